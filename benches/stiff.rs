//! Every backend through `sim::simulate` end to end (driver, three observers, the 0.1 s
//! output grid) on both built-in drives from rtol 1e-4 to 1e-12, with each run's error
//! against CVODE at rtol 1e-12 (the evidence of the `auto` rule); then the integrators
//! alone on the EV drives (fixed-size and heap storage) and on Van der Pol (ε = 1e-6). All
//! in one process, interleaved: each round times every case of a group once, in rotated
//! order, so a noisy neighbour slows them all alike. Prints the median time per run with
//! its range over the rounds, the steps, the cost per step and the ratio to the group's
//! fastest; then the same cases through criterion.
//!
//! `cargo bench --bench stiff` (EVSIM_BENCH_ROUNDS sets the rounds, 31 by default). The
//! integrator-level drive is `tests/support/drive.rs`: evsim's driver (segments, stop times,
//! band events and restarts) on a backend built here, without `sim::simulate`'s outputs.

#[path = "../tests/support/drive.rs"]
mod drive;

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::Criterion;
use evsim::model::{EvModel, Segment};
use evsim::ode::{Integrator, StepOutcome, Tolerances};
use evsim::reference::VanDerPol;
use evsim::rk45::{Rk45, Rk45Config};
use evsim::rodas::{Rodas, RodasConfig};
use evsim::scenario::Scenario;
use evsim::sim::{SimOptions, Simulation, SolverKind, simulate};
use evsim::storage::Fixed;

/// One measured case: runs once, returns (accepted steps, a value of the result).
struct Case {
    label: String,
    run: Box<dyn FnMut() -> (u64, f64)>,
    /// What to print after the timing (the error against a reference).
    note: String,
}

fn rodas_config(rtol: f64) -> RodasConfig {
    RodasConfig {
        tolerances: Tolerances::new(rtol, rtol),
        ..RodasConfig::default()
    }
}

fn rk45_config(rtol: f64) -> Rk45Config {
    Rk45Config {
        tolerances: Tolerances::new(rtol, rtol),
        ..Rk45Config::default()
    }
}

/// The integrators as `sim::integrate` builds them: native quadratures under the
/// simulation's control, on fixed-size storage (2 states, 7 quadratures in vectors 10
/// wide) and, for comparison, on the heap; CVODE with the quadratures as states.
fn drive_cases(scenario: &Scenario, rtol: f64) -> Vec<Case> {
    let (model, segments, y0) = drive::setup_native(scenario);
    let t0 = segments[0].t0;
    let control = evsim::sim::quadrature_control(&evsim::model::Layout::base(), rtol);
    let rodas_config = move |rtol| RodasConfig {
        quadratures: control.clone(),
        ..rodas_config(rtol)
    };
    let control = evsim::sim::quadrature_control(&evsim::model::Layout::base(), rtol);
    let rk45_config = move |rtol| Rk45Config {
        quadratures: control.clone(),
        ..rk45_config(rtol)
    };
    let name = format!("{} {rtol:e}", scenario.name);
    fn case<I: Integrator<Problem = evsim::ode::Counted<EvModel>>>(
        label: String,
        segments: Vec<Segment>,
        mut make: impl FnMut() -> I + 'static,
    ) -> Case {
        Case {
            label,
            run: Box::new(move || {
                let mut integ = make();
                let d = drive::drive(&mut integ, &segments).expect("the drive completes");
                (d.stats.steps, d.y[evsim::model::MOMENTUM] + d.y[0])
            }),
            note: String::new(),
        }
    }
    let mut cases = Vec::new();
    {
        let (m, y) = (model.clone(), y0);
        let cfg = rodas_config(rtol);
        cases.push(case(
            format!("{name} rodas5p fixed"),
            segments.clone(),
            move || Rodas::<_, Fixed<2, 10>>::with_storage(m.clone(), t0, &y, &cfg).unwrap(),
        ));
    }
    {
        let (m, y) = (model.clone(), y0);
        let cfg = rodas_config(rtol);
        cases.push(case(
            format!("{name} rodas5p heap"),
            segments.clone(),
            move || Rodas::new(m.clone(), t0, &y, &cfg).unwrap(),
        ));
    }
    {
        let (m, y) = (model.clone(), y0);
        let cfg = rk45_config(rtol);
        cases.push(case(
            format!("{name} rk45 fixed"),
            segments.clone(),
            move || Rk45::<_, Fixed<2, 10>>::with_storage(m.clone(), t0, &y, &cfg).unwrap(),
        ));
    }
    {
        let (m, y) = (model.clone(), y0);
        let cfg = rk45_config(rtol);
        cases.push(case(
            format!("{name} rk45 heap"),
            segments.clone(),
            move || Rk45::new(m.clone(), t0, &y, &cfg).unwrap(),
        ));
    }
    #[cfg(feature = "sundials")]
    {
        use evsim::cvode::{Cvode, CvodeConfig};
        let (m, _, y) = drive::setup(scenario);
        cases.push(case(format!("{name} cvode"), segments.clone(), move || {
            let cfg = CvodeConfig {
                tolerances: Tolerances::new(rtol, rtol),
                ..CvodeConfig::default()
            };
            Cvode::new(m.clone(), t0, &y, &cfg).unwrap()
        }));
    }
    cases
}

