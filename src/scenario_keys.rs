//! Scenario keys: any key of a scenario's TOML form, set by its dotted name
//! (`parameters.mass`, `battery_voltage`, `cycles`, `t_end`, `profile.points`), one at a time
//! or from `KEY=VALUE` strings.
//!
//! A key is set on the TOML form and the scenario is rebuilt from it with
//! [`Scenario::from_toml_str`], so a value set here is checked exactly as it would be in a
//! file. [`ScenarioForm`] keeps the form of a base scenario for setting keys on it many times
//! (a sweep's runs).
//!
//! ```
//! use evsim::scenario::Scenario;
//! use evsim::scenario_keys::{parse_assignment, set_key};
//!
//! let (key, value) = parse_assignment("parameters.mass=250")?;
//! let heavier = set_key(&Scenario::seed(), &key, value)?;
//! assert_eq!(heavier.params.mass, 250.0);
//!
//! let err = set_key(&Scenario::seed(), "parameters.mas", 1.0.into()).unwrap_err();
//! assert!(err.to_string().contains("parameters.mass"));   // the valid keys are listed
//! # Ok::<(), evsim::Error>(())
//! ```

use crate::error::{Error, Result};
use crate::scenario::Scenario;

/// What a key's value is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyKind {
    /// A number (an integer is taken as the same number).
    Float,
    /// A whole number.
    Integer,
    /// A string (names, variants).
    Text,
    /// An array (the profile's points, RC pairs).
    Array,
    /// A name or an array (an OCV table: a built-in name or `[[soc, volts], ...]`).
    TextOrArray,
}

/// Every settable key, in the order of a scenario file, with its kind and its SI unit (as
/// the CSV headers write units; `None` for names, variants, counts and ratios).
const KEYS: [(&str, KeyKind, Option<&str>); 33] = [
    ("name", KeyKind::Text, None),
    ("description", KeyKind::Text, None),
    ("battery_voltage", KeyKind::Text, None),
    ("cutoff", KeyKind::Text, None),
    ("cycles", KeyKind::Integer, None),
    ("t_end", KeyKind::Float, Some("s")),
    ("brake_friction", KeyKind::Text, None),
    ("current_limit", KeyKind::Float, Some("A")),
    ("regen_current_limit", KeyKind::Float, Some("A")),
    ("parameters.capacity_ah", KeyKind::Float, Some("A*h")),
    ("parameters.nominal_voltage", KeyKind::Float, Some("V")),
    ("parameters.battery_resistance", KeyKind::Float, Some("Ohm")),
    (
        "parameters.armature_resistance",
        KeyKind::Float,
        Some("Ohm"),
    ),
    ("parameters.torque_constant", KeyKind::Float, Some("N*m/A")),
    ("parameters.viscous_friction", KeyKind::Float, Some("N*m*s")),
    ("parameters.mass", KeyKind::Float, Some("kg")),
    ("parameters.tire_radius", KeyKind::Float, Some("m")),
    ("parameters.ratio_min", KeyKind::Float, None),
    ("parameters.ratio_max", KeyKind::Float, None),
    ("parameters.brake_torque", KeyKind::Float, Some("N*m")),
    ("parameters.delta", KeyKind::Float, Some("rad/s")),
    ("road_load.rolling_coefficient", KeyKind::Float, None),
    ("road_load.drag_area", KeyKind::Float, Some("m^2")),
    ("road_load.air_density", KeyKind::Float, Some("kg/m^3")),
    ("road_load.grade", KeyKind::Float, Some("rad")),
    ("road_load.rolling_delta", KeyKind::Float, Some("m/s")),
    ("road_load.gravity", KeyKind::Float, Some("m/s^2")),
    ("battery.model", KeyKind::Text, None),
    ("battery.ocv", KeyKind::TextOrArray, None),
    ("battery.interpolation", KeyKind::Text, None),
    ("battery.r0", KeyKind::Float, Some("Ohm")),
    ("battery.rc", KeyKind::Array, None),
    ("battery.initial_soc", KeyKind::Float, None),
];

