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
//! The elements of MODEL.md §8.4–8.7 are off unless the file switches them on:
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

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::{
    Battery, BatteryTable, BrakeFriction, BatteryVoltage, CurrentLimit, Cutoff, Elements, Params,
    RcPair, RoadLoad, StickProfile, Thevenin, Variants,
};

/// A complete, validated description of one drive.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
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
    /// Road load, battery model, current limit, brake friction (MODEL.md §8.4–8.7).
    pub elements: Elements,
}

/// The TOML form of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    #[serde(default, skip_serializing_if = "Option::is_none")]
    t_end: Option<f64>,
    #[serde(default, skip_serializing_if = "is_saturated")]
    brake_friction: BrakeFriction,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    current_limit: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    regen_current_limit: Option<f64>,
    #[serde(default)]
    parameters: Params,
    #[serde(default)]
    profile: Option<ProfileTable>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    road_load: Option<RoadLoad>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    battery: Option<BatteryTable>,
}

fn is_saturated(b: &BrakeFriction) -> bool {
    *b == BrakeFriction::Saturated
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// The case study as printed: the default drive, battery voltage `seed`, cutoff `zero`.
    pub fn seed() -> Self {
        Scenario {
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

    /// The fixed model: consistent battery voltage, battery cut off wherever θ ≤ 0.
    pub fn full_stop() -> Self {
        Scenario {
            name: "full-stop".into(),
            description:
                "the fixes: consistent battery voltage, battery cut off wherever theta <= 0".into(),
            variants: Variants {
                battery_voltage: BatteryVoltage::Consistent,
                cutoff: Cutoff::NonPositive,
            },
            ..Scenario::seed()
        }
    }

    /// The seed drive as a vehicle: `full-stop`'s fixes and all four elements of MODEL.md
    /// §8.4–8.7 at plausible values (MODEL.md §10.1 gives their sources): road load with
    /// C_rr 0.015 and C_dA 0.6 m²; a 13s NMC pack (the built-in OCV table) at 45 % SOC, 48.1 V,
    /// with R0 2.9 mΩ and one RC pair of 4.3 mΩ, 7000 F (τ = 30 s); the controller limited to
    /// 16 A both ways, the motor's maximum-power current; stick–slip brakes.
    pub fn realistic() -> Self {
        let ocv = crate::model::OcvTable::builtin("nmc-13s", crate::model::Interpolation::Pchip)
            .expect("the built-in OCV table is valid");
        Scenario {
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
            ..Scenario::full_stop()
        }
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

    /// A built-in name, or else a TOML file path.
    pub fn load(name_or_path: &str) -> Result<Self> {
        if let Some(s) = Scenario::builtin(name_or_path) {
            return Ok(s);
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            return Err(Error::UnknownScenario(name_or_path.into()));
        }
        Scenario::from_file(path)
    }

    /// Read and validate a TOML scenario file.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.into(),
            source,
        })?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        Scenario::parse(&text, &path.display().to_string(), &stem)
    }

    /// Parse and validate a TOML scenario.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        Scenario::parse(text, "<scenario>", "custom")
    }

    fn parse(text: &str, origin: &str, default_name: &str) -> Result<Self> {
        let file: ScenarioFile = toml::from_str(text).map_err(|e| Error::ScenarioFile {
            path: origin.into(),
            message: describe_toml_error(&e, text),
        })?;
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
        let cycles = u32::try_from(file.cycles)
            .ok()
            .filter(|c| *c >= 1)
            .ok_or_else(|| Error::invalid("cycles", file.cycles, "must be a whole number >= 1"))?;
        let scenario = Scenario {
            name: file.name.unwrap_or_else(|| default_name.to_string()),
            description: file.description.unwrap_or_default(),
            params: file.parameters,
            variants: Variants {
                battery_voltage: file.battery_voltage,
                cutoff: file.cutoff,
            },
            profile,
            cycles,
            t_end: file.t_end,
            elements,
        };
        scenario.validate()?;
        Ok(scenario)
    }

    /// Check parameters, the repeated profile and the horizon.
    pub fn validate(&self) -> Result<()> {
        self.params.validate()?;
        self.elements.validate()?;
        let profile = self.drive_profile()?;
        if let Some(t_end) = self.t_end {
            if !t_end.is_finite() {
                return Err(Error::invalid("t_end", t_end, "must be a finite number"));
            }
            if t_end <= profile.start() || t_end > profile.end() {
                return Err(Error::invalid(
                    "t_end",
                    t_end,
                    format!(
                        "must lie in ({}, {}], the profile's span",
                        profile.start(),
                        profile.end()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The profile over the whole drive (repeated `cycles` times).
    pub fn drive_profile(&self) -> Result<StickProfile> {
        self.profile.repeated(self.cycles)
    }

    /// Start and end of the horizon.
    pub fn horizon(&self) -> Result<(f64, f64)> {
        let p = self.drive_profile()?;
        Ok((p.start(), self.t_end.unwrap_or(p.end())))
    }

    /// The scenario as TOML that [`Scenario::from_toml_str`] reads back to an equal scenario.
    pub fn to_toml(&self) -> String {
        let file = ScenarioFile {
            name: Some(self.name.clone()),
            description: Some(self.description.clone()),
            battery_voltage: self.variants.battery_voltage,
            cutoff: self.variants.cutoff,
            cycles: i64::from(self.cycles),
            t_end: self.t_end,
            brake_friction: self.elements.brake_friction,
            current_limit: self.elements.current_limit.traction,
            regen_current_limit: self.elements.current_limit.regen,
            parameters: self.params.clone(),
            profile: Some(ProfileTable {
                points: self.profile.points().map(|(t, a)| vec![t, a]).collect(),
            }),
            road_load: self.elements.road_load,
            battery: match self.elements.battery {
                Battery::Capacitor => None,
                ref b => Some(BatteryTable::from_battery(b)),
            },
        };
        toml::to_string(&file).unwrap_or_else(|e| format!("# cannot serialise scenario: {e}\n"))
    }
}

/// TOML errors come with a source excerpt over several lines. Keep one line: the parser's
/// first line (which gives line and column), the offending source line (which names the key)
/// and the message.
fn describe_toml_error(err: &toml::de::Error, source: &str) -> String {
    let full = err.to_string();
    let head = full
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("malformed TOML");
    let message = err.message().trim();
    let excerpt = err
        .span()
        .and_then(|span| {
            let start = source[..span.start.min(source.len())]
                .rfind('\n')
                .map_or(0, |i| i + 1);
            source[start..].lines().next()
        })
        .map(str::trim)
        .filter(|l| !l.is_empty());
    match excerpt {
        Some(line) => format!("{head}: `{line}`: {message}"),
        None => format!("{head}: {message}"),
    }
    .replace('\n', " ")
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
