//! Drive-cycle speed traces: the four built-in cycles (embedded in the binary) and a reader
//! for any cycle CSV, indexed by time or by distance (MODEL.md §11.1).
//!
//! The reader applies the hostile-input rules of `scenario`: a regular file of at most
//! [`MAX_CYCLE_BYTES`], at most [`MAX_SAMPLES`] rows, finite values, strictly increasing
//! times (or distances), speeds ≥ 0 and ≤ [`MAX_SPEED`]; anything else is one line naming the
//! row (exit code 2 from the command line).

use std::path::Path;

use crate::error::{Error, Result};

/// The built-in cycles: name, CSV text.
const BUILTIN: [(&str, &str); 4] = [
    ("udds", include_str!("../../data/cycles/udds.csv")),
    ("hwfet", include_str!("../../data/cycles/hwfet.csv")),
    ("us06", include_str!("../../data/cycles/us06.csv")),
    ("wltc_3b", include_str!("../../data/cycles/wltc_3b.csv")),
];

/// The built-in cycles' names.
pub const BUILTIN_CYCLES: [&str; 4] = ["udds", "hwfet", "us06", "wltc_3b"];

/// The most bytes a cycle file may have (16 MiB).
pub const MAX_CYCLE_BYTES: u64 = 16 << 20;
/// The most samples a cycle may have (a 1 Hz trace of 11.5 days).
pub const MAX_SAMPLES: usize = 1_000_000;
/// The fastest speed a trace may ask for, m/s (360 km/h).
pub const MAX_SPEED: f64 = 100.0;
/// The largest |grade| (rise over run) a trace may have.
pub const MAX_GRADE: f64 = 1.0;
/// Times and distances lie within ±this.
pub const MAX_COORDINATE: f64 = 1e9;
/// Two samples closer than this in time, s, are refused (the schedule restarts at each).
pub const MIN_SPACING: f64 = 1e-6;

/// A speed trace: reference speed piecewise linear in time between the samples; the grade
/// (rise over run) is held from one sample to the next.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// The cycle's name (the built-in name or the file's stem).
    pub name: String,
    /// Sample times, s, strictly increasing.
    pub t: Vec<f64>,
    /// Speeds, m/s.
    pub v: Vec<f64>,
    /// Grade per sample (rise over run), held until the next sample.
    pub grade: Vec<f64>,
}

/// The unit of a speed column.
#[derive(Debug, Clone, Copy, PartialEq)]
enum SpeedUnit {
    MetresPerSecond,
    KilometresPerHour,
    MilesPerHour,
}

impl SpeedUnit {
    fn to_si(self) -> f64 {
        match self {
            SpeedUnit::MetresPerSecond => 1.0,
            SpeedUnit::KilometresPerHour => 1.0 / 3.6,
            SpeedUnit::MilesPerHour => 0.44704,
        }
    }
}

/// What the first column measures.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Index {
    Time,
    /// Distance, with this factor to metres.
    Distance(f64),
}

