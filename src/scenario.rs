//! Scenarios: parameters, stick profile, variants and horizon, built in or read from TOML.
//!
//! A scenario file takes the defaults for every key it omits and rejects keys it does not
//! know. `evsim scenario show seed` prints the built-in one in this form:
//!
//! ```toml
//! name = "seed"
//! battery_voltage = "seed"      # or "consistent"
//! cutoff = "zero"               # or "non-positive"
//! cycles = 1                    # the profile played back to back this many times
//! # t_end = 62.0                # optional; defaults to the end of the (repeated) profile
//!
//! [parameters]                  # any subset; the rest take the case study's values
//! delta = 0.001
//!
//! [profile]
//! points = [[0.0, 0.0], [2.0, 0.0], [12.0, 45.0]]   # [t (s), θ (deg)] rows
//! ```
//!
//! The elements of docs/MODEL.md §8.4–8.7 are off unless the file switches them on:
//!
//! ```toml
//! brake_friction = "stick-slip" # or "saturated" (the default)
//! current_limit = 16.0          # A, traction; leave out for no limit
//! regen_current_limit = 16.0    # A, regeneration
//!
//! [road_load]                   # any subset; SI units
//! rolling_coefficient = 0.015
//! drag_area = 0.6               # C_d·A, m²
//! air_density = 1.2             # kg/m³
//! grade = 0.0                   # rad, positive uphill
//!
//! [battery]
//! model = "thevenin"            # or "capacitor"
//! ocv = "nmc-13s"               # or [[soc, volts], ...]
//! rc = [[0.0043, 7000.0]]       # [R (Ω), C (F)] pairs
//! ```
//!
//! Limits, each an input error (exit code 2) naming what is wrong:
//!
//! - the file is a regular file (not a directory, FIFO or device) of at most 16 MiB
//!   ([`MAX_FILE_BYTES`]) and 1.5 million values ([`MAX_VALUES`]), UTF-8 encoded;
//! - profile times are finite, within ±1e9 s, and increase; breakpoints closer than the time
//!   tolerance, 1e-12 × max(the profile's span, |t|, 1 s), are **rejected** (not merged),
//!   with the two points named; so is a `t_end` that close after a breakpoint, or to the
//!   start. A zero crossing of θ that close to a breakpoint does not start a segment of its
//!   own: a noisy measured angle like `[2.0, -1e-14]` is kept as it is (θ < 0, so the brakes
//!   act from that breakpoint on), without a sliver of a segment before it;
//! - `cycles` is a whole number from 1 to 1 000 000, and the repeated drive has at most
//!   1 000 000 breakpoints and ends by t = 1e9 s;
//! - every parameter, and every constant derived from them (capacitance, reciprocals, rates),
//!   is finite and positive;
//! - control characters in `name` and `description` are replaced by U+FFFD, and `name` has
//!   at most 200 characters.

use std::fmt::Write as _;
use std::io::Read;
use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, Result};
use crate::model::{
    Battery, BatteryTable, BatteryVoltage, BrakeFriction, CurrentLimit, Cutoff, Elements,
    MAX_CYCLES, Params, RcPair, RoadLoad, StickProfile, Thevenin, Variants,
};
use crate::report::Short;

/// The largest scenario file read, in bytes (16 MiB).
pub const MAX_FILE_BYTES: u64 = 16 << 20;

/// The most values (keys, arrays, array elements) a scenario file may hold: parsing takes
/// about 150 bytes per value, so this bounds its memory (~250 MB) before it starts.
pub const MAX_VALUES: usize = 1_500_000;

/// The longest scenario name, in characters.
pub const MAX_NAME_CHARS: usize = 200;

/// How much of an offending line or message an error quotes.
const QUOTE_CHARS: usize = 60;

