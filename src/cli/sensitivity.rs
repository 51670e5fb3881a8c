//! `evsim sensitivity`: which parameters a drive's results depend on, through
//! [`evsim::sim::sensitivities`]. A table ranked by |p/Y · dY/dp| on stdout (or JSON), a CSV
//! of every (result, parameter) pair (with `--trajectory` also the time histories of the
//! speed's and the battery charge's sensitivities), a tornado chart in SVG.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;

use evsim::model::PARAMETER_NAMES;
use evsim::sim::{Sensitivities, SimOptions, SolverKind, sensitivities};

use super::args::{ScenarioArgs, unit_interval};
use super::output::emit;
use super::{CliResult, Failure, internal, json, load_scenario, prepare_outputs};

/// The options of `evsim sensitivity`.
#[derive(Debug, Args)]
pub struct SensitivityArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// The parameters: keys of the scenario file's [parameters] table (`mass` or
    /// `parameters.mass`) separated by commas, or `all`.
    #[arg(long, default_value = "all", value_name = "NAME,NAME,…|all")]
    pub params: String,
    /// Relative tolerance of the run and of its sensitivities.
    #[arg(long, allow_hyphen_values = true, value_parser = unit_interval, default_value_t = 1e-8, value_name = "R")]
    pub rtol: f64,
    /// JSON on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Every (result, parameter) pair as CSV.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// A tornado chart of the normalised sensitivities.
    #[arg(long, value_name = "FILE.svg")]
    pub plot: Option<PathBuf>,
    /// Add the time histories of the sensitivities of the speed and the battery charge (on
    /// the 0.1 s output grid) to the CSV.
    #[arg(long)]
    pub trajectory: bool,
}

/// The unit of each result.
fn unit(output: &str) -> &'static str {
    match output {
        "distance" => "m",
        "final_speed" | "top_speed" => "m/s",
        _ => "C",
    }
}

/// The parameters named by `--params`.
fn parameter_names(list: &str) -> Result<Vec<&str>, Failure> {
    if list.trim() == "all" {
        return Ok(PARAMETER_NAMES.to_vec());
    }
    let names: Vec<&str> = list.split(',').map(str::trim).collect();
    if names.iter().any(|n| n.is_empty()) {
        return Err(Failure::input(format!(
            "--params '{}': an empty name (separate scenario keys by commas, or give all)",
            evsim::scenario::sanitize(list)
        )));
    }
    Ok(names)
}

pub fn run(a: SensitivityArgs) -> CliResult {
    if a.trajectory && a.csv.is_none() {
        return Err(Failure::input(
            "--trajectory adds the time histories to the CSV: give --csv FILE too",
        ));
    }
    let names = parameter_names(&a.params)?;
    // The names are checked before any work, like every other input.
    evsim::sim::parameter_indices(&names)?;
    let loaded = load_scenario(&a.scenario)?;
    let scenario = &loaded.scenario;
    let options = SimOptions::new(SolverKind::Cvode, a.rtol);
    options.validate()?;
    let outputs = prepare_outputs(
        &[("--csv", a.csv.as_deref()), ("--plot", a.plot.as_deref())],
        &loaded.inputs,
    )?;
    super::svg_only(a.plot.as_deref())?;
    let s = sensitivities(scenario, &options, &names)?;
    if let Some(out) = &outputs[0] {
        out.write(|w| write_csv(&s, a.trajectory, w))?;
    }
    if let Some(out) = &outputs[1] {
        let title = format!(
            "evsim: sensitivities of scenario '{}' at rtol {:e}, p/Y dY/dp",
            s.scenario, s.rtol
        );
        out.write_bytes(
            evsim::plot::tornado_svg(&title, &s)
                .map_err(internal)?
                .as_bytes(),
        )?;
    }
    if a.json {
        emit(&json(&JsonReport::new(&s))?)
    } else {
        emit(&table(&s))
    }
}

