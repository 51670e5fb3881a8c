//! The worker of `scripts/bench-against.sh`: built twice, once on this tree's library
//! (`evsim`) and once on another commit's (`evsim_base`, feature `base`), each in its own
//! process (a CVODE build and a CVODES build cannot share one: the two libraries export the
//! same symbols). The script drives both over stdin and alternates their batches.
//!
//! Protocol, one line each way: `SCENARIO SOLVER RTOL OUTPUT_STEP REPS` in, the seconds per
//! drive (over REPS drives) out. Uses only the API both commits share.

use std::hint::black_box;
use std::io::{BufRead, Write};
use std::time::Instant;

#[cfg(feature = "base")]
use evsim_base as lib;
#[cfg(not(feature = "base"))]
use evsim as lib;

fn main() {
    let stdin = std::io::stdin();
    let mut out = std::io::stdout().lock();
    for line in stdin.lock().lines() {
        let line = line.expect("stdin");
        let w: Vec<&str> = line.split_whitespace().collect();
        let [scenario, solver, rtol, output_step, reps] = w[..] else {
            panic!("bad request {line:?}");
        };
        let s = lib::scenario::Scenario::builtin(scenario).expect("a built-in scenario");
        let o = lib::sim::SimOptions {
            solver: match solver {
                "cvode" => lib::sim::SolverKind::Cvode,
                "rk45" => lib::sim::SolverKind::Rk45,
                #[cfg(not(feature = "base"))]
                "rodas" => lib::sim::SolverKind::Rodas,
                other => panic!("no solver {other:?} in this build"),
            },
            rtol: rtol.parse().expect("rtol"),
            output_step: output_step.parse().expect("output step"),
            ..Default::default()
        };
        let reps: u32 = reps.parse().expect("reps");
        let start = Instant::now();
        for _ in 0..reps {
            black_box(lib::sim::simulate(black_box(&s), &o).unwrap());
        }
        let t = start.elapsed().as_secs_f64() / f64::from(reps);
        writeln!(out, "{t:e}").unwrap();
        out.flush().unwrap();
    }
}
