//! The results table: one row per run — its id, the inputs that vary, its status, every
//! summary output of `evsim simulate --json`, the solver's counters and the wall time — and
//! its columns, units and CSV form (which the checkpoint also uses).

use std::io::Write;

use crate::ode::Stats;
use crate::report::Summary;
use crate::sim::EventKind;

use super::{Shard, SweepError};

/// The type of an input column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnKind {
    /// 64-bit float.
    Float,
    /// 64-bit signed integer.
    Integer,
    /// UTF-8 text (names, variants, arrays written as TOML).
    Text,
}

/// A column of varied inputs: the axis key, its type and unit.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputColumn {
    /// The key (`parameters.mass`, `solver`, `rtol`).
    pub name: String,
    /// Its type.
    pub kind: ColumnKind,
    /// Its SI unit, if it has one.
    pub unit: Option<String>,
}

/// One varied input of a run.
#[derive(Debug, Clone, PartialEq)]
pub enum InputValue {
    /// A number.
    Float(f64),
    /// A whole number.
    Integer(i64),
    /// Text.
    Text(String),
}

impl InputValue {
    /// The same input, bit for bit (NaN equal to itself).
    fn same(&self, other: &InputValue) -> bool {
        match (self, other) {
            (InputValue::Float(a), InputValue::Float(b)) => a.to_bits() == b.to_bits(),
            _ => self == other,
        }
    }
}

impl std::fmt::Display for InputValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            // `{}` on f64 prints the shortest text that reads back to the same bits.
            InputValue::Float(x) => write!(f, "{x}"),
            InputValue::Integer(i) => write!(f, "{i}"),
            InputValue::Text(s) => f.write_str(s),
        }
    }
}

/// A summary output: its column name, unit and where it comes from.
pub type OutputColumn = (&'static str, &'static str, fn(&Summary) -> f64);

/// The summary outputs of a run (those of `evsim simulate --json`), in column order.
pub const OUTPUTS: [OutputColumn; 12] = [
    ("final_t", "s", |s| s.final_state.t),
    ("final_speed", "m/s", |s| s.final_state.v),
    ("distance", "m", |s| s.final_state.x),
    ("final_battery_charge", "C", |s| s.final_state.q_batt),
    ("v_max", "m/s", |s| s.v_max),
    ("t_v_max", "s", |s| s.t_v_max),
    ("charge_drawn", "C", |s| s.charge_drawn),
    ("charge_regenerated", "C", |s| s.charge_regenerated),
    ("net_charge_drawn", "C", |s| s.net_charge_drawn),
    ("energy_battery", "J", |s| s.energy_battery),
    ("peak_motor_current", "A", |s| s.peak_motor_current),
    ("peak_charging_current", "A", |s| s.peak_charging_current),
];

/// The event counts of a run, in column order.
pub const EVENT_COUNTS: [(&str, EventKind); 2] = [
    ("band_entries", EventKind::BandEntry),
    ("band_exits", EventKind::BandExit),
];

/// A solver counter: its column name and where it comes from.
pub type StatColumn = (&'static str, fn(&Stats) -> u64);

/// The solver counters of a run, in column order.
pub const STATS: [StatColumn; 5] = [
    ("steps", |s| s.steps),
    ("rhs_evals", |s| s.rhs_evals),
    ("jac_evals", |s| s.jac_evals),
    ("error_test_failures", |s| s.error_test_failures),
    ("restarts", |s| s.restarts),
];

/// The column of wall time, the one column that differs from one execution to the next.
pub const WALL_TIME: &str = "wall_time";

/// What a run computed: the summary outputs and event counts (of the partial run, for a run
/// that failed on the way).
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutputs {
    /// [`OUTPUTS`], in order.
    pub values: [f64; OUTPUTS.len()],
    /// [`EVENT_COUNTS`], in order.
    pub events: [u64; EVENT_COUNTS.len()],
}

impl RunOutputs {
    /// The outputs of a summary.
    pub fn of(summary: &Summary) -> Self {
        RunOutputs {
            values: OUTPUTS.map(|(_, _, get)| get(summary)),
            events: EVENT_COUNTS
                .map(|(_, kind)| summary.events.iter().filter(|e| e.kind == kind).count() as u64),
        }
    }

    /// The value of an output by column name.
    pub fn get(&self, name: &str) -> Option<f64> {
        OUTPUTS
            .iter()
            .position(|(n, _, _)| *n == name)
            .map(|i| self.values[i])
    }
}

/// One run's row.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    /// The run id: its place in the sweep's expansion.
    pub run: u64,
    /// The varied inputs, one per input column.
    pub inputs: Vec<InputValue>,
    /// Why the run failed (`None`: status ok).
    pub error: Option<String>,
    /// What it computed (`None` when it never started, its input rejected).
    pub outputs: Option<RunOutputs>,
    /// [`STATS`], in order.
    pub stats: [u64; STATS.len()],
    /// Seconds the simulation took.
    pub wall_time: f64,
}

