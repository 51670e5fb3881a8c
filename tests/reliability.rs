//! Reliability: property tests over random drives, fault injection on both backends, and
//! determinism.

use evsim::model::{BatteryVoltage, Cutoff, EvModel, Params, StickProfile, Variants};
use evsim::ode::{CallbackResult, Integrator, OdeSystem, SolverError, StepOutcome, Tolerances};
use evsim::report::{Summary, write_csv};
use evsim::rk45::{Rk45, Rk45Config};
use evsim::scenario::{Scenario, ScenarioSpec};
use evsim::sim::{SampleKind, SimOptions, SolverKind, simulate};
use proptest::prelude::*;

fn fast_solver() -> SolverKind {
    if SolverKind::Cvode.available() {
        SolverKind::Cvode
    } else {
        SolverKind::Rk45
    }
}

fn profile_strategy() -> impl Strategy<Value = Vec<(f64, f64)>> {
    let angle = prop_oneof![Just(0.0), Just(45.0), Just(-45.0), -45.0f64..=45.0];
    prop::collection::vec((0.5f64..8.0, angle), 2..7).prop_map(|steps| {
        let mut t = 0.0;
        steps
            .into_iter()
            .enumerate()
            .map(|(k, (dt, a))| {
                if k > 0 {
                    t += dt;
                }
                (t, a)
            })
            .collect()
    })
}

fn params_strategy() -> impl Strategy<Value = Params> {
    // Physical ranges around the case study's vehicle. Without CVODE, the brake band's
    // stiffness T_b/(δ M r_t²) is kept within what an explicit method does in seconds.
    let delta_lo = if SolverKind::Cvode.available() {
        1e-3
    } else {
        2e-2
    };
    (
        (20.0f64..400.0, 12.0f64..96.0, 1e-5f64..0.05, 0.2f64..3.0),
        (2.0f64..20.0, 0.01f64..0.5, 100.0f64..1500.0, 0.2f64..0.45),
        (0.05f64..0.5, 2.0f64..15.0, 20.0f64..400.0, delta_lo..0.1),
    )
        .prop_map(
            |((cap, v, rb, ra), (alpha, b, mass, rt), (mmin, mfac, tb, delta))| Params {
                capacity_ah: cap,
                nominal_voltage: v,
                battery_resistance: rb,
                armature_resistance: ra,
                torque_constant: alpha,
                viscous_friction: b,
                mass,
                tire_radius: rt,
                ratio_min: mmin,
                ratio_max: mmin * mfac,
                brake_torque: tb,
                delta,
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, failure_persistence: None, ..ProptestConfig::default() })]

    /// Random valid drives complete, every sample is finite, and in the consistent variant the
    /// battery's energy equals the kinetic energy plus everything dissipated.
    #[test]
    fn random_valid_drives_complete_finite_and_balance_energy(
        points in profile_strategy(),
        params in params_strategy(),
        nonpositive in any::<bool>(),
    ) {
        let scenario = Scenario::new(ScenarioSpec {
            name: "random".into(),
            profile: StickProfile::new(&points).unwrap(),
            params,
            variants: Variants {
                battery_voltage: BatteryVoltage::Consistent,
                cutoff: if nonpositive { Cutoff::NonPositive } else { Cutoff::Zero },
            },
            ..ScenarioSpec::seed()
        }).unwrap();
        let options = SimOptions { solver: fast_solver(), rtol: 1e-10, ..SimOptions::default() };
        let sim = simulate(&scenario, &options).map_err(|e| TestCaseError::fail(e.to_string()))?;
        for s in &sim.samples {
            prop_assert!(s.state.iter().all(|v| v.is_finite()), "non-finite state at {}", s.out.t);
            prop_assert!(s.out.speed.is_finite() && s.out.wheel_torque.is_finite());
        }
        let o = sim.last().unwrap().out;
        let books = o.kinetic_energy + o.energy_resistance + o.energy_friction + o.energy_brake;
        // The energies are in the error test (sim::quadrature_control), so the balance
        // closes to the tolerance, in the brake band too.
        let scale = o.energy_battery.abs().max(books.abs()).max(1e-6);
        prop_assert!((o.energy_battery - books).abs() <= 1e-7 * scale,
            "battery {} J vs books {} J", o.energy_battery, books);
    }

    /// Random invalid inputs are errors, never panics.
    #[test]
    fn random_invalid_inputs_are_errors(
        field in 0usize..12,
        bad in prop_oneof![Just(0.0), Just(-1.0), Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY), -1e6f64..0.0],
        points in profile_strategy(),
        corrupt_profile in 0usize..4,
    ) {
        let mut params = Params::default();
        let slot = match field {
            0 => &mut params.capacity_ah, 1 => &mut params.nominal_voltage, 2 => &mut params.battery_resistance,
            3 => &mut params.armature_resistance, 4 => &mut params.torque_constant, 5 => &mut params.viscous_friction,
            6 => &mut params.mass, 7 => &mut params.tire_radius, 8 => &mut params.ratio_min, 9 => &mut params.ratio_max,
            10 => &mut params.brake_torque, _ => &mut params.delta,
        };
        *slot = bad;
        prop_assert!(params.validate().is_err());
        // A scenario with an invalid parameter cannot be made.
        let made = Scenario::new(ScenarioSpec { params, ..ScenarioSpec::seed() });
        prop_assert!(made.is_err());

        let mut pts = points.clone();
        match corrupt_profile {
            0 => pts[1].0 = pts[0].0,                    // repeated time
            1 => pts[1].1 = 45.0 + bad.abs().max(0.5),   // beyond the stick's range
            2 => pts[0].1 = f64::NAN,
            _ => pts.truncate(1),                        // a single point
        }
        prop_assert!(StickProfile::new(&pts).is_err());
    }
}

