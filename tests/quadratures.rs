//! Native quadratures in RK45 and Rodas against independent references: exact integrals, the
//! order of convergence with the error control on and off, the same arithmetic as the
//! quadratures integrated as states, the EV drive against CVODE at rtol 1e-12, and the
//! energy balance on every backend.

mod support;

use evsim::model::{BatteryVoltage, Cutoff, N_STATES, Variants};
use evsim::ode::{
    AbsTol, Integrator, OdeSystem, QuadratureControl, SolverError, StepControl, StepOutcome,
    Tolerances,
};
use evsim::reference::DecayBooks;
use evsim::rk45::{Rk45, Rk45Config};
use evsim::rodas::{Rodas, RodasConfig};
use evsim::scenario::Scenario;
use evsim::sim::{SimOptions, Simulation, SolverKind, simulate};
use evsim::storage::Fixed;

/// Y0 of [`DecayBooks`]: y(0) = 1, the quadratures from 0.
const Y0: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

fn rk45(tol: f64, quadratures: QuadratureControl, step: StepControl) -> Rk45Config {
    Rk45Config {
        tolerances: Tolerances::new(tol, tol),
        step,
        quadratures,
        ..Rk45Config::default()
    }
}

fn rodas(tol: f64, quadratures: QuadratureControl, step: StepControl) -> RodasConfig {
    RodasConfig {
        tolerances: Tolerances::new(tol, tol),
        step,
        quadratures,
        ..RodasConfig::default()
    }
}

/// Every native backend on `p`: RK45 and Rodas, on the heap and on fixed-size storage
/// (1 state, 3 quadratures in vectors 5 wide: `sim::integrate`'s choice).
fn backends(
    p: DecayBooks,
    tol: f64,
    control: &QuadratureControl,
    step: &StepControl,
) -> Vec<(&'static str, Box<dyn Integrator<Problem = DecayBooks>>)> {
    let (r, o) = (
        rk45(tol, control.clone(), step.clone()),
        rodas(tol, control.clone(), step.clone()),
    );
    vec![
        ("rk45 heap", Box::new(Rk45::new(p, 0.0, &Y0, &r).unwrap())),
        (
            "rk45 fixed",
            Box::new(Rk45::<_, Fixed<1, 5>>::with_storage(p, 0.0, &Y0, &r).unwrap()),
        ),
        ("rodas heap", Box::new(Rodas::new(p, 0.0, &Y0, &o).unwrap())),
        (
            "rodas fixed",
            Box::new(Rodas::<_, Fixed<1, 5>>::with_storage(p, 0.0, &Y0, &o).unwrap()),
        ),
    ]
}

fn run_to(integ: &mut dyn Integrator<Problem = DecayBooks>, t_end: f64) {
    integ.set_stop_time(t_end).unwrap();
    while integ.step().unwrap() != StepOutcome::StopTime {}
}

/// Run to `t_end`; the largest error of each component over the step ends.
fn run_worst(
    p: &DecayBooks,
    integ: &mut dyn Integrator<Problem = DecayBooks>,
    t_end: f64,
) -> [f64; 4] {
    integ.set_stop_time(t_end).unwrap();
    let mut worst = [0.0f64; 4];
    loop {
        let outcome = integ.step().unwrap();
        for (w, e) in worst.iter_mut().zip(errors(p, integ.y(), integ.t())) {
            *w = w.max(e);
        }
        if outcome == StepOutcome::StopTime {
            return worst;
        }
    }
}

/// The largest error of each component against the exact solution at `t`.
fn errors(p: &DecayBooks, y: &[f64], t: f64) -> [f64; 4] {
    let want = p.exact(1.0, t);
    std::array::from_fn(|k| (y[k] - want[k]).abs())
}