/// The profile's points: the one array key, listed after the rest.
const PROFILE_POINTS: (&str, KeyKind, Option<&str>) = ("profile.points", KeyKind::Array, None);

fn lookup(key: &str) -> Option<(&'static str, KeyKind, Option<&'static str>)> {
    KEYS.iter()
        .chain(std::iter::once(&PROFILE_POINTS))
        .find(|(k, _, _)| *k == key)
        .copied()
}

/// Every key that [`set_key`] accepts, in the order of a scenario file.
pub fn valid_keys() -> impl Iterator<Item = &'static str> {
    KEYS.iter()
        .chain(std::iter::once(&PROFILE_POINTS))
        .map(|(k, _, _)| *k)
}

/// The kind of a key's value, or `None` for an unknown key.
pub fn kind(key: &str) -> Option<KeyKind> {
    lookup(key).map(|(_, kind, _)| kind)
}

/// The SI unit of a key's value (`"kg"` for `parameters.mass`), if it has one.
pub fn unit(key: &str) -> Option<&'static str> {
    lookup(key).and_then(|(_, _, unit)| unit)
}

/// What a key means, with its unit, as `evsim scenario show` comments it.
pub fn meaning(key: &str) -> Option<&'static str> {
    Some(match key {
        "name" => "name in reports",
        "description" => "one line on what the scenario shows",
        "battery_voltage" => "\"seed\" (e1 = q1/C_b, as printed) or \"consistent\" (q_batt/C_b)",
        "cutoff" => "battery cut off where theta = 0 (\"zero\") or theta <= 0 (\"non-positive\")",
        "cycles" => "the profile played back to back this many times",
        "t_end" => "s, end of the horizon (default: the end of the repeated profile)",
        "brake_friction" => "\"saturated\" (the case study's law) or \"stick-slip\"",
        "current_limit" => "A, traction limit of the armature current (leave out: none)",
        "regen_current_limit" => "A, regenerative limit of the armature current (leave out: none)",
        "parameters.capacity_ah" => "A*h, battery capacity Q",
        "parameters.nominal_voltage" => "V, battery voltage when full V_n",
        "parameters.battery_resistance" => "Ohm, battery internal resistance R_b",
        "parameters.armature_resistance" => "Ohm, motor armature resistance R_A",
        "parameters.torque_constant" => "N*m/A, motor constant alpha (= V*s/rad)",
        "parameters.viscous_friction" => "N*m*s, viscous friction b of each axle",
        "parameters.mass" => "kg, vehicle mass M",
        "parameters.tire_radius" => "m, tire radius r_t",
        "parameters.ratio_min" => "1, smallest CVT ratio m_min (wheel speed / motor speed)",
        "parameters.ratio_max" => "1, largest CVT ratio m_max",
        "parameters.brake_torque" => "N*m, brake torque T_b outside the saturation band",
        "parameters.delta" => "rad/s, saturation width delta of the brake law in wheel speed",
        "profile.points" => "[t (s), stick angle theta (deg, -45 to 45)] rows, times increasing",
        "road_load.rolling_coefficient" => "1, rolling resistance C_rr",
        "road_load.drag_area" => "m^2, drag area C_d*A",
        "road_load.air_density" => "kg/m^3, air density rho",
        "road_load.grade" => "rad, road angle, positive uphill",
        "road_load.rolling_delta" => "m/s, smoothing width of rolling resistance around v = 0",
        "road_load.gravity" => "m/s^2, g",
        "battery.model" => "\"capacitor\" (the case study's C element) or \"thevenin\"",
        "battery.ocv" => "a built-in OCV table's name, or [[soc, volts], ...] rows",
        "battery.interpolation" => "\"linear\" or \"pchip\" between the OCV rows",
        "battery.r0" => "Ohm, series resistance R0 (default: battery_resistance)",
        "battery.rc" => "[[R (Ohm), C (F)], ...] RC pairs, one or two",
        "battery.initial_soc" => "1, state of charge at t = 0",
        _ => return None,
    })
}

/// An unknown key: the error names it and lists the valid ones.
fn unknown_key(key: &str) -> Error {
    unknown_key_among(key, &[])
}

