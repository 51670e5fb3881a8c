//! `evsim cycle`'s library path (trace and vehicle loaded once, [`run_cycle`] timed) on each
//! built-in cycle with each backend at rtol 1e-8, the CLI's default tolerance, plus `auto`,
//! the default backend, on UDDS. `cargo bench --bench drive_cycles`; the rows are in
//! docs/PERFORMANCE.md ("Drive cycles"). Few samples: a full run takes a few minutes.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use evsim::cycle::{BUILTIN_CYCLES, Trace, Vehicle, run_cycle};
use evsim::sim::{SimOptions, SolverKind};

fn cycles(c: &mut Criterion) {
    let vehicle = Vehicle::load("city-ev").expect("the built-in vehicle loads");
    for name in BUILTIN_CYCLES {
        let trace = Trace::builtin(name).expect("a built-in cycle");
        let mut group = c.benchmark_group(format!("cycle/{name}"));
        group
            .sample_size(10)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(3));
        let mut kinds = SolverKind::available_kinds();
        if name == "udds" {
            kinds.push(SolverKind::Auto);
        }
        for solver in kinds {
            let options = SimOptions {
                solver,
                rtol: 1e-8,
                ..SimOptions::default()
            };
            group.bench_with_input(BenchmarkId::new(solver.name(), "1e-8"), &options, |b, o| {
                b.iter(|| {
                    let run = run_cycle(vehicle.clone(), trace.clone(), black_box(o))
                        .expect("the cycle runs");
                    assert!(run.error.is_none(), "{name} on {solver}: {:?}", run.error);
                    black_box(run.summary.energy_net_wh)
                })
            });
        }
        group.finish();
    }
}

criterion_group!(benches, cycles);
criterion_main!(benches);
