//! Scenarios from the command line: a built-in, a file or stdin, then `--profile`, `--set`
//! and the flags, each change remembered for the reports.

use std::path::PathBuf;

use evsim::report::Short;
use evsim::scenario::{Scenario, is_file_name, read_profile_csv};
use evsim::scenario_keys::{ScenarioForm, parse_assignment};

use super::Failure;
use super::args::ScenarioChanges;

/// A scenario with the changes made to it and the files it was read from.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The validated scenario.
    pub scenario: Scenario,
    /// Each change as `KEY=VALUE` (`profile=FILE` for --profile), in the order applied.
    pub overrides: Vec<String>,
    /// The scenario file and the profile file, which no output may overwrite.
    pub inputs: Vec<PathBuf>,
}

impl Loaded {
    /// The scenario's name with its overrides, for titles and labels.
    pub fn described(&self) -> String {
        if self.overrides.is_empty() {
            self.scenario.name.clone()
        } else {
            format!("{} ({})", self.scenario.name, self.overrides.join(", "))
        }
    }
}

/// Reads stdin at most once per command.
#[derive(Debug, Default)]
pub struct Stdin {
    used: bool,
}

/// The base scenario named by `name`: `-` is stdin, a file name a file, else a built-in.
fn base(name: &str, stdin: &mut Stdin) -> Result<(Scenario, Option<PathBuf>), Failure> {
    if name == "-" {
        if stdin.used {
            return Err(Failure::input(
                "--scenario - is given twice: standard input can be read once",
            ));
        }
        stdin.used = true;
        let s = Scenario::from_reader(std::io::stdin().lock(), "stdin")?;
        return Ok((s, None));
    }
    let file = is_file_name(name).then(|| PathBuf::from(name));
    Ok((Scenario::load(name)?, file))
}

/// Load `name` and apply `changes`: --profile, then every --set, then the flags; a flag and
/// a --set of the same key is an error (which one was meant is not for evsim to guess).
pub fn load(name: &str, changes: &ScenarioChanges, stdin: &mut Stdin) -> Result<Loaded, Failure> {
    let (mut scenario, file) = base(name, stdin)?;
    let mut overrides = Vec::new();
    let mut inputs: Vec<PathBuf> = file.into_iter().collect();
    if let Some(path) = &changes.profile {
        let profile = read_profile_csv(path)?;
        scenario = scenario.with(|s| s.profile = profile)?;
        overrides.push(format!("profile={}", path.display()));
        inputs.push(path.clone());
    }
    let mut assignments = Vec::new();
    for text in &changes.set {
        let (key, value) = parse_assignment(text)?;
        if key == "profile.points" && changes.profile.is_some() {
            return Err(Failure::input(
                "--profile and --set profile.points both give the profile; give one",
            ));
        }
        overrides.push(format!("{key}={value}"));
        assignments.push((key, value));
    }
    let flags: [(&str, &str, Option<toml::Value>); 4] = [
        (
            "--delta",
            "parameters.delta",
            changes.delta.map(toml::Value::Float),
        ),
        (
            "--battery-voltage",
            "battery_voltage",
            changes
                .battery_voltage
                .map(|v| evsim::model::BatteryVoltage::from(v).to_string().into()),
        ),
        (
            "--cutoff",
            "cutoff",
            changes
                .cutoff
                .map(|c| evsim::model::Cutoff::from(c).to_string().into()),
        ),
        (
            "--cycles",
            "cycles",
            changes.cycles.map(|n| toml::Value::Integer(n.into())),
        ),
    ];
    for (flag, key, value) in flags {
        let Some(value) = value else { continue };
        if assignments.iter().any(|(k, _)| k == key) {
            return Err(Failure::input(format!(
                "{flag} and --set {key} both set {key}; give one"
            )));
        }
        overrides.push(match &value {
            toml::Value::Float(x) => format!("{key}={}", Short(*x)),
            other => format!("{key}={other}"),
        });
        assignments.push((key.to_string(), value));
    }
    if !assignments.is_empty() {
        scenario =
            ScenarioForm::new(&scenario)?.with(assignments.iter().map(|(k, v)| (k.as_str(), v)))?;
    }
    Ok(Loaded {
        scenario,
        overrides,
        inputs,
    })
}

/// Split a `--run` value into words as a shell would: whitespace separates, '…' and "…"
/// quote (no escapes inside '…'; \" and \\ inside "…").
pub fn split_words(text: &str) -> Result<Vec<String>, Failure> {
    let mut words = Vec::new();
    let mut word = String::new();
    let mut in_word = false;
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        match c {
            c if c.is_whitespace() => {
                if in_word {
                    words.push(std::mem::take(&mut word));
                    in_word = false;
                }
            }
            '\'' | '"' => {
                in_word = true;
                let quote = c;
                loop {
                    match chars.next() {
                        None => {
                            return Err(Failure::input(format!(
                                "--run '{}': a {quote} is not closed",
                                evsim::scenario::sanitize(text)
                            )));
                        }
                        Some(q) if q == quote => break,
                        Some('\\') if quote == '"' => match chars.next() {
                            Some(e @ ('"' | '\\')) => word.push(e),
                            Some(e) => {
                                word.push('\\');
                                word.push(e);
                            }
                            None => word.push('\\'),
                        },
                        Some(ch) => word.push(ch),
                    }
                }
            }
            c => {
                in_word = true;
                word.push(c);
            }
        }
    }
    if in_word {
        words.push(word);
    }
    Ok(words)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_values_split_like_a_shell() {
        let w = split_words(r#"seed --set 'profile.points=[[0, 0], [1, 2]]' --set "name=a \"b\"""#)
            .unwrap();
        assert_eq!(
            w,
            [
                "seed",
                "--set",
                "profile.points=[[0, 0], [1, 2]]",
                "--set",
                "name=a \"b\""
            ]
        );
        assert!(split_words("seed 'open").is_err());
        assert_eq!(split_words("  ").unwrap(), Vec::<String>::new());
    }
}