impl RunRow {
    /// `"ok"` or `"failed"`.
    pub fn status(&self) -> &'static str {
        if self.error.is_none() { "ok" } else { "failed" }
    }

    /// The same results, bit for bit, wall time aside: what a sweep guarantees whatever the
    /// thread count, the sharding and the interruptions.
    pub fn same_results(&self, other: &RunRow) -> bool {
        let bits =
            |o: &Option<RunOutputs>| o.as_ref().map(|o| (o.values.map(f64::to_bits), o.events));
        self.run == other.run
            && self.inputs.len() == other.inputs.len()
            && self
                .inputs
                .iter()
                .zip(&other.inputs)
                .all(|(a, b)| a.same(b))
            && self.error == other.error
            && bits(&self.outputs) == bits(&other.outputs)
            && self.stats == other.stats
    }
}

/// Where a table came from: the sweep's fingerprint and size, and the shard.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TableMeta {
    /// Fingerprint of everything that determines the runs (see [`super::Plan::fingerprint`]).
    pub fingerprint: u64,
    /// Runs in the whole sweep.
    pub total_runs: u64,
    /// The shard this table holds (`None`: every run).
    pub shard: Option<Shard>,
    /// The spec's text, for the record.
    pub spec: String,
}

/// A results table: its input columns, rows in run-id order, and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// The input columns.
    pub inputs: Vec<InputColumn>,
    /// The rows, in run-id order.
    pub rows: Vec<RunRow>,
    /// Provenance.
    pub meta: TableMeta,
}

impl Table {
    /// Runs that failed.
    pub fn failed(&self) -> impl Iterator<Item = &RunRow> {
        self.rows.iter().filter(|r| r.error.is_some())
    }

    /// The same columns and rows, bit for bit, wall time aside (see
    /// [`RunRow::same_results`]); provenance not compared.
    pub fn same_results(&self, other: &Table) -> bool {
        self.inputs == other.inputs
            && self.rows.len() == other.rows.len()
            && self
                .rows
                .iter()
                .zip(&other.rows)
                .all(|(a, b)| a.same_results(b))
    }

    /// Write as CSV: a header with units in brackets, one row per run.
    pub fn write_csv<W: Write>(&self, out: W) -> csv::Result<()> {
        let mut w = csv::Writer::from_writer(out);
        w.write_record(csv_header(&self.inputs))?;
        for row in &self.rows {
            write_record(&mut w, row)?;
        }
        w.flush()?;
        Ok(())
    }
}

fn with_unit(name: &str, unit: Option<&str>) -> String {
    match unit {
        Some(u) => format!("{name} [{u}]"),
        None => name.to_string(),
    }
}

/// The CSV header: column names, with units in brackets.
pub fn csv_header(inputs: &[InputColumn]) -> Vec<String> {
    let mut h = vec!["run".to_string()];
    h.extend(inputs.iter().map(|c| with_unit(&c.name, c.unit.as_deref())));
    h.extend(["status".into(), "error".into()]);
    h.extend(OUTPUTS.iter().map(|(n, u, _)| with_unit(n, Some(u))));
    h.extend(EVENT_COUNTS.iter().map(|(n, _)| n.to_string()));
    h.extend(STATS.iter().map(|(n, _)| n.to_string()));
    h.push(with_unit(WALL_TIME, Some("s")));
    h
}

