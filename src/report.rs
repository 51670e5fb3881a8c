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

/// The columns of the elements (docs/MODEL.md §9.1), appended after `kind` when the element is on.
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
fn element_columns(on: crate::model::ElementsOn) -> Vec<Column> {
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

/// What a trajectory row is, as the CSV's `kind` column names it: `grid`; `start` and `end`
/// of the horizon; `before` and `after` for the two rows of an interior segment boundary
/// (the earlier segment's end, then the later one's start, at the same time); `event`;
/// `failure`.
pub fn row_kinds(sim: &Simulation) -> Vec<&'static str> {
    let samples = &sim.samples;
    let pair = |a: usize, b: usize| {
        samples[a].kind == SampleKind::Boundary
            && samples[b].kind == SampleKind::Boundary
            && samples[a].out.t == samples[b].out.t
    };
    (0..samples.len())
        .map(|i| match samples[i].kind {
            SampleKind::Grid => "grid",
            SampleKind::Event => "event",
            SampleKind::Failure => "failure",
            SampleKind::Boundary if i == 0 => "start",
            SampleKind::Boundary if i + 1 < samples.len() && pair(i, i + 1) => "before",
            SampleKind::Boundary if pair(i - 1, i) => "after",
            SampleKind::Boundary if i + 1 == samples.len() => "end",
            SampleKind::Boundary => "boundary",
        })
        .collect()
}

/// A column's name without its unit: `speed` for `speed [m/s]`.
fn bare(header: &str) -> &str {
    header.split(" [").next().unwrap_or(header)
}

/// The sign convention or meaning of a column, for the CSV's comment block (docs/MODEL.md §9.1).
fn convention(name: &str) -> &'static str {
    match name {
        "t" => "time",
        "stick_angle" => "theta; > 0 forward stick, < 0 braking",
        "gear_ratio" => "CVT ratio m, wheel speed / motor speed; > 0",
        "q1" => "charge of the C element, q10 + net_charge_drawn; grows as the battery discharges",
        "battery_charge" => "q_batt = 2 q10 - q1",
        "battery_voltage" => "q_batt / C_b (the OCV under Thevenin)",
        "driving_voltage" => "e1, the voltage that drives the circuit",
        "battery_current" => "positive while charging",
        "battery_power" => "e1 * i; positive while discharging",
        "speed" | "motor_speed" | "wheel_speed" => "positive forward",
        "distance" => "distance travelled",
        "motor_current" => "i; positive while the motor draws from the battery",
        "motor_torque" => "positive driving forward, negative while regenerating",
        "wheel_torque" => "CVT torque on the driven axle; positive driving forward",
        "brake_torque" => "has the sign of the wheel speed: opposes the rotation",
        "net_charge_drawn" => "q1 - q10; positive when the battery has lost charge overall",
        "charge_drawn" | "charge_regenerated" => ">= 0, non-decreasing",
        "energy_battery" => "positive when the battery has lost energy overall",
        "charging" => "1 while the battery is charging (i < 0)",
        "kind" => {
            "grid, start, end, before/after (the two sides of a segment boundary), event, failure"
        }
        "road_load_force" => "positive against forward motion",
        "current_limit_state" => "+1 at the traction limit, -1 at the regenerative one, 0 below",
        "converter_ratio" => "i_b / i_a (1 below the limits)",
        "wheel_stuck" => "1 while the wheel is stuck",
        "state_of_charge" => "SOC = SOC0 - net_charge_drawn / Q; 1 when full",
        "open_circuit_voltage" => "OCV(SOC)",
        "terminal_voltage" => "OCV - sum of the RC voltages - R0 i_b",
        "rc_voltage_1" | "rc_voltage_2" => "voltage across RC pair k",
        "acceleration" => "dv/dt; positive forward",
        n if n.starts_with("energy_") || n == "kinetic_energy" => ">= 0",
        _ => "",
    }
}

/// One CSV column: its header, and its cell for row `i`.
enum CsvColumn {
    Number(Column),
    Charging,
    Kind,
}

fn csv_columns(on: crate::model::ElementsOn) -> Vec<(&'static str, CsvColumn)> {
    let mut cols: Vec<(&'static str, CsvColumn)> = COLUMNS
        .iter()
        .map(|c| (c.0, CsvColumn::Number(*c)))
        .collect();
    cols.push(("charging [bool]", CsvColumn::Charging));
    cols.push(("kind", CsvColumn::Kind));
    cols.extend(
        element_columns(on)
            .into_iter()
            .map(|c| (c.0, CsvColumn::Number(c))),
    );
    cols
}

/// The names `--columns` takes for a run with these elements on, in the CSV's order (the
/// headers without their units).
pub fn csv_column_names(on: crate::model::ElementsOn) -> Vec<&'static str> {
    csv_columns(on).iter().map(|(h, _)| bare(h)).collect()
}

