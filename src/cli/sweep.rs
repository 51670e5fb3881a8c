//! `evsim sweep` and `evsim merge`: thin layers over [`evsim::sweep`].

use std::path::PathBuf;

use clap::Args;

use super::{CliResult, Failure};

/// `evsim sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// The sweep spec (TOML): base scenario, axes, combination.
    #[arg(value_name = "SPEC.toml")]
    pub spec: PathBuf,
    /// Write the results table (Parquet). Finished runs go to OUT.checkpoint as they come;
    /// the same command run again resumes from it.
    #[arg(long, value_name = "FILE.parquet")]
    pub out: Option<PathBuf>,
    /// Also write the table as CSV (units in the header).
    #[arg(long, value_name = "FILE.csv")]
    pub csv: Option<PathBuf>,
    /// Threads to run on (default: one per core).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1024), value_name = "N")]
    pub threads: Option<u16>,
    /// Run shard I of N (I from 0): the runs whose id is I modulo N. Inside a Slurm job
    /// array, SLURM_ARRAY_TASK_ID, _COUNT and _MIN give it when this is absent.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Print the run count and the first runs' inputs, and run nothing.
    #[arg(long)]
    pub dry_run: bool,
}

/// `evsim merge`.
#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The shards' tables (Parquet) of one sweep.
    #[arg(value_name = "TABLE.parquet", required = true, num_args = 1..)]
    pub tables: Vec<PathBuf>,
    /// Write the merged table (Parquet).
    #[arg(long, value_name = "FILE.parquet")]
    pub out: PathBuf,
    /// Also write it as CSV.
    #[arg(long, value_name = "FILE.csv")]
    pub csv: Option<PathBuf>,
}

#[cfg(not(feature = "sweep"))]
pub fn sweep_cmd(_: SweepArgs) -> CliResult {
    Err(Failure::input(
        "sweep is not in this build (built without the `sweep` feature)",
    ))
}

#[cfg(not(feature = "sweep"))]
pub fn merge_cmd(_: MergeArgs) -> CliResult {
    Err(Failure::input(
        "merge is not in this build (built without the `sweep` feature)",
    ))
}

#[cfg(feature = "sweep")]
pub use with_sweep::{merge_cmd, sweep_cmd};

#[cfg(feature = "sweep")]
mod with_sweep {
    use std::io::IsTerminal;
    use std::path::{Path, PathBuf};
    use std::time::Instant;

    use evsim::sweep::{
        Checkpoint, Combine, Plan, Shard, SweepError, Table, TableMeta, csv_header, execute, merge,
        write_atomically, write_parquet,
    };

    use super::{CliResult, Failure, MergeArgs, SweepArgs};

    /// An output file's directory must exist before any run starts.
    fn check_writable(path: &Path) -> CliResult {
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        if dir.is_dir() && !path.is_dir() {
            Ok(())
        } else {
            Err(Failure::input(format!(
                "cannot write {}: {}",
                path.display(),
                if path.is_dir() {
                    "it is a directory"
                } else {
                    "no such directory"
                }
            )))
        }
    }

    fn failure(e: SweepError) -> Failure {
        Failure {
            code: if e.is_input_error() { 2 } else { 1 },
            message: e.to_string(),
        }
    }

    /// The checkpoint beside the table: `runs.parquet` → `runs.parquet.checkpoint`.
    fn checkpoint_path(out: &Path) -> PathBuf {
        let mut name = out.as_os_str().to_owned();
        name.push(".checkpoint");
        PathBuf::from(name)
    }

