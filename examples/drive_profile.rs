//! One built-in drive, repeated, for instruction-count profiles:
//! `cargo build --release --example drive_profile`, then
//! `valgrind --tool=callgrind target/release/examples/drive_profile seed rodas 1e-8 11`.
//! Arguments: scenario (seed, full-stop), solver, rtol, repetitions. No output grid (one row
//! at the start; the boundary rows are always recorded), atol = rtol, as the peers bench.
//! The per-drive cost is the difference of two runs' totals over the difference of their
//! repetitions, which removes the process's fixed cost.

use evsim::scenario::Scenario;
use evsim::sim::{SimOptions, simulate};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, default: &str| args.get(i).cloned().unwrap_or_else(|| default.into());
    let scenario = match arg(0, "seed").as_str() {
        "seed" => Scenario::seed(),
        "full-stop" => Scenario::full_stop(),
        other => {
            eprintln!("drive_profile: unknown scenario {other:?} (seed, full-stop)");
            std::process::exit(2);
        }
    };
    let (solver, rtol, reps) = match (
        arg(1, "rodas").parse(),
        arg(2, "1e-8").parse::<f64>(),
        arg(3, "1").parse::<u32>(),
    ) {
        (Ok(s), Ok(r), Ok(n)) => (s, r, n),
        _ => {
            eprintln!("drive_profile: usage: drive_profile SCENARIO SOLVER RTOL REPETITIONS");
            std::process::exit(2);
        }
    };
    let options = SimOptions {
        output_step: 1e3,
        ..SimOptions::new(solver, rtol)
    };
    let mut steps = 0;
    for _ in 0..reps {
        match simulate(std::hint::black_box(&scenario), &options) {
            Ok(sim) => steps = sim.stats.steps,
            Err(e) => {
                eprintln!("drive_profile: {e}");
                std::process::exit(1);
            }
        }
    }
    println!(
        "{} {solver:?} rtol {rtol:e}: {steps} steps, {reps} drives",
        scenario.name
    );
}