/// The positions of `wanted` among [`csv_column_names`], in the order given; an unknown or
/// repeated name is an error that lists the valid ones.
pub fn select_columns(
    on: crate::model::ElementsOn,
    wanted: &[String],
) -> std::result::Result<Vec<usize>, String> {
    let names = csv_column_names(on);
    let mut picked = Vec::with_capacity(wanted.len());
    for w in wanted {
        let w = w.trim();
        let Some(k) = names.iter().position(|n| *n == w) else {
            let near = names
                .iter()
                .find(|n| n.starts_with(&w[..w.len().min(3)]) && !w.is_empty())
                .map(|n| format!("did you mean {n}? "))
                .unwrap_or_default();
            return Err(format!(
                "--columns: no column '{}'; {near}the columns are {}",
                crate::scenario::sanitize(&w.chars().take(40).collect::<String>()),
                names.join(",")
            ));
        };
        if picked.contains(&k) {
            return Err(format!("--columns names '{w}' twice"));
        }
        picked.push(k);
    }
    if picked.is_empty() {
        return Err("--columns needs at least one column".into());
    }
    Ok(picked)
}

/// Where a trajectory came from, for the `#` comment block of [`write_csv_documented`].
#[derive(Debug, Clone, Default)]
pub struct Provenance {
    /// The command that made it (`evsim simulate`).
    pub command: String,
    /// The changes made to the scenario (`parameters.mass=250`, `profile=drive.csv`).
    pub overrides: Vec<String>,
}

/// Write the trajectory as CSV: one row per sample, every output (or the columns at
/// `columns`, positions among [`csv_column_names`]), a header with units, then `charging`
/// and `kind`, then the columns of the elements that are on, if any.
pub fn write_csv<W: Write>(sim: &Simulation, out: W) -> csv::Result<()> {
    write_rows(sim, None, out)
}

/// [`write_csv`] after a block of `#` lines: the evsim version, the scenario and its
/// overrides, the solver and tolerances, and each column's unit and sign convention. The
/// rows stay readable with `pandas.read_csv(path, comment='#')`.
pub fn write_csv_documented<W: Write>(
    sim: &Simulation,
    provenance: &Provenance,
    columns: Option<&[usize]>,
    mut out: W,
) -> csv::Result<()> {
    let mut head = String::new();
    let _ = writeln!(
        head,
        "# evsim {} ({})",
        env!("CARGO_PKG_VERSION"),
        one_line(&provenance.command)
    );
    let _ = writeln!(head, "# scenario: {}", one_line(&sim.scenario));
    if !provenance.overrides.is_empty() {
        let shown: Vec<String> = provenance.overrides.iter().map(|o| one_line(o)).collect();
        let _ = writeln!(head, "# overrides: {}", shown.join(", "));
    }
    let _ = writeln!(
        head,
        "# solver: {}, rtol {}, atol {} (each state in its SI unit)",
        sim.solver,
        Short(sim.rtol),
        Short(sim.atol)
    );
    let _ = writeln!(
        head,
        "# columns: name [unit]: meaning or sign convention (docs/MODEL.md section 9.1)"
    );
    let all = csv_columns(sim.elements);
    let shown: Vec<usize> = match columns {
        Some(c) => c.to_vec(),
        None => (0..all.len()).collect(),
    };
    for &k in &shown {
        let header = all[k].0;
        match convention(bare(header)) {
            "" => writeln!(head, "#   {header}"),
            c => writeln!(head, "#   {header}: {c}"),
        }
        .ok();
    }
    out.write_all(head.as_bytes())?;
    write_rows(sim, Some(&shown), out)
}

/// `text` without line breaks or `#`-line tricks: control characters replaced.
fn one_line(text: &str) -> String {
    crate::scenario::sanitize(text)
}

