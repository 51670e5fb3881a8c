//! `--solver auto`: the rule picks what the measurements of docs/PERFORMANCE.md say on both
//! built-in drives, and the facts the rule rests on hold in the runs themselves — the
//! brake band is entered exactly where the rule expects it, and there RK45's step count
//! explodes while elsewhere it stays bounded.

use evsim::model::{Cutoff, StickProfile, Variants};
use evsim::scenario::Scenario;
use evsim::sim::{EventKind, SimOptions, SolverKind, simulate};

#[test]
fn auto_picks_what_the_measurements_say_on_both_drives() {
    let (seed, full_stop) = (Scenario::seed(), Scenario::full_stop());
    for rtol in [1e-3, 1e-4, 1e-6, 1e-8, 1e-10] {
        assert_eq!(
            SolverKind::Auto.resolve(&seed, rtol),
            SolverKind::Rodas,
            "{rtol:e}"
        );
        assert_eq!(
            SolverKind::Auto.resolve(&full_stop, rtol),
            SolverKind::Rodas,
            "{rtol:e}"
        );
    }
    for rtol in [1e-11, 1e-12] {
        assert_eq!(
            SolverKind::Auto.resolve(&seed, rtol),
            SolverKind::Rk45,
            "{rtol:e}"
        );
        assert_eq!(
            SolverKind::Auto.resolve(&full_stop, rtol),
            SolverKind::Rodas,
            "{rtol:e}"
        );
    }
    // A named backend is itself, whatever the scenario.
    for kind in SolverKind::ALL {
        assert_eq!(kind.resolve(&seed, 1e-12), kind);
    }
    assert_eq!(SimOptions::default().solver, SolverKind::Auto);
    assert_eq!("auto".parse::<SolverKind>().unwrap(), SolverKind::Auto);
}

/// What the rule reads: braking with the battery cut off, which only `cutoff =
/// non-positive` gives, and only where the stick goes negative.
#[test]
fn auto_reads_the_drive_not_the_scenario_name() {
    let constant = |theta: f64, cutoff: Cutoff| {
        Scenario::seed()
            .with(|s| {
                s.name = "custom".into();
                s.profile = StickProfile::new(&[(0.0, 20.0), (5.0, theta), (10.0, theta)]).unwrap();
                s.variants = Variants {
                    cutoff,
                    ..Variants::default()
                };
            })
            .unwrap()
    };
    let tight = 1e-12;
    for cutoff in [Cutoff::Zero, Cutoff::NonPositive] {
        assert_eq!(
            SolverKind::Auto.resolve(&constant(30.0, cutoff), tight),
            SolverKind::Rk45
        );
    }
    assert_eq!(
        SolverKind::Auto.resolve(&constant(-30.0, Cutoff::Zero), tight),
        SolverKind::Rk45
    );
    assert_eq!(
        SolverKind::Auto.resolve(&constant(-30.0, Cutoff::NonPositive), tight),
        SolverKind::Rodas
    );
}

/// The rule's premises in the runs: `full-stop` enters the brake band and RK45 needs over
/// 30× Rodas' steps at every tolerance; `seed` never enters it, and there RK45's step count
/// is bounded by the battery-connected low-ratio mode while Rodas' grows like rtol^(-1/5):
/// 7× Rodas' at rtol 1e-6, under 2× at 1e-12, where RK45's steps (six evaluations, no
/// Jacobian, no LU) are also the cheaper ones. A run reports the backend that ran.
#[test]
fn the_brake_band_is_where_rk45_explodes() {
    let band = |s: &evsim::sim::Simulation| s.events.iter().any(|e| e.kind == EventKind::BandEntry);
    for rtol in [1e-6, 1e-10] {
        let rk = simulate(
            &Scenario::full_stop(),
            &SimOptions::new(SolverKind::Rk45, rtol),
        )
        .unwrap();
        let auto = simulate(
            &Scenario::full_stop(),
            &SimOptions::new(SolverKind::Auto, rtol),
        )
        .unwrap();
        assert_eq!(auto.solver, SolverKind::Rodas);
        assert!(band(&rk) && band(&auto));
        assert!(
            rk.stats.steps > 30 * auto.stats.steps,
            "rtol {rtol:e}: rk45 {} vs rodas {}",
            rk.stats.steps,
            auto.stats.steps
        );
    }
    let mut ratios = Vec::new();
    for rtol in [1e-6, 1e-12] {
        let rk = simulate(&Scenario::seed(), &SimOptions::new(SolverKind::Rk45, rtol)).unwrap();
        let rodas = simulate(&Scenario::seed(), &SimOptions::new(SolverKind::Rodas, rtol)).unwrap();
        assert!(!band(&rk) && !band(&rodas));
        ratios.push(rk.stats.steps as f64 / rodas.stats.steps as f64);
    }
    assert!(
        ratios[0] > 5.0 && ratios[1] < 2.0,
        "rk45/rodas steps {ratios:?}"
    );
    let auto = simulate(&Scenario::seed(), &SimOptions::new(SolverKind::Auto, 1e-12)).unwrap();
    assert_eq!(auto.solver, SolverKind::Rk45);
}

/// Stick–slip brakes have no saturation band (a stopped wheel is a stuck mode), so the rule
/// picks RK45 at every tolerance; the premise in the runs: on `realistic` and on
/// `full-stop` with stick–slip brakes RK45 does less work than Rodas (about as many steps,
/// each of them six evaluations, no Jacobian, no LU), and with saturated brakes the same
/// drive still enters the band and RK45's steps explode.
#[test]
fn stick_slip_brakes_leave_nothing_stiff() {
    use evsim::model::BrakeFriction;
    let stick_slip = Scenario::full_stop()
        .with(|s| s.elements.brake_friction = BrakeFriction::StickSlip)
        .unwrap();
    for scenario in [Scenario::realistic(), stick_slip] {
        for rtol in [1e-4, 1e-8, 1e-11] {
            assert_eq!(SolverKind::Auto.resolve(&scenario, rtol), SolverKind::Rk45);
            let rk = simulate(&scenario, &SimOptions::new(SolverKind::Rk45, rtol)).unwrap();
            let rodas = simulate(&scenario, &SimOptions::new(SolverKind::Rodas, rtol)).unwrap();
            // The work: model evaluations, a Jacobian counted as the n evaluations a
            // difference quotient would take (RK45 needs none, Rodas one per step).
            let n = rk.layout.states as u64;
            let work = |s: &evsim::ode::Stats| s.rhs_evals + n * s.jac_evals;
            assert!(
                work(&rk.stats) < work(&rodas.stats),
                "{} rtol {rtol:e}: rk45 {} steps, {} f vs rodas {} steps, {} f, {} J",
                scenario.name,
                rk.stats.steps,
                rk.stats.rhs_evals,
                rodas.stats.steps,
                rodas.stats.rhs_evals,
                rodas.stats.jac_evals
            );
        }
    }
    let saturated = Scenario::realistic()
        .with(|s| s.elements.brake_friction = BrakeFriction::Saturated)
        .unwrap();
    assert_eq!(
        SolverKind::Auto.resolve(&saturated, 1e-8),
        SolverKind::Rodas
    );
    let rk = simulate(&saturated, &SimOptions::new(SolverKind::Rk45, 1e-8)).unwrap();
    let rodas = simulate(&saturated, &SimOptions::new(SolverKind::Rodas, 1e-8)).unwrap();
    assert!(rk.stats.steps > 30 * rodas.stats.steps);
}
