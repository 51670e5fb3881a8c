//! The sweep spec: parsed, checked and expanded into a [`Plan`] that builds any run from its
//! id without storing the runs.

use std::path::Path;

use serde::Deserialize;

use crate::error::Error;
use crate::scenario::{Scenario, is_file_name};
use crate::scenario_keys::{self, KeyKind, ScenarioForm};
use crate::sim::SimOptions;

use super::SweepError;
use super::axis::{Scale, Spread, fnv1a};
use super::run::SUMMARY_OUTPUT_STEP;
use super::table::{ColumnKind, InputColumn, InputValue};

/// Most runs a sweep may have: each keeps a row (a few hundred bytes) until the table is
/// written.
pub const MAX_RUNS: u64 = 100_000_000;

/// How axes combine into runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Combine {
    /// Every combination of values (nested loops, the last axis fastest).
    #[default]
    Product,
    /// The k-th value of every axis together; all axes have the same count.
    Zip,
}

/// What an axis varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AxisTarget {
    /// A scenario key.
    Scenario,
    /// The backend.
    Solver,
    /// The relative tolerance.
    Rtol,
    /// The absolute tolerance.
    Atol,
}

/// One axis, expanded.
#[derive(Debug, Clone)]
pub struct Axis {
    /// The key it varies.
    pub key: String,
    /// What the key belongs to.
    pub target: AxisTarget,
    /// How the values were made.
    pub spread: Spread,
    /// The values, as set on the scenario.
    pub values: Vec<toml::Value>,
    /// The same values as written to the table.
    pub inputs: Vec<InputValue>,
}

/// A validated sweep: the base scenario and options, the axes, and how runs are numbered.
#[derive(Debug, Clone)]
pub struct Plan {
    spec: String,
    base: Scenario,
    form: ScenarioForm,
    options: SimOptions,
    axes: Vec<Axis>,
    combine: Combine,
    total: u64,
    fingerprint: u64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    #[serde(default = "seed")]
    scenario: String,
    #[serde(default)]
    combine: Combine,
    solver: Option<String>,
    rtol: Option<f64>,
    atol: Option<f64>,
    max_steps: Option<u64>,
    #[serde(default)]
    set: toml::Table,
    #[serde(default, rename = "axis")]
    axes: Vec<AxisFile>,
}

fn seed() -> String {
    "seed".into()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AxisFile {
    key: String,
    values: Option<Vec<toml::Value>>,
    linear: Option<RangeFile>,
    log: Option<RangeFile>,
    random: Option<SampleFile>,
    lhs: Option<SampleFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RangeFile {
    from: f64,
    to: f64,
    count: u64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SampleFile {
    from: f64,
    to: f64,
    count: u64,
    seed: u64,
    #[serde(default)]
    scale: Scale,
}

/// Dotted keys of a (nested) `[set]` table.
fn flatten(prefix: &str, table: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) => flatten(&key, t, out),
            v => out.push((key, v.clone())),
        }
    }
}

/// A TOML error on one line: where, and what.
fn one_line(err: &toml::de::Error) -> String {
    let full = err.to_string();
    let head = full.lines().next().unwrap_or("malformed TOML").trim();
    format!("{head}: {}", err.message().trim()).replace('\n', " ")
}

impl Plan {
    /// Read a spec file; a scenario file it names is found relative to the spec.
    pub fn from_file(path: &Path) -> Result<Plan, SweepError> {
        let text = std::fs::read_to_string(path).map_err(|e| SweepError::io(path, e))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Plan::parse(&text, &path.display().to_string(), dir)
    }

