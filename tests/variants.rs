//! The elements of docs/MODEL.md §8.4–8.7 — road load, the Thevenin battery, the current limit,
//! stick–slip brakes — against independent results: closed forms (coasting against drag, a
//! constant grade, rolling resistance, an RC circuit, a current-limited launch, a braking stop
//! and a release), the matrix exponential, the OCV table's integral, the energy balance,
//! the backends against each other; and, with every element off, the case study's results
//! bit for bit.
//!
//! Scenarios are written as TOML, the way a user switches the elements on.

use evsim::model::{EvModel, Interpolation, MOMENTUM, OcvTable};
use evsim::ode::{DriverOptions, EventView, Observer, PointView, SolverError, StepView};
use evsim::report::Summary;
use evsim::scenario::Scenario;
use evsim::sim::observers::{EventLog, Trajectory};
use evsim::sim::{
    EventKind, EventRecord, Sample, SampleKind, SimOptions, Simulation, SolverKind, integrate,
    simulate,
};
use nalgebra::{DMatrix, DVector};

fn solvers() -> Vec<SolverKind> {
    SolverKind::available_kinds()
}

fn options(solver: SolverKind, rtol: f64) -> SimOptions {
    SimOptions {
        solver,
        rtol,
        ..SimOptions::default()
    }
}

fn run(scenario: &Scenario, solver: SolverKind, rtol: f64) -> Simulation {
    simulate(scenario, &options(solver, rtol))
        .unwrap_or_else(|e| panic!("{solver} on {}: {e}", scenario.name))
}

