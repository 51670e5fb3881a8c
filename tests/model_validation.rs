//! The EV model and the hybrid simulation against independent references: the matrix
//! exponential of Eqs. (13)–(14) as printed, the energy balance, the other backend, and the
//! figures docs/MODEL.md gives.

use evsim::model::{
    BatteryVoltage, Cutoff, EvModel, MOMENTUM, N_STATES, Params, StickProfile, Variants,
};
use evsim::ode::OdeSystem;
use evsim::scenario::{Scenario, ScenarioSpec};
use evsim::sim::{EventKind, SimOptions, Simulation, SolverKind, simulate};
use nalgebra::{DMatrix, DVector};

fn solvers() -> Vec<SolverKind> {
    [SolverKind::Cvode, SolverKind::Rk45]
        .into_iter()
        .filter(|s| s.available())
        .collect()
}

fn run(scenario: &Scenario, solver: SolverKind, rtol: f64) -> Simulation {
    let options = SimOptions {
        solver,
        rtol,
        ..SimOptions::default()
    };
    simulate(scenario, &options).unwrap_or_else(|e| panic!("{} on {}: {e}", solver, scenario.name))
}

fn constant_stick(theta: f64) -> Scenario {
    Scenario::new(ScenarioSpec {
        name: format!("constant {theta}"),
        profile: StickProfile::new(&[(0.0, theta), (10.0, theta)]).unwrap(),
        ..ScenarioSpec::seed()
    })
    .unwrap()
}

/// With a constant stick angle and the brakes off, Eqs. (13)–(14) are linear with constant
/// coefficients: z' = A z + c for z = (q1 − q10, p11, x). The exact solution at 10 s comes from
/// the exponential of the augmented matrix [[A, c], [0, 0]], with A and c transcribed from the
/// equations as the case study prints them (not from the model's code).
#[test]
fn constant_stick_matches_the_matrix_exponential() {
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
    for theta in [10.0, 30.0, 45.0] {
        let m = p.ratio_min + (p.ratio_max - p.ratio_min) * theta / 45.0;
        // Eq. (13): q1' = q1/(C_b R) − α p/(R m r_t M), with q1 = q10 + z0.
        // Eq. (14): p' = α q1/(R C_b m r_t) − (α²/(M R m² r_t²) + b/(M m² r_t²) + b/(M r_t²)) p.
        #[rustfmt::skip]
        let aug = DMatrix::from_row_slice(4, 4, &[
            1.0 / (cb * r), -a / (r * m * rt * mass), 0.0, q10 / (cb * r),
            a / (r * cb * m * rt), -(a * a / (mass * r * m * m * rt * rt) + b / (mass * m * m * rt * rt) + b / (mass * rt * rt)), 0.0, a * q10 / (r * cb * m * rt),
            0.0, 1.0 / mass, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0,
        ]);
        let exact = (aug * 10.0).exp() * DVector::from_column_slice(&[0.0, 0.0, 0.0, 1.0]);
        for solver in solvers() {
            let sim = run(&constant_stick(theta), solver, 1e-12);
            let last = sim.last().unwrap();
            assert_eq!(last.out.t, 10.0);
            for (k, name) in [(0, "q1 - q10"), (1, "p11"), (2, "x")] {
                let (got, want) = (last.state[k], exact[k]);
                let rel = ((got - want) / want).abs();
                assert!(
                    rel < 1e-9,
                    "{solver} θ = {theta}: {name} = {got}, exact {want}, relative error {rel:e}"
                );
            }
        }
    }
}