/// y, ∫y, ∫cos ωt and ∫t·y at the end and inside the last step (dense output), against
/// their exact values; f at the end is the state's alone, the interpolant's derivative the
/// whole system's. With the analytic derivatives and with difference quotients, the error
/// control of the quadratures on and off.
#[test]
fn quadratures_match_their_exact_integrals() {
    let tol = 1e-10;
    for derivatives in [true, false] {
        let p = DecayBooks {
            lambda: 1.0,
            omega: 3.0,
            derivatives,
        };
        for control in [
            QuadratureControl::Off,
            QuadratureControl::On(AbsTol::Scalar(tol)),
        ] {
            for (name, mut integ) in backends(p, tol, &control, &StepControl::default()) {
                run_to(integ.as_mut(), 5.0);
                let label = format!("{name}, derivatives {derivatives}, {control:?}");
                assert_eq!(integ.t(), 5.0);
                assert_eq!(integ.y().len(), 4, "{label}");
                let end = errors(&p, integ.y(), 5.0);
                let tm = integ.last_step_start() + 0.3 * (5.0 - integ.last_step_start());
                let mut y = [0.0; 4];
                integ.dense(tm, 0, &mut y).unwrap();
                let mid = errors(&p, &y, tm);
                // Out of the error test, ∫cos 3t rides on the steps of y' = -y alone.
                let bound = match control {
                    QuadratureControl::Off => [1e-9, 1e-9, 1e-6, 1e-9],
                    QuadratureControl::On(_) => [1e-9; 4],
                };
                for k in 0..4 {
                    assert!(
                        end[k] < bound[k] && mid[k] < 10.0 * bound[k],
                        "{label}: component {k} errs by {:e} at the end, {:e} inside the step",
                        end[k],
                        mid[k]
                    );
                }
                let y_end = integ.y().to_vec();
                let f = integ.derivative().unwrap().to_vec();
                assert_eq!(f, vec![-y_end[0]], "{label}: f of the state alone");
                // With f known at the end, the interpolant's derivative there is f and g.
                let mut dy = [0.0; 4];
                integ.dense(5.0, 1, &mut dy).unwrap();
                let g = [y_end[0], (15f64).cos(), 5.0 * y_end[0]];
                for k in 0..3 {
                    assert!(
                        (dy[k + 1] - g[k]).abs() < 1e-12,
                        "{label}: dQ{k}/dt = {}",
                        dy[k + 1]
                    );
                }
            }
        }
    }
}

/// Fixed steps (the error test never rejects at this tolerance): the global error of every
/// quadrature falls as h⁵ on both methods, as the state's does — the quadratures share the
/// stages, and Rodas' stage equations carry ∂g/∂y and ∂g/∂t. (Rodas' error on the linear
/// state falls a little faster; pairs below 1e-13 are rounding, not truncation.)
#[test]
fn quadratures_converge_at_order_five_with_fixed_steps() {
    let p = DecayBooks {
        lambda: 1.0,
        omega: 3.0,
        derivatives: true,
    };
    let hs = [0.4, 0.2, 0.1, 0.05];
    for control in [
        QuadratureControl::Off,
        QuadratureControl::On(AbsTol::Scalar(1e6)),
    ] {
        let mut errs: Vec<Vec<[f64; 4]>> = vec![Vec::new(); 4];
        let mut names = Vec::new();
        for &h in &hs {
            let step = StepControl {
                initial_step: Some(h),
                max_step: Some(h),
                ..StepControl::default()
            };
            // rtol 0.5 and atol 1e6: every step passes the error test.
            let configs = backends(p, 0.5, &control, &step);
            names.clear();
            for (b, (name, mut integ)) in configs.into_iter().enumerate() {
                // atol 1e6 through the tolerance above; rtol 0.5.
                run_to(integ.as_mut(), 2.0);
                assert_eq!(
                    integ.stats().steps,
                    (2.0 / h).round() as u64,
                    "{name} h {h}"
                );
                errs[b].push(errors(&p, integ.y(), 2.0));
                names.push(name);
            }
        }
        for (b, name) in names.iter().enumerate() {
            for k in 0..4 {
                let slopes: Vec<f64> = errs[b]
                    .windows(2)
                    .filter(|w| w[1][k] > 1e-13)
                    .map(|w| (w[0][k] / w[1][k]).log2())
                    .collect();
                assert!(!slopes.is_empty(), "{name}: component {k}: {:?}", errs[b]);
                for s in &slopes {
                    assert!(
                        (4.5..6.3).contains(s),
                        "{name} {control:?}: component {k}: slopes {slopes:?}, errors {:?}",
                        errs[b].iter().map(|e| e[k]).collect::<Vec<_>>()
                    );
                }
            }
        }
    }
}

