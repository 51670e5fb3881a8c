//! `sim::sensitivities` against finite differences of evsim's own runs (issue 14's
//! acceptance): every parameter, every result, both built-in scenarios and a drive that
//! brakes into the brake band twice (state events whose times move with the parameters).
//!
//! The finite differences are central differences of whole runs at rtol 1e-12, with relative
//! steps h = 1e-2 and h/2 of the parameter, Richardson-extrapolated, `(4 D(h/2) − D(h)) / 3`:
//! the truncation error is O(h⁴) (D(1e-2) alone errs by up to 1e-3 relative, from the
//! curvature), and a step this large keeps the runs' own error (a few 1e-12 of each result,
//! changing from one step sequence to the next) below 1e-6 of every difference whose
//! normalised sensitivity is at least 1e-4. Smaller steps are noisier: at h = 1e-4 the
//! capacity's differences err by up to 8e-4. A sensitivity is negligible where a 1 % change
//! of the parameter moves the result by less than 1e-6 of itself, |p·dY/dp| < 1e-4 |Y|, or
//! where |p·dY/dp| < 1e-9 of the result's unit (the full stop's final speed is 1e-46 m/s:
//! no digit of it, nor of its derivatives, means anything).
#![cfg(feature = "sundials")]

use evsim::model::{PARAMETER_NAMES, Params};
use evsim::scenario::Scenario;
use evsim::sim::{
    EventKind, SENSITIVITY_OUTPUTS, SimOptions, Simulation, SolverKind, sensitivities, simulate,
};

/// A drive that brakes into the brake's saturation band twice, with the motor pushing
/// against the brakes (cutoff `zero`): the band entries are state events, and the final
/// creep inside the band depends on δ and T_b.
fn band_drive() -> Scenario {
    Scenario::from_toml_str(
        r#"
name = "band"
[parameters]
delta = 0.5
[profile]
points = [[0.0, 0.0], [2.0, 0.0], [12.0, 45.0], [20.0, 45.0], [22.0, -45.0], [30.0, -45.0],
          [31.0, 10.0], [34.0, 10.0], [35.0, -45.0], [40.0, -45.0]]
"#,
    )
    .unwrap()
}

fn set(params: &mut Params, j: usize, value: f64) {
    let p = params;
    let field = match j {
        0 => &mut p.capacity_ah,
        1 => &mut p.nominal_voltage,
        2 => &mut p.battery_resistance,
        3 => &mut p.armature_resistance,
        4 => &mut p.torque_constant,
        5 => &mut p.viscous_friction,
        6 => &mut p.mass,
        7 => &mut p.tire_radius,
        8 => &mut p.ratio_min,
        9 => &mut p.ratio_max,
        10 => &mut p.brake_torque,
        _ => &mut p.delta,
    };
    *field = value;
}

fn run(scenario: &Scenario, rtol: f64) -> Simulation {
    simulate(scenario, &SimOptions::new(SolverKind::Cvode, rtol)).unwrap()
}

/// The six results of a run, in [`SENSITIVITY_OUTPUTS`]' order.
fn results(sim: &Simulation) -> [f64; 6] {
    let o = sim.last().unwrap().out;
    [
        o.net_charge_drawn,
        o.charge_drawn,
        o.charge_regenerated,
        o.distance,
        o.speed,
        sim.top_speed.value,
    ]
}

/// Richardson-extrapolated central differences of the results in parameter `j`, from runs
/// at `rtol`.
fn finite_differences(scenario: &Scenario, j: usize, rtol: f64) -> [f64; 6] {
    let p = scenario.params.named_values()[j].1;
    let central = |h: f64| {
        let with = |v: f64| {
            let s = scenario.with(|spec| set(&mut spec.params, j, v)).unwrap();
            results(&run(&s, rtol))
        };
        let (up, down) = (with(p * (1.0 + h)), with(p * (1.0 - h)));
        std::array::from_fn::<f64, 6, _>(|k| (up[k] - down[k]) / (2.0 * h * p))
    };
    let (d1, d2) = (central(1e-2), central(5e-3));
    std::array::from_fn(|k| (4.0 * d2[k] - d1[k]) / 3.0)
}