fn write_rows<W: Write>(sim: &Simulation, columns: Option<&[usize]>, out: W) -> csv::Result<()> {
    let mut w = csv::Writer::from_writer(out);
    let all = csv_columns(sim.elements);
    let picked: Vec<&(&str, CsvColumn)> = match columns {
        Some(c) => c.iter().filter_map(|&k| all.get(k)).collect(),
        None => all.iter().collect(),
    };
    w.write_record(picked.iter().map(|(h, _)| *h))?;
    let kinds = row_kinds(sim);
    let mut row: Vec<String> = Vec::with_capacity(picked.len());
    for (s, kind) in sim.samples.iter().zip(&kinds) {
        row.clear();
        for (_, col) in &picked {
            row.push(match col {
                // The shortest representation that reads back to the same f64.
                CsvColumn::Number((_, get)) => cell(get(&s.out)),
                CsvColumn::Charging => if s.out.charging { "1" } else { "0" }.into(),
                CsvColumn::Kind => (*kind).into(),
            });
        }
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
            "{} breakpoints, {} zero crossings, {} band entries, {} band exits, {} current reversals",
            count(sim, EventKind::Breakpoint),
            count(sim, EventKind::ZeroCrossing),
            count(sim, EventKind::BandEntry),
            count(sim, EventKind::BandExit),
            count(sim, EventKind::RegenerationStart) + count(sim, EventKind::RegenerationEnd)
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
        let edge = edge_label(e.kind, e.edge);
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

/// The label the event table gives an event's edge (`+delta`, `-limit`, `fwd`, …), empty
/// where it has none.
fn edge_label(kind: EventKind, edge: Option<crate::model::BandEdge>) -> &'static str {
    let Some(edge) = edge else { return "" };
    let up = edge == crate::model::BandEdge::Upper;
    match kind {
        EventKind::CurrentLimitEntry | EventKind::CurrentLimitExit => {
            if up {
                "+limit"
            } else {
                "-limit"
            }
        }
        EventKind::WheelReversed | EventKind::WheelReleased => {
            if up {
                "fwd"
            } else {
                "back"
            }
        }
        EventKind::RollingBandEntry | EventKind::RollingBandExit => {
            if up {
                "+dv"
            } else {
                "-dv"
            }
        }
        _ => {
            if up {
                "+delta"
            } else {
                "-delta"
            }
        }
    }
}

/// An event as `evsim events --json` prints it: every column of the text table, under the
/// keys of `simulate --json` (`kind`, `t`, `edge`, and `v` for the speed).
#[derive(Debug, Serialize)]
pub struct EventJson {
    /// Kind.
    pub kind: EventKind,
    /// Time, s.
    pub t: f64,
    /// Vehicle speed there, m/s.
    pub v: f64,
    /// Stick angle there, degrees.
    pub stick_angle: f64,
    /// The edge's sign (+1 upper, −1 lower), as in `simulate --json`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub edge: Option<i8>,
    /// The edge as the text table shows it (`+delta`, `-limit`, `fwd`, …).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub edge_label: Option<&'static str>,
}

/// The event log as `evsim events --json` prints it.
pub fn event_records(sim: &Simulation) -> Vec<EventJson> {
    sim.events
        .iter()
        .map(|e| EventJson {
            kind: e.kind,
            t: e.t,
            v: e.speed,
            stick_angle: e.stick_angle,
            edge: e.edge.map(crate::model::BandEdge::sign),
            edge_label: e.edge.map(|_| edge_label(e.kind, e.edge)),
        })
        .collect()
}

/// Solver counters of a study point, named as in `simulate --json`'s `stats`.
#[derive(Debug, Serialize)]
pub struct StatsJson {
    /// Internal steps.
    pub steps: u64,
    /// Right-hand-side evaluations.
    pub rhs_evals: u64,
    /// Jacobian evaluations.
    pub jac_evals: u64,
}

/// A study point's relative errors against the reference, keyed by the quantities'
/// `simulate --json` names (without units: the errors are relative).
#[derive(Debug, Serialize)]
pub struct RelativeErrors {
    /// The largest of the three.
    pub max: f64,
    /// Of the net charge drawn.
    pub net_charge_drawn: f64,
    /// Of the speed.
    pub v: f64,
    /// Of the distance.
    pub x: f64,
    /// Of the charge drawn (not in `max`).
    pub charge_drawn: f64,
    /// Of the charge regenerated (not in `max`).
    pub charge_regenerated: f64,
}

/// A point of `evsim study --json`.
#[derive(Debug, Serialize)]
pub struct StudyPointJson {
    /// Backend.
    pub solver: String,
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance, when given (else rtol × 1 unit).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub atol: Option<f64>,
    /// `"ok"` or `"failed"`.
    pub status: &'static str,
    /// The failure, when there was one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Relative errors (null for a failed point).
    pub rel_error: RelativeErrors,
    /// Solver counters.
    pub stats: StatsJson,
    /// Median wall time over the repeats, s.
    pub median_wall_time_s: f64,
    /// Timed runs of the point (`--min-time`, `--repeats`).
    pub runs: u32,
}

/// Which run a study measured against.
#[derive(Debug, Serialize)]
pub struct ReferenceJson {
    /// Backend.
    pub solver: String,
    /// Relative tolerance.
    pub rtol: f64,
}

/// `evsim study --json`.
#[derive(Debug, Serialize)]
pub struct StudyJson {
    /// Scenario name.
    pub scenario: String,
    /// The reference run.
    pub reference: ReferenceJson,
    /// Every point, solver by solver, loosest tolerance first.
    pub points: Vec<StudyPointJson>,
}

impl StudyJson {
    /// The study, with the absolute tolerance its runs used if one was given.
    pub fn new(study: &crate::study::Study, atol: Option<f64>) -> Self {
        StudyJson {
            scenario: study.scenario.clone(),
            reference: ReferenceJson {
                solver: study.reference_solver.to_string(),
                rtol: study.reference_rtol,
            },
            points: study
                .points
                .iter()
                .map(|p| StudyPointJson {
                    solver: p.solver.to_string(),
                    rtol: p.rtol,
                    atol,
                    status: if p.failure.is_some() { "failed" } else { "ok" },
                    error: p.failure.clone(),
                    rel_error: RelativeErrors {
                        max: p.error,
                        net_charge_drawn: p.error_charge,
                        v: p.error_speed,
                        x: p.error_distance,
                        charge_drawn: p.error_drawn,
                        charge_regenerated: p.error_regenerated,
                    },
                    stats: StatsJson {
                        steps: p.steps,
                        rhs_evals: p.rhs_evals,
                        jac_evals: p.jac_evals,
                    },
                    median_wall_time_s: p.median_seconds,
                    runs: p.runs,
                })
                .collect(),
        }
    }
}

/// The final speed and distance of a δ-study run, as `simulate --json`'s `final` names them.
#[derive(Debug, Serialize)]
pub struct FinalJson {
    /// Speed, m/s.
    pub v: f64,
    /// Distance, m.
    pub x: f64,
}

/// A point of `evsim delta-study --json`.
#[derive(Debug, Serialize)]
pub struct DeltaJson {
    /// Backend.
    pub solver: String,
    /// Saturation width δ, rad/s.
    pub delta: f64,
    /// `"ok"` or `"failed"`.
    pub status: &'static str,
    /// The failure, when there was one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The end of the run.
    #[serde(rename = "final")]
    pub final_state: FinalJson,
    /// Net charge drawn, C.
    #[serde(rename = "net_charge_drawn_C")]
    pub net_charge_drawn: f64,
    /// When ω_w entered the band |ω_w| < δ, s (null if it did not).
    pub t_band_entry: Option<f64>,
    /// Solver counters.
    pub stats: StatsJson,
    /// Wall time of the run, s.
    pub wall_time_s: f64,
}

impl From<&crate::study::DeltaPoint> for DeltaJson {
    fn from(p: &crate::study::DeltaPoint) -> Self {
        DeltaJson {
            solver: p.solver.to_string(),
            delta: p.delta,
            status: if p.failure.is_some() { "failed" } else { "ok" },
            error: p.failure.clone(),
            final_state: FinalJson {
                v: p.final_speed,
                x: p.distance,
            },
            net_charge_drawn: p.net_charge_drawn,
            t_band_entry: p.band_entry,
            stats: StatsJson {
                steps: p.steps,
                rhs_evals: p.rhs_evals,
                jac_evals: p.jac_evals,
            },
            wall_time_s: p.seconds,
        }
    }
}

/// A δ study as CSV: one row per point, the JSON keys as the header (`final.v` flattened to
/// `final_v`).
pub fn write_delta_csv<W: Write>(points: &[DeltaJson], out: W) -> csv::Result<()> {
    let mut w = csv::Writer::from_writer(out);
    w.write_record([
        "solver",
        "delta",
        "status",
        "error",
        "final_v",
        "final_x",
        "net_charge_drawn_C",
        "t_band_entry",
        "steps",
        "rhs_evals",
        "jac_evals",
        "wall_time_s",
    ])?;
    for p in points {
        w.write_record([
            p.solver.clone(),
            Short(p.delta).to_string(),
            p.status.into(),
            p.error.clone().unwrap_or_default(),
            cell(p.final_state.v),
            cell(p.final_state.x),
            cell(p.net_charge_drawn),
            p.t_band_entry.map(cell).unwrap_or_default(),
            p.stats.steps.to_string(),
            p.stats.rhs_evals.to_string(),
            p.stats.jac_evals.to_string(),
            cell(p.wall_time_s),
        ])?;
    }
    w.flush()?;
    Ok(())
}
