//! Drive cycles with the speed controller (MODEL.md §11): every built-in cycle on every
//! backend, their agreement, the energy balance, the EPA band, and a constant-speed case
//! against road load computed by hand.

use evsim::cycle::{BUILTIN_CYCLES, CycleRun, Trace, Vehicle, run_cycle};
use evsim::sim::{SimOptions, SolverKind};

fn run(cycle: &Trace, solver: SolverKind, rtol: f64) -> CycleRun {
    let options = SimOptions {
        solver,
        rtol,
        // The charge, the RC voltage and the integrator are small numbers in their units.
        atol: Some(rtol * 1e-2),
        ..SimOptions::default()
    };
    let r = run_cycle(Vehicle::load("city-ev").unwrap(), cycle.clone(), &options).unwrap();
    assert!(
        r.error.is_none(),
        "{} on {solver}: {:?}",
        cycle.name,
        r.error
    );
    r
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// Every cycle on every backend at rtol 1e-10: energy, distance and SOC agree within 1e-6,
/// the energy balance closes, city-ev stays in the EPA band, the distance is the trace's.
#[test]
fn every_cycle_on_every_backend_agrees() {
    for name in BUILTIN_CYCLES {
        let trace = Trace::builtin(name).unwrap();
        let runs: Vec<CycleRun> = SolverKind::available_kinds()
            .into_iter()
            .map(|k| run(&trace, k, 1e-10))
            .collect();
        let base = &runs[0].summary;
        for r in &runs {
            let s = &r.summary;
            assert!(
                rel(s.energy_net_wh, base.energy_net_wh) < 1e-6,
                "{name} {}",
                s.solver
            );
            assert!(
                rel(s.energy_regen_wh, base.energy_regen_wh) < 1e-6,
                "{name}"
            );
            assert!(rel(s.distance, base.distance) < 1e-6, "{name} {}", s.solver);
            assert!(
                rel(s.final_soc, base.final_soc) < 1e-6,
                "{name} {}",
                s.solver
            );
            // CVODE restarts at order 1 every second; its balance is the loosest (2e-8).
            let tol = if s.solver == "cvode" { 5e-8 } else { 1e-8 };
            assert!(
                s.balance_relative.abs() < tol,
                "{name} {}: {}",
                s.solver,
                s.balance_relative
            );
            assert!(s.outside_band <= 0.02, "{name}: {}", s.outside_band);
            // The trace's own distance: the exact integral of its piecewise-linear speed.
            assert!(rel(s.distance, s.cycle_distance) < 1e-3, "{name}");
            assert!(s.stats.restarts as usize >= trace.t.len() - 1);
            assert!(s.regen_share > 0.0 && s.regen_share <= 1.0, "{name}");
        }
    }
}

/// Ramp to 15 m/s, hold it for 300 s: the controller settles and the battery's current is
/// what road load, the axles' friction, the armature and the battery's resistances need,
/// computed here from the parameters alone.
#[test]
fn constant_speed_matches_road_load_by_hand() {
    let v0 = 15.0;
    let text = format!("time [s],speed [m/s]\n0,0\n30,{v0}\n330,{v0}\n");
    let trace = Trace::parse(&text, "const.csv", "const").unwrap();
    let r = run(&trace, SolverKind::Rk45, 1e-10);
    let last = r.samples.last().unwrap();
    assert!((last.v - v0).abs() < 1e-9, "{}", last.v);
    let veh = Vehicle::load("city-ev").unwrap();
    let p = &veh.params;
    let road = veh.rolling + veh.aero * v0 * v0;
    let omega_w = v0 / p.tire_radius;
    let m = last.ratio;
    let omega_m = omega_w / m;
    // Torque balance at the motor: α i_a = m (F r_t + b ω_w) + b ω_m.
    let i_a = (m * (road * p.tire_radius + p.viscous_friction * omega_w)
        + p.viscous_friction * omega_m)
        / p.torque_constant;
    let power_a = (p.torque_constant * omega_m + p.armature_resistance * i_a) * i_a;
    // Steady battery: OCV i_b − (R0 + R1) i_b² = P_a.
    let (ocv, _) = veh.ocv.eval(last.soc).unwrap();
    let rs = veh.r0 + veh.r1;
    let i_b = 2.0 * power_a / (ocv + (ocv * ocv - 4.0 * rs * power_a).sqrt());
    assert!(rel(last.i_a, i_a) < 1e-6, "{} vs {i_a}", last.i_a);
    // The RC pair relaxes with τ = 30 s while the SOC drifts: 1e-4 is its lag.
    assert!(rel(last.i_b, i_b) < 1e-4, "{} vs {i_b}", last.i_b);
    // Wheel power over battery power: the efficiency, between 0.8 and 1.
    let eff = road * v0 / (ocv * i_b);
    assert!(eff > 0.8 && eff < 1.0, "{eff}");
}

/// A distance-indexed route: the same driving as its time-indexed twin.
#[test]
fn distance_indexed_route_drives_its_distance() {
    let text = "distance [m],speed [km/h],stop [s]\n0,0,2\n100,36,0\n400,36,0\n500,0,5\n";
    let trace = Trace::parse(text, "route.csv", "route").unwrap();
    assert_eq!(trace.t, vec![0.0, 2.0, 22.0, 52.0, 72.0, 77.0]);
    let r = run(&trace, SolverKind::Rk45, 1e-9);
    assert!(
        rel(r.summary.distance, 500.0) < 1e-4,
        "{}",
        r.summary.distance
    );
}

/// A trace of two rows a billion seconds apart is refused before anything is allocated.
#[test]
fn a_huge_span_is_refused_up_front() {
    let trace = Trace::parse("t [s],speed [m/s]\n0,0\n1e9,0\n", "long.csv", "long").unwrap();
    let options = SimOptions {
        max_rows: Some(1_000_000),
        ..SimOptions::default()
    };
    let e = run_cycle(Vehicle::load("city-ev").unwrap(), trace, &options).unwrap_err();
    assert!(e.is_input_error());
    assert!(e.to_string().contains("--max-rows"), "{e}");
}

/// The cycle study measures what it says: the reference against itself is exact, and on a
/// short piece of UDDS each backend's error falls as its tolerance tightens (RK45 here as
/// the reference, so neither is judged against itself).
#[test]
fn cycle_study_errors_fall_with_the_tolerance() {
    use evsim::study::{StudyOptions, cycle_errors_against, run_cycle_study};
    let full = Trace::builtin("udds").unwrap();
    let n = 120;
    let trace = Trace {
        t: full.t[..n].to_vec(),
        v: full.v[..n].to_vec(),
        grade: full.grade[..n].to_vec(),
        ..full
    };
    let vehicle = Vehicle::load("city-ev").unwrap();
    let options = StudyOptions {
        solvers: vec![SolverKind::Rodas],
        rtol_from: 1e-4,
        rtol_to: 1e-10,
        per_decade: 1,
        min_time: 0.0,
        reference_solver: Some(SolverKind::Rk45),
        reference_rtol: 1e-12,
        ..StudyOptions::default()
    };
    let study = run_cycle_study(&vehicle, &trace, &options, |_, _| {}).unwrap();
    let errors: Vec<f64> = study.points.iter().map(|p| p.error).collect();
    assert!(
        study.points.iter().all(|p| p.failure.is_none()),
        "{errors:?}"
    );
    assert!(
        errors[errors.len() - 1] < 1e-9 && errors[errors.len() - 1] < errors[0],
        "{errors:?}"
    );
    let run = |rtol| {
        let o = SimOptions {
            solver: SolverKind::Rk45,
            rtol,
            ..SimOptions::default()
        };
        run_cycle(vehicle.clone(), trace.clone(), &o).unwrap()
    };
    let (a, b) = (run(1e-12), run(1e-12));
    assert_eq!(
        cycle_errors_against(&a, &b, vehicle.capacity).unwrap(),
        [0.0; 3]
    );
}
