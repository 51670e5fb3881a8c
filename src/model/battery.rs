//! The battery (docs/MODEL.md §8.5): the case study's capacitor, or a Thevenin equivalent circuit —
//! an open-circuit voltage OCV(SOC) from a table, a series resistance R0 and one or two RC
//! pairs for the polarisation.
//!
//! A scenario's `[battery]` table ([`BatteryTable`]) selects it:
//!
//! ```toml
//! [battery]
//! model = "thevenin"            # or "capacitor" (the default)
//! ocv = "nmc-13s"               # a built-in table, or rows [[soc, volts], ...]
//! interpolation = "pchip"       # or "linear"
//! r0 = 0.0029                   # Ω; default: parameters.battery_resistance
//! rc = [[0.0043, 7000.0]]       # [R in Ω, C in F], one or two pairs; default none
//! initial_soc = 0.45            # 1; default 0.45
//! ```

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// How the OCV table is interpolated between its rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Interpolation {
    /// Piecewise linear: the OCV is continuous, its slope jumps at the rows.
    Linear,
    /// Monotone piecewise-cubic Hermite (Fritsch–Carlson): continuous slope, and monotone
    /// wherever the data are.
    #[default]
    Pchip,
}

impl std::fmt::Display for Interpolation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Interpolation::Linear => "linear",
            Interpolation::Pchip => "pchip",
        })
    }
}

/// The built-in OCV tables: name, the CSV file in `data/ocv/`.
const BUILTIN_OCV: [(&str, &str); 1] = [("nmc-13s", include_str!("../../data/ocv/nmc-13s.csv"))];

/// Names of the built-in OCV tables.
pub fn builtin_ocv_names() -> impl Iterator<Item = &'static str> {
    BUILTIN_OCV.iter().map(|(name, _)| *name)
}

/// An open-circuit voltage table OCV(SOC), validated: at least two rows, SOC strictly
/// increasing within [0, 1], voltages finite, > 0 and non-decreasing in SOC.
#[derive(Debug, Clone, PartialEq)]
pub struct OcvTable {
    /// The built-in table's name, or `None` for a table given row by row.
    name: Option<&'static str>,
    soc: Vec<f64>,
    volts: Vec<f64>,
    /// The interpolant's slope dOCV/dSOC at each row (Fritsch–Carlson for pchip, unused for
    /// linear).
    slopes: Vec<f64>,
    interpolation: Interpolation,
}

