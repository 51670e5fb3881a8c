//! The harness of `scripts/bench-against.sh`: the default drives on this tree (`evsim`) and
//! on another commit (`evsim_base`), interleaved in rounds. Uses only the API both share.

use std::hint::black_box;
use std::time::Instant;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Seconds per drive of `f`, over enough repetitions to last about 20 ms.
fn per_drive(reps: u32, mut f: impl FnMut()) -> f64 {
    let start = Instant::now();
    for _ in 0..reps {
        f();
    }
    start.elapsed().as_secs_f64() / f64::from(reps)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rev = args.get(1).cloned().unwrap_or_else(|| "base".into());
    let rounds: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(31);
    println!("machine: {} cores; {rounds} rounds; base = {rev}", std::thread::available_parallelism().map_or(0, |n| n.get()));
    println!("{:<10} {:<6} {:>6} {:>12} {:>12} {:>8} {:>16}", "scenario", "solver", "rtol", "base", "this tree", "ratio", "ratio range");
    // EVSIM_BENCH_SOLVERS=cvode,rk45 and EVSIM_BENCH_RTOLS=1e-6,1e-8 (the defaults) choose
    // the drives timed.
    let list = |var: &str, default: &str| -> Vec<String> {
        std::env::var(var)
            .unwrap_or_else(|_| default.into())
            .split(',')
            .map(|s| s.trim().to_string())
            .collect()
    };
    let solvers = list("EVSIM_BENCH_SOLVERS", "cvode,rk45");
    let rtols: Vec<f64> = list("EVSIM_BENCH_RTOLS", "1e-6,1e-8")
        .iter()
        .map(|s| s.parse().expect("EVSIM_BENCH_RTOLS: numbers"))
        .collect();
    // The output grid's spacing (the library's default, 0.1 s; 1e3 is no grid, as the peers
    // bench runs).
    let output_step: f64 = std::env::var("EVSIM_BENCH_OUTPUT_STEP")
        .map(|s| s.parse().expect("EVSIM_BENCH_OUTPUT_STEP: a number"))
        .unwrap_or(0.1);
    for scenario in ["seed", "full-stop"] {
        for solver in solvers.iter().map(String::as_str) {
            for &rtol in &rtols {
                let new_s = evsim::scenario::Scenario::builtin(scenario).unwrap();
                let old_s = evsim_base::scenario::Scenario::builtin(scenario).unwrap();
                let new_o = evsim::sim::SimOptions {
                    solver: solver.parse().unwrap(),
                    rtol,
                    output_step,
                    ..Default::default()
                };
                let old_o = evsim_base::sim::SimOptions {
                    solver: match solver {
                        "cvode" => evsim_base::sim::SolverKind::Cvode,
                        "rk45" => evsim_base::sim::SolverKind::Rk45,
                        "rodas" => evsim_base::sim::SolverKind::Rodas,
                        other => panic!("EVSIM_BENCH_SOLVERS: no solver {other:?} in the base"),
                    },
                    rtol,
                    output_step,
                    ..Default::default()
                };
                let mut run_new = || {
                    black_box(evsim::sim::simulate(black_box(&new_s), &new_o).unwrap());
                };
                let mut run_old = || {
                    black_box(evsim_base::sim::simulate(black_box(&old_s), &old_o).unwrap());
                };
                // Repetitions per batch: about 20 ms each.
                let probe = per_drive(3, &mut run_new);
                let reps = ((0.02 / probe).ceil() as u32).clamp(1, 1000);
                let (mut old_t, mut new_t, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
                for r in 0..rounds {
                    // Alternate which goes first, so neither always runs on a warmer cache.
                    let (o, n) = if r % 2 == 0 {
                        let o = per_drive(reps, &mut run_old);
                        (o, per_drive(reps, &mut run_new))
                    } else {
                        let n = per_drive(reps, &mut run_new);
                        (per_drive(reps, &mut run_old), n)
                    };
                    old_t.push(o);
                    new_t.push(n);
                    ratios.push(n / o);
                }
                let (lo, hi) = ratios.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &r| (a.min(r), b.max(r)));
                println!(
                    "{scenario:<10} {solver:<6} {rtol:>6.0e} {:>9.1} µs {:>9.1} µs {:>8.3} {:>7.3}–{:<7.3}",
                    median(&mut old_t) * 1e6,
                    median(&mut new_t) * 1e6,
                    median(&mut ratios),
                    lo,
                    hi
                );
            }
        }
    }
}