fn negligible(p: f64, y: f64, dy_dp: f64) -> bool {
    let effect = (p * dy_dp).abs();
    effect < 1e-4 * y.abs() || effect < 1e-9
}

/// Sensitivities at rtol 1e-10 against the finite differences, within 1e-5 relative
/// wherever not negligible; the table is printed (`--nocapture`). Returns the pairs compared.
fn check_against_finite_differences(scenario: &Scenario, fd_rtol: f64) -> usize {
    let s = sensitivities(
        scenario,
        &SimOptions::new(SolverKind::Cvode, 1e-10),
        &PARAMETER_NAMES,
    )
    .unwrap();
    let nominal = results(&run(scenario, fd_rtol));
    let (mut compared, mut worst) = (0, 0.0f64);
    println!(
        "{}: output, parameter, dY/dp, finite difference, relative difference",
        scenario.name
    );
    for (j, name) in PARAMETER_NAMES.iter().enumerate() {
        let p = scenario.params.named_values()[j].1;
        let fd = finite_differences(scenario, j, fd_rtol);
        for (k, output) in SENSITIVITY_OUTPUTS.iter().enumerate() {
            let sens = s.get(output, name).unwrap();
            let y = s.output(output).unwrap();
            assert!(
                (y - nominal[k]).abs() <= 1e-7 * y.abs().max(1e-9),
                "{output}: {y} vs the simulation's {}",
                nominal[k]
            );
            let rel = (sens.value - fd[k]).abs() / sens.value.abs().max(fd[k].abs()).max(1e-300);
            let skip = negligible(p, y, sens.value) && negligible(p, y, fd[k]);
            println!(
                "  {output:<19} {name:<20} {:+.9e} {:+.9e} {}",
                sens.value,
                fd[k],
                if skip {
                    "negligible".to_string()
                } else {
                    format!("{rel:.1e}")
                }
            );
            if skip {
                continue;
            }
            compared += 1;
            worst = worst.max(rel);
            assert!(
                rel < 1e-5,
                "{}: d{output}/d{name} = {:e}, finite differences {:e} (relative {rel:e})",
                scenario.name,
                sens.value,
                fd[k]
            );
        }
    }
    println!(
        "{}: {compared} pairs compared, worst {worst:.1e}",
        scenario.name
    );
    compared
}

#[test]
fn seed_sensitivities_match_finite_differences() {
    let compared = check_against_finite_differences(&Scenario::seed(), 1e-12);
    // Only the battery resistance (0.1 mΩ beside 1.5 Ω), δ and the brakes' torque on the
    // charge regenerated and the top speed are negligible in the seed drive.
    assert!(compared >= 55, "{compared}");
}

#[test]
fn full_stop_sensitivities_match_finite_differences() {
    let compared = check_against_finite_differences(&Scenario::full_stop(), 1e-12);
    assert!(compared >= 45, "{compared}");
}

/// The brake band's edges are state events whose times move with the parameters; `sat()` is
/// continuous there, so the sensitivities carry over with no jump. If they needed one, the
/// sensitivities after the entries (the final speed inside the band, the distance) would
/// miss it and disagree with the finite differences of whole runs.
#[test]
fn band_events_need_no_sensitivity_jump() {
    let scenario = band_drive();
    let sim = run(&scenario, 1e-10);
    let entries = sim
        .events
        .iter()
        .filter(|e| e.kind == EventKind::BandEntry)
        .count();
    assert_eq!(entries, 2, "{:?}", sim.events);
    // The runs at rtol 1e-13: at 1e-12 their error drifts with the capacity enough to bias
    // the regenerated charge's difference (normalised sensitivity 1.8e-4) by 3.5e-5.
    let compared = check_against_finite_differences(&scenario, 1e-13);
    assert!(compared >= 55, "{compared}");
    // δ and T_b set the creep speed inside the band: far from negligible.
    let s = sensitivities(
        &scenario,
        &SimOptions::new(SolverKind::Cvode, 1e-10),
        &["delta", "brake_torque"],
    )
    .unwrap();
    for p in ["delta", "brake_torque"] {
        let n = s.get("final_speed", p).unwrap().normalized.unwrap();
        assert!(n.abs() > 0.01, "{p}: {n}");
    }
}

