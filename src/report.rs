//! What a simulation looks like to a reader: CSV rows with units, the JSON summary, the
//! human summary, the event table.

use std::fmt::Write as _;
use std::io::Write;

use serde::Serialize;

use crate::model::Outputs;
use crate::ode::Stats;
use crate::scenario::Scenario;
use crate::sim::{EventKind, SampleKind, Simulation};

/// A number in a short form that reads back to the same `f64`: Rust's shortest round-trip
/// digits, in plain form for 1e-4 ≤ |x| < 1e16 and in exponent form outside (`1e-300`, not
/// 300 zeros; Python's `repr` rule).
///
/// ```
/// use evsim::report::Short;
/// assert_eq!(Short(0.1).to_string(), "0.1");
/// assert_eq!(Short(62.0).to_string(), "62");
/// assert_eq!(Short(1e-300).to_string(), "1e-300");
/// assert_eq!(Short(5e-324).to_string().parse::<f64>().unwrap(), 5e-324);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Short(pub f64);

impl std::fmt::Display for Short {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a != 0.0 && a.is_finite() && !(1e-4..1e16).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// The longest `{}` form a CSV cell keeps; longer ones (tiny or huge magnitudes, up to 767
/// digits for a subnormal) switch to exponent form. Ordinary values print as `{}` does.
const MAX_PLAIN_CELL: usize = 24;

fn cell(x: f64) -> String {
    let plain = format!("{x}");
    if plain.len() <= MAX_PLAIN_CELL {
        plain
    } else {
        format!("{x:e}")
    }
}

/// `x` with `decimals` digits after the point, as `{:.N}` prints it, unless that would be
/// long (|x| ≥ 1e15): then `{:.Ne}`, so a runaway value cannot print hundreds of digits.
///
/// ```
/// use evsim::report::fixed;
/// assert_eq!(fixed(10.54321, 2), "10.54");
/// assert_eq!(fixed(4.2e180, 3), "4.200e180");
/// ```
pub fn fixed(x: f64, decimals: usize) -> String {
    if x.is_finite() && x.abs() >= 1e15 {
        format!("{x:.decimals$e}")
    } else {
        format!("{x:.decimals$}")
    }
}

/// A CSV column: its header (with the unit) and how to read it from a sample.
type Column = (&'static str, fn(&Outputs) -> f64);

/// The CSV columns, in order.
const COLUMNS: [Column; 25] = [
    ("t [s]", |o| o.t),
    ("stick_angle [deg]", |o| o.stick_angle),
    ("gear_ratio [-]", |o| o.gear_ratio),
    ("q1 [C]", |o| o.q1),
    ("battery_charge [C]", |o| o.battery_charge),
    ("battery_voltage [V]", |o| o.battery_voltage),
    ("driving_voltage [V]", |o| o.driving_voltage),
    ("battery_current [A]", |o| o.battery_current),
    ("battery_power [W]", |o| o.battery_power),
    ("speed [m/s]", |o| o.speed),
    ("distance [m]", |o| o.distance),
    ("motor_speed [rad/s]", |o| o.motor_speed),
    ("wheel_speed [rad/s]", |o| o.wheel_speed),
    ("motor_current [A]", |o| o.motor_current),
    ("motor_torque [N*m]", |o| o.motor_torque),
    ("wheel_torque [N*m]", |o| o.wheel_torque),
    ("brake_torque [N*m]", |o| o.brake_torque),
    ("net_charge_drawn [C]", |o| o.net_charge_drawn),
    ("charge_drawn [C]", |o| o.charge_drawn),
    ("charge_regenerated [C]", |o| o.charge_regenerated),
    ("kinetic_energy [J]", |o| o.kinetic_energy),
    ("energy_resistance [J]", |o| o.energy_resistance),
    ("energy_friction [J]", |o| o.energy_friction),
    ("energy_brake [J]", |o| o.energy_brake),
    ("energy_battery [J]", |o| o.energy_battery),
];

/// The columns of the elements (MODEL.md §9.1), appended after `row` when the element is on.
const ROAD_LOAD_COLUMNS: [Column; 2] = [
    ("road_load_force [N]", |o| o.road_load_force),
    ("energy_road [J]", |o| o.energy_road),
];
const THEVENIN_COLUMNS: [Column; 6] = [
    ("state_of_charge [-]", |o| o.state_of_charge),
    ("open_circuit_voltage [V]", |o| o.open_circuit_voltage),
    ("terminal_voltage [V]", |o| o.terminal_voltage),
    ("energy_r0 [J]", |o| o.energy_r0),
    ("energy_rc [J]", |o| o.energy_rc),
    ("energy_rc_stored [J]", |o| o.energy_rc_stored),
];
const RC_COLUMNS: [Column; 2] = [
    ("rc_voltage_1 [V]", |o| o.rc_voltage[0]),
    ("rc_voltage_2 [V]", |o| o.rc_voltage[1]),
];
const LIMIT_COLUMNS: [Column; 3] = [
    ("current_limit_state [-]", |o| {
        f64::from(o.current_limit_state)
    }),
    ("converter_ratio [-]", |o| o.converter_ratio),
    ("energy_controller [J]", |o| o.energy_controller),
];
const STICK_SLIP_COLUMNS: [Column; 1] =
    [(
        "wheel_stuck [bool]",
        |o| {
            if o.wheel_stuck { 1.0 } else { 0.0 }
        },
    )];

/// The element columns of a run: those of the elements that were on.
fn element_columns(sim: &Simulation) -> Vec<Column> {
    let on = sim.elements;
    let mut cols = Vec::new();
    if on.road_load {
        cols.extend(ROAD_LOAD_COLUMNS);
    }
    if let Some(pairs) = on.thevenin {
        cols.extend(THEVENIN_COLUMNS);
        cols.extend(RC_COLUMNS.iter().take(pairs));
    }
    if on.current_limit {
        cols.extend(LIMIT_COLUMNS);
    }
    if on.stick_slip {
        cols.extend(STICK_SLIP_COLUMNS);
    }
    cols
}

/// Write the trajectory as CSV: one row per sample, every output, a header with units, and
/// two last columns saying whether the battery is charging and what the row is; then the
/// columns of the elements that are on, if any.
pub fn write_csv<W: Write>(sim: &Simulation, out: W) -> csv::Result<()> {
    let mut w = csv::Writer::from_writer(out);
    let extra = element_columns(sim);
    let mut header: Vec<&str> = COLUMNS.iter().map(|c| c.0).collect();
    header.extend(["charging [bool]", "row"]);
    header.extend(extra.iter().map(|c| c.0));
    w.write_record(&header)?;
    let mut row: Vec<String> = Vec::with_capacity(header.len());
    for s in &sim.samples {
        row.clear();
        // The shortest representation that reads back to the same f64.
        row.extend(COLUMNS.iter().map(|(_, get)| cell(get(&s.out))));
        row.push(if s.out.charging {
            "1".into()
        } else {
            "0".into()
        });
        row.push(
            match s.kind {
                SampleKind::Grid => "grid",
                SampleKind::Boundary => "boundary",
                SampleKind::Event => "event",
                SampleKind::Failure => "failure",
            }
            .into(),
        );
        row.extend(extra.iter().map(|(_, get)| format!("{}", get(&s.out))));
        w.write_record(&row)?;
    }
    w.flush()?;
    Ok(())
}

/// The final state in the JSON summary.
#[derive(Debug, Serialize)]
pub struct FinalState {
    /// Time, s.
    pub t: f64,
    /// q1, C.
    pub q1: f64,
    /// p11, kg·m/s.
    pub p11: f64,
    /// Battery charge, C.
    pub q_batt: f64,
    /// Speed, m/s.
    pub v: f64,
    /// Distance, m.
    pub x: f64,
}

/// An event in the JSON summary.
#[derive(Debug, Serialize)]
pub struct EventSummary {
    /// Kind.
    pub kind: EventKind,
    /// Time, s.
    pub t: f64,
    /// Band edge for band events (+1: +δ, −1: −δ).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub edge: Option<i8>,
}

/// The machine-readable summary of one run (`evsim simulate --json`).
#[derive(Debug, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Backend.
    pub solver: String,
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// `"ok"`, or `"failed"` with `error`.
    pub status: &'static str,
    /// The failure, when there was one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// State at the end (or where the solver stopped).
    #[serde(rename = "final")]
    pub final_state: FinalState,
    /// Top speed, m/s.
    pub v_max: f64,
    /// When it was reached, s.
    pub t_v_max: f64,
    /// ∫ max(i, 0) dt, C.
    #[serde(rename = "charge_drawn_C")]
    pub charge_drawn: f64,
    /// ∫ max(−i, 0) dt, C.
    #[serde(rename = "charge_regenerated_C")]
    pub charge_regenerated: f64,
    /// Net charge drawn, q1 − q10, C.
    #[serde(rename = "net_charge_drawn_C")]
    pub net_charge_drawn: f64,
    /// Energy delivered by the battery, J.
    #[serde(rename = "energy_battery_J")]
    pub energy_battery: f64,
    /// Peak motor current drawn, A.
    #[serde(rename = "peak_motor_current_A")]
    pub peak_motor_current: f64,
    /// Peak charging current, A.
    #[serde(rename = "peak_charging_current_A")]
    pub peak_charging_current: f64,
    /// Event log.
    pub events: Vec<EventSummary>,
    /// Solver counters.
    pub stats: Stats,
}

impl Summary {
    /// Summarise a (possibly partial) run.
    pub fn new(sim: &Simulation, error: Option<String>) -> Self {
        // A run rejected before its first sample reports zeros.
        let (o, state) = sim.last().map(|s| (s.out, s.state)).unwrap_or_default();
        Summary {
            scenario: sim.scenario.clone(),
            solver: sim.solver.to_string(),
            rtol: sim.rtol,
            atol: sim.atol,
            status: if error.is_some() { "failed" } else { "ok" },
            error,
            final_state: FinalState {
                t: o.t,
                q1: o.q1,
                p11: state[crate::model::MOMENTUM],
                q_batt: o.battery_charge,
                v: o.speed,
                x: o.distance,
            },
            v_max: sim.top_speed.value.max(0.0),
            t_v_max: sim.top_speed.t,
            charge_drawn: o.charge_drawn,
            charge_regenerated: o.charge_regenerated,
            net_charge_drawn: o.net_charge_drawn,
            energy_battery: o.energy_battery,
            peak_motor_current: sim.peak_motor_current.value.max(0.0),
            peak_charging_current: sim.peak_charging_current.value.max(0.0),
            events: sim
                .events
                .iter()
                .map(|e| EventSummary {
                    kind: e.kind,
                    t: e.t,
                    edge: e.edge.map(crate::model::BandEdge::sign),
                })
                .collect(),
            stats: sim.stats.clone(),
        }
    }
}

fn count(sim: &Simulation, kind: EventKind) -> usize {
    sim.events.iter().filter(|e| e.kind == kind).count()
}

/// The human summary printed by `evsim simulate`.
pub fn human_summary(scenario: &Scenario, sim: &Simulation) -> String {
    let mut s = String::new();
    let v = scenario.variants;
    let _ = writeln!(
        s,
        "evsim: scenario '{}' (battery voltage {}, cutoff {}, delta {} rad/s, {} cycle{}), solver {}, rtol {:e}, atol {:e}",
        sim.scenario,
        v.battery_voltage,
        v.cutoff,
        Short(scenario.params.delta),
        scenario.cycles,
        if scenario.cycles == 1 { "" } else { "s" },
        sim.solver,
        sim.rtol,
        sim.atol
    );
    let Some(last) = sim.last() else {
        let _ = writeln!(s, "  no samples");
        return s;
    };
    let o = last.out;
    let q0 = scenario.params.capacity_coulombs();
    let row = |s: &mut String, k: &str, v: String| {
        let _ = writeln!(s, "  {k:<22}{v}");
    };
    row(
        &mut s,
        "top speed",
        format!(
            "{} m/s at t = {} s",
            fixed(sim.top_speed.value, 4),
            fixed(sim.top_speed.t, 2)
        ),
    );
    row(
        &mut s,
        "final speed",
        format!("{} m/s at t = {} s", fixed(o.speed, 6), Short(o.t)),
    );
    row(&mut s, "distance", format!("{} m", fixed(o.distance, 3)));
    row(
        &mut s,
        "charge drawn",
        format!("{} C", fixed(o.charge_drawn, 3)),
    );
    row(
        &mut s,
        "charge regenerated",
        format!("{} C", fixed(o.charge_regenerated, 3)),
    );
    row(
        &mut s,
        "net charge drawn",
        format!(
            "{} C ({} W*h from the battery)",
            fixed(o.net_charge_drawn, 3),
            fixed(o.energy_battery / 3600.0, 2)
        ),
    );
    row(
        &mut s,
        "state of charge",
        format!(
            "{} % (q_batt {} C, {} V)",
            fixed(100.0 * o.battery_charge / q0, 4),
            fixed(o.battery_charge, 1),
            fixed(o.battery_voltage, 4)
        ),
    );
    row(
        &mut s,
        "peak currents",
        format!(
            "{} A drawn at t = {} s, {} A charging at t = {} s",
            fixed(sim.peak_motor_current.value, 2),
            fixed(sim.peak_motor_current.t, 2),
            fixed(sim.peak_charging_current.value, 2),
            fixed(sim.peak_charging_current.t, 2)
        ),
    );
    row(
        &mut s,
        "events",
        format!(
            "{} breakpoints, {} zero crossings, {} band entries, {} band exits",
            count(sim, EventKind::Breakpoint),
            count(sim, EventKind::ZeroCrossing),
            count(sim, EventKind::BandEntry),
            count(sim, EventKind::BandExit)
        ),
    );
    let element_events = [
        EventKind::RollingBandEntry,
        EventKind::RollingBandExit,
        EventKind::CurrentLimitEntry,
        EventKind::CurrentLimitExit,
        EventKind::WheelStuck,
        EventKind::WheelReversed,
        EventKind::WheelReleased,
    ];
    let counts: Vec<String> = element_events
        .iter()
        .filter(|k| count(sim, **k) > 0)
        .map(|k| format!("{} {k}", count(sim, *k)))
        .collect();
    if !scenario.elements.all_off() {
        row(&mut s, "elements", scenario.elements.describe());
        row(
            &mut s,
            "element events",
            if counts.is_empty() {
                "none".into()
            } else {
                counts.join(", ")
            },
        );
    }
    let st = &sim.stats;
    row(
        &mut s,
        "solver",
        format!(
            "{} steps, {} RHS evals, {} Jacobian evals, {} error-test failures, {} restarts",
            st.steps, st.rhs_evals, st.jac_evals, st.error_test_failures, st.restarts
        ),
    );
    if !st.stiffness_detected_at.is_empty() {
        let times: Vec<String> = st
            .stiffness_detected_at
            .iter()
            .map(|&t| Short(t).to_string())
            .collect();
        row(
            &mut s,
            "stiffness",
            format!("DOPRI5's test fired at t = [{}]", times.join(", ")),
        );
    }
    s
}

/// The event log as a table (`evsim events`).
pub fn event_table(sim: &Simulation) -> String {
    let mut s = String::new();
    // The elements' kinds are longer than the base model's 14 characters.
    let w = sim
        .events
        .iter()
        .map(|e| e.kind.to_string().len())
        .fold(14, usize::max);
    let _ = writeln!(
        s,
        "{:<w$} {:>20} {:>14} {:>12} {:>6}",
        "kind", "t [s]", "speed [m/s]", "stick [deg]", "edge"
    );
    for e in &sim.events {
        let upper = e.edge.map(|b| b == crate::model::BandEdge::Upper);
        let edge = match (e.kind, upper) {
            (_, None) => "",
            (EventKind::CurrentLimitEntry | EventKind::CurrentLimitExit, Some(up)) => {
                if up {
                    "+limit"
                } else {
                    "-limit"
                }
            }
            (EventKind::WheelReversed | EventKind::WheelReleased, Some(up)) => {
                if up {
                    "fwd"
                } else {
                    "back"
                }
            }
            (EventKind::RollingBandEntry | EventKind::RollingBandExit, Some(up)) => {
                if up {
                    "+dv"
                } else {
                    "-dv"
                }
            }
            (_, Some(true)) => "+delta",
            (_, Some(false)) => "-delta",
        };
        let _ = writeln!(
            s,
            "{:<w$} {:>20} {:>14.6e} {:>12} {:>6}",
            e.kind.to_string(),
            fixed(e.t, 12),
            e.speed,
            fixed(e.stick_angle, 4),
            edge
        );
    }
    s
}