impl OcvTable {
    /// A table through `(soc, volts)` rows.
    pub fn new(rows: &[(f64, f64)], interpolation: Interpolation) -> Result<Self> {
        if rows.len() < 2 {
            return Err(Error::invalid(
                "battery.ocv",
                format!("{} rows", rows.len()),
                "needs at least two [soc, volts] rows",
            ));
        }
        for (k, &(s, v)) in rows.iter().enumerate() {
            let at = format!("battery.ocv[{k}]");
            if !(s.is_finite() && (0.0..=1.0).contains(&s)) {
                return Err(Error::invalid(at, s, "state of charge must lie in [0, 1]"));
            }
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(at, v, "voltage must be finite and > 0"));
            }
            if k > 0 && s <= rows[k - 1].0 {
                return Err(Error::invalid(
                    at,
                    s,
                    format!(
                        "state of charge must increase (previous row {})",
                        rows[k - 1].0
                    ),
                ));
            }
            if k > 0 && v < rows[k - 1].1 {
                return Err(Error::invalid(
                    at,
                    v,
                    format!(
                        "the open-circuit voltage must not fall as the charge rises (previous row {} V)",
                        rows[k - 1].1
                    ),
                ));
            }
        }
        let soc: Vec<f64> = rows.iter().map(|r| r.0).collect();
        let volts: Vec<f64> = rows.iter().map(|r| r.1).collect();
        let slopes = fritsch_carlson(&soc, &volts);
        Ok(OcvTable {
            name: None,
            soc,
            volts,
            slopes,
            interpolation,
        })
    }

    /// A built-in table by name (see [`builtin_ocv_names`]).
    pub fn builtin(name: &str, interpolation: Interpolation) -> Result<Self> {
        let Some(&(name, text)) = BUILTIN_OCV.iter().find(|(n, _)| *n == name) else {
            return Err(Error::invalid(
                "battery.ocv",
                format!("\"{name}\""),
                format!(
                    "is not a built-in table (built-in: {}); or give rows [[soc, volts], ...]",
                    builtin_ocv_names().collect::<Vec<_>>().join(", ")
                ),
            ));
        };
        let mut rows = Vec::new();
        for line in text.lines() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') || line.starts_with("soc") {
                continue;
            }
            let parsed = line
                .split_once(',')
                .and_then(|(s, v)| Some((s.trim().parse().ok()?, v.trim().parse().ok()?)));
            match parsed {
                Some(row) => rows.push(row),
                None => {
                    return Err(Error::invalid(
                        "built-in OCV table",
                        name,
                        format!("has an unreadable row `{line}`"),
                    ));
                }
            }
        }
        let mut table = OcvTable::new(&rows, interpolation)?;
        table.name = Some(name);
        Ok(table)
    }

    /// The built-in table's name, if it is one.
    pub fn name(&self) -> Option<&'static str> {
        self.name
    }

    /// The rows `(soc, volts)`.
    pub fn rows(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.soc.iter().copied().zip(self.volts.iter().copied())
    }

    /// The interpolation.
    pub fn interpolation(&self) -> Interpolation {
        self.interpolation
    }

    /// The range of SOC the table covers.
    pub fn range(&self) -> (f64, f64) {
        (self.soc[0], self.soc[self.soc.len() - 1])
    }

    /// The interval `k` (rows k, k+1) holding `s`, which lies in the range.
    fn interval(&self, s: f64) -> usize {
        let n = self.soc.len();
        self.soc.partition_point(|&x| x <= s).clamp(1, n - 1) - 1
    }

    /// OCV(s) and dOCV/dSOC at `s`; `None` outside the table's range.
    pub fn eval(&self, s: f64) -> Option<(f64, f64)> {
        let (lo, hi) = self.range();
        if !(s >= lo && s <= hi) {
            return None;
        }
        let k = self.interval(s);
        let (x0, x1, y0, y1) = (
            self.soc[k],
            self.soc[k + 1],
            self.volts[k],
            self.volts[k + 1],
        );
        let h = x1 - x0;
        match self.interpolation {
            Interpolation::Linear => {
                let slope = (y1 - y0) / h;
                Some((y0 + slope * (s - x0), slope))
            }
            Interpolation::Pchip => {
                let (d0, d1) = (self.slopes[k], self.slopes[k + 1]);
                let t = (s - x0) / h;
                let (t2, t3) = (t * t, t * t * t);
                let value = (2.0 * t3 - 3.0 * t2 + 1.0) * y0
                    + (t3 - 2.0 * t2 + t) * h * d0
                    + (-2.0 * t3 + 3.0 * t2) * y1
                    + (t3 - t2) * h * d1;
                let slope = ((6.0 * t2 - 6.0 * t) * y0
                    + (3.0 * t2 - 4.0 * t + 1.0) * h * d0
                    + (-6.0 * t2 + 6.0 * t) * y1
                    + (3.0 * t2 - 2.0 * t) * h * d1)
                    / h;
                Some((value, slope))
            }
        }
    }

    /// ∫ OCV ds from `a` to `b` (both in the range), exact for the interpolant.
    pub fn integral(&self, a: f64, b: f64) -> f64 {
        if b < a {
            return -self.integral(b, a);
        }
        // Simpson's rule is exact on a cubic (and a linear) piece, and on any part of one.
        let f = |s: f64| self.eval(s).map_or(f64::NAN, |v| v.0);
        let piece =
            |from: f64, to: f64| (to - from) / 6.0 * (f(from) + 4.0 * f(0.5 * (from + to)) + f(to));
        let (ka, kb) = (self.interval(a), self.interval(b));
        if ka == kb {
            return piece(a, b);
        }
        let mut sum = piece(a, self.soc[ka + 1]);
        for k in ka + 1..kb {
            sum += piece(self.soc[k], self.soc[k + 1]);
        }
        sum + piece(self.soc[kb], b)
    }
}