/// Adaptive steps on a quadrature harder than the state (∫cos 10t beside y' = -y), errors
/// the largest over the step ends. Under error control its error follows the tolerance;
/// out of it the steps are the state's, and the quadrature still converges with the
/// tolerance but far above it. The state and the easy quadratures meet the tolerance
/// either way.
#[test]
fn error_control_of_a_quadrature_follows_the_tolerance_and_off_only_follows_the_steps() {
    let p = DecayBooks {
        lambda: 1.0,
        omega: 10.0,
        derivatives: true,
    };
    let tols = [1e-6, 1e-8, 1e-10];
    for backend in 0..4 {
        let (mut on, mut off) = (Vec::new(), Vec::new());
        let (mut steps_on, mut steps_off) = (0, 0);
        let mut name = "";
        for &tol in &tols {
            for (control, errs, steps) in [
                (
                    QuadratureControl::On(AbsTol::Scalar(tol)),
                    &mut on,
                    &mut steps_on,
                ),
                (QuadratureControl::Off, &mut off, &mut steps_off),
            ] {
                let (n, mut integ) =
                    backends(p, tol, &control, &StepControl::default()).swap_remove(backend);
                name = n;
                errs.push(run_worst(&p, integ.as_mut(), 5.0));
                *steps = integ.stats().steps;
            }
            eprintln!(
                "{name} tol {tol:e}: ∫cos 10t errs {:.1e} controlled ({steps_on} steps), {:.1e} not ({steps_off} steps)",
                on.last().unwrap()[2],
                off.last().unwrap()[2]
            );
            assert!(steps_on > steps_off, "{name}: control takes more steps");
        }
        for (i, &tol) in tols.iter().enumerate() {
            assert!(on[i][2] < 50.0 * tol, "{name} tol {tol:e}: {:e}", on[i][2]);
            assert!(
                off[i][2] > 20.0 * on[i][2],
                "{name} tol {tol:e}: off {:e} vs on {:e}",
                off[i][2],
                on[i][2]
            );
            for k in [0, 1, 3] {
                assert!(
                    on[i][k] < 50.0 * tol && off[i][k] < 50.0 * tol,
                    "{name} {k}"
                );
            }
        }
        // Out of control the quadrature still converges: a decade of tolerance gains
        // about a decade of error.
        for w in off.windows(2) {
            let slope = (w[0][2] / w[1][2]).log10() / 2.0;
            eprintln!("{name}: off slope {slope:.2}");
            assert!((0.6..1.4).contains(&slope), "{name}: {off:?}");
        }
    }
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// With every quadrature under error control, RK45's native quadratures are the
/// quadratures integrated as states, operation for operation: the EV drives give
/// bit-identical results and the same counters (its stiffness test, which looks at the
/// states alone natively, aside). Heap and fixed-size storage agree bit for bit.
#[test]
fn rk45_native_quadratures_under_control_are_the_quadratures_as_states() {
    for scenario in [Scenario::seed(), Scenario::full_stop()] {
        for rtol in [1e-6, 1e-8] {
            let (as_states, segments, y0) = support::drive::setup(&scenario);
            let (native, _, _) = support::drive::setup_native(&scenario);
            let t0 = segments[0].t0;
            let all = QuadratureControl::On(AbsTol::Scalar(rtol));
            let label = format!("{} rtol {rtol:e}", scenario.name);
            let cfg = rk45(rtol, QuadratureControl::Off, StepControl::default());
            let mut a = Rk45::new_fixed(as_states, t0, &y0, &cfg).unwrap();
            let cfg = rk45(rtol, all, StepControl::default());
            let mut b =
                Rk45::<_, Fixed<2, 10>>::with_storage(native.clone(), t0, &y0, &cfg).unwrap();
            let mut c = Rk45::new(native, t0, &y0, &cfg).unwrap();
            let (a, b, c) = (
                support::drive::drive(&mut a, &segments).unwrap(),
                support::drive::drive(&mut b, &segments).unwrap(),
                support::drive::drive(&mut c, &segments).unwrap(),
            );
            assert_eq!(bits(&a.y), bits(&b.y), "{label}");
            assert_eq!(bits(&b.y), bits(&c.y), "heap, {label}");
            let strip = |s: &evsim::ode::Stats| evsim::ode::Stats {
                stiffness_detected_at: Vec::new(),
                ..s.clone()
            };
            assert_eq!(strip(&a.stats), strip(&b.stats), "{label}");
            assert_eq!(b.stats, c.stats, "heap, {label}");
            assert_eq!(a.events, b.events);
        }
    }
}

/// Rodas sums the quadratures' stage equations once per step, through their weights (Γᵀ
/// times the increments', tableau.rs), instead of stage by stage as the quadratures
/// integrated as states are: the same numbers but for rounding. Checked on the EV drives
/// with fixed steps (a tolerance no step fails, so that a rounding-level difference cannot
/// flip an acceptance): every state and book agrees to 1e-12 relative after ~6000 steps,
/// with the same events; heap and fixed-size storage agree bit for bit.
#[test]
fn rodas_native_quadratures_are_the_quadratures_as_states_to_rounding() {
    let step = StepControl {
        initial_step: Some(1e-2),
        max_step: Some(1e-2),
        ..StepControl::default()
    };
    for scenario in [Scenario::seed(), Scenario::full_stop()] {
        let (as_states, segments, y0) = support::drive::setup(&scenario);
        let (native, _, _) = support::drive::setup_native(&scenario);
        let t0 = segments[0].t0;
        let all = QuadratureControl::On(AbsTol::Scalar(1e6));
        let cfg = rodas(0.5, QuadratureControl::Off, step.clone());
        let cfg = RodasConfig {
            tolerances: Tolerances::new(0.5, 1e6),
            ..cfg
        };
        let mut a = Rodas::new_fixed(as_states, t0, &y0, &cfg).unwrap();
        let cfg = RodasConfig {
            quadratures: all,
            ..cfg
        };
        let mut b = Rodas::<_, Fixed<2, 10>>::with_storage(native.clone(), t0, &y0, &cfg).unwrap();
        let mut c = Rodas::new(native, t0, &y0, &cfg).unwrap();
        let (a, b, c) = (
            support::drive::drive(&mut a, &segments).unwrap(),
            support::drive::drive(&mut b, &segments).unwrap(),
            support::drive::drive(&mut c, &segments).unwrap(),
        );
        assert!(a.stats.steps > 6000, "{}", a.stats.steps);
        assert_eq!(a.stats.error_test_failures, 0);
        for k in 0..N_STATES {
            let rel = (a.y[k] - b.y[k]).abs() / a.y[k].abs().max(1.0);
            assert!(
                rel < 1e-12,
                "{}: y[{k}] {} vs {} ({rel:e})",
                scenario.name,
                a.y[k],
                b.y[k]
            );
        }
        assert_eq!(bits(&b.y), bits(&c.y), "heap, {}", scenario.name);
        let counts = |s: &evsim::ode::Stats| (s.steps, s.rhs_evals, s.jac_evals, s.root_evals);
        assert_eq!(counts(&a.stats), counts(&b.stats), "{}", scenario.name);
        assert_eq!(b.stats, c.stats, "heap, {}", scenario.name);
        assert_eq!(a.events, b.events);
    }
}

/// The reference of a scenario: CVODE at rtol 1e-12 (Rodas at 1e-12 where the build has no
/// CVODE: still a different configuration from every run it judges but its own).
fn reference(scenario: &Scenario) -> Simulation {
    let kind = if SolverKind::Cvode.available() {
        SolverKind::Cvode
    } else {
        SolverKind::Rk45
    };
    simulate(scenario, &SimOptions::new(kind, 1e-12)).unwrap()
}

/// The default drives through `simulate` (native quadratures; distance and charges under
/// error control, the energies not) against the reference: every final state and book, in
/// its unit, within a small multiple of the tolerance; the error-controlled books and the
/// free-running energies alike.
#[test]
fn ev_drives_match_a_tight_reference_with_native_quadratures() {
    for scenario in [Scenario::seed(), Scenario::full_stop()] {
        let want = reference(&scenario);
        let want_y = want.last().unwrap().state;
        for solver in [SolverKind::Rk45, SolverKind::Rodas] {
            for rtol in [1e-6, 1e-8] {
                let got = simulate(&scenario, &SimOptions::new(solver, rtol)).unwrap();
                let y = got.last().unwrap().state;
                let errs: Vec<f64> = (0..N_STATES)
                    .map(|k| (y[k] - want_y[k]).abs() / want_y[k].abs().max(1.0))
                    .collect();
                let grid = evsim::study::errors_against(&got, &want).unwrap();
                let show = |v: &[f64]| v.iter().map(|e| format!("{e:.1e}")).collect::<Vec<_>>();
                eprintln!(
                    "{} {solver} rtol {rtol:e}: {} steps; final errors {:?}; grid {:?}",
                    scenario.name,
                    got.stats.steps,
                    show(&errs),
                    show(&grid)
                );
                assert_eq!(got.events.len(), want.events.len(), "{}", scenario.name);
                for (k, e) in errs.iter().enumerate() {
                    assert!(
                        *e < 100.0 * rtol,
                        "{} {solver} rtol {rtol:e}: component {k}: {} vs {} ({e:e})",
                        scenario.name,
                        y[k],
                        want_y[k]
                    );
                }
                for e in grid {
                    assert!(
                        e < 100.0 * rtol,
                        "{} {solver}: grid {grid:?}",
                        scenario.name
                    );
                }
            }
        }
    }
}

/// Energy balance over the whole drive in the `consistent` variant, on every backend of the
/// build: the energy the battery delivers equals the kinetic energy gained plus everything
/// dissipated — four quadratures out of the error test and the states, summed.
#[test]
fn energy_balance_holds_on_every_backend() {
    let consistent = Scenario::seed()
        .with(|s| {
            s.variants = Variants {
                battery_voltage: BatteryVoltage::Consistent,
                cutoff: Cutoff::Zero,
            }
        })
        .unwrap();
    for scenario in [consistent, Scenario::full_stop()] {
        for solver in SolverKind::available_kinds() {
            // CVODE's energies leave the error test too (CVodeSetQuadErrCon with the energies'
            // atol out of reach): BDF's quadrature then follows its states less closely than a
            // one-step method's stages do, 1.27e-8 on the seed at rtol 1e-10.
            let fine = if solver == SolverKind::Cvode {
                2e-8
            } else {
                1e-8
            };
            // At rtol 1e-6 BDF's global error in the books reaches 2.3e-5 of the battery's
            // energy on the consistent-voltage seed (the energies in the error test).
            for (rtol, bound) in [(1e-6, 5e-5), (1e-10, fine)] {
                let o = simulate(&scenario, &SimOptions::new(solver, rtol))
                    .unwrap()
                    .last()
                    .unwrap()
                    .out;
                let books =
                    o.kinetic_energy + o.energy_resistance + o.energy_friction + o.energy_brake;
                let rel = ((o.energy_battery - books) / o.energy_battery).abs();
                assert!(
                    rel < bound,
                    "{solver} {} rtol {rtol:e}: battery {} J vs {books} J, relative {rel:e}",
                    scenario.name,
                    o.energy_battery
                );
            }
        }
    }
}

/// Quadrature tolerances that do not fit the problem are errors, not panics; so is a
/// fixed-size storage that does not hold the system.
#[test]
fn bad_quadrature_options_are_errors() {
    let p = DecayBooks {
        lambda: 1.0,
        omega: 1.0,
        derivatives: true,
    };
    let wrong = QuadratureControl::On(AbsTol::Vector(vec![1e-8; 2]));
    let negative = QuadratureControl::On(AbsTol::Scalar(-1.0));
    for control in [wrong, negative] {
        let r = rk45(1e-6, control.clone(), StepControl::default());
        assert!(matches!(
            Rk45::new(p, 0.0, &Y0, &r),
            Err(SolverError::InvalidOption { .. })
        ));
        let o = rodas(1e-6, control, StepControl::default());
        assert!(matches!(
            Rodas::new(p, 0.0, &Y0, &o),
            Err(SolverError::InvalidOption { .. })
        ));
    }
    let r = rk45(1e-6, QuadratureControl::Off, StepControl::default());
    assert!(Rk45::<_, Fixed<1, 3>>::with_storage(p, 0.0, &Y0, &r).is_err());
    assert!(Rk45::<_, Fixed<2, 8>>::with_storage(p, 0.0, &Y0, &r).is_err());
    let mut integ = Rodas::new(
        p,
        0.0,
        &Y0,
        &rodas(1e-6, QuadratureControl::Off, StepControl::default()),
    )
    .unwrap();
    assert!(
        integ.reinit(0.0, &[1.0]).is_err(),
        "the quadratures are part of y"
    );
    assert_eq!(p.total_dim(), 4);
}

/// The EV model's fused evaluation (what Rodas calls at each step's start) gives exactly
/// what the separate calls give, in every mode: on a ramp up and down, at a constant stick,
/// coasting and braking, inside and outside the brake's band.
#[test]
fn ev_fused_evaluation_is_the_separate_calls() {
    use evsim::model::{EvModel, Params, StickProfile};
    use nalgebra::DMatrix;
    for cutoff in [Cutoff::Zero, Cutoff::NonPositive] {
        for battery_voltage in [BatteryVoltage::Seed, BatteryVoltage::Consistent] {
            let variants = Variants {
                battery_voltage,
                cutoff,
            };
            for angles in [
                (10.0, 40.0),
                (45.0, 0.0),
                (30.0, 30.0),
                (0.0, 0.0),
                (-5.0, -45.0),
            ] {
                let profile = StickProfile::new(&[(0.0, angles.0), (1.0, angles.1)]).unwrap();
                let mut m = EvModel::new(Params::default(), variants, &profile).unwrap();
                m.set_segment(&profile.segments(1.0)[0]);
                for p11 in [350.0, -80.0, 0.01, -0.005] {
                    let (t, y) = (0.4, [37.0, p11]);
                    let (mut f, mut g) = ([0.0; 2], [0.0; 7]);
                    let mut jac = DMatrix::<f64>::zeros(9, 2);
                    let mut dfdt = [0.0; 9];
                    m.rhs_and_jacobian(t, &y, &mut f, &mut g, jac.as_view_mut(), &mut dfdt)
                        .unwrap();
                    let (mut f1, mut g1) = ([0.0; 2], [0.0; 7]);
                    m.rhs_with_quadratures(t, &y, &mut f1, &mut g1).unwrap();
                    let mut j1 = DMatrix::<f64>::zeros(9, 2);
                    m.jacobian(t, &y, &f1, j1.view_mut((0, 0), (2, 2))).unwrap();
                    m.quadrature_jacobian(t, &y, j1.view_mut((2, 0), (7, 2)))
                        .unwrap();
                    let mut d1 = [0.0; 9];
                    let (df, dg) = d1.split_at_mut(2);
                    m.time_derivative(t, &y, &f1, df).unwrap();
                    m.quadrature_time_derivative(t, &y, dg).unwrap();
                    let label = format!("{variants:?} θ {angles:?} p {p11}");
                    assert_eq!(bits(&f), bits(&f1), "{label}");
                    assert_eq!(bits(&g), bits(&g1), "{label}");
                    assert_eq!(bits(jac.as_slice()), bits(j1.as_slice()), "{label}");
                    assert_eq!(bits(&dfdt), bits(&d1), "{label}");
                }
            }
        }
    }
}

/// A problem that offers the fused evaluation through the trait's default (the separate
/// calls in one): Rodas takes the fused path and gives bit for bit what it gives without.
#[test]
fn rodas_fused_path_is_the_separate_path() {
    #[derive(Clone, Copy)]
    struct Fused(DecayBooks);
    impl OdeSystem for Fused {
        fn dim(&self) -> usize {
            self.0.dim()
        }
        fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> evsim::ode::CallbackResult {
            self.0.rhs(t, y, dy)
        }
        fn has_jacobian(&self) -> bool {
            true
        }
        fn jacobian(
            &mut self,
            t: f64,
            y: &[f64],
            fy: &[f64],
            j: nalgebra::DMatrixViewMut<'_, f64>,
        ) -> evsim::ode::CallbackResult {
            self.0.jacobian(t, y, fy, j)
        }
        fn has_time_derivative(&self) -> bool {
            true
        }
        fn time_derivative(
            &mut self,
            t: f64,
            y: &[f64],
            fy: &[f64],
            d: &mut [f64],
        ) -> evsim::ode::CallbackResult {
            self.0.time_derivative(t, y, fy, d)
        }
        fn num_quadratures(&self) -> usize {
            3
        }
        fn quadrature_rhs(
            &mut self,
            t: f64,
            y: &[f64],
            dq: &mut [f64],
        ) -> evsim::ode::CallbackResult {
            self.0.quadrature_rhs(t, y, dq)
        }
        fn has_quadrature_jacobian(&self) -> bool {
            true
        }
        fn quadrature_jacobian(
            &mut self,
            t: f64,
            y: &[f64],
            j: nalgebra::DMatrixViewMut<'_, f64>,
        ) -> evsim::ode::CallbackResult {
            self.0.quadrature_jacobian(t, y, j)
        }
        fn has_quadrature_time_derivative(&self) -> bool {
            true
        }
        fn quadrature_time_derivative(
            &mut self,
            t: f64,
            y: &[f64],
            d: &mut [f64],
        ) -> evsim::ode::CallbackResult {
            self.0.quadrature_time_derivative(t, y, d)
        }
        fn has_rhs_and_jacobian(&self) -> bool {
            true
        }
    }
    let p = DecayBooks {
        lambda: 2.0,
        omega: 3.0,
        derivatives: true,
    };
    let cfg = rodas(
        1e-8,
        QuadratureControl::On(AbsTol::Scalar(1e-8)),
        StepControl::default(),
    );
    let mut a = Rodas::new(p, 0.0, &Y0, &cfg).unwrap();
    let mut b = Rodas::new(Fused(p), 0.0, &Y0, &cfg).unwrap();
    run_to(&mut a, 3.0);
    b.set_stop_time(3.0).unwrap();
    loop {
        // The driver's pattern: f at each step end, then the next step.
        b.derivative().unwrap();
        if b.step().unwrap() == StepOutcome::StopTime {
            break;
        }
    }
    assert_eq!(bits(a.y()), bits(b.y()));
    assert_eq!(a.stats().steps, b.stats().steps);
    assert_eq!(a.stats().jac_evals, b.stats().jac_evals);
}
