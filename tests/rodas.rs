//! The native Rodas5P against independent references: exact solutions, the Bari IVP test
//! set's reference solutions of VDPOL and ROBER, measured orders of convergence, the matrix
//! exponential of the EV model's linear segments, and the other backends on the EV drive.

mod support;

use evsim::model::{
    BatteryVoltage, Cutoff, DISTANCE, EvModel, MOMENTUM, N_STATES, NET_CHARGE, Params,
    StickProfile, Variants,
};
use evsim::ode::events::{EventLocator, EventOptions};
use evsim::ode::{
    CallbackResult, Counted, Direction, Integrator, OdeSystem, SolverError, StepControl,
    StepOutcome, Tolerances,
};
use evsim::reference::{Decay, FallingBall, Oscillator, ProtheroRobinson, Robertson, VanDerPol};
use evsim::rk45::{Rk45, Rk45Config};
use evsim::rodas::{Rodas, RodasConfig};
use evsim::scenario::Scenario;
use nalgebra::{DMatrix, DVector};

fn config(rtol: f64, atol: f64) -> RodasConfig {
    RodasConfig {
        tolerances: Tolerances::new(rtol, atol),
        ..RodasConfig::default()
    }
}

/// Step until the stop time.
fn run_to<I: Integrator + ?Sized>(integ: &mut I, t_end: f64) -> Result<(), SolverError> {
    integ.set_stop_time(t_end)?;
    while integ.step()? != StepOutcome::StopTime {}
    Ok(())
}

/// The problem without its analytic Jacobian and ∂f/∂t: the difference-quotient paths.
#[derive(Clone)]
struct NoDerivatives<P>(P);

impl<P: OdeSystem> OdeSystem for NoDerivatives<P> {
    fn dim(&self) -> usize {
        self.0.dim()
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        self.0.rhs(t, y, dy)
    }
}

#[test]
fn decay_and_oscillator_match_their_exact_solutions() {
    let decay = Decay { lambda: 3.0 };
    let mut d = Rodas::new(decay, 0.0, &[2.0], &config(1e-10, 1e-12)).unwrap();
    run_to(&mut d, 5.0).unwrap();
    let want = decay.exact(2.0, 5.0);
    assert_eq!(d.t(), 5.0);
    // y(5) ≈ 6e-7: the absolute tolerance governs.
    assert!((d.y()[0] - want).abs() < 1e-11, "{} vs {want}", d.y()[0]);

    let osc = Oscillator { omega: 2.0 };
    let y0 = [1.0, 0.5];
    let mut o = Rodas::new_fixed(osc, 0.0, &y0, &config(1e-10, 1e-12)).unwrap();
    run_to(&mut o, 10.0).unwrap();
    let want = osc.exact(y0, 10.0);
    for k in 0..2 {
        assert!((o.y()[k] - want[k]).abs() < 1e-8, "{:?} vs {want:?}", o.y());
    }
}

/// Prothero–Robinson, y' = λ(y − sin t) + cos t with λ = −1e6: stiff and non-autonomous,
/// exact solution sin t. With the analytic ∂f/∂t and with the difference quotients alike.
#[test]
fn stiff_non_autonomous_problem_follows_sin_t() {
    let p = ProtheroRobinson { lambda: -1e6 };
    let mut analytic = Rodas::new(p, 0.0, &[0.0], &config(1e-8, 1e-10)).unwrap();
    let mut quotients = Rodas::new(NoDerivatives(p), 0.0, &[0.0], &config(1e-8, 1e-10)).unwrap();
    run_to(&mut analytic, 10.0).unwrap();
    assert!(
        (analytic.y()[0] - 10f64.sin()).abs() < 1e-8,
        "{}",
        analytic.y()[0]
    );
    run_to(&mut quotients, 10.0).unwrap();
    assert!((quotients.y()[0] - 10f64.sin()).abs() < 1e-8);
    let (a, q) = (analytic.stats(), quotients.stats());
    // Stiffness costs a stiff solver nothing: the step follows sin t, not λ.
    assert!(a.steps < 200, "{a}");
    assert_eq!(a.ls_rhs_evals, 0);
    assert_eq!(
        q.ls_rhs_evals,
        2 * q.jac_evals,
        "one column and ∂f/∂t per Jacobian"
    );
}

