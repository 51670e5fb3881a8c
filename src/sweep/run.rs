//! Running a sweep: each run on its own, on a rayon pool, every finished row handed to the
//! caller at once (to checkpoint it) and the table kept in run-id order.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::mpsc;
use std::time::Instant;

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

/// Run the shard's runs that `done` does not already hold, on `threads` threads.
///
/// `finished` gets each row as soon as it is computed (in completion order), from the
/// calling thread: the place to checkpoint it. `progress` gets (rows so far, rows of the
/// shard) after each. Returns every row of the shard, `done`'s included, in run-id order.
/// An error from `finished` stops the sweep after the runs in flight.
pub fn execute(
    plan: &Plan,
    shard: Shard,
    threads: usize,
    done: Vec<RunRow>,
    mut finished: impl FnMut(&RunRow) -> Result<(), SweepError>,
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
    rows.reserve(pending.len());
    progress(rows.len() as u64, shard_total);

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .thread_name(|i| format!("evsim-sweep-{i}"))
        .build()
        .map_err(|e| SweepError::Table(format!("cannot start {threads} threads: {e}")))?;
    let stop = std::sync::atomic::AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<RunRow>();
    let mut failure = None;
    std::thread::scope(|scope| {
        let (pending, stop) = (&pending, &stop);
        scope.spawn(move || {
            pool.install(|| {
                use rayon::prelude::*;
                pending.par_iter().for_each_with(tx, |tx, &id| {
                    if !stop.load(std::sync::atomic::Ordering::Relaxed) {
                        // The receiver only goes away once the sweep is over.
                        let _ = tx.send(run_one(plan, id));
                    }
                });
            });
        });
        for row in rx {
            if failure.is_none() {
                if let Err(e) = finished(&row) {
                    stop.store(true, std::sync::atomic::Ordering::Relaxed);
                    failure = Some(e);
                }
                rows.push(row);
                progress(rows.len() as u64, shard_total);
            }
        }
    });
    if let Some(e) = failure {
        return Err(e);
    }
    rows.sort_by_key(|r| r.run);
    rows.dedup_by_key(|r| r.run);
    Ok(rows)
}