/// Energy balance over the whole default drive in the `consistent` variant: the energy the
/// battery delivers equals the kinetic energy gained plus everything dissipated, and the
/// imbalance shrinks with the tolerance. The four energy books are out of the error test
/// (`sim::quadrature_control`): on CVODE they are native quadratures, which ride on the
/// states' BDF steps at the formula's own accuracy for them (1.3e-8 at rtol 1e-10, 2e-10 at
/// 1e-12, measured); RK45 still integrates them as states, under its error test.
#[test]
fn energy_balance_holds_in_the_consistent_variant() {
    let consistent = Scenario::new(ScenarioSpec {
        variants: Variants {
            battery_voltage: BatteryVoltage::Consistent,
            cutoff: Cutoff::Zero,
        },
        ..ScenarioSpec::seed()
    })
    .unwrap();
    for scenario in [consistent, Scenario::full_stop()] {
        for solver in solvers() {
            let bounds: &[(f64, f64)] = match solver {
                SolverKind::Cvode => &[(1e-10, 5e-8), (1e-12, 1e-9)],
                _ => &[(1e-10, 1e-8)],
            };
            for &(rtol, bound) in bounds {
                let o = run(&scenario, solver, rtol).last().unwrap().out;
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

/// In the `seed` variant the driving voltage q1/C_b differs from the battery's q_batt/C_b by
/// 2(q1 − q10)/C_b, so the books miss exactly ∫ 2Δ/C_b dΔ = Δ²/C_b (Δ = q1 − q10): the
/// size of the printed sign error, predicted analytically.
#[test]
fn seed_voltage_breaks_the_balance_by_exactly_delta_squared_over_cb() {
    let cb = Params::default().capacitance();
    for solver in solvers() {
        let o = run(&Scenario::seed(), solver, 1e-10).last().unwrap().out;
        let books = o.kinetic_energy + o.energy_resistance + o.energy_friction + o.energy_brake;
        let residual = o.energy_battery - books;
        let predicted = -o.net_charge_drawn.powi(2) / cb;
        assert!(
            residual < -10.0,
            "{solver}: the seed variant must not balance ({residual} J)"
        );
        assert!(
            (residual - predicted).abs() < 1e-8 * o.energy_battery,
            "{solver}: residual {residual} J, predicted {predicted} J"
        );
    }
}

/// The two backends on both built-in scenarios at rtol 1e-10.
#[test]
fn cvode_and_rk45_agree_on_both_scenarios() {
    if solvers().len() < 2 {
        return; // one backend in this build: nothing to compare
    }
    for scenario in [Scenario::seed(), Scenario::full_stop()] {
        let (a, b) = (
            run(&scenario, SolverKind::Cvode, 1e-10),
            run(&scenario, SolverKind::Rk45, 1e-10),
        );
        let (fa, fb) = (a.last().unwrap().out, b.last().unwrap().out);
        let rel = |x: f64, y: f64, scale: f64| ((x - y) / scale).abs();
        // Relative to what a user reads: the net charge drawn (not q_batt's 648 000 C offset),
        // the distance, and the speed against its top value (the full stop ends at v ≈ 0).
        let checks = [
            (
                "net charge drawn",
                fa.net_charge_drawn,
                fb.net_charge_drawn,
                fa.net_charge_drawn.abs(),
            ),
            (
                "battery charge",
                fa.battery_charge,
                fb.battery_charge,
                fa.battery_charge.abs(),
            ),
            ("distance", fa.distance, fb.distance, fa.distance.abs()),
            ("speed", fa.speed, fb.speed, a.top_speed.value),
        ];
        for (name, x, y, scale) in checks {
            assert!(
                rel(x, y, scale) < 1e-7,
                "{}: {name} cvode {x} vs rk45 {y}",
                scenario.name
            );
        }
        // The top speed is located inside a step on each backend's own interpolant.
        let (va, vb) = (a.top_speed.value, b.top_speed.value);
        assert!(
            ((va - vb) / va).abs() < 1e-8,
            "{}: top speed cvode {va} vs rk45 {vb}",
            scenario.name
        );
        for sim in [&a, &b] {
            let sampled = sim
                .samples
                .iter()
                .map(|s| s.out.speed)
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(
                sim.top_speed.value >= sampled,
                "the located maximum is at least every sample"
            );
        }
        let kinds = |s: &Simulation| {
            s.events
                .iter()
                .map(|e| (e.kind, e.edge))
                .collect::<Vec<_>>()
        };
        assert_eq!(
            kinds(&a),
            kinds(&b),
            "{}: event lists differ",
            scenario.name
        );
        for (ea, eb) in a.events.iter().zip(&b.events) {
            // A crossing of i = 0 is located to the current's error over its slope, which
            // is small where the current turns slowly (2.1e-8 s apart at 42.7 s on `seed`);
            // the band edges are crossed steeply.
            let tol = match ea.kind {
                EventKind::RegenerationStart | EventKind::RegenerationEnd => 1e-7,
                _ => 1e-8,
            };
            assert!(
                (ea.t - eb.t).abs() < tol,
                "{}: {:?} at {} vs {}",
                scenario.name,
                ea.kind,
                ea.t,
                eb.t
            );
        }
    }
}

/// docs/MODEL.md's rough figures (2–3 digits).
#[test]
fn the_rough_figures_of_model_md_hold() {
    let close = |got: f64, want: f64, digits_rel: f64| ((got - want) / want).abs() < digits_rel;
    for solver in solvers() {
        let seed = run(&Scenario::seed(), solver, 1e-8);
        let (t_top, v_top) = (seed.top_speed.t, seed.top_speed.value);
        assert!(
            close(v_top, 10.5, 0.01) && t_top > 40.0 && t_top < 45.0,
            "{solver}: top speed {v_top} at {t_top}"
        );
        let at12 = seed.shared_rows().find(|s| s.out.t == 12.0).unwrap();
        assert!(
            close(at12.out.speed, 5.7, 0.01),
            "{solver}: v(12) = {}",
            at12.out.speed
        );
        let (t_i, i_max) = (seed.peak_motor_current.t, seed.peak_motor_current.value);
        assert!(
            close(i_max, 32.0, 0.01) && (t_i - 2.0).abs() < 1e-9,
            "{solver}: peak current {i_max} at {t_i}"
        );
        let (t_c, i_charge) = (
            seed.peak_charging_current.t,
            seed.peak_charging_current.value,
        );
        assert!(
            close(i_charge, 34.0, 0.02) && (40.0..50.0).contains(&t_c),
            "{solver}: charging {i_charge} at {t_c}"
        );
        let last = seed.last().unwrap().out;
        assert!(
            close(last.speed, 0.135, 0.01),
            "{solver}: creep speed {}",
            last.speed
        );
        assert!(last.brake_torque > 0.0, "the brakes are on at the end");
        assert!(
            close(last.net_charge_drawn, 411.0, 0.005),
            "{solver}: charge drawn {}",
            last.net_charge_drawn
        );

        let full = run(&Scenario::full_stop(), solver, 1e-8);
        let entry: Vec<_> = full
            .events
            .iter()
            .filter(|e| e.kind == EventKind::BandEntry)
            .collect();
        assert_eq!(
            entry.len(),
            1,
            "{solver}: one band entry, got {:?}",
            full.events
        );
        assert!(
            (52.0..62.0).contains(&entry[0].t),
            "{solver}: the car stops during the brake phase"
        );
        assert!(full.last().unwrap().out.wheel_speed.abs() < Params::default().delta);
    }
}

/// The stiffness figures: the mechanical eigenvalue at m = 0.1 and the brake's inside the band.
#[test]
fn stiffness_figures() {
    let p = Params::default();
    let profile = StickProfile::new(&[(0.0, -10.0), (1.0, -10.0)]).unwrap();
    let mut model = EvModel::new(p.clone(), Variants::default(), &profile).unwrap();
    model.set_segment(&profile.segments(1.0)[0]);
    let mut jac = DMatrix::<f64>::zeros(N_STATES, N_STATES);
    let fy = [0.0; N_STATES];
    // Outside the band (ω_w = 1 rad/s): only the motor's back-EMF and friction at m = 0.1.
    let mut y = [0.0; N_STATES];
    y[MOMENTUM] = p.mass * p.tire_radius;
    model.jacobian(0.5, &y, &fy, jac.as_view_mut()).unwrap();
    assert!(
        (jac[(MOMENTUM, MOMENTUM)] + 370.0).abs() < 5.0,
        "mechanical eigenvalue {}",
        jac[(MOMENTUM, MOMENTUM)]
    );
    // Inside the band: the brake adds −T_b/(δ M r_t²).
    y[MOMENTUM] = 0.0;
    model.jacobian(0.5, &y, &fy, jac.as_view_mut()).unwrap();
    let brake = -p.brake_torque / (p.delta * p.mass * p.tire_radius.powi(2));
    assert!((brake + 1.1e4).abs() < 0.02e4);
    assert!(
        (jac[(MOMENTUM, MOMENTUM)] - (brake - 370.0)).abs() < 10.0,
        "{}",
        jac[(MOMENTUM, MOMENTUM)]
    );
    // The battery's time constant C_b R_bA.
    assert!((p.capacitance() * p.resistance() - 20_000.0).abs() < 300.0);
}

#[test]
fn repeated_profile_runs_the_drive_back_to_back() {
    let solver = solvers()[0];
    let one = run(&Scenario::full_stop(), solver, 1e-8);
    let three = run(
        &Scenario::new(ScenarioSpec {
            cycles: 3,
            ..Scenario::full_stop().into_spec()
        })
        .unwrap(),
        solver,
        1e-8,
    );
    let (o1, o3) = (one.last().unwrap().out, three.last().unwrap().out);
    assert_eq!(o3.t, 186.0);
    // Each cycle of the full-stop drive starts and ends at rest, so the cycles repeat: three
    // times the distance, and nearly three times the charge (the battery voltage sags a bit).
    assert!(
        (o3.distance / o1.distance - 3.0).abs() < 1e-2,
        "{} vs {}",
        o3.distance,
        o1.distance
    );
    assert!((o3.net_charge_drawn / o1.net_charge_drawn - 3.0).abs() < 1e-2);
}

#[test]
fn trajectory_has_grid_boundaries_and_events_in_time_order() {
    let sim = run(&Scenario::full_stop(), solvers()[0], 1e-8);
    for w in sim.samples.windows(2) {
        assert!(
            w[0].out.t <= w[1].out.t,
            "samples out of order at {}",
            w[0].out.t
        );
    }
    // 621 grid/boundary times over 62 s at 0.1 s, boundaries twice (8 segments: 16 rows on
    // 9 breakpoint times), the band entry and the current's one sign change (regeneration
    // starts in the cruise's ratio sweep).
    let grid_and_boundaries = sim.shared_rows().count();
    assert_eq!(grid_and_boundaries, 621 - 9 + 16);
    assert_eq!(sim.samples.len(), grid_and_boundaries + 2);
}