/// Fritsch and Carlson's slopes for a monotone piecewise-cubic Hermite interpolant (SIAM J.
/// Numer. Anal. 17 (1980) 238–246): three-point averages of the secants, zero where the data
/// turn or stay flat, scaled down where (α, β) leaves the circle of radius 3.
fn fritsch_carlson(x: &[f64], y: &[f64]) -> Vec<f64> {
    let n = x.len();
    let secant: Vec<f64> = (0..n - 1)
        .map(|k| (y[k + 1] - y[k]) / (x[k + 1] - x[k]))
        .collect();
    let mut d = vec![0.0; n];
    d[0] = secant[0];
    d[n - 1] = secant[n - 2];
    for k in 1..n - 1 {
        d[k] = if secant[k - 1] * secant[k] <= 0.0 {
            0.0
        } else {
            0.5 * (secant[k - 1] + secant[k])
        };
    }
    for k in 0..n - 1 {
        if secant[k] == 0.0 {
            d[k] = 0.0;
            d[k + 1] = 0.0;
            continue;
        }
        let (a, b) = (d[k] / secant[k], d[k + 1] / secant[k]);
        let r2 = a * a + b * b;
        if r2 > 9.0 {
            let tau = 3.0 / r2.sqrt();
            d[k] = tau * a * secant[k];
            d[k + 1] = tau * b * secant[k];
        }
    }
    d
}

/// One RC pair of the Thevenin battery: the polarisation's resistance and capacitance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RcPair {
    /// R_k, Ω.
    pub resistance: f64,
    /// C_k, F.
    pub capacitance: f64,
}

/// The Thevenin equivalent circuit of a battery.
#[derive(Debug, Clone, PartialEq)]
pub struct Thevenin {
    /// OCV(SOC).
    pub ocv: OcvTable,
    /// Series resistance R0, Ω; `None`: the parameters' `battery_resistance`.
    pub r0: Option<f64>,
    /// Zero, one or two RC pairs.
    pub rc: Vec<RcPair>,
    /// State of charge at the start of the drive.
    pub initial_soc: f64,
}

/// The initial state of charge of a Thevenin battery whose `[battery]` table gives none: at
/// 45 % the built-in 13s NMC pack's OCV is 48.1 V, the case study's nominal 48 V.
pub const DEFAULT_INITIAL_SOC: f64 = 0.45;

impl Thevenin {
    /// R0 > 0, each RC pair's R and C > 0 and finite, at most two pairs, the initial SOC
    /// inside the OCV table.
    pub fn validate(&self) -> Result<()> {
        if let Some(r0) = self.r0
            && !(r0.is_finite() && r0 > 0.0)
        {
            return Err(Error::invalid("battery.r0", r0, "must be finite and > 0"));
        }
        if self.rc.len() > 2 {
            return Err(Error::invalid(
                "battery.rc",
                format!("{} pairs", self.rc.len()),
                "takes one or two [R, C] pairs",
            ));
        }
        for (k, pair) in self.rc.iter().enumerate() {
            for (what, v) in [("R", pair.resistance), ("C", pair.capacitance)] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(Error::invalid(
                        format!("battery.rc[{k}] {what}"),
                        v,
                        "must be finite and > 0",
                    ));
                }
            }
        }
        let (lo, hi) = self.ocv.range();
        let s = self.initial_soc;
        if !(s.is_finite() && s >= lo && s <= hi) {
            return Err(Error::invalid(
                "battery.initial_soc",
                s,
                format!("must lie in the OCV table's range [{lo}, {hi}]"),
            ));
        }
        Ok(())
    }
}

/// Which battery model drives the circuit.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Battery {
    /// The case study's C element, e = q / C_b (docs/MODEL.md §1, §8.1).
    #[default]
    Capacitor,
    /// OCV(SOC), R0 and RC pairs (docs/MODEL.md §8.5).
    Thevenin(Thevenin),
}