/// One step of size h from the exact solution: the local error of the solution is O(h⁶)
/// (order 5), that of the dense output inside the step O(h⁵) (order 4). Measured on
/// Prothero–Robinson with λ = −1 (smooth, non-autonomous, exact solution sin t) from t = 1.
#[test]
fn local_errors_show_order_five_and_dense_order_four() {
    let p = ProtheroRobinson { lambda: -1.0 };
    let t0 = 1.0;
    let mut end_err = Vec::new();
    let mut mid_err = Vec::new();
    let hs = [0.2, 0.1, 0.05, 0.025];
    for h in hs {
        let cfg = RodasConfig {
            tolerances: Tolerances::new(0.5, 1e6),
            step: StepControl {
                initial_step: Some(h),
                max_step: Some(h),
                ..StepControl::default()
            },
            ..RodasConfig::default()
        };
        let mut integ = Rodas::new(p, t0, &[t0.sin()], &cfg).unwrap();
        assert_eq!(integ.step().unwrap(), StepOutcome::Step);
        assert_eq!(integ.t(), t0 + h);
        end_err.push((integ.y()[0] - (t0 + h).sin()).abs());
        let mut y = [0.0];
        let tm = t0 + 0.4 * h;
        integ.dense(tm, 0, &mut y).unwrap();
        mid_err.push((y[0] - tm.sin()).abs());
    }
    let slopes = |e: &[f64]| -> Vec<f64> { e.windows(2).map(|w| (w[0] / w[1]).log2()).collect() };
    let (end, mid) = (slopes(&end_err), slopes(&mid_err));
    for s in &end {
        assert!(
            (5.5..6.6).contains(s),
            "solution: local error slopes {end:?}, errors {end_err:?}"
        );
    }
    for s in &mid {
        assert!(
            (4.6..5.5).contains(s),
            "dense: local error slopes {mid:?}, errors {mid_err:?}"
        );
    }
}

/// Global error against the tolerance: Rodas' error per step makes it proportional to the
/// tolerance (slope ≈ 1 on a log-log plot), on a smooth nonlinear problem with an exact
/// solution (the oscillator's energy stays exact; the state is checked).
#[test]
fn global_error_is_proportional_to_the_tolerance() {
    let osc = Oscillator { omega: 1.0 };
    let y0 = [1.0, 0.0];
    let mut errors = Vec::new();
    let tols = [1e-5, 1e-7, 1e-9];
    for rtol in tols {
        let mut integ = Rodas::new_fixed(osc, 0.0, &y0, &config(rtol, rtol)).unwrap();
        run_to(&mut integ, 20.0).unwrap();
        let want = osc.exact(y0, 20.0);
        errors.push(
            (integ.y()[0] - want[0])
                .abs()
                .max((integ.y()[1] - want[1]).abs()),
        );
    }
    for w in errors.windows(2) {
        let slope = (w[0] / w[1]).log10() / 2.0;
        assert!(
            (0.7..1.3).contains(&slope),
            "errors {errors:?} against tolerances {tols:?}"
        );
    }
}

#[test]
fn stop_time_is_landed_on_exactly_and_never_passed() {
    let osc = Oscillator { omega: 1.0 };
    let mut integ = Rodas::new(osc, 0.0, &[1.0, 0.0], &config(1e-6, 1e-9)).unwrap();
    for tstop in [0.1, 0.1 + 1e-12, 1.0 / 3.0, 2.5, 7.0] {
        integ.set_stop_time(tstop).unwrap();
        loop {
            let outcome = integ.step().unwrap();
            assert!(integ.t() <= tstop, "{} passed {tstop}", integ.t());
            if outcome == StepOutcome::StopTime {
                break;
            }
        }
        assert_eq!(integ.t(), tstop);
    }
    // The stop time is spent: stepping on goes past it.
    assert_eq!(integ.step().unwrap(), StepOutcome::Step);
    assert!(integ.t() > 7.0);
}