/// A row as CSV fields: floats in their shortest exact form, empty where nothing was
/// computed.
pub fn csv_record(row: &RunRow) -> Vec<String> {
    let mut r = Vec::with_capacity(4 + row.inputs.len() + OUTPUTS.len() + STATS.len() + 3);
    r.push(row.run.to_string());
    r.extend(row.inputs.iter().map(ToString::to_string));
    r.push(row.status().into());
    // One line per record, so a torn checkpoint line is the last line.
    r.push(
        row.error
            .as_deref()
            .unwrap_or("")
            .replace(['\n', '\r'], " "),
    );
    match &row.outputs {
        Some(o) => {
            r.extend(o.values.iter().map(|v| v.to_string()));
            r.extend(o.events.iter().map(|v| v.to_string()));
        }
        None => r.extend(std::iter::repeat_n(
            String::new(),
            OUTPUTS.len() + EVENT_COUNTS.len(),
        )),
    }
    r.extend(row.stats.iter().map(ToString::to_string));
    r.push(row.wall_time.to_string());
    r
}

/// Write a row as one CSV record: the fields of [`csv_record`], the same bytes, without a
/// `String` per field (the checkpoint writes one such record per run).
pub fn write_record<W: Write>(w: &mut csv::Writer<W>, row: &RunRow) -> csv::Result<()> {
    use std::fmt::Write as _;
    let mut text = String::with_capacity(32);
    let mut field = |w: &mut csv::Writer<W>, value: &dyn std::fmt::Display| {
        text.clear();
        // Writing to a String cannot fail.
        let _ = write!(text, "{value}");
        w.write_field(&text)
    };
    field(w, &row.run)?;
    for x in &row.inputs {
        field(w, x)?;
    }
    w.write_field(row.status())?;
    match row.error.as_deref() {
        Some(e) if e.contains(['\n', '\r']) => w.write_field(e.replace(['\n', '\r'], " "))?,
        e => w.write_field(e.unwrap_or(""))?,
    }
    match &row.outputs {
        Some(o) => {
            for v in &o.values {
                field(w, v)?;
            }
            for v in &o.events {
                field(w, v)?;
            }
        }
        None => {
            for _ in 0..OUTPUTS.len() + EVENT_COUNTS.len() {
                w.write_field("")?;
            }
        }
    }
    for v in &row.stats {
        field(w, v)?;
    }
    field(w, &row.wall_time)?;
    w.write_record(None::<&[u8]>)
}