/// The error for a key that is neither a scenario key nor one of `extra` (other keys the
/// caller accepts, listed first): the nearest key first, since the full list can be longer
/// than an error line may be.
pub fn unknown_key_among(key: &str, extra: &[&'static str]) -> Error {
    let keys: Vec<&str> = extra.iter().copied().chain(valid_keys()).collect();
    // A leaf without its section (`mass` for `parameters.mass`) first, else the nearest typo.
    let leaf = format!(".{key}");
    let nearest = keys.iter().find(|k| k.ends_with(&leaf)).or_else(|| {
        keys.iter()
            .min_by_key(|k| edit_distance(key, k))
            .filter(|k| edit_distance(key, k) <= key.len().max(3) / 3)
    });
    let hint = nearest
        .map(|k| format!("did you mean {k}? "))
        .unwrap_or_default();
    Error::invalid(
        "scenario key",
        key,
        format!("no such key; {hint}the keys are {}", keys.join(", ")),
    )
}

/// Levenshtein distance, for suggesting the key a typo meant.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let substitute = diagonal + usize::from(ca != *cb);
            diagonal = row[j + 1];
            row[j + 1] = substitute.min(row[j] + 1).min(row[j + 1] + 1);
        }
    }
    row[b.len()]
}

/// `value` as the key's kind wants it: integers widen to floats, anything else that does
/// not fit is an error naming the key.
fn coerce(key: &str, kind: KeyKind, value: toml::Value) -> Result<toml::Value> {
    use toml::Value as V;
    let wanted = match kind {
        KeyKind::Float => "a number",
        KeyKind::Integer => "a whole number",
        KeyKind::Text => "a string",
        KeyKind::Array => "an array",
        KeyKind::TextOrArray => "a name or an array",
    };
    match (kind, value) {
        (KeyKind::Float, V::Integer(i)) => Ok(V::Float(i as f64)),
        (KeyKind::Float, v @ V::Float(_))
        | (KeyKind::Integer, v @ V::Integer(_))
        | (KeyKind::Text, v @ V::String(_))
        | (KeyKind::Array, v @ V::Array(_))
        | (KeyKind::TextOrArray, v @ (V::String(_) | V::Array(_))) => Ok(v),
        (_, v) => Err(Error::invalid(key, &v, format!("must be {wanted}"))),
    }
}

/// The TOML form of a scenario, to set keys on and rebuild from.
#[derive(Debug, Clone)]
pub struct ScenarioForm {
    table: toml::Table,
}

impl ScenarioForm {
    /// The form of `scenario`.
    pub fn new(scenario: &Scenario) -> Result<Self> {
        let text = scenario.to_toml();
        let table = toml::from_str(&text).map_err(|e| Error::ScenarioFile {
            path: "<scenario>".into(),
            message: e.message().to_string(),
        })?;
        Ok(ScenarioForm { table })
    }

    /// The scenario with every `(key, value)` set, validated as a file would be. Errors name
    /// the key (and, for an unknown key, list the valid ones).
    pub fn with<'a>(
        &self,
        assignments: impl IntoIterator<Item = (&'a str, &'a toml::Value)>,
    ) -> Result<Scenario> {
        let (table, set) = self.assigned(assignments)?;
        Scenario::from_toml_table(table).map_err(|e| explain(e, &set))
    }

    /// The form's table with every `(key, value)` set, and the keys set.
    fn assigned<'a>(
        &self,
        assignments: impl IntoIterator<Item = (&'a str, &'a toml::Value)>,
    ) -> Result<(toml::Table, Vec<&'static str>)> {
        let mut table = self.table.clone();
        let mut set: Vec<&str> = Vec::new();
        for (key, value) in assignments {
            let (name, kind, _) = lookup(key).ok_or_else(|| unknown_key(key))?;
            let value = coerce(name, kind, value.clone())?;
            match name.split_once('.') {
                None => {
                    table.insert(name.into(), value);
                }
                Some((section, leaf)) => {
                    let entry = table
                        .entry(section)
                        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                    match entry {
                        toml::Value::Table(t) => {
                            t.insert(leaf.into(), value);
                        }
                        other => {
                            *other =
                                toml::Value::Table([(leaf.into(), value)].into_iter().collect())
                        }
                    }
                }
            }
            set.push(name);
        }
        Ok((table, set))
    }
}