/// Van der Pol, ε = 1e-6, over [0, 2] against the test set's reference solution, at four
/// tolerances. The counts are this implementation's (deterministic, pinned against silent
/// changes); neither Hairer nor the test set publishes counts for Rodas5P.
#[test]
fn van_der_pol_matches_the_test_set_reference() {
    let vdp = VanDerPol { epsilon: 1e-6 };
    for (tol, max_rel_err) in [(1e-4, 1e-2), (1e-6, 1e-4), (1e-8, 1e-6), (1e-10, 1e-8)] {
        let cfg = config(tol, tol);
        let mut integ = Rodas::new_fixed(vdp, 0.0, &VanDerPol::Y0, &cfg).unwrap();
        run_to(&mut integ, VanDerPol::T_END).unwrap();
        let s = integ.stats();
        let err = (0..2)
            .map(|k| ((integ.y()[k] - VanDerPol::REFERENCE[k]) / VanDerPol::REFERENCE[k]).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "VDPOL tol {tol:e}: rel err {err:.2e}, steps {} rejected {} rhs {} jac {} lu {}",
            s.steps, s.error_test_failures, s.rhs_evals, s.jac_evals, s.ls_setups
        );
        assert!(err < max_rel_err, "tol {tol:e}: relative error {err:e}");
    }
}

/// ROBER to t = 1e11 against the test set's reference; mass conserved throughout.
#[test]
fn robertson_matches_the_test_set_reference() {
    // y1 ends at 2e-8 and y2 at 8e-14: absolute tolerances far below both.
    let atol = vec![1e-20, 1e-24, 1e-20];
    for (rtol, max_rel_err) in [(1e-6, 1e-4), (1e-8, 1e-6), (1e-10, 1e-8)] {
        let cfg = RodasConfig {
            tolerances: Tolerances {
                rtol,
                atol: evsim::ode::AbsTol::Vector(atol.clone()),
            },
            ..RodasConfig::default()
        };
        let mut integ = Rodas::new_fixed(Robertson, 0.0, &Robertson::Y0, &cfg).unwrap();
        integ.set_stop_time(Robertson::T_END).unwrap();
        let mut worst_mass: f64 = 0.0;
        loop {
            let outcome = integ.step().unwrap();
            worst_mass = worst_mass.max((integ.y().iter().sum::<f64>() - 1.0).abs());
            if outcome == StepOutcome::StopTime {
                break;
            }
        }
        let s = integ.stats();
        let err = (0..3)
            .map(|k| ((integ.y()[k] - Robertson::REFERENCE[k]) / Robertson::REFERENCE[k]).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "ROBER rtol {rtol:e}: rel err {err:.2e}, mass {worst_mass:.1e}, steps {} rejected {} rhs {} lu {}",
            s.steps, s.error_test_failures, s.rhs_evals, s.ls_setups
        );
        assert!(err < max_rel_err, "rtol {rtol:e}: relative error {err:e}");
        assert!(worst_mass < 1e-12, "mass drifts by {worst_mass:e}");
    }
}

/// The difference-quotient Jacobian gives the same answer as the analytic one.
#[test]
fn difference_quotient_jacobian_is_as_accurate() {
    let vdp = VanDerPol { epsilon: 1e-6 };
    let mut fd = Rodas::new(NoDerivatives(vdp), 0.0, &VanDerPol::Y0, &config(1e-8, 1e-8)).unwrap();
    run_to(&mut fd, VanDerPol::T_END).unwrap();
    for k in 0..2 {
        let rel = ((fd.y()[k] - VanDerPol::REFERENCE[k]) / VanDerPol::REFERENCE[k]).abs();
        assert!(rel < 1e-6, "component {k}: {rel:e}");
    }
    let s = fd.stats();
    assert_eq!(
        s.ls_rhs_evals,
        3 * s.jac_evals,
        "two columns and ∂f/∂t per Jacobian"
    );
}