    /// Peak resident memory of this process, MiB (Linux; `None` elsewhere).
    fn peak_rss_mib() -> Option<f64> {
        let status = std::fs::read_to_string("/proc/self/status").ok()?;
        let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
        let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kib / 1024.0)
    }

    fn write_outputs(table: &Table, out: &Path, csv: Option<&Path>) -> Result<(), SweepError> {
        write_parquet(table, out)?;
        if let Some(path) = csv {
            write_atomically(path, |file| {
                let mut w = std::io::BufWriter::new(file);
                table
                    .write_csv(&mut w)
                    .map_err(|e| SweepError::Table(format!("{}: {e}", path.display())))?;
                std::io::Write::flush(&mut w).map_err(|source| SweepError::Io {
                    path: path.into(),
                    source,
                })
            })?;
        }
        Ok(())
    }

    fn dry_run(plan: &Plan, spec: &Path, shard: Shard) {
        let axes: Vec<String> = plan
            .axes()
            .iter()
            .map(|a| format!("{} ({} values)", a.key, a.values.len()))
            .collect();
        let o = plan.options();
        println!(
            "{}: {} runs, {} of {}; base '{}', solver {}, rtol {:e}",
            spec.display(),
            plan.total_runs(),
            match plan.combine() {
                Combine::Product => "product",
                Combine::Zip => "zip",
            },
            if axes.is_empty() {
                "no axes".to_string()
            } else {
                axes.join(", ")
            },
            plan.base().name,
            o.solver,
            o.rtol
        );
        let ids: Vec<u64> = shard.ids(plan.total_runs()).collect();
        if shard != Shard::ALL {
            println!("shard {shard}: {} runs", ids.len());
        }
        let header = csv_header(&plan.input_columns());
        let n_inputs = plan.axes().len();
        println!("{}", header[..=n_inputs].join("\t"));
        for &id in ids.iter().take(10) {
            let row: Vec<String> = std::iter::once(id.to_string())
                .chain(plan.inputs(id).iter().map(ToString::to_string))
                .collect();
            println!("{}", row.join("\t"));
        }
        if ids.len() > 10 {
            println!("... ({} more)", ids.len() - 10);
        }
    }

    pub fn sweep_cmd(a: SweepArgs) -> CliResult {
        let plan = Plan::from_file(&a.spec).map_err(failure)?;
        let shard = match &a.shard {
            Some(s) => s.parse::<Shard>()?,
            None => Shard::from_slurm(|k| std::env::var(k).ok())?.unwrap_or(Shard::ALL),
        };
        if a.dry_run {
            dry_run(&plan, &a.spec, shard);
            return Ok(());
        }
        let Some(out) = a.out.as_deref() else {
            return Err(Failure::input(
                "sweep needs --out FILE.parquet (or --dry-run)",
            ));
        };
        check_writable(out)?;
        if let Some(csv) = &a.csv {
            check_writable(csv)?;
        }
        let threads = a
            .threads
            .map(usize::from)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));

        let (checkpoint, done) =
            Checkpoint::open(&checkpoint_path(out), &plan, shard).map_err(failure)?;
        let resumed = done.len() as u64;
        if resumed > 0 {
            eprintln!(
                "evsim: resuming from {}: {resumed} runs already done",
                checkpoint.path().display()
            );
        }
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(shard.ids(plan.total_runs()).count() as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{msg} [{bar:40}] {pos}/{len} runs, {per_sec}, ETA {eta}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            bar.set_message("sweep");
            bar
        });
        let start = Instant::now();
        let result = execute(
            &plan,
            shard,
            threads,
            done,
            |row| checkpoint.append(row),
            |done, total| {
                if let Some(b) = &bar {
                    b.set_length(total);
                    b.set_position(done);
                    if done == resumed {
                        b.reset_eta(); // runs resumed from the checkpoint took no time here
                    }
                }
            },
        );
        let elapsed = start.elapsed().as_secs_f64();
        if let Some(b) = &bar {
            b.finish_and_clear();
        }
        let rows = result.map_err(failure)?;
        let table = Table {
            inputs: plan.input_columns(),
            rows,
            meta: TableMeta {
                fingerprint: plan.fingerprint(),
                total_runs: plan.total_runs(),
                shard: (shard != Shard::ALL).then_some(shard),
                spec: plan.spec().to_string(),
            },
        };
        write_outputs(&table, out, a.csv.as_deref()).map_err(failure)?;
        checkpoint.remove().map_err(failure)?;

        let ran = table.rows.len() as u64 - resumed;
        let failed: Vec<_> = table.failed().collect();
        let mut wrote = out.display().to_string();
        if let Some(c) = &a.csv {
            wrote.push_str(&format!(", {}", c.display()));
        }
        println!(
            "evsim: {} runs{} ({} failed); ran {ran} in {elapsed:.2} s ({:.1} runs/s on {threads} thread{}){}; wrote {wrote}",
            table.rows.len(),
            if shard == Shard::ALL {
                String::new()
            } else {
                format!(" of shard {shard}")
            },
            failed.len(),
            ran as f64 / elapsed.max(1e-9),
            if threads == 1 { "" } else { "s" },
            peak_rss_mib()
                .map(|m| format!(", peak RSS {m:.1} MiB"))
                .unwrap_or_default(),
        );
        match failed.first() {
            None => Ok(()),
            Some(first) => Err(Failure {
                code: 1,
                message: format!(
                    "{} of {} runs failed (first: run {}: {}); every row is in {wrote}",
                    failed.len(),
                    table.rows.len(),
                    first.run,
                    first.error.as_deref().unwrap_or_default()
                ),
            }),
        }
    }

    pub fn merge_cmd(a: MergeArgs) -> CliResult {
        check_writable(&a.out)?;
        if let Some(csv) = &a.csv {
            check_writable(csv)?;
        }
        let table = merge(&a.tables).map_err(failure)?;
        write_outputs(&table, &a.out, a.csv.as_deref()).map_err(failure)?;
        println!(
            "evsim: merged {} tables, {} runs ({} failed); wrote {}",
            a.tables.len(),
            table.rows.len(),
            table.failed().count(),
            a.out.display()
        );
        Ok(())
    }
}