impl Battery {
    /// The Thevenin circuit, if that is the model.
    pub fn thevenin(&self) -> Option<&Thevenin> {
        match self {
            Battery::Capacitor => None,
            Battery::Thevenin(t) => Some(t),
        }
    }

    /// Check the circuit's values.
    pub fn validate(&self) -> Result<()> {
        self.thevenin().map_or(Ok(()), Thevenin::validate)
    }
}

/// `model = "capacitor" | "thevenin"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BatteryModel {
    /// The C element.
    #[default]
    Capacitor,
    /// The equivalent circuit.
    Thevenin,
}

/// The `[battery]` table of a scenario file, as written.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatteryTable {
    /// Which model.
    #[serde(default)]
    pub model: BatteryModel,
    /// A built-in table's name or rows `[soc, volts]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ocv: Option<toml::Value>,
    /// Interpolation of the OCV table.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interpolation: Option<Interpolation>,
    /// R0, Ω.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r0: Option<f64>,
    /// RC pairs `[R, C]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rc: Option<Vec<Vec<f64>>>,
    /// Initial state of charge.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_soc: Option<f64>,
}

impl BatteryTable {
    /// The battery the table describes, validated.
    pub fn to_battery(&self) -> Result<Battery> {
        if self.model == BatteryModel::Capacitor {
            let given = [
                ("ocv", self.ocv.is_some()),
                ("interpolation", self.interpolation.is_some()),
                ("r0", self.r0.is_some()),
                ("rc", self.rc.is_some()),
                ("initial_soc", self.initial_soc.is_some()),
            ];
            if let Some((key, _)) = given.iter().find(|(_, g)| *g) {
                return Err(Error::invalid(
                    format!("battery.{key}"),
                    "(given)",
                    "applies to model = \"thevenin\" only",
                ));
            }
            return Ok(Battery::Capacitor);
        }
        let interpolation = self.interpolation.unwrap_or_default();
        let ocv = match &self.ocv {
            None => OcvTable::builtin("nmc-13s", interpolation)?,
            Some(toml::Value::String(name)) => OcvTable::builtin(name, interpolation)?,
            Some(toml::Value::Array(rows)) => {
                let mut points = Vec::with_capacity(rows.len());
                for (k, row) in rows.iter().enumerate() {
                    let pair = row.as_array().and_then(|r| match r.as_slice() {
                        [s, v] => Some((number(s)?, number(v)?)),
                        _ => None,
                    });
                    match pair {
                        Some(p) => points.push(p),
                        None => {
                            return Err(Error::invalid(
                                format!("battery.ocv[{k}]"),
                                row,
                                "each row is [soc, volts], two numbers",
                            ));
                        }
                    }
                }
                OcvTable::new(&points, interpolation)?
            }
            Some(other) => {
                return Err(Error::invalid(
                    "battery.ocv",
                    other,
                    "must be a built-in table's name or rows [[soc, volts], ...]",
                ));
            }
        };
        let mut rc = Vec::new();
        for (k, row) in self.rc.iter().flatten().enumerate() {
            match row.as_slice() {
                [r, c] => rc.push(RcPair {
                    resistance: *r,
                    capacitance: *c,
                }),
                _ => {
                    return Err(Error::invalid(
                        format!("battery.rc[{k}]"),
                        format!("{} values", row.len()),
                        "each pair is [R in ohm, C in farad]",
                    ));
                }
            }
        }
        let thevenin = Thevenin {
            ocv,
            r0: self.r0,
            rc,
            initial_soc: self.initial_soc.unwrap_or(DEFAULT_INITIAL_SOC),
        };
        thevenin.validate()?;
        Ok(Battery::Thevenin(thevenin))
    }