/// Heap and fixed-size storage do the same arithmetic: bit-identical trajectories.
#[test]
fn heap_and_fixed_storage_give_identical_results() {
    let vdp = VanDerPol { epsilon: 1e-6 };
    let cfg = config(1e-7, 1e-7);
    let mut heap = Rodas::new(vdp, 0.0, &VanDerPol::Y0, &cfg).unwrap();
    let mut fixed = Rodas::new_fixed(vdp, 0.0, &VanDerPol::Y0, &cfg).unwrap();
    heap.set_stop_time(2.0).unwrap();
    fixed.set_stop_time(2.0).unwrap();
    loop {
        let (a, b) = (heap.step().unwrap(), fixed.step().unwrap());
        assert_eq!(a, b);
        assert_eq!(heap.t().to_bits(), fixed.t().to_bits());
        for k in 0..2 {
            assert_eq!(heap.y()[k].to_bits(), fixed.y()[k].to_bits());
        }
        if a == StepOutcome::StopTime {
            break;
        }
    }
    assert_eq!(heap.stats(), fixed.stats());
}

/// Bounces located through the shared event locator on the dense output, at the analytic
/// impact times.
#[test]
fn bouncing_ball_events_match_the_analytic_times() {
    let ball = FallingBall { g: 9.81 };
    let (h0, e, n) = (10.0, 0.8, 6);
    let want = ball.bounce_times(h0, e, n);
    let mut integ = Rodas::new_fixed(ball, 0.0, &[h0, 0.0], &config(1e-10, 1e-12)).unwrap();
    let mut locator = EventLocator::new(vec![Direction::Decreasing], EventOptions::default());
    let t_end = want[n - 1] + 0.1;
    integ.set_stop_time(t_end).unwrap();
    locator.start(&mut integ).unwrap();
    let mut times = Vec::new();
    let mut y = [0.0; 2];
    loop {
        let outcome = integ.step().unwrap();
        if let Some(events) = locator.next_event(&mut integ).unwrap() {
            let te = events[0].t;
            integ.dense(te, 0, &mut y).unwrap();
            times.push(te);
            integ.reinit(te, &[0.0, -e * y[1]]).unwrap();
            integ.set_stop_time(t_end).unwrap();
            locator.start(&mut integ).unwrap();
            continue;
        }
        if outcome == StepOutcome::StopTime {
            break;
        }
    }
    assert_eq!(times.len(), n, "{times:?}");
    for (got, want) in times.iter().zip(&want) {
        assert!((got - want).abs() < 1e-8, "{got} vs {want}");
    }
}

/// The model on the profile's first segment, its quadratures integrated as states.
fn model_on(profile: &[(f64, f64)], variants: Variants) -> Counted<EvModel> {
    let profile = StickProfile::new(profile).unwrap();
    let mut model = EvModel::new(Params::default(), variants, &profile).unwrap();
    model.set_segment(&profile.segments(profile.end())[0]);
    Counted::with_quadratures_as_states(model)
}

/// One segment at a constant 30° stick, brakes off: Eqs. (13)–(14) are linear with constant
/// coefficients, and the exact state at 10 s is the exponential of the augmented matrix,
/// transcribed from the printed equations (as in tests/model_validation.rs).
#[test]
fn ev_segment_at_constant_stick_matches_the_matrix_exponential() {
    let p = Params::default();
    let (cb, r, a, b, mass, rt) = (
        p.capacitance(),
        p.resistance(),
        p.torque_constant,
        p.viscous_friction,
        p.mass,
        p.tire_radius,
    );
    let q10 = p.initial_charge();
    let theta = 30.0;
    let m = p.ratio_min + (p.ratio_max - p.ratio_min) * theta / 45.0;
    #[rustfmt::skip]
    let aug = DMatrix::from_row_slice(4, 4, &[
        1.0 / (cb * r), -a / (r * m * rt * mass), 0.0, q10 / (cb * r),
        a / (r * cb * m * rt), -(a * a / (mass * r * m * m * rt * rt) + b / (mass * m * m * rt * rt) + b / (mass * rt * rt)), 0.0, a * q10 / (r * cb * m * rt),
        0.0, 1.0 / mass, 0.0, 0.0,
        0.0, 0.0, 0.0, 0.0,
    ]);
    let exact = (aug * 10.0).exp() * DVector::from_column_slice(&[0.0, 0.0, 0.0, 1.0]);
    let model = model_on(&[(0.0, theta), (10.0, theta)], Variants::default());
    let y0: [f64; N_STATES] = model.inner().initial_state().try_into().unwrap();
    let mut integ = Rodas::new_fixed(model, 0.0, &y0, &config(1e-12, 1e-12)).unwrap();
    run_to(&mut integ, 10.0).unwrap();
    for (k, name) in [(NET_CHARGE, "q1 - q10"), (MOMENTUM, "p11"), (DISTANCE, "x")] {
        let rel = ((integ.y()[k] - exact[k]) / exact[k]).abs();
        assert!(
            rel < 1e-9,
            "{name}: {} vs exact {}, relative {rel:e}",
            integ.y()[k],
            exact[k]
        );
    }
}