/// The history of the speed's and the battery charge's sensitivities on the output grid,
/// against finite differences of the trajectories' grid rows (the same times in every run).
#[test]
fn history_matches_finite_differences_of_the_trajectories() {
    let scenario = Scenario::seed();
    let s = sensitivities(
        &scenario,
        &SimOptions::new(SolverKind::Cvode, 1e-10),
        &["capacity_ah", "mass", "torque_constant"],
    )
    .unwrap();
    assert_eq!(s.history.len(), 621, "t = 0, 0.1, …, 62");
    // The trajectory's rows on the grid: grid samples, and boundary samples where a boundary
    // falls on the grid (it stands for the grid point there).
    let grid = |sim: &Simulation| -> Vec<(f64, f64, f64)> {
        s.history
            .iter()
            .map(|h| {
                let row = sim
                    .samples
                    .iter()
                    .find(|x| (x.out.t - h.t).abs() <= 1e-9)
                    .unwrap_or_else(|| panic!("no sample at t = {}", h.t));
                (h.t, row.out.speed, row.out.battery_charge)
            })
            .collect()
    };
    for (k, (name, j)) in [("capacity_ah", 0), ("mass", 6), ("torque_constant", 4)]
        .into_iter()
        .enumerate()
    {
        let p = scenario.params.named_values()[j].1;
        let h = 1e-3;
        let with = |v: f64| {
            grid(&run(
                &scenario.with(|spec| set(&mut spec.params, j, v)).unwrap(),
                1e-12,
            ))
        };
        let (up, down) = (with(p * (1.0 + h)), with(p * (1.0 - h)));
        let mut checked = 0;
        for (row, (u, d)) in s.history.iter().zip(up.iter().zip(&down)) {
            let fd_v = (u.1 - d.1) / (2.0 * h * p);
            let fd_q = (u.2 - d.2) / (2.0 * h * p);
            let (dv, dq) = (
                row.speed_sensitivities[k],
                row.battery_charge_sensitivities[k],
            );
            // The charge's sensitivity to the capacity is 3600 C/Ah (q10 = 3600 Q) less the
            // net charge's: a difference of nearly equal numbers, so a looser test there.
            let tol_q = if j == 0 { 1e-3 } else { 1e-4 };
            if !negligible(p, row.speed, dv) {
                assert!(
                    (dv - fd_v).abs() <= 1e-4 * dv.abs(),
                    "t {}: dv/d{name} {dv} vs {fd_v}",
                    row.t
                );
                checked += 1;
            }
            assert!(
                (dq - fd_q).abs() <= tol_q * dq.abs().max(1e-6),
                "t {}: dq/d{name} {dq} vs {fd_q}",
                row.t
            );
        }
        assert!(checked > 400, "{name}: {checked}");
    }
    // The last row is the end of the run.
    let last = s.history.last().unwrap();
    assert_eq!(last.t, 62.0);
    assert_eq!(
        last.speed_sensitivities[1],
        s.get("final_speed", "mass").unwrap().value
    );
}