/// The parts of a scenario, as a user or a file gives them: not yet checked. A [`Scenario`]
/// is made from one by [`Scenario::new`], which validates it once.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioSpec {
    /// Name, for reports.
    pub name: String,
    /// One line on what it shows.
    pub description: String,
    /// Physical parameters.
    pub params: Params,
    /// Model variants.
    pub variants: Variants,
    /// The stick profile of one cycle.
    pub profile: StickProfile,
    /// How many times the profile is played back to back.
    pub cycles: u32,
    /// End of the horizon (default: the end of the repeated profile).
    pub t_end: Option<f64>,
    /// Road load, battery model, current limit, brake friction (docs/MODEL.md §8.4–8.7).
    pub elements: Elements,
}

/// A complete, validated description of one drive: constructed only through validation
/// ([`Scenario::new`], the built-ins, a file), so nothing downstream checks it again. It
/// reads as its [`ScenarioSpec`] (`scenario.params`, `scenario.name`, …); to change one,
/// [`Scenario::with`] makes a validated copy.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    spec: ScenarioSpec,
    /// The profile repeated `cycles` times.
    drive: StickProfile,
    /// Start and end of the horizon.
    horizon: (f64, f64),
}

impl std::ops::Deref for Scenario {
    type Target = ScenarioSpec;
    fn deref(&self) -> &ScenarioSpec {
        &self.spec
    }
}

/// The TOML form of a scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    description: Option<String>,
    #[serde(default)]
    battery_voltage: BatteryVoltage,
    #[serde(default)]
    cutoff: Cutoff,
    #[serde(default = "one")]
    cycles: i64,
    #[serde(default)]
    t_end: Option<f64>,
    #[serde(default)]
    brake_friction: BrakeFriction,
    #[serde(default)]
    current_limit: Option<f64>,
    #[serde(default)]
    regen_current_limit: Option<f64>,
    #[serde(default)]
    parameters: Params,
    #[serde(default)]
    profile: Option<ProfileTable>,
    #[serde(default)]
    road_load: Option<RoadLoad>,
    #[serde(default)]
    battery: Option<BatteryTable>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileTable {
    points: Vec<Vec<f64>>,
}

fn one() -> i64 {
    1
}

/// Names of the built-in scenarios.
pub const BUILTIN_NAMES: [&str; 3] = ["seed", "full-stop", "realistic"];

impl Scenario {
    /// Validate `spec`: parameters, the repeated profile and the horizon.
    pub fn new(spec: ScenarioSpec) -> Result<Self> {
        spec.validate()?;
        let drive = spec.profile.repeated(spec.cycles)?;
        let horizon = (drive.start(), spec.t_end.unwrap_or(drive.end()));
        Ok(Scenario {
            spec,
            drive,
            horizon,
        })
    }

    /// A validated copy with `change` applied to its parts.
    ///
    /// ```
    /// # use evsim::scenario::Scenario;
    /// let long = Scenario::full_stop().with(|s| s.cycles = 4)?;
    /// assert_eq!(long.horizon(), (0.0, 248.0));
    /// assert!(Scenario::seed().with(|s| s.params.mass = -1.0).is_err());
    /// # Ok::<(), evsim::Error>(())
    /// ```
    pub fn with(&self, change: impl FnOnce(&mut ScenarioSpec)) -> Result<Self> {
        let mut spec = self.spec.clone();
        change(&mut spec);
        Scenario::new(spec)
    }

    /// The parts.
    pub fn spec(&self) -> &ScenarioSpec {
        &self.spec
    }

    /// The parts, to change and validate again.
    pub fn into_spec(self) -> ScenarioSpec {
        self.spec
    }

    /// The profile over the whole drive (repeated `cycles` times).
    pub fn drive_profile(&self) -> &StickProfile {
        &self.drive
    }

    /// Start and end of the horizon.
    pub fn horizon(&self) -> (f64, f64) {
        self.horizon
    }

    /// The case study as printed: the default drive, battery voltage `seed`, cutoff `zero`.
    pub fn seed() -> Self {
        Scenario::new(ScenarioSpec::seed()).expect("the built-in scenario is valid")
    }

