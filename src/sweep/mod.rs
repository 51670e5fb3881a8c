//! Sweeps: thousands of variants of a scenario, run in parallel, collected as one table
//! (feature `sweep`).
//!
//! A sweep spec (TOML) names a base scenario, fixed changes to it, and axes over any
//! scenario key ([`crate::scenario_keys`]) or over the solver, `rtol` and `atol`:
//!
//! ```toml
//! scenario = "seed"            # built-in name, or a scenario file (relative to the spec)
//! combine = "product"          # or "zip": the k-th value of every axis together
//! solver = "rk45"              # defaults of every run; axes may vary them
//! rtol = 1e-6
//!
//! [set]                        # fixed changes to the base scenario
//! parameters.delta = 1e-3
//!
//! [[axis]]
//! key = "parameters.mass"
//! values = [150.0, 200.0, 250.0]                              # a list
//!
//! [[axis]]
//! key = "parameters.capacity_ah"
//! linear = { from = 90.0, to = 270.0, count = 5 }            # or log = { ... }
//!
//! [[axis]]
//! key = "parameters.brake_torque"
//! lhs = { from = 100.0, to = 300.0, count = 4, seed = 1 }    # or random = { ... };
//!                                                             # scale = "log" for either
//! ```
//!
//! Runs are numbered in the order of the expansion — for `product`, the last axis varies
//! fastest, as in nested loops over the axes in spec order — and that number is the run id.
//! Each run is independent and deterministic, so the table does not depend on the thread
//! count, the sharding or interruptions: rows are written in run-id order, identical bit for
//! bit but for the wall time.
//!
//! - [`Plan`]: the validated spec and its expansion (`spec.rs`; axes in `axis.rs`);
//! - [`execute`]: the runs of a shard on a thread pool, each finished row handed over at once
//!   on its worker (`run.rs`), and [`Checkpoint`], the side file that makes a sweep resumable
//!   (`checkpoint.rs`);
//! - [`Table`]: the results (`table.rs`), written as Parquet with units in the field
//!   metadata ([`write_parquet`], `parquet.rs`) or CSV, and [`merge`] for shards (`merge.rs`).

mod axis;
mod checkpoint;
mod merge;
mod parquet;
mod run;
mod spec;
mod table;

use std::path::{Path, PathBuf};

pub use axis::{Scale, SplitMix64, Spread, fnv1a};
pub use checkpoint::Checkpoint;
pub use merge::merge;
pub use parquet::{read_parquet, write_parquet};
pub use run::{SUMMARY_OUTPUT_STEP, execute, run_one};
pub use spec::{Axis, AxisTarget, Combine, MAX_RUNS, Plan};
pub use table::{
    ColumnKind, EVENT_COUNTS, InputColumn, InputValue, OUTPUTS, RunOutputs, RunRow, STATS, Table,
    TableMeta, WALL_TIME, csv_header, csv_record, parse_record, write_record,
};

use crate::error::Error;

/// What went wrong in a sweep or a merge (a run's own failure is a row, not an error).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SweepError {
    /// The spec, a scenario, a key or a value is wrong.
    #[error(transparent)]
    Input(#[from] Error),
    /// A sweep spec could not be read.
    #[error("{path}: {message}")]
    Spec {
        /// The spec file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// A checkpoint was written by another sweep, or another shard of it.
    #[error(
        "{path} belongs to another sweep ({found}; this one is {expected}): delete it to start over, or choose another --out"
    )]
    CheckpointMismatch {
        /// The checkpoint.
        path: PathBuf,
        /// What it says it belongs to.
        found: String,
        /// What this sweep is.
        expected: String,
    },
    /// A table (Parquet, CSV or checkpoint) is not one that evsim wrote, or is damaged.
    #[error("{0}")]
    Table(String),
    /// Shards do not add up to the sweep: run ids missing or duplicated.
    #[error("{0}")]
    Incomplete(String),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The system's reason.
        source: std::io::Error,
    },
}

impl SweepError {
    /// Whether the user's input is at fault (exit code 2) rather than the results (1).
    pub fn is_input_error(&self) -> bool {
        match self {
            SweepError::Input(e) => e.is_input_error(),
            SweepError::Spec { .. }
            | SweepError::CheckpointMismatch { .. }
            | SweepError::Table(_) => true,
            SweepError::Incomplete(_) | SweepError::Io { .. } => false,
        }
    }

    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        SweepError::Io {
            path: path.into(),
            source,
        }
    }
}

/// One of `count` shards of a sweep: the runs whose id is `index` modulo `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Which shard, `0..count`.
    pub index: u64,
    /// How many shards.
    pub count: u64,
}

impl Shard {
    /// The whole sweep.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Shard `index` of `count` (`index < count`).
    pub fn new(index: u64, count: u64) -> Result<Self, Error> {
        if count == 0 || index >= count {
            return Err(Error::invalid(
                "shard",
                format!("{index}/{count}"),
                "must be I/N with N >= 1 and 0 <= I < N",
            ));
        }
        Ok(Shard { index, count })
    }

