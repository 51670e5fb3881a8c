//! The drives at four tolerances on every backend, the right-hand side alone, and horizon
//! scaling. `cargo bench --bench drive`; see docs/PERFORMANCE.md for the results.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use evsim::model::{EvModel, MOMENTUM, N_STATES, StickProfile};
use evsim::ode::JacobianSource as Jacobian;
use evsim::ode::OdeSystem;
use evsim::scenario::{Scenario, ScenarioSpec};
use evsim::sim::{CvodeSettings, SimOptions, SolverKind, simulate};

/// (label, solver, Jacobian) for every backend this build has, and CVODE once more with
/// difference-quotient Jacobians (the labels scripts/bench_report.py reads).
fn backends() -> Vec<(&'static str, SolverKind, Jacobian)> {
    let mut all: Vec<_> = SolverKind::available_kinds()
        .into_iter()
        .map(|k| match k {
            SolverKind::Cvode => ("cvode-analytic-jac", k, Jacobian::Analytic),
            _ => (k.name(), k, Jacobian::Analytic),
        })
        .collect();
    if SolverKind::Cvode.available() {
        all.push((
            "cvode-dq-jac",
            SolverKind::Cvode,
            Jacobian::DifferenceQuotient,
        ));
    }
    all
}

fn drives(c: &mut Criterion) {
    for scenario in [Scenario::seed(), Scenario::full_stop()] {
        let mut group = c.benchmark_group(format!("drive/{}", scenario.name));
        for rtol in [1e-4, 1e-6, 1e-8, 1e-10] {
            for (label, solver, jacobian) in backends() {
                let options = SimOptions {
                    solver,
                    rtol,
                    cvode: CvodeSettings {
                        jacobian,
                        ..CvodeSettings::default()
                    },
                    ..SimOptions::default()
                };
                group.bench_with_input(
                    BenchmarkId::new(label, format!("{rtol:e}")),
                    &options,
                    |b, o| {
                        b.iter(|| simulate(black_box(&scenario), o).expect("the drive completes"))
                    },
                );
            }
        }
        group.finish();
    }
}

fn rhs(c: &mut Criterion) {
    let profile = StickProfile::seed();
    let mut model = EvModel::new(Default::default(), Default::default(), &profile).unwrap();
    model.set_segment(&profile.segments(62.0)[1]);
    let mut y = [0.0; N_STATES];
    y[0] = 100.0;
    y[MOMENTUM] = 1000.0;
    let mut dy = [0.0; N_STATES];
    c.bench_function("rhs/ev-model", |b| {
        b.iter(|| {
            model.rhs(black_box(5.0), black_box(&y), &mut dy).unwrap();
            black_box(dy[1])
        })
    });
}

fn horizon(c: &mut Criterion) {
    let mut group = c.benchmark_group("horizon/full-stop-1e-8");
    group.sample_size(10);
    for cycles in [1u32, 4, 16] {
        let scenario = Scenario::new(ScenarioSpec {
            cycles,
            ..Scenario::full_stop().into_spec()
        })
        .unwrap();
        for (label, solver, jacobian) in backends().into_iter().filter(|b| b.0 != "cvode-dq-jac") {
            let options = SimOptions {
                solver,
                rtol: 1e-8,
                cvode: CvodeSettings {
                    jacobian,
                    ..CvodeSettings::default()
                },
                ..SimOptions::default()
            };
            group.bench_with_input(BenchmarkId::new(label, cycles), &options, |b, o| {
                b.iter(|| simulate(black_box(&scenario), o).expect("the drive completes"))
            });
        }
    }
    group.finish();
}

fn config() -> Criterion {
    // 2-core noisy machines: short, repeated measurements; criterion reports medians.
    Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
}

criterion_group! { name = benches; config = config(); targets = drives, rhs, horizon }
criterion_main!(benches);