fn vdp_cases(rtol: f64) -> Vec<Case> {
    let vdp = VanDerPol { epsilon: 1e-6 };
    fn to_end<I: Integrator>(mut integ: I) -> (u64, f64) {
        integ.set_stop_time(VanDerPol::T_END).unwrap();
        while integ.step().unwrap() != StepOutcome::StopTime {}
        (integ.stats().steps, integ.y()[0])
    }
    #[cfg_attr(not(feature = "sundials"), allow(unused_mut))]
    let mut cases = vec![
        Case {
            label: format!("vdpol {rtol:e} rodas5p fixed"),
            run: Box::new(move || {
                to_end(Rodas::new_fixed(vdp, 0.0, &VanDerPol::Y0, &rodas_config(rtol)).unwrap())
            }),
            note: String::new(),
        },
        Case {
            label: format!("vdpol {rtol:e} rodas5p heap"),
            run: Box::new(move || {
                to_end(Rodas::new(vdp, 0.0, &VanDerPol::Y0, &rodas_config(rtol)).unwrap())
            }),
            note: String::new(),
        },
    ];
    #[cfg(feature = "sundials")]
    {
        use evsim::cvode::{Cvode, CvodeConfig};
        cases.push(Case {
            label: format!("vdpol {rtol:e} cvode"),
            run: Box::new(move || {
                let cfg = CvodeConfig {
                    tolerances: Tolerances::new(rtol, rtol),
                    ..CvodeConfig::default()
                };
                to_end(Cvode::new(vdp, 0.0, &VanDerPol::Y0, &cfg).unwrap())
            }),
            note: String::new(),
        });
    }
    cases
}

/// The reference of a scenario: CVODE at rtol 1e-12 (Rodas where the build has no CVODE).
fn reference(scenario: &Scenario) -> Simulation {
    let kind = if SolverKind::Cvode.available() {
        SolverKind::Cvode
    } else {
        SolverKind::Rodas
    };
    simulate(scenario, &SimOptions::new(kind, 1e-12)).expect("the reference completes")
}

/// `run` against `reference`: the study's error (charge, speed, distance on the shared
/// rows, relative to each one's largest value) and the largest relative error of the final
/// states and books.
fn errors(run: &Simulation, reference: &Simulation) -> (f64, f64) {
    let grid = evsim::study::errors_against(run, reference)
        .expect("same rows")
        .into_iter()
        .fold(0.0, f64::max);
    let (a, b) = (run.last().unwrap().state, reference.last().unwrap().state);
    let books = a
        .iter()
        .zip(b.iter())
        .map(|(x, r)| (x - r).abs() / r.abs().max(f64::MIN_POSITIVE))
        .fold(0.0, f64::max);
    (grid, books)
}