    /// Parse a spec; `origin` names it in errors, `dir` is where scenario files are looked
    /// for.
    pub fn parse(text: &str, origin: &str, dir: &Path) -> Result<Plan, SweepError> {
        let spec_error = |message: String| SweepError::Spec {
            path: origin.into(),
            message,
        };
        let file: SpecFile = toml::from_str(text).map_err(|e| spec_error(one_line(&e)))?;

        // The command line's naming rule: a name with a `/` or ending in `.toml` is a file
        // (relative to the spec), anything else a built-in.
        let base = if is_file_name(&file.scenario) {
            Scenario::from_file(&dir.join(&file.scenario))?
        } else {
            Scenario::load(&file.scenario)?
        };
        let mut fixed = Vec::new();
        flatten("", &file.set, &mut fixed);
        let base = ScenarioForm::new(&base)?.with(fixed.iter().map(|(k, v)| (k.as_str(), v)))?;
        let form = ScenarioForm::new(&base)?;

        let mut options = SimOptions {
            output_step: SUMMARY_OUTPUT_STEP,
            ..SimOptions::default()
        };
        if let Some(s) = &file.solver {
            options.solver = s.parse()?;
        }
        if let Some(r) = file.rtol {
            options.rtol = r;
        }
        options.atol = file.atol;
        if let Some(n) = file.max_steps {
            options.max_steps = Some(n);
        }
        check_options(&options)?;

        let mut axes = Vec::with_capacity(file.axes.len());
        for (k, a) in file.axes.into_iter().enumerate() {
            let key = a.key.clone();
            let axis = build_axis(a, &form, &options).map_err(|e| match e {
                SweepError::Input(Error::InvalidParameter {
                    name,
                    value,
                    reason,
                }) => Error::InvalidParameter {
                    name: format!("axis {} ({key}): {name}", k + 1),
                    value,
                    reason,
                }
                .into(),
                other => other,
            })?;
            if fixed.iter().any(|(f, _)| *f == axis.key) {
                return Err(spec_error(format!(
                    "{} is both in [set] and an axis",
                    axis.key
                )));
            }
            if axes.iter().any(|b: &Axis| b.key == axis.key) {
                return Err(spec_error(format!("two axes over {}", axis.key)));
            }
            axes.push(axis);
        }

        let total = match file.combine {
            Combine::Product => axes
                .iter()
                .try_fold(1u64, |n, a| n.checked_mul(a.values.len() as u64))
                .filter(|&n| n <= MAX_RUNS),
            Combine::Zip => {
                let n = axes.first().map_or(1, |a| a.values.len() as u64);
                if let Some(b) = axes.iter().find(|b| b.values.len() as u64 != n) {
                    return Err(spec_error(format!(
                        "combine = \"zip\" needs axes of one count: {} has {}, {} has {}",
                        axes[0].key,
                        n,
                        b.key,
                        b.values.len()
                    )));
                }
                Some(n).filter(|&n| n <= MAX_RUNS)
            }
        }
        .ok_or_else(|| spec_error(format!("more than {MAX_RUNS} runs")))?;

        let mut plan = Plan {
            spec: text.to_string(),
            base,
            form,
            options,
            axes,
            combine: file.combine,
            total,
            fingerprint: 0,
        };
        plan.fingerprint = fnv1a(plan.canonical().as_bytes());
        Ok(plan)
    }

    /// Everything that determines the runs, as text: the base scenario, the options, the
    /// combination and every axis value (not the spec's comments or layout).
    fn canonical(&self) -> String {
        use std::fmt::Write;
        let o = &self.options;
        let mut s = format!(
            "evsim {}\n{}\nsolver {} rtol {:?} atol {:?} max_steps {:?}\ncombine {:?}\n",
            env!("CARGO_PKG_VERSION"),
            self.base.to_toml(),
            o.solver,
            o.rtol,
            o.atol,
            o.max_steps,
            self.combine
        );
        for a in &self.axes {
            let _ = write!(s, "axis {}:", a.key);
            for v in &a.inputs {
                let _ = write!(s, " {v:?}");
            }
            s.push('\n');
        }
        s
    }

    /// The spec's text.
    pub fn spec(&self) -> &str {
        &self.spec
    }

    /// The base scenario (with `[set]` applied).
    pub fn base(&self) -> &Scenario {
        &self.base
    }

    /// The options every run starts from.
    pub fn options(&self) -> &SimOptions {
        &self.options
    }

    /// The axes, in spec order.
    pub fn axes(&self) -> &[Axis] {
        &self.axes
    }

    /// How the axes combine.
    pub fn combine(&self) -> Combine {
        self.combine
    }

    /// Runs in the sweep.
    pub fn total_runs(&self) -> u64 {
        self.total
    }

    /// A fingerprint (FNV-1a) of everything that determines the runs, evsim's version
    /// included: a checkpoint or a shard with another fingerprint belongs to another sweep.
    pub fn fingerprint(&self) -> u64 {
        self.fingerprint
    }