impl Trace {
    /// A built-in cycle by name.
    pub fn builtin(name: &str) -> Option<Trace> {
        BUILTIN
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(n, text)| Trace::parse(text, n, n).expect("the built-in cycles are valid"))
    }

    /// A built-in name, or else a CSV file.
    pub fn load(name_or_path: &str) -> Result<Trace> {
        if let Some(t) = Trace::builtin(name_or_path) {
            return Ok(t);
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            return Err(Error::invalid(
                "cycle",
                crate::scenario::sanitize(name_or_path),
                "is neither a built-in cycle (udds, hwfet, us06, wltc_3b) nor a file",
            ));
        }
        Trace::from_file(path)
    }

    /// Read a cycle CSV file (bounded, as a scenario file is).
    pub fn from_file(path: &Path) -> Result<Trace> {
        let text = crate::scenario::read_bounded_limit(path, MAX_CYCLE_BYTES, "cycle file")?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        Trace::parse(&text, &path.display().to_string(), &stem)
    }

    /// Parse a cycle CSV (MODEL.md §11.1). `source` names it in errors.
    pub fn parse(text: &str, source: &str, name: &str) -> Result<Trace> {
        let fail = |msg: String| Error::ScenarioFile {
            path: crate::scenario::sanitize(source),
            message: msg,
        };
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
        let Some((hline, header)) = lines.next() else {
            return Err(fail(
                "is empty: a cycle needs a header and at least two rows".into(),
            ));
        };
        let cols: Vec<String> = header.split(',').map(|c| c.trim().to_lowercase()).collect();
        if cols.len() < 2 {
            return Err(fail(format!(
                "line {hline}: the header needs at least two columns (time or distance, speed)"
            )));
        }
        let index = match column_kind(&cols[0]) {
            Some(Kind::Time) => Index::Time,
            Some(Kind::Distance(f)) => Index::Distance(f),
            _ => {
                return Err(fail(format!(
                    "line {hline}: the first column '{}' is neither a time ('time [s]', 't [s]', 'cycSecs') nor a distance ('distance [m]', 'distance [km]', 'distance [mi]')",
                    crate::scenario::sanitize(&cols[0])
                )));
            }
        };
        let unit = match column_kind(&cols[1]) {
            Some(Kind::Speed(u)) => u,
            _ => {
                return Err(fail(format!(
                    "line {hline}: the second column '{}' is not a speed with its unit ('speed [m/s]', 'speed [km/h]', 'speed [mph]', 'cycMps')",
                    crate::scenario::sanitize(&cols[1])
                )));
            }
        };
        let grade_col = cols
            .iter()
            .position(|c| matches!(column_kind(c), Some(Kind::Grade)));
        let dwell_col = cols
            .iter()
            .position(|c| matches!(column_kind(c), Some(Kind::Dwell)));
        if dwell_col.is_some() && index == Index::Time {
            return Err(fail(format!(
                "line {hline}: a stop column belongs to distance-indexed cycles only"
            )));
        }
        let mut x = Vec::new();
        let mut v = Vec::new();
        let mut grade = Vec::new();
        let mut dwell = Vec::new();
        for (line, row) in lines {
            if x.len() >= MAX_SAMPLES {
                return Err(fail(format!(
                    "line {line}: more than {MAX_SAMPLES} samples"
                )));
            }
            let fields: Vec<&str> = row.split(',').map(str::trim).collect();
            if fields.len() != cols.len() {
                return Err(fail(format!(
                    "line {line}: {} fields, the header has {}",
                    fields.len(),
                    cols.len()
                )));
            }
            let num = |k: usize, what: &str| -> Result<f64> {
                match fields[k].parse::<f64>() {
                    Ok(value) if value.is_finite() => Ok(value),
                    _ => Err(fail(format!(
                        "line {line}: the {what} '{}' is not a finite number",
                        crate::scenario::sanitize(fields[k])
                    ))),
                }
            };
            let xi = num(0, "time or distance")?;
            let factor = match index {
                Index::Time => 1.0,
                Index::Distance(f) => f,
            };
            let xi = xi * factor;
            let vi = num(1, "speed")? * unit.to_si();
            if xi.abs() > MAX_COORDINATE {
                return Err(fail(format!(
                    "line {line}: {xi} is beyond ±{MAX_COORDINATE:e}"
                )));
            }
            if !(0.0..=MAX_SPEED).contains(&vi) {
                return Err(fail(format!(
                    "line {line}: the speed {vi} m/s is outside [0, {MAX_SPEED}] m/s"
                )));
            }
            if let Some(&last) = x.last() {
                let min = if index == Index::Time {
                    MIN_SPACING
                } else {
                    0.0
                };
                if xi - last <= min {
                    return Err(fail(format!(
                        "line {line}: {} {xi} does not increase from {last}",
                        if index == Index::Time {
                            "time"
                        } else {
                            "distance"
                        }
                    )));
                }
            }
            let gi = match grade_col {
                Some(k) => num(k, "grade")?,
                None => 0.0,
            };
            if gi.abs() > MAX_GRADE {
                return Err(fail(format!(
                    "line {line}: the grade {gi} is beyond ±{MAX_GRADE} (rise over run)"
                )));
            }
            let di = match dwell_col {
                Some(k) => num(k, "stop")?,
                None => 0.0,
            };
            if !(0.0..=MAX_COORDINATE).contains(&di) {
                return Err(fail(format!("line {line}: the stop {di} s is negative")));
            }
            x.push(xi);
            v.push(vi);
            grade.push(gi);
            dwell.push(di);
        }
        if x.len() < 2 {
            return Err(fail(
                "has fewer than two rows: a cycle needs at least two".into(),
            ));
        }
        let trace = match index {
            Index::Time => Trace {
                name: name.to_string(),
                t: x,
                v,
                grade,
            },
            Index::Distance(_) => from_distance(name, &x, &v, &grade, &dwell).map_err(fail)?,
        };
        Ok(trace)
    }

    /// The first and last sample times.
    pub fn span(&self) -> (f64, f64) {
        (self.t[0], self.t[self.t.len() - 1])
    }

    /// The trace's distance: the exact integral of the piecewise-linear speed, m.
    pub fn distance(&self) -> f64 {
        self.t
            .windows(2)
            .zip(self.v.windows(2))
            .map(|(t, v)| 0.5 * (v[0] + v[1]) * (t[1] - t[0]))
            .sum()
    }

    /// The reference speed at `t` (held at the end values outside the span).
    pub fn speed_at(&self, t: f64) -> f64 {
        let k = self.t.partition_point(|&tk| tk <= t);
        if k == 0 {
            return self.v[0];
        }
        if k >= self.t.len() {
            return self.v[self.v.len() - 1];
        }
        let (t0, t1, v0, v1) = (self.t[k - 1], self.t[k], self.v[k - 1], self.v[k]);
        v0 + (v1 - v0) * (t - t0) / (t1 - t0)
    }

    /// The top speed, m/s.
    pub fn top_speed(&self) -> f64 {
        self.v.iter().copied().fold(0.0, f64::max)
    }
}

