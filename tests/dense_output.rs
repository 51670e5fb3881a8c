//! `Simulation::at` against the trajectory's own samples and against runs with the time on
//! their grid; `sample_at` by a re-run; streaming against the stored samples.

use evsim::scenario::Scenario;
use evsim::sim::{
    SampleKind, SimOptions, Simulation, SolverKind, sample_at, simulate, simulate_with,
};

fn solvers() -> Vec<SolverKind> {
    SolverKind::available_kinds()
}

fn run(scenario: &Scenario, solver: SolverKind, output_step: f64, dense: bool) -> Simulation {
    let options = SimOptions {
        output_step,
        dense_output: dense,
        ..SimOptions::new(solver, 1e-8)
    };
    simulate(scenario, &options).expect("run")
}

/// Relative difference of the state vectors, against the larger magnitude (at least 1).
fn rel(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / x.abs().max(y.abs()).max(1.0))
        .fold(0.0, f64::max)
}

#[test]
fn at_a_sample_is_the_sample_bit_for_bit() {
    for solver in solvers() {
        let sim = run(&Scenario::full_stop(), solver, 0.1, true);
        for s in sim.samples.iter().filter(|s| s.kind == SampleKind::Grid) {
            let p = sim.at(s.out.t).expect("inside");
            assert_eq!(p.state, s.state);
            assert_eq!(p.out, s.out);
        }
    }
}

#[test]
fn at_matches_a_run_with_that_time_on_its_grid() {
    for scenario in [Scenario::seed(), Scenario::full_stop()] {
        for solver in solvers() {
            // A coarse grid with the dense output, against a fine grid: the fine grid's times
            // fall inside the coarse run's steps.
            let coarse = run(&scenario, solver, 1.0, true);
            let fine = run(&scenario, solver, 0.1, false);
            let mut checked = 0;
            for s in fine.samples.iter().filter(|s| s.kind == SampleKind::Grid) {
                if coarse.samples.iter().any(|c| c.out.t == s.out.t) {
                    continue;
                }
                let p = coarse.at(s.out.t).expect("inside");
                // The same steps and the same interpolant: equal to rounding.
                assert!(
                    rel(&p.state, &s.state) < 1e-9,
                    "{solver} at t = {}",
                    s.out.t
                );
                assert!((p.out.speed - s.out.speed).abs() < 1e-8 * s.out.speed.abs().max(1.0));
                assert!((p.out.motor_current - s.out.motor_current).abs() < 1e-6);
                checked += 1;
            }
            assert!(checked > 400, "{checked} points");
        }
    }
}

#[test]
fn sample_at_reruns_to_the_time() {
    let scenario = Scenario::full_stop();
    for solver in solvers() {
        let options = SimOptions::new(solver, 1e-8);
        let dense = run(&scenario, solver, 0.1, true);
        for t in [0.05, 13.37, 49.999, 52.5, 60.0] {
            let p = sample_at(&scenario, &options, t).expect("inside");
            let q = dense.at(t).expect("inside");
            assert_eq!(p.out.t, t);
            // Two runs to the solver's tolerance.
            assert!(
                rel(&p.state, &q.state) < 1e-5,
                "{solver} at {t}: {:?} vs {:?}",
                p.state,
                q.state
            );
        }
        assert!(sample_at(&scenario, &options, -1.0).is_err());
        assert!(sample_at(&scenario, &options, 1e6).is_err());
    }
}

#[test]
fn at_needs_the_dense_output_and_a_time_inside() {
    let sim = run(&Scenario::seed(), SolverKind::Rk45, 0.1, false);
    let err = sim.at(10.05).unwrap_err().to_string();
    assert!(err.contains("dense_output"), "{err}");
    // A sample's time works without it.
    assert!(sim.at(10.0).is_ok() || sim.samples.iter().all(|s| s.out.t != 10.0));
    let dense = run(&Scenario::seed(), SolverKind::Rk45, 0.1, true);
    assert!(dense.at(-0.5).is_err() && dense.at(1e3).is_err() && dense.at(f64::NAN).is_err());
}

#[test]
fn streamed_samples_are_the_stored_ones() {
    for solver in solvers() {
        let options = SimOptions::new(solver, 1e-7);
        let stored = simulate(&Scenario::full_stop(), &options).expect("run");
        let mut streamed = Vec::new();
        let run =
            simulate_with(&Scenario::full_stop(), &options, |s| streamed.push(*s)).expect("run");
        assert!(run.samples.is_empty());
        assert_eq!(streamed, stored.samples);
        assert_eq!(run.events, stored.events);
        assert_eq!(run.stats, stored.stats);
    }
}