    /// The fixed model: consistent battery voltage, battery cut off wherever θ ≤ 0.
    pub fn full_stop() -> Self {
        Scenario::new(ScenarioSpec {
            name: "full-stop".into(),
            description:
                "the fixes: consistent battery voltage, battery cut off wherever theta <= 0".into(),
            variants: Variants {
                battery_voltage: BatteryVoltage::Consistent,
                cutoff: Cutoff::NonPositive,
            },
            ..ScenarioSpec::seed()
        })
        .expect("the built-in scenario is valid")
    }

    /// The seed drive as a vehicle: `full-stop`'s fixes and all four elements of docs/MODEL.md
    /// §8.4–8.7 at plausible values (docs/MODEL.md §10.1 gives their sources): road load with
    /// C_rr 0.015 and C_dA 0.6 m²; a 13s NMC pack (the built-in OCV table) at 45 % SOC, 48.1 V,
    /// with R0 2.9 mΩ and one RC pair of 4.3 mΩ, 7000 F (τ = 30 s); the controller limited to
    /// 16 A both ways, the motor's maximum-power current; stick–slip brakes.
    pub fn realistic() -> Self {
        let ocv = crate::model::OcvTable::builtin("nmc-13s", crate::model::Interpolation::Pchip)
            .expect("the built-in OCV table is valid");
        Scenario::new(ScenarioSpec {
            name: "realistic".into(),
            description: "the seed drive with road load, a Thevenin 13s NMC battery, a 16 A current limit and stick-slip brakes".into(),
            elements: Elements {
                road_load: Some(RoadLoad::default()),
                battery: Battery::Thevenin(Thevenin {
                    ocv,
                    r0: Some(0.0029),
                    rc: vec![RcPair {
                        resistance: 0.0043,
                        capacitance: 7000.0,
                    }],
                    initial_soc: crate::model::battery::DEFAULT_INITIAL_SOC,
                }),
                current_limit: CurrentLimit {
                    traction: Some(16.0),
                    regen: Some(16.0),
                },
                brake_friction: BrakeFriction::StickSlip,
            },
            ..Scenario::full_stop().into_spec()
        })
        .expect("the built-in scenario is valid")
    }

    /// A built-in scenario by name.
    pub fn builtin(name: &str) -> Option<Self> {
        match name {
            "seed" => Some(Scenario::seed()),
            "full-stop" => Some(Scenario::full_stop()),
            "realistic" => Some(Scenario::realistic()),
            _ => None,
        }
    }

    /// A built-in scenario by its name, or a TOML file by its path: `./seed`, any text with a
    /// `/` or ending in `.toml` is a file ([`is_file_name`]), a bare name is a built-in.
    pub fn load(name_or_path: &str) -> Result<Self> {
        if is_file_name(name_or_path) {
            return Scenario::from_file(Path::new(name_or_path));
        }
        Scenario::builtin(name_or_path).ok_or_else(|| Error::UnknownScenario(quote(name_or_path)))
    }

