//! The checkpoint: a side file to which every finished run is appended as one CSV line, so
//! that a sweep stopped by Ctrl-C, a kill or a crash loses only the runs in flight, and the
//! same command run again resumes.
//!
//! Its first line names the sweep (fingerprint, shard, run count): a checkpoint of another
//! sweep is refused, never mixed in. The second is the CSV header. A line cut short by the
//! stop is dropped (its run is done again).

use std::cell::RefCell;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

use super::table::{RunRow, csv_header, parse_record, write_record};
use super::{Plan, Shard, SweepError};

/// How often appended lines are forced to disk (a killed process loses nothing written
/// before; this bounds what a machine crash loses).
const SYNC_EVERY: Duration = Duration::from_secs(2);

/// An open checkpoint. Any thread may append to it: each line is formatted on the
/// appending thread and written whole under a lock.
#[derive(Debug)]
pub struct Checkpoint {
    path: PathBuf,
    file: Mutex<Appending>,
}

/// The file and when it was last forced to disk.
#[derive(Debug)]
struct Appending {
    file: File,
    last_sync: Instant,
}

thread_local! {
    /// Each thread's CSV writer for checkpoint lines, kept so that a line costs no
    /// allocation.
    static LINE: RefCell<csv::Writer<Line>> = RefCell::new(
        csv::WriterBuilder::new()
            .terminator(csv::Terminator::Any(b'\n'))
            .from_writer(Line::default()),
    );
}

/// The bytes of one line, to be taken from under the CSV writer that fills them.
#[derive(Debug, Default)]
struct Line(RefCell<Vec<u8>>);

impl Write for Line {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.get_mut().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn identity(plan: &Plan, shard: Shard) -> String {
    format!(
        "# evsim sweep checkpoint: fingerprint {:016x}, shard {shard}, {} runs",
        plan.fingerprint(),
        plan.total_runs()
    )
}

impl Checkpoint {
    /// Open the checkpoint at `path` for the plan's shard: the rows it already holds, and the
    /// file ready to append to. A missing file is started; one that belongs to another sweep
    /// or shard is an error.
    pub fn open(
        path: &Path,
        plan: &Plan,
        shard: Shard,
    ) -> Result<(Checkpoint, Vec<RunRow>), SweepError> {
        let io = |e| SweepError::io(path, e);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(io)?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(io)?;
        let ident = identity(plan, shard);
        let header = csv_line(&csv_header(&plan.input_columns()));
        // Whole lines only: what follows the last newline was cut short.
        let whole = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let mut rows = Vec::new();
        let text = std::str::from_utf8(&bytes[..whole]).unwrap_or("");
        let (first, rest) = text.split_once('\n').unwrap_or((text, ""));
        let torn_start = whole == 0 && ident.as_bytes().starts_with(&bytes);
        if first != ident && !torn_start {
            let found = String::from_utf8_lossy(&bytes[..bytes.len().min(120)]);
            let found = found.lines().next().unwrap_or_default();
            return Err(SweepError::CheckpointMismatch {
                path: path.into(),
                found: found
                    .trim_start_matches("# evsim sweep checkpoint: ")
                    .into(),
                expected: ident
                    .trim_start_matches("# evsim sweep checkpoint: ")
                    .into(),
            });
        }
        let keep = if rest.is_empty() {
            // New, or stopped before its header was whole: start it (again).
            file.set_len(0).map_err(io)?;
            file.seek(SeekFrom::Start(0)).map_err(io)?;
            let mut start = format!("{ident}\n").into_bytes();
            start.extend_from_slice(&header);
            file.write_all(&start).map_err(io)?;
            None
        } else {
            let mut reader = csv::ReaderBuilder::new()
                .has_headers(true)
                .from_reader(rest.as_bytes());
            let found = reader.headers().map_err(|e| bad(path, &e))?.clone();
            let want = csv::StringRecord::from(csv_header(&plan.input_columns()));
            if found != want {
                return Err(SweepError::Table(format!(
                    "{}: the columns are not this sweep's",
                    path.display()
                )));
            }
            let columns = plan.input_columns();
            let mut seen = vec![false; plan.total_runs().div_ceil(shard.count) as usize];
            for record in reader.records() {
                let record = record.map_err(|e| bad(path, &e))?;
                let row = parse_record(&record, &columns)
                    .map_err(|e| SweepError::Table(format!("{}: {e}", path.display())))?;
                if row.run >= plan.total_runs() || !shard.contains(row.run) {
                    return Err(SweepError::Table(format!(
                        "{}: run {} is not in shard {shard}",
                        path.display(),
                        row.run
                    )));
                }
                if row.inputs != plan.inputs(row.run) {
                    return Err(SweepError::Table(format!(
                        "{}: the inputs of run {} are not this sweep's",
                        path.display(),
                        row.run
                    )));
                }
                let slot = &mut seen[(row.run / shard.count) as usize];
                if !*slot {
                    *slot = true;
                    rows.push(row);
                }
            }
            Some(whole as u64)
        };
        if let Some(len) = keep {
            file.set_len(len).map_err(io)?;
        }
        file.seek(SeekFrom::End(0)).map_err(io)?;
        file.sync_data().map_err(io)?;
        Ok((
            Checkpoint {
                path: path.into(),
                file: Mutex::new(Appending {
                    file,
                    last_sync: Instant::now(),
                }),
            },
            rows,
        ))
    }

    /// Append a finished run: one line, written at once (one `write` call, so that another
    /// thread's line never lands inside it and a kill tears at most the last line).
    pub fn append(&self, row: &RunRow) -> Result<(), SweepError> {
        LINE.with_borrow_mut(|line| {
            let io = |e| SweepError::io(&self.path, e);
            line.get_ref().0.borrow_mut().clear();
            write_record(line, row)
                .and_then(|()| Ok(line.flush()?))
                .map_err(|e| io(e.into()))?;
            let bytes = &mut *line.get_ref().0.borrow_mut();
            let mut out = self.file.lock().unwrap_or_else(PoisonError::into_inner);
            let written = out.file.write_all(bytes);
            bytes.clear();
            written.map_err(io)?;
            if out.last_sync.elapsed() >= SYNC_EVERY {
                out.file.sync_data().map_err(io)?;
                out.last_sync = Instant::now();
            }
            Ok(())
        })
    }

    /// The sweep is written: the checkpoint goes.
    pub fn remove(self) -> Result<(), SweepError> {
        drop(self.file.into_inner());
        std::fs::remove_file(&self.path).map_err(|e| SweepError::io(&self.path, e))
    }

    /// Where it is.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

fn bad(path: &Path, e: &csv::Error) -> SweepError {
    SweepError::Table(format!("{}: {e}", path.display()))
}

/// One CSV line, newline included.
fn csv_line(fields: &[String]) -> Vec<u8> {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    // Writing to a Vec cannot fail.
    let _ = w.write_record(fields);
    w.into_inner().unwrap_or_default()
}