/// `{"scenario", "rtol", "outputs": {name: value}, "sensitivities": [{output, parameter,
/// value, normalized}]}`.
#[derive(serde::Serialize)]
struct JsonReport<'a> {
    scenario: &'a str,
    rtol: f64,
    outputs: serde_json::Map<String, serde_json::Value>,
    sensitivities: &'a [evsim::sim::Sensitivity],
}

impl<'a> JsonReport<'a> {
    fn new(s: &'a Sensitivities) -> Self {
        JsonReport {
            scenario: &s.scenario,
            rtol: s.rtol,
            outputs: s
                .outputs
                .iter()
                .map(|o| (o.name.to_string(), serde_json::Value::from(o.value)))
                .collect(),
            sensitivities: &s.sensitivities,
        }
    }
}

/// The results, then every pair ranked by |normalised|.
fn table(s: &Sensitivities) -> String {
    let mut t = format!(
        "Sensitivities of scenario '{}' at rtol {:e} (CVODES, {} parameters, {} steps)\n",
        s.scenario,
        s.rtol,
        s.parameters.len(),
        s.stats.steps
    );
    for o in &s.outputs {
        t.push_str(&format!(
            "  {:<20} = {:>14} {:<3} at t = {:.6} s\n",
            o.name,
            if o.value != 0.0 && o.value.abs() < 1e-3 {
                format!("{:.6e}", o.value)
            } else {
                format!("{:.9}", o.value)
            },
            unit(o.name),
            o.t
        ));
    }
    t.push_str(&format!(
        "\n{:>4}  {:<20} {:<20} {:>16} {:>13}\n",
        "rank", "output", "parameter", "dY/dp", "p/Y·dY/dp"
    ));
    for (k, x) in s.ranked().iter().enumerate() {
        let normalized = x
            .normalized
            .map_or_else(|| "-".to_string(), |v| format!("{v:+.6e}"));
        t.push_str(&format!(
            "{:>4}  {:<20} {:<20} {:>+16.8e} {:>13}\n",
            k + 1,
            x.output,
            x.parameter,
            x.value,
            normalized
        ));
    }
    t
}

/// Long format, one row per value: `result` rows for every (result, parameter) pair at the
/// result's time, and with `trajectory` `history` rows for the speed and the battery charge
/// at every grid time.
fn write_csv(s: &Sensitivities, trajectory: bool, w: &mut dyn Write) -> std::io::Result<()> {
    writeln!(
        w,
        "kind,t,output,parameter,output_value,parameter_value,value,normalized"
    )?;
    let norm = |n: Option<f64>| n.map_or(String::new(), |v| format!("{v:e}"));
    for x in &s.sensitivities {
        let out = s.outputs.iter().find(|o| o.name == x.output);
        let (y, t) = out.map_or((f64::NAN, f64::NAN), |o| (o.value, o.t));
        let p = s
            .parameters
            .iter()
            .find(|(n, _)| *n == x.parameter)
            .map_or(f64::NAN, |(_, v)| *v);
        writeln!(
            w,
            "result,{t:e},{},{},{y:e},{p:e},{:e},{}",
            x.output,
            x.parameter,
            x.value,
            norm(x.normalized)
        )?;
    }
    if trajectory {
        for h in &s.history {
            for (name, y, row, resolution) in [
                ("speed", h.speed, &h.speed_sensitivities, s.speed_atol),
                (
                    "battery_charge",
                    h.battery_charge,
                    &h.battery_charge_sensitivities,
                    s.atol,
                ),
            ] {
                for ((parameter, p), d) in s.parameters.iter().zip(row) {
                    let normalized = (y.abs() > resolution).then(|| p / y * d);
                    writeln!(
                        w,
                        "history,{:e},{name},{parameter},{y:e},{p:e},{d:e},{}",
                        h.t,
                        norm(normalized)
                    )?;
                }
            }
        }
    }
    Ok(())
}