/// The EV model whose speed derivative turns NaN once it is evaluated past `from`, and stays
/// NaN (a corrupted computation). A NaN only beyond a time could be stepped around: the
/// integrator would creep up to that time with ever smaller steps.
struct Poisoned {
    inner: EvModel,
    from: f64,
    tripped: bool,
}

impl OdeSystem for Poisoned {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        self.inner.rhs(t, y, dy)?;
        self.tripped |= t > self.from;
        if self.tripped {
            dy[1] = f64::NAN;
        }
        Ok(())
    }
}

/// The two dynamic states only (the wrapper declares no quadratures).
fn poisoned() -> (Poisoned, [f64; 2]) {
    let profile = StickProfile::seed();
    let mut inner = EvModel::new(Params::default(), Variants::default(), &profile).unwrap();
    inner.set_segment(&profile.segments(62.0)[1]);
    let y0 = [0.0; 2];
    (
        Poisoned {
            inner,
            from: 5.0,
            tripped: false,
        },
        y0,
    )
}

fn run_until_error(integ: &mut dyn Integrator<Problem = Poisoned>) -> SolverError {
    integ.reinit(2.0, &[0.0; 2]).unwrap();
    integ.set_stop_time(12.0).unwrap();
    for _ in 0..100_000 {
        match integ.step() {
            Ok(StepOutcome::StopTime) => panic!("{} integrated through NaN", integ.name()),
            Ok(_) => {}
            Err(e) => return e,
        }
    }
    panic!("{}: no error after 100 000 steps", integ.name());
}

#[test]
fn a_nan_right_hand_side_is_a_clear_error_with_the_time_on_both_backends() {
    let (p, y0) = poisoned();
    let mut rk = Rk45::new(
        p,
        2.0,
        &y0,
        &Rk45Config {
            tolerances: Tolerances::new(1e-8, 1e-8),
            ..Default::default()
        },
    )
    .unwrap();
    let err = run_until_error(&mut rk);
    let text = err.to_string();
    assert!(
        text.contains("non-finite") && err.time().is_some_and(|t| (4.0..5.5).contains(&t)),
        "rk45: {text}"
    );
    #[cfg(feature = "sundials")]
    {
        use evsim::cvode::{Cvode, CvodeConfig};
        let (p, y0) = poisoned();
        let cfg = CvodeConfig {
            tolerances: Tolerances::new(1e-8, 1e-8),
            ..Default::default()
        };
        let mut cv = Cvode::new(p, 2.0, &y0, &cfg).unwrap();
        let err = run_until_error(&mut cv);
        let text = err.to_string();
        assert!(
            text.contains("non-finite") && text.contains("CV_"),
            "cvode: {text}"
        );
        assert!(
            err.time().is_some_and(|t| (4.0..5.5).contains(&t)),
            "cvode: {text}"
        );
    }
}

#[test]
fn a_step_limit_too_small_is_reported_with_the_partial_trajectory_on_both_backends() {
    for solver in [SolverKind::Cvode, SolverKind::Rk45]
        .into_iter()
        .filter(|s| s.available())
    {
        let options = SimOptions {
            solver,
            max_steps: Some(15),
            ..SimOptions::default()
        };
        let err = simulate(&Scenario::seed(), &options).unwrap_err();
        assert!(
            matches!(
                err.error,
                evsim::Error::Solver(SolverError::TooManySteps { max_steps: 15, .. })
            ),
            "{solver}: {err}"
        );
        let partial = err.partial.expect("partial trajectory");
        let last = partial.samples.last().unwrap();
        assert_eq!(last.kind, SampleKind::Failure);
        assert!(
            last.out.t > 2.0 && last.out.t < 12.0,
            "{solver}: stopped at {}",
            last.out.t
        );
        assert!(
            partial.samples.len() > 20,
            "grid samples before the failure are kept"
        );
    }
}

#[test]
fn an_unreachable_tolerance_fails_cleanly_on_rk45() {
    // Below machine precision the error estimate cannot be met: the step collapses.
    let options = SimOptions {
        solver: SolverKind::Rk45,
        rtol: 1e-17,
        atol: Some(1e-300),
        max_steps: Some(20_000),
        ..SimOptions::default()
    };
    let err = simulate(&Scenario::seed(), &options).unwrap_err();
    assert!(
        matches!(
            err.error,
            evsim::Error::Solver(
                SolverError::StepSizeTooSmall { .. } | SolverError::TooManySteps { .. }
            )
        ),
        "{err}"
    );
    assert!(err.partial.is_some_and(|p| !p.samples.is_empty()));
}

#[test]
fn the_same_run_twice_is_bit_identical() {
    for solver in [SolverKind::Cvode, SolverKind::Rk45]
        .into_iter()
        .filter(|s| s.available())
    {
        for scenario in [Scenario::seed(), Scenario::full_stop()] {
            let options = SimOptions {
                solver,
                rtol: 1e-9,
                ..SimOptions::default()
            };
            let render = || {
                let sim = simulate(&scenario, &options).unwrap();
                let mut csv = Vec::new();
                write_csv(&sim, &mut csv).unwrap();
                let json = serde_json::to_string(&Summary::new(&sim, None)).unwrap();
                (csv, json)
            };
            let (a, b) = (render(), render());
            assert!(
                a.0 == b.0,
                "{solver} {}: CSV differs between runs",
                scenario.name
            );
            assert_eq!(
                a.1, b.1,
                "{solver} {}: JSON differs between runs",
                scenario.name
            );
        }
    }
}