fn toml(text: &str) -> Scenario {
    Scenario::from_toml_str(text).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

/// The default parameters with these overrides, a profile and more keys, as a scenario file.
fn scenario(params: &str, points: &str, rest: &str) -> Scenario {
    toml(&format!(
        "battery_voltage = \"consistent\"\ncutoff = \"non-positive\"\n{rest}\n[parameters]\n{params}\n[profile]\npoints = {points}\n"
    ))
}

/// A run of `scenario`'s model from the state `y0` (not at rest), with the trajectory and
/// the event log.
struct Driven {
    y: Vec<f64>,
    samples: Vec<Sample>,
    events: Vec<EventRecord>,
}

fn drive_from(
    scenario: &Scenario,
    solver: SolverKind,
    rtol: f64,
    set: impl Fn(&mut [f64]),
    extra: &mut [&mut dyn Observer<EvModel>],
) -> Driven {
    let profile = scenario.drive_profile();
    let (t0, t_end) = scenario.horizon();
    let model = EvModel::with_elements(
        scenario.params.clone(),
        scenario.variants,
        scenario.elements.clone(),
        profile,
        t_end,
    )
    .unwrap();
    let mut y0 = model.initial_state();
    set(&mut y0);
    // The elements' books, each with its error control, as `simulate` sets them.
    let config = options(solver, rtol)
        .validate()
        .unwrap()
        .with_quadratures(evsim::sim::quadrature_control(model.layout(), rtol));
    let mut trajectory = Trajectory::new(t0, 0.1, 1000);
    let mut log = EventLog::default();
    let mut observers: Vec<&mut dyn Observer<EvModel>> = vec![&mut trajectory, &mut log];
    for o in extra.iter_mut() {
        observers.push(&mut **o);
    }
    let run = integrate(
        &config,
        model,
        &y0,
        &DriverOptions::default(),
        &mut observers,
    )
    .unwrap();
    assert!(run.error.is_none(), "{solver}: {:?}", run.error);
    Driven {
        y: run.y,
        samples: trajectory.into_samples(),
        events: log.into_events(),
    }
}

/// |a − b| within `rel` of `scale`.
fn near(a: f64, b: f64, rel: f64, scale: f64, what: &str) {
    assert!(
        (a - b).abs() <= rel * scale,
        "{what}: {a} vs {b} ({:.2e} of {scale})",
        (a - b).abs() / scale
    );
}

fn close(a: f64, b: f64, rel: f64, what: &str) {
    assert!(
        (a - b).abs() <= rel * b.abs().max(1e-300),
        "{what}: {a} vs {b} (relative {:.2e})",
        (a - b).abs() / b.abs()
    );
}

const M: f64 = 200.0;
const G: f64 = 9.81;

// ---------------------------------------------------------------------------------------
// Elements off: the case study, bit for bit.

/// With every element off, `simulate --json` gives exactly what it gave before the elements
/// existed (files written by `evsim simulate --json`, rtol 1e-8: CVODE's at commit 20a9b30,
/// RK45's and Rodas' regenerated when their quadratures became native and only distance and
/// the two charges stayed in the error test — 2–8 fewer steps, v_max within 7e-9 relative,
/// the step-end peak currents within 4e-4; all six regenerated when the charge books became
/// sums between crossings of i = 0, logged as events, and the energies took the place of
/// the charge quadratures in the error test — 6–67 fewer steps, v_max within 3e-8
/// relative): every digit of the final state, the peaks, the books, the event times and the
/// solver's counters.
/// A backend change that alters results on purpose regenerates them with
/// `evsim simulate --scenario S --solver B --json > tests/data/elements-off/S-B.json`.
#[test]
fn seed_and_full_stop_are_unchanged_bit_for_bit() {
    for name in ["seed", "full-stop"] {
        for solver in solvers() {
            let sim = run(&Scenario::builtin(name).unwrap(), solver, 1e-8);
            let json = serde_json::to_string_pretty(&Summary::new(&sim, None)).unwrap() + "\n";
            let path = format!(
                "{}/tests/data/elements-off/{name}-{solver}.json",
                env!("CARGO_MANIFEST_DIR")
            );
            let before = std::fs::read_to_string(&path).unwrap();
            assert!(
                json == before,
                "{name} on {solver} changed:\n{json}\nwas\n{before}"
            );
            assert_eq!(sim.layout, evsim::model::Layout::base());
        }
    }
}

// ---------------------------------------------------------------------------------------
// Road load.

/// Coasting with only aerodynamic drag, M v' = −½ρC_dA v², has v(t) = v0 / (1 + k v0 t)
/// and x(t) = ln(1 + k v0 t) / k with k = ½ρC_dA / M; all the kinetic energy lost is the
/// road-load book. (The axles' friction is made negligible, b = 1e-12 N·m·s.)
#[test]
fn coasting_against_drag_follows_the_closed_form() {
    let s = scenario(
        "viscous_friction = 1e-12",
        "[[0.0, 0.0], [10.0, 0.0]]",
        "[road_load]\nrolling_coefficient = 0.0\ndrag_area = 0.6\nair_density = 1.2",
    );
    let (v0, k) = (12.0, 0.5 * 1.2 * 0.6 / M);
    for solver in solvers() {
        let d = drive_from(&s, solver, 1e-10, |y| y[MOMENTUM] = M * v0, &mut []);
        let l = evsim::model::Layout::new(0, true, false, false);
        for sample in d.samples.iter().filter(|s| s.kind == SampleKind::Grid) {
            let t = sample.out.t;
            close(
                sample.out.speed,
                v0 / (1.0 + k * v0 * t),
                1e-9,
                &format!("{solver} v({t})"),
            );
            if t > 0.5 {
                close(
                    sample.out.distance,
                    (1.0 + k * v0 * t).ln() / k,
                    1e-9,
                    &format!("{solver} x({t})"),
                );
            }
        }
        let v = v0 / (1.0 + k * v0 * 10.0);
        let lost = 0.5 * M * (v0 * v0 - v * v);
        close(
            d.y[l.e_road.unwrap()],
            lost,
            1e-9,
            &format!("{solver} road-load work"),
        );
    }
}

/// On a constant grade with nothing else acting, v(t) = v0 − g sin(grade) t, and the
/// road-load book is the potential energy M g sin(grade) x.
#[test]
fn a_constant_grade_decelerates_uniformly() {
    let grade: f64 = 0.05;
    let s = scenario(
        "viscous_friction = 1e-12",
        "[[0.0, 0.0], [8.0, 0.0]]",
        &format!("[road_load]\nrolling_coefficient = 0.0\ndrag_area = 0.0\ngrade = {grade}"),
    );
    let (v0, a) = (5.0, G * grade.sin());
    for solver in solvers() {
        let d = drive_from(&s, solver, 1e-10, |y| y[MOMENTUM] = M * v0, &mut []);
        let t: f64 = 8.0;
        let x = v0 * t - 0.5 * a * t * t;
        let last = d.samples.last().unwrap().out;
        close(last.speed, v0 - a * t, 1e-9, &format!("{solver} v"));
        close(last.distance, x, 1e-9, &format!("{solver} x"));
        close(
            last.energy_road,
            M * G * grade.sin() * x,
            1e-9,
            &format!("{solver} M g sin x"),
        );
        close(last.road_load_force, M * G * grade.sin(), 1e-12, "F");
    }
}

/// Rolling resistance alone: the speed falls at C_rr g until the rolling band, v = δ_v, is
/// entered at t = (v0 − δ_v) / (C_rr g) (a located event), then decays exponentially at the
/// rate C_rr g / δ_v. Under stick–slip the car stops at v0 / (C_rr g) and stays at exactly 0.
#[test]
fn rolling_resistance_saturated_and_stick_slip() {
    let (crr, delta, v0) = (0.015, 0.05, 1.0);
    let road = format!(
        "[road_load]\nrolling_coefficient = {crr}\ndrag_area = 0.0\nrolling_delta = {delta}"
    );
    let sat = scenario(
        "viscous_friction = 1e-12",
        "[[0.0, 0.0], [8.0, 0.0]]",
        &road,
    );
    let stick = scenario(
        "viscous_friction = 1e-12",
        "[[0.0, 0.0], [8.0, 0.0]]",
        &format!("brake_friction = \"stick-slip\"\n{road}"),
    );
    let decel = crr * G;
    let entry = (v0 - delta) / decel;
    let stop = v0 / decel;
    for solver in solvers() {
        let d = drive_from(&sat, solver, 1e-10, |y| y[MOMENTUM] = M * v0, &mut []);
        let e = d
            .events
            .iter()
            .find(|e| e.kind == EventKind::RollingBandEntry)
            .expect("band entry");
        assert!(
            (e.t - entry).abs() < 1e-8,
            "{solver}: entry at {} vs {entry}",
            e.t
        );
        let v_end = d.samples.last().unwrap().out.speed;
        close(
            v_end,
            delta * (-(decel / delta) * (8.0 - entry)).exp(),
            1e-7,
            &format!("{solver} decay"),
        );

        let d = drive_from(&stick, solver, 1e-10, |y| y[MOMENTUM] = M * v0, &mut []);
        let e = d
            .events
            .iter()
            .find(|e| e.kind == EventKind::WheelStuck)
            .expect("stuck");
        assert!(
            (e.t - stop).abs() < 1e-8,
            "{solver}: stuck at {} vs {stop}",
            e.t
        );
        let x_stop = v0 * v0 / (2.0 * decel);
        for s in d.samples.iter().filter(|s| s.out.t > e.t) {
            assert_eq!(s.state[MOMENTUM], 0.0, "{solver} at {}", s.out.t);
            close(
                s.out.distance,
                x_stop,
                1e-9,
                &format!("{solver} x at {}", s.out.t),
            );
        }
    }
}

// ---------------------------------------------------------------------------------------
// The Thevenin battery.

/// A flat OCV E behind R_t = R0 + R_a, one RC pair (R, C), the motor stalled (the wheel
/// held by stick–slip brakes): V(t) = V∞ (1 − e^(−t/τ)), V∞ = E R / (R + R_t),
/// τ = C R R_t / (R + R_t), i = (E − V) / R_t; the books follow by integrating exponentials.
#[test]
fn an_rc_pair_charges_with_the_circuits_time_constant() {
    let (e, r0, r, c) = (48.0, 0.02, 0.5, 20.0);
    let s = toml(&format!(
        "brake_friction = \"stick-slip\"\n[parameters]\nbrake_torque = 5000.0\n\
         [profile]\npoints = [[0.0, -10.0], [10.0, -10.0]]\n\
         [battery]\nmodel = \"thevenin\"\nocv = [[0.0, {e}], [1.0, {e}]]\nr0 = {r0}\nrc = [[{r}, {c}]]\ninitial_soc = 0.5\n"
    ));
    let rt = r0 + 1.5;
    let (v_inf, tau) = (e * r / (r + rt), c * r * rt / (r + rt));
    let v = |t: f64| v_inf * (1.0 - (-t / tau).exp());
    let i = |t: f64| (e - v(t)) / rt;
    // ∫0^t of V, of V² and of i², in closed form.
    let int_v = |t: f64| v_inf * (t - tau * (1.0 - (-t / tau).exp()));
    let int_v2 = |t: f64| {
        let x = (-t / tau).exp();
        v_inf * v_inf * (t - 2.0 * tau * (1.0 - x) + 0.5 * tau * (1.0 - x * x))
    };
    let int_i2 = |t: f64| (e * e * t - 2.0 * e * int_v(t) + int_v2(t)) / (rt * rt);
    for solver in solvers() {
        let sim = run(&s, solver, 1e-10);
        let l = sim.layout;
        // Books are compared with their size at the end: early on they are tiny, and their
        // error is the tolerance's absolute part.
        let (r0_end, rc_end, ra_end) = (r0 * int_i2(10.0), int_v2(10.0) / r, 1.5 * int_i2(10.0));
        for sample in sim
            .samples
            .iter()
            .filter(|s| s.kind == SampleKind::Grid && s.out.t > 0.0)
        {
            let (t, o) = (sample.out.t, &sample.out);
            assert!(o.wheel_stuck && o.speed == 0.0, "{solver}: held at {t}");
            close(o.rc_voltage[0], v(t), 1e-9, &format!("{solver} V({t})"));
            close(o.motor_current, i(t), 1e-9, &format!("{solver} i({t})"));
            close(
                o.net_charge_drawn,
                (e * t - int_v(t)) / rt,
                1e-9,
                &format!("{solver} q({t})"),
            );
            near(
                sample.state[l.e_r0.unwrap()],
                r0 * int_i2(t),
                1e-8,
                r0_end,
                &format!("{solver} R0 book at {t}"),
            );
            near(
                sample.state[l.e_rc.unwrap()],
                int_v2(t) / r,
                1e-8,
                rc_end,
                &format!("{solver} RC book at {t}"),
            );
            close(
                o.energy_battery,
                e * o.net_charge_drawn,
                1e-12,
                &format!("{solver} OCV book"),
            );
            near(
                o.energy_resistance,
                1.5 * int_i2(t),
                1e-8,
                ra_end,
                &format!("{solver} armature book"),
            );
        }
    }
}

/// Two RC pairs under a flat OCV with the motor stalled form the linear system
/// V̇_k = (E − V_1 − V_2) / (R_t C_k) − V_k / (R_k C_k): its exact solution at 10 s is the
/// exponential of the augmented matrix.
#[test]
fn two_rc_pairs_match_the_matrix_exponential() {
    let (e, r0) = (48.0, 0.01);
    let pairs = [(0.3, 40.0), (0.05, 4.0)];
    let s = toml(&format!(
        "brake_friction = \"stick-slip\"\n[parameters]\nbrake_torque = 5000.0\n\
         [profile]\npoints = [[0.0, -10.0], [10.0, -10.0]]\n\
         [battery]\nmodel = \"thevenin\"\nocv = [[0.0, {e}], [1.0, {e}]]\nr0 = {r0}\n\
         rc = [[{}, {}], [{}, {}]]\ninitial_soc = 0.5\n",
        pairs[0].0, pairs[0].1, pairs[1].0, pairs[1].1
    ));
    let rt = r0 + 1.5;
    let (r1, c1, r2, c2) = (pairs[0].0, pairs[0].1, pairs[1].0, pairs[1].1);
    // z = (V1, V2, q, 1): q' = i = (E − V1 − V2) / R_t.
    #[rustfmt::skip]
    let aug = DMatrix::from_row_slice(4, 4, &[
        -1.0 / (rt * c1) - 1.0 / (r1 * c1), -1.0 / (rt * c1), 0.0, e / (rt * c1),
        -1.0 / (rt * c2), -1.0 / (rt * c2) - 1.0 / (r2 * c2), 0.0, e / (rt * c2),
        -1.0 / rt, -1.0 / rt, 0.0, e / rt,
        0.0, 0.0, 0.0, 0.0,
    ]);
    let exact = (aug * 10.0).exp() * DVector::from_column_slice(&[0.0, 0.0, 0.0, 1.0]);
    for solver in solvers() {
        let sim = run(&s, solver, 1e-11);
        let o = sim.last().unwrap().out;
        close(o.rc_voltage[0], exact[0], 1e-9, &format!("{solver} V1"));
        close(o.rc_voltage[1], exact[1], 1e-9, &format!("{solver} V2"));
        close(o.net_charge_drawn, exact[2], 1e-9, &format!("{solver} q"));
    }
}

/// The OCV book ∫ OCV i_b dt is Q ∫ OCV(s) ds between the final and the initial state of
/// charge (dSOC = −i_b dt / Q): the table's exact integral, not the integrator's.
#[test]
fn the_ocv_book_is_the_tables_integral() {
    let table = OcvTable::builtin("nmc-13s", Interpolation::Pchip).unwrap();
    let q = 180.0 * 3600.0;
    for solver in solvers() {
        let sim = run(&Scenario::realistic(), solver, 1e-10);
        let o = sim.last().unwrap().out;
        let soc0 = 0.45;
        close(
            o.state_of_charge,
            soc0 - o.net_charge_drawn / q,
            1e-12,
            "SOC",
        );
        close(
            o.energy_battery,
            q * table.integral(o.state_of_charge, soc0),
            1e-9,
            &format!("{solver} OCV energy"),
        );
    }
}

// ---------------------------------------------------------------------------------------
// The current limit.

/// Checks |i_a| ≤ the limit at every step end and every located event.
struct LimitWatch {
    traction: f64,
    regen: f64,
    checked: usize,
    worst: f64,
}

impl LimitWatch {
    fn check(&mut self, model: &EvModel, t: f64, y: &[f64]) -> Result<(), SolverError> {
        let (_, i) = model.speed_and_current(t, y);
        // At an entry event the current is the unconstrained one, at the limit to the
        // locator's time tolerance.
        let excess = (i - self.traction).max(-self.regen - i);
        self.worst = self.worst.max(excess);
        self.checked += 1;
        assert!(excess <= 1e-9, "|i| = {i} beyond the limit at t = {t}");
        Ok(())
    }
}

impl Observer<EvModel> for LimitWatch {
    fn step(&mut self, step: &StepView<'_, EvModel>) -> Result<(), SolverError> {
        self.check(step.system, step.t, step.y())
    }
    fn events(&mut self, at: &EventView<'_, EvModel>) -> Result<(), SolverError> {
        self.check(at.system, at.t, at.y)
    }
    fn restart(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        self.check(at.system, at.t, at.y)
    }
    fn piece_start(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        self.check(at.system, at.t, at.y)
    }
}

/// A constant stick: the battery connects at rest and the unconstrained current (32 A)
/// exceeds the limit, so the armature current is held at I and, with the ratio fixed,
/// M v' = α I / (m r_t) − k_b M v with k_b = b (1/m² + 1) / (M r_t²): v rises as
/// (α I / (m r_t k_b M)) (1 − e^(−k_b t)) until the back-EMF brings the current below I.
#[test]
fn the_current_limit_holds_a_plateau() {
    let limit = 10.0;
    let s = scenario(
        "",
        "[[0.0, 6.0], [3.0, 6.0]]",
        &format!("current_limit = {limit}\nregen_current_limit = {limit}"),
    );
    let (alpha, b, rt) = (10.0, 0.1, 0.3);
    let m = 0.1 + 9.9 * 6.0 / 45.0;
    let kb = b * (1.0 / (m * m) + 1.0) / (M * rt * rt);
    let v = |t: f64| alpha * limit / (m * rt * kb * M) * (1.0 - (-kb * t).exp());
    for solver in solvers() {
        let mut watch = LimitWatch {
            traction: limit,
            regen: limit,
            checked: 0,
            worst: f64::NEG_INFINITY,
        };
        let d = drive_from(&s, solver, 1e-10, |_| {}, &mut [&mut watch]);
        let exit = d
            .events
            .iter()
            .find(|e| e.kind == EventKind::CurrentLimitExit)
            .expect("exit");
        assert!(
            d.events
                .iter()
                .all(|e| e.kind != EventKind::CurrentLimitEntry),
            "starts limited"
        );
        let plateau: Vec<_> = d
            .samples
            .iter()
            .filter(|s| s.out.t > 0.0 && s.out.t < exit.t)
            .collect();
        assert!(
            plateau.len() > 5,
            "{solver}: the plateau lasts {} s",
            exit.t
        );
        for sample in plateau {
            let o = &sample.out;
            assert_eq!(o.motor_current, limit);
            assert_eq!(o.current_limit_state, 1);
            close(o.speed, v(o.t), 1e-9, &format!("{solver} v({})", o.t));
            // Power balance across the converter.
            let u_a = alpha * o.motor_speed + 1.5 * limit;
            close(
                o.terminal_voltage * -o.battery_current,
                u_a * limit,
                1e-12,
                "u_t i_b = u_a i_a",
            );
        }
        // At the exit the unconstrained current is back at the limit: the back-EMF there.
        let o = d
            .samples
            .iter()
            .find(|s| s.kind == SampleKind::Event && s.out.t == exit.t)
            .unwrap()
            .out;
        close(
            (o.driving_voltage - alpha * o.motor_speed) / 1.5001,
            limit,
            1e-9,
            "i_u at the exit",
        );
        assert!(
            watch.checked > 20 && watch.worst <= 1e-9,
            "{solver}: {} checks",
            watch.checked
        );
    }
}

/// The seed drive under both limits, with the regenerative one binding in the downshift:
/// |i_a| within the limits at every step end and event, on every backend.
#[test]
fn the_current_stays_within_both_limits_all_drive() {
    let s = toml("current_limit = 12.0\nregen_current_limit = 8.0\n");
    for solver in solvers() {
        let mut watch = LimitWatch {
            traction: 12.0,
            regen: 8.0,
            checked: 0,
            worst: f64::NEG_INFINITY,
        };
        let d = drive_from(&s, solver, 1e-8, |_| {}, &mut [&mut watch]);
        let sides: Vec<_> = d
            .events
            .iter()
            .filter(|e| e.kind == EventKind::CurrentLimitEntry)
            .map(|e| e.edge.unwrap().sign())
            .collect();
        assert!(
            sides.contains(&1) && sides.contains(&-1),
            "{solver}: {sides:?}"
        );
        assert!(watch.checked > 100, "{solver}");
        let min = d
            .samples
            .iter()
            .map(|s| s.out.motor_current)
            .fold(f64::INFINITY, f64::min);
        assert!(
            (min + 8.0).abs() < 1e-9,
            "{solver}: the regenerative limit binds ({min})"
        );
    }
}

// ---------------------------------------------------------------------------------------
// Stick–slip brakes.

/// `full-stop` with stick–slip brakes: from the state at 52 s the sliding wheel obeys
/// p' = −k_b p − T_b / r_t (battery cut off, m_min), so it stops at
/// t_s = 52 + ln(1 + p0 r_t k_b / T_b) / k_b — a located `wheel-stuck` event — and then p11
/// stays exactly 0 and the distance exactly constant at every step end: no creep.
/// (Interpolated grid rows agree to an ulp: Rodas's dense output (1 − θ) y0 + θ y1 rounds
/// even where y0 = y1.)
#[test]
fn stick_slip_brakes_stop_and_hold_without_creep() {
    let s = toml(
        "battery_voltage = \"consistent\"\ncutoff = \"non-positive\"\nbrake_friction = \"stick-slip\"\n",
    );
    let (b, rt, tb, m) = (0.1, 0.3, 200.0, 0.1);
    let kb = b * (1.0 / (m * m) + 1.0) / (M * rt * rt);
    for solver in solvers() {
        let sim = run(&s, solver, 1e-10);
        let at52 = sim
            .samples
            .iter()
            .rev()
            .find(|s| s.kind == SampleKind::Boundary && s.out.t == 52.0)
            .unwrap();
        let p0 = at52.state[MOMENTUM];
        let t_stop = 52.0 + (1.0 + p0 * rt * kb / tb).ln() / kb;
        let stuck: Vec<_> = sim
            .events
            .iter()
            .filter(|e| e.kind == EventKind::WheelStuck)
            .collect();
        assert_eq!(stuck.len(), 1, "{solver}");
        assert!(
            (stuck[0].t - t_stop).abs() < 1e-9,
            "{solver}: {} vs {t_stop}",
            stuck[0].t
        );
        let held: Vec<_> = sim
            .samples
            .iter()
            .filter(|s| s.out.t > stuck[0].t)
            .collect();
        let x = held.last().unwrap().out.distance;
        for s in &held {
            assert_eq!(s.state[MOMENTUM], 0.0, "{solver} creeps at {}", s.out.t);
            assert!(s.out.wheel_stuck);
            if s.kind == SampleKind::Grid {
                assert!(
                    (s.out.distance - x).abs() <= 2.0 * f64::EPSILON * x,
                    "{solver} at {}",
                    s.out.t
                );
            } else {
                assert_eq!(
                    s.out.distance.to_bits(),
                    x.to_bits(),
                    "{solver} moves at {}",
                    s.out.t
                );
            }
        }
        assert!(held.iter().filter(|s| s.kind != SampleKind::Grid).count() >= 3);
        assert_eq!(sim.last().unwrap().out.speed, 0.0);
        assert!(
            sim.events.iter().all(|e| e.kind != EventKind::BandEntry),
            "no band"
        );
    }
}

/// A car held on a slope by its rolling resistance (stick–slip, T_dry = C_rr M g r_t) while
/// the stick backs off: the motor's stall torque through the falling ratio, α e(t) / (R m(t)),
/// grows until T_drive = α i / m − M g r_t sin(grade) reaches T_dry, where a located
/// `wheel-released` event starts it forward. e(t) = e0 exp(−t / (R C_b)) (the stalled motor
/// discharges the capacitor through R), m(t) follows θ = 45° − 1.5°/s · t; the release time
/// solves T_drive(t) = T_dry by bisection here.
#[test]
fn a_stuck_wheel_releases_at_the_static_limit() {
    let crr = 0.015;
    let hold = 30.0; // N·m of grade torque at the wheel
    let grade = (hold / (M * G * 0.3)).asin();
    let s = toml(&format!(
        "battery_voltage = \"consistent\"\nbrake_friction = \"stick-slip\"\n\
         [profile]\npoints = [[0.0, 45.0], [10.0, 30.0]]\n\
         [road_load]\nrolling_coefficient = {crr}\ndrag_area = 0.0\ngrade = {grade}\n"
    ));
    let (alpha, r, cb) = (10.0, 1.5001, 13_500.0);
    let t_dry = crr * M * G * 0.3;
    let drive = |t: f64| {
        let e = 48.0 * (-t / (r * cb)).exp();
        let m = 0.1 + 9.9 * (45.0 - 1.5 * t) / 45.0;
        alpha * e / (r * m) - hold - t_dry
    };
    let (mut lo, mut hi) = (0.0, 10.0);
    assert!(drive(lo) < 0.0 && drive(hi) > 0.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if drive(mid) < 0.0 { lo = mid } else { hi = mid }
    }
    for solver in solvers() {
        let sim = run(&s, solver, 1e-10);
        let release = sim
            .events
            .iter()
            .find(|e| e.kind == EventKind::WheelReleased)
            .expect("release");
        assert_eq!(release.edge.unwrap().sign(), 1, "forward");
        assert!(
            (release.t - lo).abs() < 1e-8,
            "{solver}: released at {} vs {lo}",
            release.t
        );
        for s in sim.samples.iter().filter(|s| s.out.t < release.t) {
            assert_eq!(s.out.speed, 0.0, "{solver}: held at {}", s.out.t);
        }
        assert!(
            sim.last().unwrap().out.speed > 0.1,
            "{solver}: it moves after"
        );
    }
}

/// As δ → 0 the saturated law's results approach stick–slip's on `full-stop`: the band entry
/// precedes the stop by the time the wheel takes to slow from δ to 0 at T_b / (M r_t²), i.e.
/// δ M r_t² / T_b to first order; the distance and the brake's energy differ by O(δ²) (what
/// the wheel covers inside the band), down to the tolerance's floor.
#[test]
fn saturated_friction_converges_to_stick_slip() {
    let base = "battery_voltage = \"consistent\"\ncutoff = \"non-positive\"\n";
    let solver = SolverKind::Rodas;
    let stick = run(
        &toml(&format!("{base}brake_friction = \"stick-slip\"\n")),
        solver,
        1e-10,
    );
    let t_stop = stick
        .events
        .iter()
        .find(|e| e.kind == EventKind::WheelStuck)
        .unwrap()
        .t;
    let (x, eb) = (
        stick.last().unwrap().out.distance,
        stick.last().unwrap().out.energy_brake,
    );
    let band_time = M * 0.3 * 0.3 / 200.0;
    for delta in [1e-1, 1e-2, 1e-3, 1e-4, 1e-5] {
        let sat = run(
            &toml(&format!("{base}[parameters]\ndelta = {delta}\n")),
            solver,
            1e-10,
        );
        let entry = sat
            .events
            .iter()
            .find(|e| e.kind == EventKind::BandEntry)
            .unwrap()
            .t;
        let o = sat.last().unwrap().out;
        let diff = [
            (t_stop - entry).abs(),
            (o.distance - x).abs(),
            (o.energy_brake - eb).abs(),
        ];
        assert!(
            (diff[0] / delta - band_time).abs() < 0.01 * band_time,
            "δ {delta}: {diff:?}"
        );
        // The floor is the tolerance's: 1e-10 of the distance (the two runs take different
        // steps, stick-slip keeping every book in the error test).
        assert!(
            diff[1] < 0.02 * delta * delta + 1e-10 * x,
            "δ {delta}: {diff:?}"
        );
        // The saturated run's brake energy is a quadrature outside the error test
        // (sim::quadrature_control), stick-slip's is in it: their floor is a small fraction of
        // the energy flowing through the drive (1.7e-9 J measured at δ = 1e-4, of 18.7 kJ).
        assert!(
            diff[2] < 0.02 * delta * delta + 1e-12 * o.energy_battery.abs(),
            "δ {delta}: {diff:?}"
        );
    }
}

// ---------------------------------------------------------------------------------------
// Every element on.

fn everything() -> Vec<Scenario> {
    let two_rc = toml(
        "name = \"two RC, grade, saturated\"\nbattery_voltage = \"consistent\"\ncutoff = \"non-positive\"\n\
         current_limit = 14.0\nregen_current_limit = 6.0\n\
         [road_load]\ngrade = 0.02\n\
         [battery]\nmodel = \"thevenin\"\ninterpolation = \"linear\"\nr0 = 0.004\n\
         rc = [[0.003, 9000.0], [0.002, 400.0]]\ninitial_soc = 0.6\n",
    );
    vec![Scenario::realistic(), two_rc]
}

/// The battery's energy equals the kinetic energy plus every dissipated and stored book
/// (docs/MODEL.md §8.8) within 1e-8 relative at rtol 1e-10, on every backend, with every element on.
#[test]
fn the_energy_balance_closes_with_every_element_on() {
    for s in everything() {
        for solver in solvers() {
            let sim = run(&s, solver, 1e-10);
            for sample in sim.shared_rows() {
                let o = &sample.out;
                let residual = o.energy_battery - o.energy_accounted();
                assert!(
                    residual.abs() <= 1e-8 * o.energy_battery.abs().max(1.0),
                    "{} on {solver} at {}: residual {residual} of {}",
                    s.name,
                    o.t,
                    o.energy_battery
                );
            }
        }
    }
}

/// Every backend gives the same drive within 1e-7 of each quantity's largest magnitude, with
/// every element on.
#[test]
fn backends_agree_with_every_element_on() {
    type Read = fn(&evsim::model::Outputs) -> f64;
    let read: [(&str, Read); 9] = [
        ("speed", |o| o.speed),
        ("distance", |o| o.distance),
        ("net charge", |o| o.net_charge_drawn),
        ("motor current", |o| o.motor_current),
        ("terminal voltage", |o| o.terminal_voltage),
        ("RC voltage", |o| o.rc_voltage[0]),
        ("road work", |o| o.energy_road),
        ("battery energy", |o| o.energy_battery),
        ("brake energy", |o| o.energy_brake),
    ];
    for s in everything() {
        let runs: Vec<_> = solvers()
            .into_iter()
            .map(|k| (k, run(&s, k, 1e-10)))
            .collect();
        let (k0, r0) = &runs[0];
        for (k, r) in &runs[1..] {
            let a: Vec<_> = r0.shared_rows().collect();
            let b: Vec<_> = r.shared_rows().collect();
            assert_eq!(a.len(), b.len(), "{} rows", s.name);
            for (name, get) in read {
                let scale = a
                    .iter()
                    .map(|x| get(&x.out).abs())
                    .fold(0.0, f64::max)
                    .max(1e-12);
                let worst = a
                    .iter()
                    .zip(&b)
                    .map(|(x, y)| (get(&x.out) - get(&y.out)).abs() / scale)
                    .fold(0.0, f64::max);
                assert!(
                    worst <= 1e-7,
                    "{}: {name}, {k0} vs {k}: {worst:.2e}",
                    s.name
                );
            }
            let kinds = |r: &Simulation| r.events.iter().map(|e| e.kind).collect::<Vec<_>>();
            assert_eq!(kinds(r0), kinds(r), "{}: the same events", s.name);
        }
    }
}

// ---------------------------------------------------------------------------------------
// Scenario keys.

#[test]
fn element_keys_are_checked_and_named() {
    for (text, needle) in [
        ("[road_load]\ndrag_area = -1.0\n", "road_load.drag_area"),
        ("[road_load]\ndrag_areas = 1.0\n", "drag_areas"),
        ("[road_load]\ngrade = 2.0\n", "road_load.grade"),
        ("current_limit = 0.0\n", "current_limit"),
        ("regen_current_limit = -3.0\n", "regen_current_limit"),
        ("brake_friction = \"sticky\"\n", "brake_friction"),
        ("[battery]\nr0 = 0.01\n", "battery.r0"),
        ("[battery]\nmodel = \"lead\"\n", "model"),
        (
            "[battery]\nmodel = \"thevenin\"\nocv = \"lfp\"\n",
            "nmc-13s",
        ),
        (
            "[battery]\nmodel = \"thevenin\"\nocv = [[0.0, 40.0]]\n",
            "battery.ocv",
        ),
        (
            "[battery]\nmodel = \"thevenin\"\nrc = [[1.0]]\n",
            "battery.rc[0]",
        ),
        (
            "[battery]\nmodel = \"thevenin\"\nrc = [[1.0, -1.0]]\n",
            "battery.rc[0]",
        ),
        (
            "[battery]\nmodel = \"thevenin\"\ninitial_soc = -0.1\n",
            "battery.initial_soc",
        ),
    ] {
        let err = Scenario::from_toml_str(text).unwrap_err().to_string();
        assert!(err.contains(needle), "{text}: {err}");
        assert!(!err.contains('\n'), "one line: {err}");
    }
    let s = toml(
        "brake_friction = \"stick-slip\"\n[road_load]\ngrade = 0.01\n[battery]\nmodel = \"thevenin\"\nocv = [[0.0, 40.0], [0.5, 47.0], [1.0, 50.0]]\nrc = [[0.01, 100.0]]\n",
    );
    assert_eq!(Scenario::from_toml_str(&s.to_toml()).unwrap(), s);
    assert_eq!(
        s.elements.road_load.unwrap().rolling_coefficient,
        0.015,
        "defaults fill the table"
    );
    assert!(!s.elements.all_off());
}

/// A battery run flat is an error that says so, not a panic or a silent extrapolation.
#[test]
fn an_empty_battery_is_a_clear_error() {
    let s = toml(
        "[parameters]\ncapacity_ah = 0.01\n[battery]\nmodel = \"thevenin\"\ninitial_soc = 0.05\n",
    );
    for solver in solvers() {
        let err = simulate(&s, &options(solver, 1e-8)).unwrap_err();
        assert!(err.to_string().contains("OCV table"), "{solver}: {err}");
        assert!(err.partial.is_some());
    }
}

/// The trajectory, the event log and the modes agree: samples in the stuck span say so, the
/// controller's state follows its events.
#[test]
fn the_realistic_drive_logs_its_modes() {
    let sim = run(&Scenario::realistic(), solvers()[0], 1e-8);
    let kinds: Vec<EventKind> = sim.events.iter().map(|e| e.kind).collect();
    for k in [
        EventKind::CurrentLimitEntry,
        EventKind::CurrentLimitExit,
        EventKind::WheelStuck,
    ] {
        assert!(kinds.contains(&k), "{k}: {kinds:?}");
    }
    let stuck = sim
        .events
        .iter()
        .find(|e| e.kind == EventKind::WheelStuck)
        .unwrap()
        .t;
    for s in &sim.samples {
        if s.out.t > stuck {
            assert!(s.out.wheel_stuck && s.out.speed == 0.0);
        }
        assert!(s.out.motor_current.abs() <= 16.0 + 1e-9);
        assert!(s.out.state_of_charge > 0.44 && s.out.state_of_charge <= 0.45);
    }
}