/// Inside the brake's saturation band with the battery cut off (θ < 0, cutoff
/// `non-positive`) the momentum decays as p0 e^{λt}, λ = −(b/m² + b + T_b/δ)/(M r_t²)
/// ≈ −1.1e4 s⁻¹: stiff. Rodas takes about a hundred steps over the 6 s hold (most of them
/// resolving the decay itself) where RK45 is held to its stability bound, |hλ| ≲ 3.3, for
/// about twenty thousand; both match the exact decay and distance.
#[test]
fn ev_brake_band_is_integrated_with_few_steps() {
    let p = Params::default();
    let variants = Variants {
        battery_voltage: BatteryVoltage::Seed,
        cutoff: Cutoff::NonPositive,
    };
    let model = model_on(&[(0.0, -45.0), (6.0, -45.0)], variants);
    let lambda = -(p.viscous_friction / (p.ratio_min * p.ratio_min)
        + p.viscous_friction
        + p.brake_torque / p.delta)
        / (p.mass * p.tire_radius * p.tire_radius);
    assert!((lambda + 1.1e4).abs() < 200.0, "λ = {lambda}");
    let mut y0 = [0.0; N_STATES];
    y0[MOMENTUM] = 0.5 * p.delta * p.mass * p.tire_radius; // ω_w = δ/2
    let p0 = y0[MOMENTUM];
    let t_end = 6.0;
    // The distance covered is 1.35e-8 m: absolute tolerances well below it.
    let cfg = config(1e-8, 1e-14);
    let mut rodas = Rodas::new_fixed(model.clone(), 0.0, &y0, &cfg).unwrap();
    run_to(&mut rodas, t_end).unwrap();
    let rk_cfg = Rk45Config {
        tolerances: Tolerances::new(1e-8, 1e-14),
        ..Rk45Config::default()
    };
    let mut rk = Rk45::new(model, 0.0, &y0, &rk_cfg).unwrap();
    run_to(&mut rk, t_end).unwrap();
    let distance = p0 / (p.mass * lambda) * ((lambda * t_end).exp() - 1.0);
    for (name, y) in [("rodas", rodas.y()), ("rk45", rk.y())] {
        // p0 e^{λt} ≈ 0 at 6 s: within a few absolute tolerances.
        assert!(y[MOMENTUM].abs() < 1e-7, "{name}: p = {}", y[MOMENTUM]);
        assert_eq!(y[NET_CHARGE], 0.0, "{name}: battery cut off");
        let rel = ((y[DISTANCE] - distance) / distance).abs();
        assert!(rel < 1e-7, "{name}: distance {} vs {distance}", y[DISTANCE]);
    }
    let (rs, ks) = (rodas.stats(), rk.stats());
    eprintln!(
        "brake band: rodas {} steps, rk45 {} steps",
        rs.steps, ks.steps
    );
    assert!(rs.steps < 200, "{rs}");
    assert!(
        ks.steps > 10 * rs.steps,
        "rk45 {} vs rodas {}",
        ks.steps,
        rs.steps
    );
}