/// Read a row back from its CSV fields.
pub fn parse_record(
    record: &csv::StringRecord,
    inputs: &[InputColumn],
) -> Result<RunRow, SweepError> {
    let want = csv_header(inputs).len();
    if record.len() != want {
        return Err(SweepError::Table(format!(
            "a row has {} fields where {want} were expected",
            record.len()
        )));
    }
    let mut f = record.iter();
    let mut next = || f.next().unwrap_or_default();
    fn bad(what: &str, text: &str) -> SweepError {
        SweepError::Table(format!("unreadable {what} '{text}'"))
    }
    let run: u64 = {
        let t = next();
        t.parse().map_err(|_| bad("run id", t))?
    };
    let mut values = Vec::with_capacity(inputs.len());
    for c in inputs {
        let t = next();
        values.push(match c.kind {
            ColumnKind::Float => InputValue::Float(t.parse().map_err(|_| bad(&c.name, t))?),
            ColumnKind::Integer => InputValue::Integer(t.parse().map_err(|_| bad(&c.name, t))?),
            ColumnKind::Text => InputValue::Text(t.to_string()),
        });
    }
    let status = next();
    let error = next();
    let error = match status {
        "ok" => None,
        "failed" => Some(error.to_string()),
        other => return Err(bad("status", other)),
    };
    let mut out_values = [0.0; OUTPUTS.len()];
    let mut present = true;
    for (k, (name, _, _)) in OUTPUTS.iter().enumerate() {
        let t = next();
        if t.is_empty() {
            present = false;
        } else {
            out_values[k] = t.parse().map_err(|_| bad(name, t))?;
        }
    }
    let mut events = [0; EVENT_COUNTS.len()];
    for (k, (name, _)) in EVENT_COUNTS.iter().enumerate() {
        let t = next();
        if !t.is_empty() {
            events[k] = t.parse().map_err(|_| bad(name, t))?;
        }
    }
    let mut stats = [0; STATS.len()];
    for (k, (name, _)) in STATS.iter().enumerate() {
        let t = next();
        stats[k] = t.parse().map_err(|_| bad(name, t))?;
    }
    let t = next();
    let wall_time = t.parse().map_err(|_| bad(WALL_TIME, t))?;
    Ok(RunRow {
        run,
        inputs: values,
        error,
        outputs: present.then_some(RunOutputs {
            values: out_values,
            events,
        }),
        stats,
        wall_time,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs() -> Vec<InputColumn> {
        vec![
            InputColumn {
                name: "parameters.mass".into(),
                kind: ColumnKind::Float,
                unit: Some("kg".into()),
            },
            InputColumn {
                name: "cycles".into(),
                kind: ColumnKind::Integer,
                unit: None,
            },
            InputColumn {
                name: "solver".into(),
                kind: ColumnKind::Text,
                unit: None,
            },
        ]
    }

    #[test]
    fn rows_survive_csv_bit_for_bit() {
        let awkward = [
            0.1 + 0.2,
            -0.0,
            f64::NAN,
            f64::INFINITY,
            5e-324,
            1.7976931348623157e308,
        ];
        let mut values = [1.0; OUTPUTS.len()];
        values[..awkward.len()].copy_from_slice(&awkward);
        let rows = [
            RunRow {
                run: 7,
                inputs: vec![
                    InputValue::Float(1.0 / 3.0),
                    InputValue::Integer(-2),
                    InputValue::Text("a, \"b\"".into()),
                ],
                error: None,
                outputs: Some(RunOutputs {
                    values,
                    events: [3, 4],
                }),
                stats: [1, 2, 3, 4, 5],
                wall_time: 1.25e-3,
            },
            RunRow {
                run: 8,
                inputs: vec![
                    InputValue::Float(2.0),
                    InputValue::Integer(1),
                    InputValue::Text("rk45".into()),
                ],
                error: Some("invalid mass = -1: must be > 0".into()),
                outputs: None,
                stats: [0; 5],
                wall_time: 0.0,
            },
        ];
        for row in rows {
            let rec = csv::StringRecord::from(csv_record(&row));
            let back = parse_record(&rec, &inputs()).unwrap();
            assert!(back.same_results(&row), "{row:?}\n{back:?}");
            assert_eq!(back.wall_time.to_bits(), row.wall_time.to_bits());
        }
    }

    #[test]
    fn write_record_writes_the_bytes_of_csv_record() {
        let mut values = [0.1 + 0.2; OUTPUTS.len()];
        values[1] = -0.0;
        values[2] = 5e-324;
        values[3] = f64::NAN;
        let rows = [
            RunRow {
                run: 12,
                inputs: vec![
                    InputValue::Float(1e-4),
                    InputValue::Integer(-7),
                    InputValue::Text("a, \"b\"\nc".into()),
                ],
                error: None,
                outputs: Some(RunOutputs {
                    values,
                    events: [0, 9],
                }),
                stats: [10, 20, 30, 0, 1],
                wall_time: 2.5e-4,
            },
            RunRow {
                run: 13,
                inputs: vec![
                    InputValue::Float(f64::INFINITY),
                    InputValue::Integer(0),
                    InputValue::Text(String::new()),
                ],
                error: Some("step size too small,\r\nat t = \"3\"".into()),
                outputs: None,
                stats: [0; 5],
                wall_time: 0.0,
            },
        ];
        let mut fast = csv::Writer::from_writer(Vec::new());
        let mut plain = csv::Writer::from_writer(Vec::new());
        for row in &rows {
            write_record(&mut fast, row).unwrap();
            plain.write_record(csv_record(row)).unwrap();
        }
        let (fast, plain) = (fast.into_inner().unwrap(), plain.into_inner().unwrap());
        assert_eq!(
            String::from_utf8(fast).unwrap(),
            String::from_utf8(plain).unwrap()
        );
    }

    #[test]
    fn header_carries_units_and_matches_records() {
        let h = csv_header(&inputs());
        assert_eq!(h[..4], ["run", "parameters.mass [kg]", "cycles", "solver"]);
        assert!(h.contains(&"v_max [m/s]".to_string()));
        assert_eq!(h.last().unwrap(), "wall_time [s]");
        let row = RunRow {
            run: 0,
            inputs: vec![
                InputValue::Float(1.0),
                InputValue::Integer(1),
                InputValue::Text("x".into()),
            ],
            error: None,
            outputs: None,
            stats: [0; 5],
            wall_time: 0.0,
        };
        assert_eq!(csv_record(&row).len(), h.len());
    }
}