    /// The table's input columns: one per axis.
    pub fn input_columns(&self) -> Vec<InputColumn> {
        self.axes
            .iter()
            .map(|a| InputColumn {
                name: a.key.clone(),
                kind: match a.inputs.first() {
                    Some(InputValue::Integer(_)) => ColumnKind::Integer,
                    Some(InputValue::Text(_)) => ColumnKind::Text,
                    _ => ColumnKind::Float,
                },
                unit: match a.target {
                    AxisTarget::Scenario => scenario_keys::unit(&a.key).map(String::from),
                    // atol is in each state's own unit.
                    AxisTarget::Solver | AxisTarget::Rtol | AxisTarget::Atol => None,
                },
            })
            .collect()
    }

    /// Which value of each axis run `id` takes.
    pub fn value_indices(&self, id: u64) -> Vec<usize> {
        match self.combine {
            Combine::Zip => vec![id as usize; self.axes.len()],
            Combine::Product => {
                let mut rest = id;
                let mut idx = vec![0; self.axes.len()];
                for (k, a) in self.axes.iter().enumerate().rev() {
                    let n = a.values.len() as u64;
                    idx[k] = (rest % n) as usize;
                    rest /= n;
                }
                idx
            }
        }
    }

    /// The varied inputs of run `id`, one per axis.
    pub fn inputs(&self, id: u64) -> Vec<InputValue> {
        self.value_indices(id)
            .into_iter()
            .zip(&self.axes)
            .map(|(i, a)| a.inputs[i].clone())
            .collect()
    }

    /// The scenario and options of run `id` (`id < total_runs()`). A combination of values
    /// that breaks a rule (each value alone was checked) is an error here: the run fails.
    pub fn build(&self, id: u64) -> Result<(Scenario, SimOptions), Error> {
        let idx = self.value_indices(id);
        let mut options = self.options.clone();
        let mut keys = Vec::new();
        for (a, &i) in self.axes.iter().zip(&idx) {
            apply(a, i, &mut options, &mut keys)?;
        }
        let scenario = if keys.is_empty() {
            self.base.clone()
        } else {
            self.form.with(keys)?
        };
        Ok((scenario, options))
    }
}