enum Kind {
    Time,
    Distance(f64),
    Speed(SpeedUnit),
    Grade,
    Dwell,
}

/// What a header cell names (case-insensitive, spaces ignored).
fn column_kind(cell: &str) -> Option<Kind> {
    let c: String = cell.chars().filter(|c| !c.is_whitespace()).collect();
    Some(match c.as_str() {
        "cycsecs" | "time[s]" | "t[s]" | "time" | "t" => Kind::Time,
        "distance[m]" | "x[m]" => Kind::Distance(1.0),
        "distance[km]" => Kind::Distance(1000.0),
        "distance[mi]" => Kind::Distance(1609.344),
        "cycmps" | "speed[m/s]" | "v[m/s]" => Kind::Speed(SpeedUnit::MetresPerSecond),
        "speed[km/h]" | "v[km/h]" => Kind::Speed(SpeedUnit::KilometresPerHour),
        "speed[mph]" | "v[mph]" => Kind::Speed(SpeedUnit::MilesPerHour),
        "cycgrade" | "grade" | "grade[-]" => Kind::Grade,
        "stop[s]" | "dwell[s]" => Kind::Dwell,
        _ => return None,
    })
}

/// A distance-indexed trace as a time-indexed one: between two points the speed is linear in
/// time, so the time the car needs for the distance between them is 2 Δx / (v_a + v_b) (the
/// trapezoid is exact for a linear speed); a stop of `dwell` seconds at a point of zero speed
/// inserts a second sample there. Two consecutive zero speeds with distance between them
/// cannot be driven.
fn from_distance(
    name: &str,
    x: &[f64],
    v: &[f64],
    grade: &[f64],
    dwell: &[f64],
) -> std::result::Result<Trace, String> {
    let mut tr = Trace {
        name: name.to_string(),
        t: vec![0.0],
        v: vec![v[0]],
        grade: vec![grade[0]],
    };
    let add_dwell = |tr: &mut Trace, k: usize| -> std::result::Result<(), String> {
        if dwell[k] > 0.0 {
            if v[k] != 0.0 {
                return Err(format!(
                    "row {}: a stop needs zero speed there, not {} m/s",
                    k + 1,
                    v[k]
                ));
            }
            let t = tr.t[tr.t.len() - 1] + dwell[k];
            tr.t.push(t);
            tr.v.push(0.0);
            tr.grade.push(grade[k]);
        }
        Ok(())
    };
    add_dwell(&mut tr, 0)?;
    for k in 1..x.len() {
        let mean = 0.5 * (v[k - 1] + v[k]);
        if mean <= 0.0 {
            return Err(format!(
                "row {}: the speed is 0 at both ends of {} m: the car cannot cover it",
                k + 1,
                x[k] - x[k - 1]
            ));
        }
        let dt = (x[k] - x[k - 1]) / mean;
        if dt <= MIN_SPACING {
            return Err(format!(
                "row {}: the point is reached in {dt} s, too soon",
                k + 1
            ));
        }
        let t = tr.t[tr.t.len() - 1] + dt;
        if t > MAX_COORDINATE {
            return Err(format!(
                "row {}: the cycle lasts beyond {MAX_COORDINATE:e} s",
                k + 1
            ));
        }
        tr.t.push(t);
        tr.v.push(v[k]);
        tr.grade.push(grade[k]);
        add_dwell(&mut tr, k)?;
    }
    Ok(tr)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_read_and_match_their_provenance_table() {
        // data/cycles/README.md: duration, top speed, distance.
        let expect = [
            ("udds", 1369.0, 25.35, 11.99),
            ("hwfet", 765.0, 26.78, 16.51),
            ("us06", 600.0, 35.90, 12.89),
            ("wltc_3b", 1800.0, 36.47, 23.27),
        ];
        for (name, dur, top, km) in expect {
            let t = Trace::builtin(name).unwrap();
            let (a, b) = t.span();
            assert_eq!(b - a, dur, "{name}");
            assert!((t.top_speed() - top).abs() < 0.005, "{name}");
            assert!((t.distance() / 1000.0 - km).abs() < 0.005, "{name}");
        }
    }

    #[test]
    fn units_and_distance_index() {
        let t = Trace::parse("time [s],speed [km/h]\n0,0\n10,36\n", "x", "x").unwrap();
        assert_eq!(t.v, vec![0.0, 10.0]);
        let t = Trace::parse("t [s], speed [mph]\n0,0\n1,1\n", "x", "x").unwrap();
        assert_eq!(t.v[1], 0.44704);
        // 100 m from 0 to 10 m/s: 20 s; a 5 s stop; 100 m back to 0: 20 s.
        let d = Trace::parse(
            "distance [m],speed [m/s],stop [s]\n0,0,0\n100,10,0\n200,0,5\n",
            "x",
            "x",
        )
        .unwrap();
        assert_eq!(d.t, vec![0.0, 20.0, 40.0, 45.0]);
        assert_eq!(d.distance(), 200.0);
    }

    #[test]
    fn bad_rows_are_named() {
        let cases = [
            ("time [s],speed [m/s]\n0,0\n0,1\n", "line 3"),
            ("time [s],speed [m/s]\n0,0\n1,nan\n", "line 3"),
            ("time [s],speed [m/s]\n0,0\n1,-1\n", "line 3"),
            ("time [s],speed\n0,0\n1,1\n", "line 1"),
            ("time [s],speed [m/s]\n0,0\n", "fewer than two"),
            ("time [s],speed [m/s]\n0,0\n1,1,1\n", "line 3"),
            ("distance [m],speed [m/s]\n0,0\n10,0\n", "cannot cover"),
            ("", "empty"),
        ];
        for (text, needle) in cases {
            let e = Trace::parse(text, "f.csv", "f").unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
            assert!(e.starts_with("f.csv:"), "{e}");
        }
    }
}
