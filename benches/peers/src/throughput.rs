//! Throughput: a batch of varied scenarios through evsim's library, on one thread and on all
//! cores (std threads taking the next scenario from a shared counter).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use evsim::model::StateVec;
use evsim::scenario::Scenario;
use evsim::sim::{SolverKind, simulate};

use crate::solvers::evsim_options;

/// SplitMix64: a small deterministic generator, so a seed names the batch.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `n` scenarios from `seed`: the default profile with random cruise and brake amplitudes,
/// random mass, capacity, brake torque and δ (log-uniform), and random variants, each
/// written as a scenario file and read back by `Scenario::from_toml_str`.
pub fn scenarios(n: usize, seed: u64) -> Result<Vec<Scenario>, String> {
    let mut rng = SplitMix(seed);
    (0..n)
        .map(|k| {
            let mass = rng.uniform(150.0, 300.0);
            let capacity = rng.uniform(90.0, 270.0);
            let brake = rng.uniform(100.0, 300.0);
            let delta = 10f64.powf(rng.uniform(-3.5, -2.5));
            let cruise = rng.uniform(15.0, 45.0);
            let braking = rng.uniform(10.0, 45.0);
            let voltage = if rng.next() & 1 == 0 { "seed" } else { "consistent" };
            let cutoff = if rng.next() & 1 == 0 { "zero" } else { "non-positive" };
            let text = format!(
                "name = \"batch-{k}\"\n\
                 battery_voltage = \"{voltage}\"\n\
                 cutoff = \"{cutoff}\"\n\
                 [parameters]\n\
                 mass = {mass}\n\
                 capacity_ah = {capacity}\n\
                 brake_torque = {brake}\n\
                 delta = {delta}\n\
                 [profile]\n\
                 points = [[0.0, 0.0], [2.0, 0.0], [12.0, {cruise}], [40.0, {cruise}], [50.0, 0.0], \
                 [52.0, 0.0], [54.0, -{braking}], [60.0, -{braking}], [62.0, 0.0]]\n"
            );
            Scenario::from_toml_str(&text).map_err(|e| format!("scenario {k}: {e}"))
        })
        .collect()
}

/// One pass over the batch.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Pass {
    /// Threads used.
    pub threads: usize,
    /// Wall time, s.
    pub seconds: f64,
    /// Drives per second.
    pub drives_per_second: f64,
    /// Runs that failed.
    pub failures: usize,
}

/// The batch through `kind` at `tol` on `threads` threads; the final states, in batch order,
/// so that passes can be compared.
pub fn pass(
    batch: &[Scenario],
    kind: SolverKind,
    tol: f64,
    threads: usize,
) -> (Pass, Vec<Option<StateVec>>) {
    let options = evsim_options(kind, tol);
    let next = AtomicUsize::new(0);
    let start = Instant::now();
    let mut parts: Vec<Vec<(usize, Option<StateVec>)>> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut out = Vec::new();
                    loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        let Some(scenario) = batch.get(k) else { break };
                        let end = simulate(scenario, &options)
                            .ok()
                            .and_then(|sim| sim.last().map(|s| s.state));
                        out.push((k, end));
                    }
                    out
                })
            })
            .collect();
        workers
            .into_iter()
            .map(|w| w.join().unwrap_or_default())
            .collect()
    });
    let seconds = start.elapsed().as_secs_f64();
    let mut ends = vec![None; batch.len()];
    for (k, end) in parts.drain(..).flatten() {
        ends[k] = end;
    }
    let failures = ends.iter().filter(|e| e.is_none()).count();
    (
        Pass {
            threads,
            seconds,
            drives_per_second: batch.len() as f64 / seconds,
            failures,
        },
        ends,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::Drive;

    #[test]
    fn the_batch_is_deterministic_and_varied() {
        let a = scenarios(20, 7).unwrap();
        let b = scenarios(20, 7).unwrap();
        assert_eq!(a, b);
        let masses: Vec<f64> = a
            .iter()
            .map(|s| Drive::from_scenario(s).unwrap().vehicle.mass)
            .collect();
        assert!(masses.iter().all(|m| (150.0..300.0).contains(m)));
        assert!(masses.windows(2).any(|w| w[0] != w[1]));
        assert_ne!(scenarios(1, 8).unwrap(), scenarios(1, 7).unwrap());
    }

    /// Threads change nothing but the time: every drive ends in the same state.
    #[test]
    fn threads_give_the_same_drives() {
        let batch = scenarios(6, 3).unwrap();
        let (one, ends1) = pass(&batch, SolverKind::Rk45, 1e-6, 1);
        let (two, ends2) = pass(&batch, SolverKind::Rk45, 1e-6, 2);
        assert_eq!((one.failures, two.failures), (0, 0));
        assert_eq!(ends1, ends2);
    }
}
