//! What the Rust path costs over plain C: the seed drive through evsim (safe CVODE wrapper,
//! shared event engine, simulation driver) against the same drive written in C against the
//! same SUNDIALS (`benches/c-baseline/c/ev_seed.c`), in one criterion run.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use evsim::scenario::Scenario;
use evsim::sim::{SimOptions, SolverKind, simulate};

fn wrapper_cost(c: &mut Criterion) {
    if !evsim_c_baseline::AVAILABLE {
        eprintln!("wrapper-cost: no C baseline in this build (evsim on its vendored SUNDIALS)");
        return;
    }
    let scenario = Scenario::seed();
    let mut group = c.benchmark_group("wrapper-cost/seed");
    for rtol in [1e-4, 1e-6, 1e-8, 1e-10] {
        let options = SimOptions {
            solver: SolverKind::Cvode,
            rtol,
            ..SimOptions::default()
        };
        // Both must do the same work: same final state to the tolerance, same step counts
        // within a few percent (the event engines differ: CVODE's own vs evsim's).
        let rust = simulate(&scenario, &options).expect("rust drive");
        let c_run = evsim_c_baseline::seed_drive(rtol, options.output_step).expect("C drive");
        let last = rust.last().unwrap().state;
        for (k, (rust_v, c_v)) in last.iter().zip(&c_run.state).take(3).enumerate() {
            let scale = rust_v.abs().max(1.0);
            assert!(
                (rust_v - c_v).abs() < 1e3 * rtol * scale,
                "rtol {rtol}: state {k} {rust_v} vs C {c_v}"
            );
        }
        eprintln!(
            "rtol {rtol:e}: rust {} steps / {} rhs, C {} steps / {} rhs",
            rust.stats.steps, rust.stats.rhs_evals, c_run.steps, c_run.rhs_evals
        );
        let label = format!("{rtol:e}");
        group.bench_with_input(BenchmarkId::new("rust-evsim", &label), &options, |b, o| {
            b.iter(|| simulate(black_box(&scenario), o).expect("rust drive"))
        });
        group.bench_with_input(BenchmarkId::new("plain-c", &label), &rtol, |b, &r| {
            b.iter(|| evsim_c_baseline::seed_drive(black_box(r), 0.1).expect("C drive"))
        });
    }
    group.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3))
}

criterion_group! { name = benches; config = config(); targets = wrapper_cost }
criterion_main!(benches);