/// The sensitivities converge with the tolerance: at rtol 1e-10 and 1e-12 they agree to 1e-7
/// wherever they are not negligible.
#[test]
fn sensitivities_converge_with_the_tolerance() {
    for scenario in [Scenario::seed(), Scenario::full_stop()] {
        let at = |rtol: f64| {
            sensitivities(
                &scenario,
                &SimOptions::new(SolverKind::Cvode, rtol),
                &PARAMETER_NAMES,
            )
            .unwrap()
        };
        let (a, b) = (at(1e-10), at(1e-12));
        for (x, y) in a.sensitivities.iter().zip(&b.sensitivities) {
            let j = evsim::model::parameter_index(x.parameter).unwrap();
            let p = scenario.params.named_values()[j].1;
            if negligible(p, b.output(y.output).unwrap(), y.value) {
                continue;
            }
            let rel = (x.value - y.value).abs() / y.value.abs();
            assert!(
                rel < 1e-7,
                "{} d{}/d{}: {} vs {} ({rel:e})",
                scenario.name,
                x.output,
                x.parameter,
                x.value,
                y.value
            );
        }
    }
}

/// Bad requests are input errors; the ranking puts the largest |normalised| first.
#[test]
fn bad_requests_are_errors_and_the_ranking_is_by_size() {
    let seed = Scenario::seed();
    let options = SimOptions::new(SolverKind::Cvode, 1e-8);
    for bad in [
        &[][..],
        &["mass", "mass"][..],
        &["weight"][..],
        &["Mass"][..],
    ] {
        let err = sensitivities(&seed, &options, bad).unwrap_err();
        assert!(err.is_input_error(), "{bad:?}: {err}");
    }
    let rk45 = SimOptions::new(SolverKind::Rk45, 1e-8);
    assert!(
        sensitivities(&seed, &rk45, &["mass"])
            .unwrap_err()
            .is_input_error()
    );
    let s = sensitivities(&seed, &options, &["mass", "delta", "torque_constant"]).unwrap();
    assert_eq!(s.sensitivities.len(), 18);
    assert_eq!(s.parameters[0], ("mass", 200.0));
    let ranked = s.ranked();
    let sizes: Vec<f64> = ranked
        .iter()
        .map(|r| r.normalized.map_or(-1.0, f64::abs))
        .collect();
    assert!(sizes.windows(2).all(|w| w[0] >= w[1]), "{sizes:?}");
    // δ acts only inside the brake band, which the seed drive never enters.
    assert!(
        s.sensitivities
            .iter()
            .filter(|x| x.parameter == "delta")
            .all(|x| x.value == 0.0)
    );
}

/// Issue 14's minimal case for the charge books: the current changes sign inside segments, at
/// times that move with every parameter. The books' sensitivities are sums of the net
/// charge's over the runs between the crossings (`i = 0` there, so a moving crossing adds no
/// term); if the crossings needed more, the books' sensitivities would miss it.
#[test]
fn charge_book_sensitivities_across_current_reversals() {
    let scenario = Scenario::from_toml_str(
        "name = \"books-minimal\"\n[profile]\npoints = [[0.0, -24.26], [3.204, 1.03], [11.957, -9.58]]\n",
    )
    .unwrap();
    let sim = run(&scenario, 1e-10);
    let reversals = sim
        .events
        .iter()
        .filter(|e| {
            matches!(
                e.kind,
                EventKind::RegenerationStart | EventKind::RegenerationEnd
            )
        })
        .count();
    assert!(reversals >= 2, "{:?}", sim.events);
    let s = sensitivities(
        &scenario,
        &SimOptions::new(SolverKind::Cvode, 1e-10),
        &PARAMETER_NAMES,
    )
    .unwrap();
    for output in ["charge_drawn", "charge_regenerated"] {
        let moved = PARAMETER_NAMES
            .iter()
            .filter(|p| {
                s.get(output, p)
                    .unwrap()
                    .normalized
                    .is_some_and(|n| n.abs() > 1e-2)
            })
            .count();
        assert!(moved >= 4, "{output}: only {moved} parameters matter");
    }
    let compared = check_against_finite_differences(&scenario, 1e-12);
    assert!(compared >= 40, "{compared}");
}