/// Set value `i` of axis `a`: on the options now, or as a scenario key to set.
fn apply<'a>(
    a: &'a Axis,
    i: usize,
    options: &mut SimOptions,
    keys: &mut Vec<(&'a str, &'a toml::Value)>,
) -> Result<(), Error> {
    let value = &a.values[i];
    match a.target {
        AxisTarget::Scenario => keys.push((a.key.as_str(), value)),
        AxisTarget::Solver => options.solver = value.as_str().unwrap_or_default().parse()?,
        AxisTarget::Rtol => options.rtol = number(value).unwrap_or(f64::NAN),
        AxisTarget::Atol => options.atol = Some(number(value).unwrap_or(f64::NAN)),
    }
    Ok(())
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// Options a run can use: the tolerances as the CLI takes them, and the rest as
/// [`SimOptions::validate`] checks them.
fn check_options(o: &SimOptions) -> Result<(), Error> {
    if !(o.rtol > 0.0 && o.rtol < 1.0) {
        return Err(Error::invalid(
            "rtol",
            o.rtol,
            "must lie strictly between 0 and 1",
        ));
    }
    o.validate().map(|_| ())
}

fn build_axis(a: AxisFile, form: &ScenarioForm, options: &SimOptions) -> Result<Axis, SweepError> {
    let key = a.key.trim().to_string();
    let target = match key.as_str() {
        "solver" => AxisTarget::Solver,
        "rtol" => AxisTarget::Rtol,
        "atol" => AxisTarget::Atol,
        _ if scenario_keys::kind(&key).is_some() => AxisTarget::Scenario,
        _ => {
            return Err(scenario_keys::unknown_key_among(&key, &["solver", "rtol", "atol"]).into());
        }
    };
    let range = |r: RangeFile, scale| Spread::Range {
        from: r.from,
        to: r.to,
        count: r.count,
        scale,
    };
    let spread = match (a.values, a.linear, a.log, a.random, a.lhs) {
        (Some(v), None, None, None, None) => Spread::List(v),
        (None, Some(r), None, None, None) => range(r, Scale::Linear),
        (None, None, Some(r), None, None) => range(r, Scale::Log),
        (None, None, None, Some(s), None) => Spread::Random {
            from: s.from,
            to: s.to,
            count: s.count,
            seed: s.seed,
            scale: s.scale,
        },
        (None, None, None, None, Some(s)) => Spread::LatinHypercube {
            from: s.from,
            to: s.to,
            count: s.count,
            seed: s.seed,
            scale: s.scale,
        },
        _ => {
            return Err(Error::invalid(
                "values",
                "(spread)",
                "give exactly one of values, linear, log, random, lhs",
            )
            .into());
        }
    };
    check_spread(&key, target, &spread)?;

    // Each value alone must make a valid run: list values one by one, numeric spreads at
    // their ends (the rules are intervals, so the ends speak for what lies between).
    let probes: Vec<toml::Value> = match (&spread, spread.ends()) {
        (Spread::List(v), _) => v.clone(),
        (_, Some((from, to))) => vec![from.into(), to.into()],
        _ => Vec::new(),
    };
    for v in &probes {
        match target {
            AxisTarget::Scenario => {
                form.with([(key.as_str(), v)])?;
            }
            _ => {
                let axis = Axis {
                    key: key.clone(),
                    target,
                    spread: Spread::List(vec![v.clone()]),
                    values: vec![v.clone()],
                    inputs: Vec::new(),
                };
                let mut o = options.clone();
                apply(&axis, 0, &mut o, &mut Vec::new())?;
                if target != AxisTarget::Solver && number(v).is_none() {
                    return Err(Error::invalid(&key, v, "must be a number").into());
                }
                check_options(&o)?;
            }
        }
    }

    let values = spread.values(fnv1a(key.as_bytes()));
    let kind = match target {
        AxisTarget::Scenario => scenario_keys::kind(&key).unwrap_or(KeyKind::Text),
        AxisTarget::Solver => KeyKind::Text,
        AxisTarget::Rtol | AxisTarget::Atol => KeyKind::Float,
    };
    let inputs = values
        .iter()
        .map(|v| match (kind, v) {
            (KeyKind::Float, v) => InputValue::Float(number(v).unwrap_or(f64::NAN)),
            (KeyKind::Integer, toml::Value::Integer(i)) => InputValue::Integer(*i),
            (_, toml::Value::String(s)) => InputValue::Text(s.clone()),
            (_, v) => InputValue::Text(v.to_string()),
        })
        .collect();
    Ok(Axis {
        key,
        target,
        spread,
        values,
        inputs,
    })
}

/// A spread's own rules: a count, finite ends, positive ends on a log scale, and numbers
/// only for number keys.
fn check_spread(key: &str, target: AxisTarget, spread: &Spread) -> Result<(), Error> {
    if let Spread::List(values) = spread
        && values.is_empty()
    {
        return Err(Error::invalid(
            "values",
            "[]",
            "must list at least one value",
        ));
    }
    if spread.count() == 0 {
        return Err(Error::invalid("count", 0, "must be at least 1"));
    }
    let Some((from, to)) = spread.ends() else {
        return Ok(());
    };
    let numeric = match target {
        AxisTarget::Scenario => scenario_keys::kind(key) == Some(KeyKind::Float),
        AxisTarget::Rtol | AxisTarget::Atol => true,
        AxisTarget::Solver => false,
    };
    if !numeric {
        return Err(Error::invalid(
            key,
            "(range)",
            "takes no range or sample; list its values with values = [...]",
        ));
    }
    for (name, v) in [("from", from), ("to", to)] {
        if !v.is_finite() {
            return Err(Error::invalid(name, v, "must be a finite number"));
        }
    }
    let log = matches!(
        spread,
        Spread::Range {
            scale: Scale::Log,
            ..
        } | Spread::Random {
            scale: Scale::Log,
            ..
        } | Spread::LatinHypercube {
            scale: Scale::Log,
            ..
        }
    );
    if log && !(from > 0.0 && to > 0.0) {
        return Err(Error::invalid(
            "from",
            from.min(to),
            "must be > 0 on a log scale (and so must to)",
        ));
    }
    Ok(())
}