    /// The table that reads back to `battery`.
    pub fn from_battery(battery: &Battery) -> Self {
        match battery {
            Battery::Capacitor => BatteryTable::default(),
            Battery::Thevenin(t) => BatteryTable {
                model: BatteryModel::Thevenin,
                ocv: Some(match t.ocv.name() {
                    Some(name) => toml::Value::String(name.into()),
                    None => toml::Value::Array(
                        t.ocv
                            .rows()
                            .map(|(s, v)| toml::Value::Array(vec![s.into(), v.into()]))
                            .collect(),
                    ),
                }),
                interpolation: Some(t.ocv.interpolation()),
                r0: t.r0,
                rc: (!t.rc.is_empty()).then(|| {
                    t.rc.iter()
                        .map(|p| vec![p.resistance, p.capacitance])
                        .collect()
                }),
                initial_soc: Some(t.initial_soc),
            },
        }
    }
}

/// A TOML number (an integer is taken as the same number).
fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(interpolation: Interpolation) -> OcvTable {
        OcvTable::builtin("nmc-13s", interpolation).unwrap()
    }

    #[test]
    fn the_builtin_table_is_a_48_volt_pack() {
        let t = table(Interpolation::Pchip);
        assert_eq!(t.range(), (0.0, 1.0));
        assert_eq!(t.rows().count(), 41);
        let (v, slope) = t.eval(DEFAULT_INITIAL_SOC).unwrap();
        assert!((v - 48.12).abs() < 0.01, "{v}");
        assert!(slope > 0.0);
        // 13 cells between the LG M50's 2.5 V and 4.2 V limits.
        let (lo, hi) = (t.eval(0.0).unwrap().0, t.eval(1.0).unwrap().0);
        assert!((lo - 13.0 * 2.5).abs() < 1e-9 && hi < 13.0 * 4.2 && hi > 13.0 * 4.15);
        assert!(t.eval(1.0 + 1e-12).is_none() && t.eval(-1e-12).is_none());
    }

    #[test]
    fn both_interpolants_go_through_every_row() {
        for interp in [Interpolation::Linear, Interpolation::Pchip] {
            let t = table(interp);
            for (s, v) in t.rows() {
                assert_eq!(t.eval(s).unwrap().0, v, "{interp:?} at {s}");
            }
        }
    }

    /// Monotone data give a monotone interpolant (the property Fritsch–Carlson guarantees),
    /// with a continuous slope at the rows, even where a plain cubic would overshoot: a
    /// plateau between steep rises.
    #[test]
    fn pchip_is_monotone_and_smooth() {
        let rows = [
            (0.0, 30.0),
            (0.1, 40.0),
            (0.2, 40.5),
            (0.8, 40.6),
            (0.9, 50.0),
            (1.0, 51.0),
        ];
        let t = OcvTable::new(&rows, Interpolation::Pchip).unwrap();
        let mut prev = f64::NEG_INFINITY;
        for k in 0..=10_000 {
            let s = k as f64 / 10_000.0;
            let (v, slope) = t.eval(s).unwrap();
            assert!(v >= prev, "not monotone at {s}");
            assert!(slope >= 0.0, "negative slope at {s}");
            prev = v;
        }
        for &(s, _) in &rows[1..rows.len() - 1] {
            let (left, right) = (t.eval(s - 1e-9).unwrap().1, t.eval(s + 1e-9).unwrap().1);
            assert!(
                (left - right).abs() <= 1e-5 * left.abs().max(1.0),
                "slope jumps at {s}"
            );
        }
        // The slope is the derivative of the value.
        for s in [0.05, 0.15, 0.5, 0.85, 0.95] {
            let h = 1e-6;
            let fd = (t.eval(s + h).unwrap().0 - t.eval(s - h).unwrap().0) / (2.0 * h);
            let an = t.eval(s).unwrap().1;
            assert!(
                (fd - an).abs() < 1e-6 * an.abs().max(1.0),
                "{s}: {fd} vs {an}"
            );
        }
    }

    #[test]
    fn linear_data_are_reproduced_by_both() {
        let rows = [(0.0, 40.0), (0.3, 43.0), (0.5, 45.0), (1.0, 50.0)];
        for interp in [Interpolation::Linear, Interpolation::Pchip] {
            let t = OcvTable::new(&rows, interp).unwrap();
            for s in [0.0, 0.1, 0.42, 0.77, 1.0] {
                let (v, slope) = t.eval(s).unwrap();
                assert!((v - (40.0 + 10.0 * s)).abs() < 1e-12, "{interp:?} {s}: {v}");
                assert!((slope - 10.0).abs() < 1e-9);
            }
            // ∫ (40 + 10 s) ds over [0.1, 0.9] = 32 + 5 (0.81 − 0.01) = 36.
            assert!((t.integral(0.1, 0.9) - 36.0).abs() < 1e-12);
        }
    }

    #[test]
    fn the_integral_matches_a_fine_quadrature() {
        for interp in [Interpolation::Linear, Interpolation::Pchip] {
            let t = table(interp);
            let (a, b) = (0.213, 0.871);
            let n = 200_000;
            let h = (b - a) / n as f64;
            let midpoint: f64 = (0..n)
                .map(|k| t.eval(a + (k as f64 + 0.5) * h).unwrap().0 * h)
                .sum();
            assert!((t.integral(a, b) - midpoint).abs() < 1e-7, "{interp:?}");
            assert!((t.integral(b, a) + t.integral(a, b)).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_tables_are_rejected_with_the_row() {
        for (rows, needle) in [
            (vec![(0.0, 40.0)], "at least two"),
            (vec![(0.0, 40.0), (0.0, 41.0)], "battery.ocv[1]"),
            (vec![(0.0, 40.0), (0.5, 39.0)], "must not fall"),
            (vec![(0.0, 40.0), (1.5, 41.0)], "[0, 1]"),
            (vec![(0.0, -1.0), (1.0, 41.0)], "> 0"),
        ] {
            let err = OcvTable::new(&rows, Interpolation::Linear)
                .unwrap_err()
                .to_string();
            assert!(err.contains(needle), "{err}");
        }
        let err = OcvTable::builtin("lead-acid", Interpolation::Pchip)
            .unwrap_err()
            .to_string();
        assert!(err.contains("nmc-13s"), "{err}");
    }

    #[test]
    fn the_table_form_round_trips_and_rejects_misplaced_keys() {
        let text = "model = \"thevenin\"\nocv = [[0.0, 40.0], [1.0, 50.0]]\ninterpolation = \"linear\"\nr0 = 0.01\nrc = [[0.002, 5000.0], [0.001, 100.0]]\ninitial_soc = 0.7\n";
        let t: BatteryTable = toml::from_str(text).unwrap();
        let b = t.to_battery().unwrap();
        let th = b.thevenin().unwrap();
        assert_eq!(th.rc.len(), 2);
        assert_eq!(th.ocv.interpolation(), Interpolation::Linear);
        let back = BatteryTable::from_battery(&b).to_battery().unwrap();
        assert_eq!(back, b);
        let named: BatteryTable = toml::from_str("model = \"thevenin\"").unwrap();
        assert_eq!(
            named.to_battery().unwrap().thevenin().unwrap().ocv.name(),
            Some("nmc-13s")
        );
        let misplaced: BatteryTable = toml::from_str("r0 = 0.01").unwrap();
        let err = misplaced.to_battery().unwrap_err().to_string();
        assert!(
            err.contains("battery.r0") && err.contains("thevenin"),
            "{err}"
        );
        let three: BatteryTable =
            toml::from_str("model = \"thevenin\"\nrc = [[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]")
                .unwrap();
        assert!(
            three
                .to_battery()
                .unwrap_err()
                .to_string()
                .contains("one or two")
        );
        let soc: BatteryTable = toml::from_str("model = \"thevenin\"\ninitial_soc = 1.2").unwrap();
        assert!(
            soc.to_battery()
                .unwrap_err()
                .to_string()
                .contains("battery.initial_soc")
        );
        let bad: BatteryTable = toml::from_str("model = \"thevenin\"\nocv = 5").unwrap();
        assert!(
            bad.to_battery()
                .unwrap_err()
                .to_string()
                .contains("battery.ocv")
        );
    }
}