    /// Read and validate a TOML scenario file: a regular file of at most [`MAX_FILE_BYTES`],
    /// read through a bounded reader (a FIFO or `/dev/zero` is refused, not read). Its name
    /// is its `name` key, or else its path; a built-in's name is replaced by the path, so a
    /// report never passes a file off as a built-in.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = read_bounded(path)?;
        let shown = path.display().to_string();
        Scenario::parse(&text, &shown, &name_from(&shown))?.not_builtin(&shown)
    }

    /// Read and validate a TOML scenario from `reader` (standard input), bounded like a file
    /// ([`MAX_FILE_BYTES`]); `origin` names it in errors and is its name if it has no `name`
    /// key (or a built-in's).
    pub fn from_reader(reader: impl Read, origin: &str) -> Result<Self> {
        let mut bytes = Vec::new();
        reader
            .take(MAX_FILE_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(|source| Error::Io {
                path: origin.into(),
                source,
            })?;
        let refuse = |message: String| Error::ScenarioFile {
            path: origin.into(),
            message,
        };
        if bytes.len() as u64 > MAX_FILE_BYTES {
            return Err(refuse(format!(
                "is more than the {MAX_FILE_BYTES} bytes (16 MiB) a scenario may have"
            )));
        }
        let text = String::from_utf8(bytes).map_err(|e| {
            refuse(format!(
                "is not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ))
        })?;
        Scenario::parse(&text, origin, &name_from(origin))?.not_builtin(origin)
    }

    /// This scenario renamed to `origin` if it carries a built-in's name.
    fn not_builtin(self, origin: &str) -> Result<Self> {
        if BUILTIN_NAMES.contains(&self.name.as_str()) {
            let name = name_from(origin);
            self.with(|s| s.name = name)
        } else {
            Ok(self)
        }
    }

    /// Parse and validate a TOML scenario.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        Scenario::parse(text, "<scenario>", "custom")
    }

    fn parse(text: &str, origin: &str, default_name: &str) -> Result<Self> {
        // Each value needs a `,`, `[` or `=` before it: counting them bounds the parser's work.
        let values = text
            .bytes()
            .filter(|b| matches!(b, b',' | b'[' | b'='))
            .count();
        if values > MAX_VALUES {
            return Err(Error::ScenarioFile {
                path: origin.into(),
                message: format!(
                    "holds about {values} values (counting `,`, `[` and `=`), more than the {MAX_VALUES} a scenario may have"
                ),
            });
        }
        let file: ScenarioFile = toml::from_str(text).map_err(|e| Error::ScenarioFile {
            path: origin.into(),
            message: describe_toml_error(&e, text),
        })?;
        Scenario::from_form(file, default_name)
    }

    /// A scenario from its TOML form already parsed into a table (named "custom" if it names
    /// none): what [`Scenario::from_toml_str`] makes of the table's text, without writing and
    /// lexing the text. A sweep builds each run's scenario this way.
    pub(crate) fn from_toml_table(table: toml::Table) -> Result<Self> {
        let file: ScenarioFile =
            table
                .try_into()
                .map_err(|e: toml::de::Error| Error::ScenarioFile {
                    path: "<scenario>".into(),
                    message: e.message().to_string(),
                })?;
        Scenario::from_form(file, "custom")
    }

    fn from_form(file: ScenarioFile, default_name: &str) -> Result<Self> {
        let profile = match file.profile {
            None => StickProfile::seed(),
            Some(table) => {
                let mut points = Vec::with_capacity(table.points.len());
                for (k, row) in table.points.iter().enumerate() {
                    match row.as_slice() {
                        [t, theta] => points.push((*t, *theta)),
                        _ => {
                            return Err(Error::InvalidProfile(format!(
                                "point {k} has {} values; each row is [t, theta]",
                                row.len()
                            )));
                        }
                    }
                }
                StickProfile::new(&points)?
            }
        };
        let cycles = u32::try_from(file.cycles)
            .ok()
            .filter(|c| (1..=MAX_CYCLES).contains(&u64::from(*c)))
            .ok_or_else(|| {
                Error::invalid(
                    "cycles",
                    file.cycles,
                    format!("must be a whole number from 1 to {MAX_CYCLES}"),
                )
            })?;
        let elements = Elements {
            road_load: file.road_load,
            battery: match &file.battery {
                None => Battery::Capacitor,
                Some(table) => table.to_battery()?,
            },
            current_limit: CurrentLimit {
                traction: file.current_limit,
                regen: file.regen_current_limit,
            },
            brake_friction: file.brake_friction,
        };
        let name = sanitize(&file.name.unwrap_or_else(|| default_name.to_string()));
        let chars = name.chars().count();
        if chars > MAX_NAME_CHARS {
            return Err(Error::invalid(
                "name",
                quote(&name),
                format!("has {chars} characters, more than {MAX_NAME_CHARS}"),
            ));
        }
        Scenario::new(ScenarioSpec {
            name,
            description: sanitize(&file.description.unwrap_or_default()),
            params: file.parameters,
            variants: Variants {
                battery_voltage: file.battery_voltage,
                cutoff: file.cutoff,
            },
            profile,
            cycles,
            t_end: file.t_end,
            elements,
        })
    }
}

impl ScenarioSpec {
    /// The parts of the case study as printed (see [`Scenario::seed`]).
    pub fn seed() -> Self {
        ScenarioSpec {
            name: "seed".into(),
            description:
                "the case study as printed: Eqs. (13)-(14), battery cut off only at theta = 0"
                    .into(),
            params: Params::default(),
            variants: Variants::default(),
            profile: StickProfile::seed(),
            cycles: 1,
            t_end: None,
            elements: Elements::default(),
        }
    }

    /// Check parameters, the repeated profile and the horizon.
    fn validate(&self) -> Result<()> {
        self.params.validate()?;
        self.elements.validate()?;
        let profile = self.profile.repeated(self.cycles)?;
        if let Some(t_end) = self.t_end {
            if !t_end.is_finite() {
                return Err(Error::invalid(
                    "t_end",
                    Short(t_end),
                    "must be a finite number",
                ));
            }
            if t_end <= profile.start() || t_end > profile.end() {
                return Err(Error::invalid(
                    "t_end",
                    Short(t_end),
                    format!(
                        "must lie in ({}, {}], the profile's span",
                        Short(profile.start()),
                        Short(profile.end())
                    ),
                ));
            }
            // The last breakpoint at or before t_end: the horizon's last segment starts there.
            let before = profile
                .points()
                .map(|(t, _)| t)
                .take_while(|&t| t <= t_end)
                .last()
                .unwrap_or(profile.start());
            let tol = profile.time_tolerance();
            if t_end > before && t_end - before < tol {
                return Err(Error::invalid(
                    "t_end",
                    Short(t_end),
                    format!(
                        "is {} s after the breakpoint at t = {}, closer than the time tolerance {} s: no step fits; put it on the breakpoint or further from it",
                        Short(t_end - before),
                        Short(before),
                        Short(tol)
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The scenario as TOML that [`Scenario::from_toml_str`] reads back to an equal scenario.
    /// Numbers print in their short round-trip form (`1e-300`, not 300 digits).
    pub fn to_toml(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "name = {}", toml_string(&self.name));
        let _ = writeln!(s, "description = {}", toml_string(&self.description));
        let _ = writeln!(s, "battery_voltage = \"{}\"", self.variants.battery_voltage);
        let _ = writeln!(s, "cutoff = \"{}\"", self.variants.cutoff);
        let _ = writeln!(s, "cycles = {}", self.cycles);
        if let Some(t_end) = self.t_end {
            let _ = writeln!(s, "t_end = {}", toml_float(t_end));
        }
        let e = &self.elements;
        if e.brake_friction != BrakeFriction::Saturated {
            let _ = writeln!(s, "brake_friction = \"{}\"", e.brake_friction);
        }
        if let Some(limit) = e.current_limit.traction {
            let _ = writeln!(s, "current_limit = {}", toml_float(limit));
        }
        if let Some(limit) = e.current_limit.regen {
            let _ = writeln!(s, "regen_current_limit = {}", toml_float(limit));
        }
        let _ = writeln!(s, "\n[parameters]");
        for (name, value) in self.params.named_values() {
            let _ = writeln!(s, "{name} = {}", toml_float(value));
        }
        let points: Vec<String> = self
            .profile
            .points()
            .map(|(t, a)| format!("[{}, {}]", toml_float(t), toml_float(a)))
            .collect();
        let _ = writeln!(s, "\n[profile]\npoints = [{}]", points.join(", "));
        if let Some(road) = &e.road_load {
            let _ = writeln!(s, "\n[road_load]");
            for (name, value) in road.named_values() {
                let _ = writeln!(s, "{name} = {}", toml_float(value));
            }
        }
        if let Some(t) = e.battery.thevenin() {
            let _ = writeln!(s, "\n[battery]\nmodel = \"thevenin\"");
            match t.ocv.name() {
                Some(name) => {
                    let _ = writeln!(s, "ocv = {}", toml_string(name));
                }
                None => {
                    let rows: Vec<String> = t
                        .ocv
                        .rows()
                        .map(|(soc, v)| format!("[{}, {}]", toml_float(soc), toml_float(v)))
                        .collect();
                    let _ = writeln!(s, "ocv = [{}]", rows.join(", "));
                }
            }
            let _ = writeln!(s, "interpolation = \"{}\"", t.ocv.interpolation());
            if let Some(r0) = t.r0 {
                let _ = writeln!(s, "r0 = {}", toml_float(r0));
            }
            if !t.rc.is_empty() {
                let pairs: Vec<String> =
                    t.rc.iter()
                        .map(|p| {
                            format!(
                                "[{}, {}]",
                                toml_float(p.resistance),
                                toml_float(p.capacitance)
                            )
                        })
                        .collect();
                let _ = writeln!(s, "rc = [{}]", pairs.join(", "));
            }
            let _ = writeln!(s, "initial_soc = {}", toml_float(t.initial_soc));
        }
        s
    }
}

/// A float as TOML writes it: the short round-trip form, with `.0` where it would read as an
/// integer.
fn toml_float(x: f64) -> String {
    if x.is_nan() {
        return "nan".into();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf" } else { "-inf" }.into();
    }
    let s = Short(x).to_string();
    if s.contains(['.', 'e']) { s } else { s + ".0" }
}

/// A TOML basic string.
fn toml_string(text: &str) -> String {
    let mut s = String::with_capacity(text.len() + 2);
    s.push('"');
    for c in text.chars() {
        match c {
            '"' => s.push_str("\\\""),
            '\\' => s.push_str("\\\\"),
            c if c.is_control() => {
                let _ = write!(s, "\\u{:04X}", c as u32);
            }
            c => s.push(c),
        }
    }
    s.push('"');
    s
}

/// Control characters (and the bidirectional overrides that reorder a terminal line)
/// replaced by U+FFFD: names end up in summaries, titles and error lines.
pub fn sanitize(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_control() || matches!(c, '\u{202A}'..='\u{202E}' | '\u{2066}'..='\u{2069}') {
                '\u{FFFD}'
            } else {
                c
            }
        })
        .collect()
}

/// Whether a `--scenario` value names a file: `./seed`, anything with a `/`, anything
/// ending in `.toml`. Any other text is a built-in's name.
pub fn is_file_name(text: &str) -> bool {
    text.contains('/') || text.ends_with(".toml")
}

/// A path as a scenario name: sanitised, at most [`MAX_NAME_CHARS`] characters (the end
/// kept, which names the file).
fn name_from(path: &str) -> String {
    let clean = sanitize(path);
    let n = clean.chars().count();
    if n <= MAX_NAME_CHARS {
        clean
    } else {
        std::iter::once('…')
            .chain(clean.chars().skip(n - MAX_NAME_CHARS + 1))
            .collect()
    }
}

/// The most rows a profile CSV may have ([`crate::model::MAX_BREAKPOINTS`]).
const MAX_PROFILE_ROWS: usize = crate::model::MAX_BREAKPOINTS;

/// A measured stick profile from CSV text: rows `t_s,angle_deg` (seconds, degrees), with or
/// without that header line; blank lines and lines starting with `#` are skipped. Times must
/// be finite and increase; each error names the line. `origin` names the file in errors.
pub fn profile_from_csv(text: &str, origin: &str) -> Result<StickProfile> {
    let bad = |line: usize, what: String| {
        Error::InvalidProfile(format!("{}, line {line}: {what}", quote(origin)))
    };
    let mut points: Vec<(f64, f64)> = Vec::new();
    let mut seen_data = false;
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let row = raw.trim();
        if row.is_empty() || row.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = row.split(',').map(str::trim).collect();
        if !seen_data && fields.first().is_some_and(|f| f.parse::<f64>().is_err()) {
            seen_data = true;
            if fields != ["t_s", "angle_deg"] {
                return Err(bad(
                    line,
                    format!(
                        "header `{}` is not `t_s,angle_deg` (time in s, stick angle in degrees)",
                        quote(row)
                    ),
                ));
            }
            continue;
        }
        seen_data = true;
        if fields.len() != 2 {
            return Err(bad(
                line,
                format!("has {} fields; each row is t_s,angle_deg", fields.len()),
            ));
        }
        if points.len() == MAX_PROFILE_ROWS {
            return Err(bad(
                line,
                format!("more than {MAX_PROFILE_ROWS} rows, the most a drive can have"),
            ));
        }
        let number = |f: &str, what: &str| -> Result<f64> {
            match f.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                Ok(_) => Err(bad(line, format!("{what} {} is not finite", quote(f)))),
                Err(_) => Err(bad(line, format!("{what} '{}' is not a number", quote(f)))),
            }
        };
        let t = number(fields[0], "time")?;
        let angle = number(fields[1], "angle")?;
        if let Some(&(prev, _)) = points.last()
            && t <= prev
        {
            return Err(bad(
                line,
                format!(
                    "time {} s does not increase (the row before has {} s)",
                    Short(t),
                    Short(prev)
                ),
            ));
        }
        points.push((t, angle));
    }
    StickProfile::new(&points).map_err(|e| Error::InvalidProfile(format!("{}: {e}", quote(origin))))
}

/// [`profile_from_csv`] on a file, read like a scenario file (a regular file of at most
/// [`MAX_FILE_BYTES`]).
pub fn read_profile_csv(path: &Path) -> Result<StickProfile> {
    let text = read_bounded(path)?;
    profile_from_csv(&text, &path.display().to_string())
}

/// The start of `text`, sanitised, for an error message.
fn quote(text: &str) -> String {
    quote_up_to(text, QUOTE_CHARS)
}

/// [`quote`] with room for a parser's message (which names what it expected).
fn quote_long(text: &str) -> String {
    quote_up_to(text, 2 * QUOTE_CHARS)
}

fn quote_up_to(text: &str, n: usize) -> String {
    let mut q: String = sanitize(text).chars().take(n).collect();
    if text.chars().nth(n).is_some() {
        q.push('…');
    }
    q
}

/// Read a scenario file, refusing what is not a regular file of at most [`MAX_FILE_BYTES`].
pub(crate) fn read_bounded(path: &Path) -> Result<String> {
    read_bounded_limit(path, MAX_FILE_BYTES, "scenario file")
}

/// Read a text file (a `what`, for the messages), refusing what is not a regular file of at
/// most `limit` bytes, through a bounded reader.
pub(crate) fn read_bounded_limit(path: &Path, limit: u64, what: &str) -> Result<String> {
    let io = |source| Error::Io {
        path: path.into(),
        source,
    };
    let refuse = |msg: String| Error::ScenarioFile {
        path: path.display().to_string(),
        message: msg,
    };
    let mib = limit >> 20;
    // Checked before opening: opening a FIFO blocks until someone writes to it.
    let meta = std::fs::metadata(path).map_err(io)?;
    if meta.is_dir() {
        return Err(refuse(format!("is a directory, not a {what}")));
    }
    if !meta.is_file() {
        return Err(refuse(format!(
            "is not a regular file (a FIFO, device or socket); give a {}",
            if what == "scenario file" {
                "TOML file"
            } else {
                what
            }
        )));
    }
    if meta.len() > limit {
        return Err(refuse(format!(
            "is {} bytes, more than the {limit} ({mib} MiB) a {what} may have",
            meta.len()
        )));
    }
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    file.take(limit + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(refuse(format!(
            "grew past {limit} bytes ({mib} MiB) while being read"
        )));
    }
    String::from_utf8(bytes).map_err(|e| {
        refuse(format!(
            "is not UTF-8 text (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        ))
    })
}

/// TOML errors come with a source excerpt over several lines. Keep one line: where (line and
/// column), the start of the offending source line (which names the key) and the message,
/// each quoted only up to [`QUOTE_CHARS`] characters so a huge line gives a short error.
fn describe_toml_error(err: &toml::de::Error, source: &str) -> String {
    let message = quote_long(err.message().trim());
    let Some(span) = err.span() else {
        return format!("TOML parse error: {message}");
    };
    let start = span.start.min(source.len());
    let start = (0..=start)
        .rev()
        .find(|&i| source.is_char_boundary(i))
        .unwrap_or(0);
    let line_start = source[..start].rfind('\n').map_or(0, |i| i + 1);
    let line = source[..line_start].bytes().filter(|&b| b == b'\n').count() + 1;
    let column = source[line_start..start].chars().count() + 1;
    let excerpt = source[line_start..]
        .lines()
        .next()
        .map(str::trim)
        .filter(|l| !l.is_empty());
    match excerpt {
        Some(text) => format!(
            "TOML parse error at line {line}, column {column}: `{}`: {message}",
            quote(text)
        ),
        None => format!("TOML parse error at line {line}, column {column}: {message}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_round_trip_through_toml() {
        for name in BUILTIN_NAMES {
            let s = Scenario::builtin(name).unwrap();
            let back = Scenario::from_toml_str(&s.to_toml()).unwrap();
            assert_eq!(back, s, "{}", s.to_toml());
        }
    }

    #[test]
    fn extreme_numbers_print_short_and_round_trip() {
        let text = "name = \"x\\u0007y\"\nt_end = 1.5e-5\n[parameters]\nmass = 1e-200\ndelta = 5e-7\n[profile]\npoints = [[-0.0, 0.0], [1e-5, 1e-30], [2e-5, -5e-324]]\n";
        let s = Scenario::from_toml_str(text).unwrap();
        assert_eq!(s.name, "x\u{FFFD}y");
        let shown = s.to_toml();
        for needle in [
            "mass = 1e-200",
            "t_end = 1.5e-5",
            "[1e-5, 1e-30]",
            "-5e-324]",
            "capacity_ah = 180.0",
        ] {
            assert!(shown.contains(needle), "{needle} in {shown}");
        }
        assert!(shown.lines().all(|l| l.len() < 200), "{shown}");
        assert_eq!(Scenario::from_toml_str(&shown).unwrap(), s);
    }

    #[test]
    fn toml_errors_quote_only_the_start_of_a_long_line() {
        let text = format!("[parameters]\nmass = \"{}\"\n", "9".repeat(100_000));
        let err = Scenario::from_toml_str(&text).unwrap_err().to_string();
        assert!(err.len() < 300, "{} characters", err.len());
        assert!(err.contains("line 2") && err.contains("mass"), "{err}");
    }

    #[test]
    fn t_end_must_leave_a_step_after_its_breakpoint() {
        for (t_end, ok) in [
            (2.0000000000000004, false),
            (1e-300, false),
            (2.0, true),
            (2.5, true),
        ] {
            let r = Scenario::from_toml_str(&format!("t_end = {t_end:e}\n"));
            assert_eq!(r.is_ok(), ok, "t_end = {t_end}: {r:?}");
        }
    }

    #[test]
    fn omitted_keys_take_defaults_and_unknown_keys_fail() {
        let s = Scenario::from_toml_str("cutoff = \"non-positive\"\n[parameters]\ndelta = 0.01\n")
            .unwrap();
        assert_eq!(s.params.delta, 0.01);
        assert_eq!(s.params.mass, 200.0);
        assert_eq!(s.variants.cutoff, Cutoff::NonPositive);
        assert_eq!(s.profile, StickProfile::seed());
        let err = Scenario::from_toml_str("[parameters]\nmas = 100.0\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("mas"), "{err}");
        let err = Scenario::from_toml_str("colour = 1\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("colour"), "{err}");
        assert!(!err.contains('\n'), "one line: {err}");
    }
}