/// `sim::simulate` end to end (driver, three observers, the 0.1 s grid) on every backend of
/// this build, with each run's error against the reference.
fn simulate_cases(scenario: &Scenario, rtol: f64, reference: &Simulation) -> Vec<Case> {
    SolverKind::available_kinds()
        .into_iter()
        .map(|kind| {
            let options = SimOptions::new(kind, rtol);
            let run = simulate(scenario, &options).expect("the drive completes");
            let (grid, books) = errors(&run, reference);
            let scenario = scenario.clone();
            Case {
                label: format!("simulate {} {rtol:e} {kind}", scenario.name),
                run: Box::new(move || {
                    let run =
                        simulate(black_box(&scenario), &options).expect("the drive completes");
                    (run.stats.steps, run.last().unwrap().state[0])
                }),
                note: format!("err {grid:.1e}, final books {books:.1e}"),
            }
        })
        .collect()
}

fn all_cases() -> Vec<Vec<Case>> {
    let (seed, full_stop) = (
        reference(&Scenario::seed()),
        reference(&Scenario::full_stop()),
    );
    let mut groups = Vec::new();
    for rtol in [1e-4, 1e-6, 1e-8, 1e-10, 1e-11, 1e-12] {
        groups.push(simulate_cases(&Scenario::seed(), rtol, &seed));
    }
    for rtol in [1e-4, 1e-6, 1e-8, 1e-10, 1e-12] {
        groups.push(simulate_cases(&Scenario::full_stop(), rtol, &full_stop));
    }
    groups.extend([
        drive_cases(&Scenario::seed(), 1e-6),
        drive_cases(&Scenario::seed(), 1e-8),
        drive_cases(&Scenario::full_stop(), 1e-8),
        vdp_cases(1e-6),
    ]);
    groups
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Rounds of every case of a group in rotated order; per case the median, min and max of the
/// time per run.
fn interleaved(group: &mut [Case], rounds: usize) {
    // Repetitions per timing: enough for ~2 ms, from a warm-up run of each case.
    let reps: Vec<usize> = group
        .iter_mut()
        .map(|c| {
            black_box((c.run)());
            let start = Instant::now();
            black_box((c.run)());
            let once = start.elapsed().as_secs_f64();
            ((2e-3 / once).ceil() as usize).clamp(1, 10_000)
        })
        .collect();
    let steps: Vec<u64> = group.iter_mut().map(|c| (c.run)().0).collect();
    let mut times = vec![Vec::with_capacity(rounds); group.len()];
    for r in 0..rounds {
        for k in 0..group.len() {
            let i = (k + r) % group.len();
            let start = Instant::now();
            for _ in 0..reps[i] {
                black_box((group[i].run)());
            }
            times[i].push(start.elapsed().as_secs_f64() / reps[i] as f64);
        }
    }
    let medians: Vec<f64> = times.iter_mut().map(|t| median(t)).collect();
    let fastest = medians.iter().copied().fold(f64::INFINITY, f64::min);
    for (i, c) in group.iter().enumerate() {
        let (lo, hi) = (times[i][0], times[i][times[i].len() - 1]);
        println!(
            "{:<34} {:>9.1} µs  [{:>8.1} – {:>8.1}]  {:>6} steps  {:>7.1} ns/step  ×{:.2}  {}",
            c.label,
            medians[i] * 1e6,
            lo * 1e6,
            hi * 1e6,
            steps[i],
            medians[i] * 1e9 / steps[i] as f64,
            medians[i] / fastest,
            c.note
        );
    }
    println!();
}

fn main() {
    let rounds = std::env::var("EVSIM_BENCH_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(31);
    let args: Vec<String> = std::env::args().collect();
    // `cargo test --benches` runs this once with `--bench` absent: keep that quick.
    let quick = !args.iter().any(|a| a == "--bench");
    println!(
        "interleaved, {} rounds: median per run [min – max], accepted steps, median / steps, \
         ratio to the group's fastest",
        if quick { 1 } else { rounds }
    );
    for mut group in all_cases() {
        interleaved(&mut group, if quick { 1 } else { rounds });
    }
    if quick {
        return;
    }
    let mut c = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1))
        .configure_from_args();
    for group in all_cases() {
        for mut case in group {
            c.bench_function(&case.label.replace(' ', "/"), |b| b.iter(|| (case.run)()));
        }
    }
    c.final_summary();
}