/// A parse error of the rebuilt form names a line of a file nobody wrote: keep the parser's
/// message and name the key instead.
fn explain(error: Error, keys: &[&str]) -> Error {
    match error {
        Error::ScenarioFile { message, .. } => {
            // describe_toml_error's form: "<where>: `<source line>`: <message>".
            let (line, reason) = match message.split_once("`: ") {
                Some((head, reason)) => (head.rsplit_once('`').map(|(_, l)| l), reason),
                None => (None, message.as_str()),
            };
            let name = line
                .and_then(|l| {
                    let leaf = l.split('=').next()?.trim();
                    keys.iter()
                        .find(|k| k.rsplit('.').next() == Some(leaf))
                        .copied()
                })
                .map(str::to_string)
                .unwrap_or_else(|| keys.join(", "));
            let value = line
                .and_then(|l| l.split_once('=').map(|(_, v)| v.trim().to_string()))
                .unwrap_or_default();
            Error::invalid(name, value, reason.trim())
        }
        other => other,
    }
}

/// `scenario` with `key` set to `value`, validated as a file would be.
pub fn set_key(scenario: &Scenario, key: &str, value: toml::Value) -> Result<Scenario> {
    ScenarioForm::new(scenario)?.with([(key, &value)])
}

/// Split `KEY=VALUE` (as `--set` takes it): the value is read as a TOML value (`250`,
/// `1e-3`, `"consistent"`, `[[0.0, 0.0], [10.0, 45.0]]`), and a bare word that is not one
/// (`consistent`) as a string. The key is checked against [`valid_keys`].
pub fn parse_assignment(text: &str) -> Result<(String, toml::Value)> {
    let (key, value) = text
        .split_once('=')
        .ok_or_else(|| Error::invalid("assignment", text, "must be KEY=VALUE"))?;
    let key = key.trim();
    if lookup(key).is_none() {
        return Err(unknown_key(key));
    }
    let value = value.trim();
    if value.is_empty() {
        return Err(Error::invalid(key, "(empty)", "needs a value after '='"));
    }
    if value.contains(['\n', '\r']) {
        return Err(Error::invalid(
            key,
            value.escape_debug(),
            "must be one line",
        ));
    }
    Ok((key.to_string(), parse_value(value)))
}

/// A TOML value, or else the text as a string.
fn parse_value(text: &str) -> toml::Value {
    toml::from_str::<toml::Table>(&format!("v = {text}"))
        .ok()
        .filter(|t| t.len() == 1)
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(text.to_string()))
}