/// The non-autonomous upshift (θ ramping 0 → 45° over 10 s) against RK45 at rtol 1e-12.
#[test]
fn ev_ramp_matches_rk45_at_tight_tolerance() {
    let model = model_on(&[(0.0, 0.0), (10.0, 45.0)], Variants::default());
    let y0: [f64; N_STATES] = model.inner().initial_state().try_into().unwrap();
    let mut rk = Rk45::new(
        model.clone(),
        0.0,
        &y0,
        &Rk45Config {
            tolerances: Tolerances::new(1e-12, 1e-12),
            ..Rk45Config::default()
        },
    )
    .unwrap();
    run_to(&mut rk, 10.0).unwrap();
    let mut rodas = Rodas::new_fixed(model.clone(), 0.0, &y0, &config(1e-8, 1e-8)).unwrap();
    run_to(&mut rodas, 10.0).unwrap();
    let mut quotients = Rodas::new(NoDerivatives(model), 0.0, &y0, &config(1e-8, 1e-8)).unwrap();
    run_to(&mut quotients, 10.0).unwrap();
    for k in 0..N_STATES {
        let want = rk.y()[k];
        for (name, got) in [("analytic", rodas.y()[k]), ("quotients", quotients.y()[k])] {
            let rel = ((got - want) / want.abs().max(1.0)).abs();
            assert!(rel < 1e-6, "{name}: y[{k}] = {got} vs {want} ({rel:e})");
        }
    }
    eprintln!(
        "ramp: rodas {} steps, rk45 {} steps",
        rodas.stats().steps,
        rk.stats().steps
    );
}

/// The default drive, every segment and band event, on Rodas against CVODE (or RK45 without
/// SUNDIALS) at rtol 1e-12.
#[test]
fn ev_drive_matches_a_tight_reference() {
    for scenario in [Scenario::seed(), Scenario::full_stop()] {
        let (model, segments, y0) = support::drive::setup(&scenario);
        let reference = {
            let rk_cfg = Rk45Config {
                tolerances: Tolerances::new(1e-12, 1e-12),
                ..Rk45Config::default()
            };
            let mut rk = Rk45::new(model.clone(), segments[0].t0, &y0, &rk_cfg).unwrap();
            support::drive::drive(&mut rk, &segments).unwrap()
        };
        for rtol in [1e-6, 1e-8] {
            let mut integ =
                Rodas::new_fixed(model.clone(), segments[0].t0, &y0, &config(rtol, rtol)).unwrap();
            let got = support::drive::drive(&mut integ, &segments).unwrap();
            let err = (0..N_STATES)
                .map(|k| ((got.y[k] - reference.y[k]) / reference.y[k].abs().max(1.0)).abs())
                .fold(0.0, f64::max);
            eprintln!(
                "{} rtol {rtol:e}: err {err:.2e}, steps {} rejected {} rhs {} lu {} restarts {} events {} (reference rk45: {} steps, {} events)",
                scenario.name,
                got.stats.steps,
                got.stats.error_test_failures,
                got.stats.rhs_evals,
                got.stats.ls_setups,
                got.stats.restarts,
                got.events,
                reference.stats.steps,
                reference.events
            );
            assert_eq!(got.events, reference.events, "{}", scenario.name);
            assert!(
                err < 100.0 * rtol,
                "{} rtol {rtol:e}: {err:e}",
                scenario.name
            );
        }
    }
}

#[test]
fn bad_options_and_dimensions_are_errors() {
    let bad = RodasConfig {
        fac_max: 0.5,
        ..RodasConfig::default()
    };
    assert!(matches!(
        Rodas::new(Decay { lambda: 1.0 }, 0.0, &[1.0], &bad),
        Err(SolverError::InvalidOption { .. })
    ));
    let mut integ =
        Rodas::new(Decay { lambda: 1.0 }, 0.0, &[1.0], &RodasConfig::default()).unwrap();
    assert!(integ.reinit(0.0, &[1.0, 2.0]).is_err());
    assert!(integ.reinit(0.0, &[f64::NAN]).is_err());
    assert!(integ.set_stop_time(-1.0).is_err());
    let mut out = [0.0];
    assert!(matches!(
        integ.dense(0.5, 0, &mut out),
        Err(SolverError::TimeOutOfRange { .. })
    ));
}
