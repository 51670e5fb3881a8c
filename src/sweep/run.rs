//! Running a sweep: each run on its own, on a rayon pool, every finished row handed to the
//! caller at once, on its worker (to checkpoint it), and the table kept in run-id order.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

use crate::report::Summary;
use crate::sim::{SimError, simulate};

use super::table::{RunOutputs, RunRow, STATS};
use super::{Plan, Shard, SweepError};

/// The output step of a sweep's runs, s: longer than any drive, so that no run samples a
/// trajectory it would throw away. A run's summary comes from its peaks, its events and its
/// final state, which do not depend on the output grid.
pub const SUMMARY_OUTPUT_STEP: f64 = 1e9;

/// Run `id` of the plan: its row, failed or not. Never panics; a panic inside the run is a
/// failed row.
pub fn run_one(plan: &Plan, id: u64) -> RunRow {
    let inputs = plan.inputs(id);
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        let (scenario, options) = match plan.build(id) {
            Ok(x) => x,
            Err(e) => return (None, Some(e.to_string()), 0.0),
        };
        let start = Instant::now();
        let result = simulate(&scenario, &options);
        let wall = start.elapsed().as_secs_f64();
        match result {
            Ok(sim) => (Some(Summary::new(&sim, None)), None, wall),
            Err(SimError {
                error,
                partial: Some(partial),
            }) => {
                let message = error.to_string();
                (
                    Some(Summary::new(&partial, Some(message.clone()))),
                    Some(message),
                    wall,
                )
            }
            Err(SimError {
                error,
                partial: None,
            }) => (None, Some(error.to_string()), wall),
        }
    }));
    let (summary, error, wall_time) = outcome.unwrap_or_else(|payload| {
        let what = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        (None, Some(format!("internal error: {what}")), 0.0)
    });
    RunRow {
        run: id,
        inputs,
        error,
        stats: summary
            .as_ref()
            .map(|s| STATS.map(|(_, get)| get(&s.stats)))
            .unwrap_or_default(),
        outputs: summary.as_ref().map(RunOutputs::of),
        wall_time,
    }
}

/// How often the calling thread reports progress while the runs go on.
const PROGRESS_EVERY: Duration = Duration::from_millis(100);

/// Run the shard's runs that `done` does not already hold, on `threads` threads.
///
/// `finished` gets each row as soon as it is computed, on the worker thread that computed
/// it (in completion order): the place to checkpoint it. It runs on the workers so that
/// the sweep has no serial per-row work: a calling thread that took every row would need a
/// core of its own, and on a machine with as many cores as threads it takes that core from
/// the runs. `progress` gets (rows so far, rows of the shard) from the calling thread, every
/// [`PROGRESS_EVERY`] and once at the end. Returns every row of the shard, `done`'s
/// included, in run-id order. An error from `finished` stops the sweep after the runs in
/// flight.
pub fn execute(
    plan: &Plan,
    shard: Shard,
    threads: usize,
    done: Vec<RunRow>,
    finished: impl Fn(&RunRow) -> Result<(), SweepError> + Sync,
    mut progress: impl FnMut(u64, u64),
) -> Result<Vec<RunRow>, SweepError> {
    let total = plan.total_runs();
    let mut have = vec![false; total.div_ceil(shard.count) as usize];
    for r in &done {
        if r.run < total && shard.contains(r.run) {
            have[(r.run / shard.count) as usize] = true;
        }
    }
    let pending: Vec<u64> = shard
        .ids(total)
        .filter(|id| !have[(id / shard.count) as usize])
        .collect();
    let shard_total = have.len() as u64;
    let mut rows = done;
    progress(rows.len() as u64, shard_total);

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .thread_name(|i| format!("evsim-sweep-{i}"))
        .build()
        .map_err(|e| SweepError::Table(format!("cannot start {threads} threads: {e}")))?;
    let stop = AtomicBool::new(false);
    let failure = Mutex::new(None);
    let count = AtomicU64::new(rows.len() as u64);
    // Nothing is sent: the pool's end hangs up when the runs are over.
    let (over, runs_over) = mpsc::channel::<()>();
    let computed = std::thread::scope(|scope| {
        let (pending, stop, failure, count, finished) =
            (&pending, &stop, &failure, &count, &finished);
        let runs = scope.spawn(move || {
            let _over = over;
            pool.install(|| {
                use rayon::prelude::*;
                pending
                    .par_iter()
                    .filter_map(|&id| {
                        if stop.load(Ordering::Relaxed) {
                            return None;
                        }
                        let row = run_one(plan, id);
                        if let Err(e) = finished(&row) {
                            stop.store(true, Ordering::Relaxed);
                            failure
                                .lock()
                                .unwrap_or_else(PoisonError::into_inner)
                                .get_or_insert(e);
                            return None;
                        }
                        count.fetch_add(1, Ordering::Relaxed);
                        Some(row)
                    })
                    .collect::<Vec<RunRow>>()
            })
        });
        while let Err(RecvTimeoutError::Timeout) = runs_over.recv_timeout(PROGRESS_EVERY) {
            progress(count.load(Ordering::Relaxed), shard_total);
        }
        runs.join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    });
    if let Some(e) = failure.into_inner().unwrap_or_else(PoisonError::into_inner) {
        return Err(e);
    }
    rows.extend(computed);
    progress(rows.len() as u64, shard_total);
    rows.sort_by_key(|r| r.run);
    rows.dedup_by_key(|r| r.run);
    Ok(rows)
}