/// The keys whose values differ between `base` and `changed`, as `key = value` (arrays as
/// `key changed`, names and descriptions left out), in the order of a scenario file: what a
/// figure's title lists as overrides.
pub fn changed_keys(base: &Scenario, changed: &Scenario) -> Vec<String> {
    let flat = |s: &Scenario| -> Vec<(String, toml::Value)> {
        let table: toml::Table = toml::from_str(&s.to_toml()).unwrap_or_default();
        let mut out = Vec::new();
        for (key, value) in table {
            match value {
                toml::Value::Table(inner) => {
                    out.extend(inner.into_iter().map(|(k, v)| (format!("{key}.{k}"), v)));
                }
                v => out.push((key, v)),
            }
        }
        out
    };
    let (a, b) = (flat(base), flat(changed));
    let value_of = |list: &[(String, toml::Value)], key: &str| {
        list.iter().find(|(k, _)| k == key).map(|(_, v)| v.clone())
    };
    let mut keys: Vec<&str> = valid_keys().collect();
    // Keys of the form a scenario file may add beyond the settable ones.
    for (k, _) in a.iter().chain(&b) {
        if !keys.contains(&k.as_str()) {
            keys.push(k);
        }
    }
    keys.into_iter()
        .filter(|k| !matches!(*k, "name" | "description"))
        .filter_map(|k| {
            let (old, new) = (value_of(&a, k), value_of(&b, k));
            if old == new {
                return None;
            }
            Some(match new {
                Some(toml::Value::Array(_)) => format!("{k} changed"),
                Some(v) => format!("{k} = {v}"),
                None => format!("{k} removed"),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{BatteryVoltage, Params};

    /// A sweep builds each run from the form's table; a file is parsed from text. The two
    /// must make the same scenario, bit for bit, for every kind of key.
    #[test]
    fn a_table_makes_the_scenario_its_text_makes() {
        use toml::Value as V;
        let cases: Vec<Vec<(&str, V)>> = vec![
            vec![],
            vec![
                ("parameters.mass", V::Float(187.123_456_789_012_35)),
                ("parameters.capacity_ah", V::Integer(130)),
                ("parameters.brake_torque", V::Float(1.0 / 3.0)),
                ("parameters.delta", V::Float(3.2e-4)),
            ],
            vec![
                ("cycles", V::Integer(3)),
                ("cutoff", V::String("non-positive".into())),
            ],
            vec![
                ("name", V::String("a \"quoted\" name".into())),
                ("t_end", V::Float(9.75)),
            ],
        ];
        for base in [Scenario::seed(), Scenario::full_stop()] {
            let form = ScenarioForm::new(&base).unwrap();
            for case in &cases {
                let (table, _) = form.assigned(case.iter().map(|(k, v)| (*k, v))).unwrap();
                let text = toml::to_string(&table).unwrap();
                let from_text = Scenario::from_toml_str(&text).unwrap();
                let from_table = Scenario::from_toml_table(table).unwrap();
                assert_eq!(from_table, from_text, "{case:?}");
                let with = form.with(case.iter().map(|(k, v)| (*k, v))).unwrap();
                assert_eq!(with, from_text, "{case:?}");
            }
        }
    }

    #[test]
    fn changed_keys_name_what_was_set() {
        let base = Scenario::seed();
        assert!(changed_keys(&base, &base).is_empty());
        let changed = set_key(&base, "parameters.delta", 0.02.into())
            .and_then(|s| set_key(&s, "cutoff", "non-positive".into()))
            .and_then(|s| set_key(&s, "name", "other".into()))
            .unwrap();
        assert_eq!(
            changed_keys(&base, &changed),
            ["cutoff = \"non-positive\"", "parameters.delta = 0.02"]
        );
    }

    #[test]
    fn every_key_of_a_scenario_file_is_settable() {
        // The keys of the TOML forms of the built-ins (and t_end, which they omit) are exactly
        // the list: `realistic` switches every element on, so its form has every key.
        let mut found = vec!["t_end".to_string()];
        for scenario in [Scenario::seed(), Scenario::realistic()] {
            let table: toml::Table = toml::from_str(&scenario.to_toml()).unwrap();
            for (k, v) in &table {
                match v {
                    toml::Value::Table(t) => {
                        found.extend(t.keys().map(|leaf| format!("{k}.{leaf}")))
                    }
                    _ => found.push(k.clone()),
                }
            }
        }
        found.sort();
        found.dedup();
        let mut listed: Vec<String> = valid_keys().map(String::from).collect();
        listed.sort();
        assert_eq!(found, listed);
    }

    #[test]
    fn every_key_has_a_meaning_that_names_its_unit() {
        for key in valid_keys() {
            let m = meaning(key).unwrap_or_else(|| panic!("{key} has no meaning"));
            if let Some(u) = unit(key) {
                assert!(
                    m.starts_with(&format!("{u},")),
                    "{key}: {m} should start with {u}"
                );
            }
        }
    }

    #[test]
    fn every_physical_parameter_has_its_unit() {
        for key in
            valid_keys().filter(|k| k.starts_with("parameters.") || k.starts_with("road_load."))
        {
            let leaf = key.split_once('.').unwrap().1;
            let dimensionless = leaf.starts_with("ratio_") || leaf == "rolling_coefficient";
            assert_eq!(unit(key).is_none(), dimensionless, "{key}");
        }
    }

    #[test]
    fn keys_set_each_part_of_a_scenario() {
        let seed = Scenario::seed();
        let s = set_key(&seed, "parameters.mass", toml::Value::Integer(250)).unwrap();
        assert_eq!(
            s.params,
            Params {
                mass: 250.0,
                ..Params::default()
            }
        );
        let s = set_key(&seed, "battery_voltage", "consistent".into()).unwrap();
        assert_eq!(s.variants.battery_voltage, BatteryVoltage::Consistent);
        let s = set_key(&seed, "cycles", 3.into()).unwrap();
        assert_eq!(s.cycles, 3);
        let s = set_key(&seed, "t_end", 30.0.into()).unwrap();
        assert_eq!(s.t_end, Some(30.0));
        assert_eq!(s.horizon(), (0.0, 30.0));
        let (k, v) = parse_assignment("profile.points = [[0.0, 0.0], [10.0, 45.0]]").unwrap();
        let s = set_key(&seed, &k, v).unwrap();
        assert_eq!(
            s.profile.points().collect::<Vec<_>>(),
            [(0.0, 0.0), (10.0, 45.0)]
        );
        // The elements: a section the base lacks is created with the rest at its defaults.
        let s = set_key(&seed, "road_load.grade", 0.05.into()).unwrap();
        assert_eq!(s.elements.road_load.unwrap().grade, 0.05);
        let s = set_key(&seed, "current_limit", 16.into()).unwrap();
        assert_eq!(s.elements.current_limit.traction, Some(16.0));
        let (k, v) = parse_assignment("battery.ocv=[[0.0, 40.0], [1.0, 54.0]]").unwrap();
        let s = ScenarioForm::new(&seed)
            .unwrap()
            .with([("battery.model", &"thevenin".into()), (k.as_str(), &v)])
            .unwrap();
        assert!(s.elements.battery.thevenin().is_some());
        // Everything else stays as it was.
        let s = set_key(&seed, "parameters.delta", 0.01.into()).unwrap();
        assert_eq!(
            s.with(|spec| spec.params = Params::default()).unwrap(),
            seed
        );
    }

    #[test]
    fn bad_keys_and_values_are_one_line_naming_the_key() {
        let seed = Scenario::seed();
        let cases: [(&str, toml::Value, &[&str]); 6] = [
            (
                "parameters.mas",
                1.0.into(),
                &["parameters.mas", "parameters.mass", "t_end"],
            ),
            ("parameters.mass", (-1.0).into(), &["mass", "> 0"]),
            (
                "parameters.mass",
                "heavy".into(),
                &["parameters.mass", "number"],
            ),
            ("cycles", 1.5.into(), &["cycles", "whole number"]),
            (
                "battery_voltage",
                "sideways".into(),
                &["battery_voltage", "sideways", "consistent"],
            ),
            ("t_end", 100.0.into(), &["t_end", "profile"]),
        ];
        for (key, value, needles) in cases {
            let err = set_key(&seed, key, value).unwrap_err().to_string();
            assert!(!err.contains('\n'), "{err}");
            for n in needles {
                assert!(err.contains(n), "{key}: {err:?} lacks {n:?}");
            }
        }
    }

    #[test]
    fn assignments_read_toml_values_and_bare_words() {
        use toml::Value as V;
        let cases = [
            ("parameters.mass=250", V::Integer(250)),
            ("parameters.delta = 1e-3", V::Float(1e-3)),
            ("battery_voltage=consistent", V::String("consistent".into())),
            ("cutoff=\"non-positive\"", V::String("non-positive".into())),
        ];
        for (text, want) in cases {
            assert_eq!(parse_assignment(text).unwrap().1, want, "{text}");
        }
        let err = parse_assignment("mass=1").unwrap_err().to_string();
        assert!(err.contains("did you mean parameters.mass?"), "{err}");
        for bad in ["parameters.mass", "mass=1", "parameters.mass=", "name=a\nb"] {
            let err = parse_assignment(bad).unwrap_err().to_string();
            assert!(!err.contains('\n'), "{err}");
        }
        // Text that is not one TOML value is one string, not a second key.
        let (_, v) = parse_assignment("name=1 x = 2").unwrap();
        assert_eq!(v, V::String("1 x = 2".into()));
    }
}