    /// Whether run `id` is in this shard.
    pub fn contains(self, id: u64) -> bool {
        id % self.count == self.index
    }

    /// The run ids of this shard among `total`.
    pub fn ids(self, total: u64) -> impl Iterator<Item = u64> {
        (self.index..total).step_by(self.count as usize)
    }

    /// From the environment of a Slurm job array: task `SLURM_ARRAY_TASK_ID` of
    /// `SLURM_ARRAY_TASK_COUNT`, counted from `SLURM_ARRAY_TASK_MIN` in steps of
    /// `SLURM_ARRAY_TASK_STEP` (default 1). `None` outside an array; an error when the
    /// variables are there but do not make a shard. `var` looks a variable up (`std::env::var`
    /// in the CLI).
    pub fn from_slurm(var: impl Fn(&str) -> Option<String>) -> Result<Option<Self>, Error> {
        let Some(id) = var("SLURM_ARRAY_TASK_ID") else {
            return Ok(None);
        };
        let number = |name: &str, default: Option<u64>| -> Result<u64, Error> {
            match var(name) {
                Some(v) => v
                    .trim()
                    .parse()
                    .map_err(|_| Error::invalid(name, &v, "must be a whole number >= 0")),
                None => default.ok_or_else(|| {
                    Error::invalid(name, "(unset)", "is needed with SLURM_ARRAY_TASK_ID")
                }),
            }
        };
        let id: u64 = id.trim().parse().map_err(|_| {
            Error::invalid("SLURM_ARRAY_TASK_ID", &id, "must be a whole number >= 0")
        })?;
        let count = number("SLURM_ARRAY_TASK_COUNT", None)?;
        let min = number("SLURM_ARRAY_TASK_MIN", None)?;
        let step = number("SLURM_ARRAY_TASK_STEP", Some(1))?.max(1);
        if id < min || (id - min) % step != 0 {
            return Err(Error::invalid(
                "SLURM_ARRAY_TASK_ID",
                id,
                format!("is not on the array's grid (min {min}, step {step})"),
            ));
        }
        Shard::new((id - min) / step, count).map(Some)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        let bad = || Error::invalid("shard", s, "must be I/N with N >= 1 and 0 <= I < N");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let i = i.trim().parse().map_err(|_| bad())?;
        let n = n.trim().parse().map_err(|_| bad())?;
        Shard::new(i, n)
    }
}

/// Write a file atomically: `write` fills a temporary file beside `path`, which then
/// replaces `path` in one rename, so a reader never sees a half-written table.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> Result<(), SweepError>,
) -> Result<(), SweepError> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| SweepError::io(path, std::io::Error::other("not a file name")))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut file = std::fs::File::create(&tmp).map_err(|e| SweepError::io(&tmp, e))?;
        write(&mut file)?;
        file.sync_all().map_err(|e| SweepError::io(&tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| SweepError::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_runs() {
        let total = 23;
        let mut seen = vec![0; total as usize];
        for i in 0..4 {
            let s = Shard::new(i, 4).unwrap();
            for id in s.ids(total) {
                assert!(s.contains(id));
                seen[id as usize] += 1;
            }
        }
        assert!(seen.iter().all(|&n| n == 1));
        assert_eq!(
            "2/4".parse::<Shard>().unwrap(),
            Shard { index: 2, count: 4 }
        );
        for bad in ["4/4", "1/0", "-1/3", "1", "a/b"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn slurm_array_variables_make_the_shard() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                pairs
                    .iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        assert_eq!(Shard::from_slurm(env(&[])).unwrap(), None);
        let s = Shard::from_slurm(env(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "3"),
        ]));
        assert_eq!(s.unwrap(), Some(Shard { index: 2, count: 4 }));
        // --array=0-12:4 runs tasks 0, 4, 8, 12: four shards.
        let s = Shard::from_slurm(env(&[
            ("SLURM_ARRAY_TASK_ID", "8"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_STEP", "4"),
        ]));
        assert_eq!(s.unwrap(), Some(Shard { index: 2, count: 4 }));
        let s = Shard::from_slurm(env(&[
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
        ]));
        assert!(
            s.unwrap_err()
                .to_string()
                .contains("SLURM_ARRAY_TASK_COUNT")
        );
        let s = Shard::from_slurm(env(&[
            ("SLURM_ARRAY_TASK_ID", "x"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
        ]));
        assert!(s.unwrap_err().to_string().contains("SLURM_ARRAY_TASK_ID"));
    }

    #[test]
    fn atomic_writes_leave_the_old_file_on_failure() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.txt");
        std::fs::write(&path, "old").unwrap();
        let r = write_atomically(&path, |f| {
            use std::io::Write;
            f.write_all(b"half").unwrap();
            Err(SweepError::Table("stopped".into()))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            1,
            "temporary file left"
        );
        write_atomically(&path, |f| {
            use std::io::Write;
            f.write_all(b"new").map_err(|e| SweepError::io(&path, e))
        })
        .unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
    }
}
