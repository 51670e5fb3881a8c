//! Command-line arguments (clap derive) and their value checks.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use evsim::model::MAX_CYCLES;
use evsim::ode::JacobianSource;
use evsim::report::Short;
use evsim::sim::{DEFAULT_MAX_EVENTS, DEFAULT_MAX_ROWS, SolverKind};

/// The largest value --max-steps, --max-events and --max-rows take.
pub const MAX_BUDGET: u64 = 1_000_000_000;

/// A backend, as the command line names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Solver {
    /// The fastest backend for the scenario and tolerance: rodas, or rk45 below rtol 1e-10 on
    /// drives that never brake with the battery cut off (the rule in evsim::sim's backend.rs).
    Auto,
    /// SUNDIALS CVODE (BDF, Newton, dense LU).
    Cvode,
    /// Native Dormand–Prince 5(4).
    Rk45,
    /// Native Rodas5P (Rosenbrock, L-stable, order 5).
    Rodas,
}

impl From<Solver> for SolverKind {
    fn from(s: Solver) -> Self {
        match s {
            Solver::Auto => SolverKind::Auto,
            Solver::Cvode => SolverKind::Cvode,
            Solver::Rk45 => SolverKind::Rk45,
            Solver::Rodas => SolverKind::Rodas,
        }
    }
}

impl Solver {
    /// Whether this build has the backend.
    pub fn available(self) -> bool {
        SolverKind::from(self).available()
    }
}

impl std::fmt::Display for Solver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        SolverKind::from(*self).fmt(f)
    }
}

/// The battery-voltage variant, as the command line names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BatteryVoltage {
    /// e1 = q1 / C_b, as Eqs. (13)–(14) print it.
    Seed,
    /// e1 = q_batt / C_b with q_batt = 2 q10 − q1.
    Consistent,
}

impl From<BatteryVoltage> for evsim::model::BatteryVoltage {
    fn from(v: BatteryVoltage) -> Self {
        match v {
            BatteryVoltage::Seed => evsim::model::BatteryVoltage::Seed,
            BatteryVoltage::Consistent => evsim::model::BatteryVoltage::Consistent,
        }
    }
}

/// The battery-cutoff variant, as the command line names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Cutoff {
    /// Disconnected only where θ = 0.
    Zero,
    /// Disconnected wherever θ ≤ 0.
    NonPositive,
}

impl From<Cutoff> for evsim::model::Cutoff {
    fn from(c: Cutoff) -> Self {
        match c {
            Cutoff::Zero => evsim::model::Cutoff::Zero,
            Cutoff::NonPositive => evsim::model::Cutoff::NonPositive,
        }
    }
}

/// Where CVODE's Jacobian comes from, as the command line names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Jacobian {
    /// The model's analytic Jacobian.
    Analytic,
    /// CVODE's difference quotients.
    DifferenceQuotient,
}

impl From<Jacobian> for JacobianSource {
    fn from(j: Jacobian) -> Self {
        match j {
            Jacobian::Analytic => JacobianSource::Analytic,
            Jacobian::DifferenceQuotient => JacobianSource::DifferenceQuotient,
        }
    }
}

impl std::fmt::Display for Jacobian {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Jacobian::Analytic => "analytic",
            Jacobian::DifferenceQuotient => "difference-quotient",
        })
    }
}

/// Electric vehicle with CVT and regenerative braking, simulated from its bond-graph model.
#[derive(Debug, Parser)]
#[command(name = "evsim", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate a drive: summary on stdout, and optionally CSV, SVG plots or JSON.
    #[command(allow_negative_numbers = true)]
    Simulate(SimulateArgs),
    /// Work-precision study: error against cost over a range of tolerances, per solver.
    ///
    /// The error of a run is the largest, over the output grid and the segment boundaries, of
    /// |value - reference| / max|reference| for the net charge drawn, the speed and the
    /// distance. The reference is computed once at a far tighter tolerance (--reference-rtol),
    /// by default with the other backend; the output says which.
    #[command(allow_negative_numbers = true)]
    Study(StudyArgs),
    /// The event log: breakpoints, zero crossings of the stick, brake-band entries and exits.
    #[command(allow_negative_numbers = true)]
    Events(EventsArgs),
    /// Run several scenarios and compare them side by side (table and one SVG figure).
    #[command(allow_negative_numbers = true)]
    Compare(CompareArgs),
    /// How the brake model's saturation width δ changes results and solver cost.
    #[command(allow_negative_numbers = true)]
    DeltaStudy(DeltaStudyArgs),
    /// Which parameters the results depend on: CVODES' forward sensitivities of the net
    /// charge, the charges drawn and regenerated, the distance, the final and the top speed.
    #[command(allow_negative_numbers = true)]
    Sensitivity(super::sensitivity::SensitivityArgs),
    /// The built-in scenarios.
    #[command(subcommand)]
    Scenario(ScenarioCommand),
    /// Drive a standard cycle (udds, hwfet, us06, wltc_3b, or a CSV trace) with the speed
    /// controller: energy, Wh/km, regeneration, SOC, trace miss, solver work.
    #[command(allow_negative_numbers = true)]
    Cycle(super::cycle::CycleArgs),
    /// Run a sweep spec's variants in parallel into one results table (Parquet, CSV).
    #[command(allow_negative_numbers = true)]
    Sweep(super::sweep::SweepArgs),
    /// Merge the tables of a sweep's shards, checking every run is there exactly once.
    Merge(super::sweep::MergeArgs),
}

#[derive(Debug, Subcommand)]
pub enum ScenarioCommand {
    /// List the built-in scenarios.
    List,
    /// Print a scenario (with --set, --profile and the flags applied) as a TOML file that
    /// --scenario FILE accepts back, each key with its unit and meaning.
    #[command(allow_negative_numbers = true)]
    Show(ShowArgs),
}

/// How `--scenario` is read, for every command's --help.
pub const SCENARIO_HELP: &str = "Built-in scenario (seed, full-stop, realistic), a TOML file, or - for TOML on stdin. \
A bare name is always a built-in; ./NAME, any path with a '/' and any name ending in .toml is always a file. \
A file scenario is named by its `name` key, or else by its path.";

#[derive(Debug, Args)]
pub struct ShowArgs {
    #[arg(default_value = "seed", value_name = "NAME|FILE|-", long_help = SCENARIO_HELP)]
    pub name: String,
    #[command(flatten)]
    pub changes: ScenarioChanges,
}

/// Which drive, and changes to it (applied in this order: --profile, --set, the flags).
#[derive(Debug, Clone, Args)]
pub struct ScenarioArgs {
    #[arg(long, default_value = "seed", value_name = "NAME|FILE|-", long_help = SCENARIO_HELP)]
    pub scenario: String,
    #[command(flatten)]
    pub changes: ScenarioChanges,
}

/// Changes to a scenario, from the command line.
#[derive(Debug, Clone, Default, Args)]
pub struct ScenarioChanges {
    /// Set any scenario key, as in a scenario file: parameters.mass=250, cutoff=non-positive,
    /// battery.model=thevenin, profile.points=[[0,0],[10,45]] (repeatable; `evsim scenario
    /// show` lists the keys with their units).
    #[arg(long = "set", value_name = "KEY=VALUE", action = clap::ArgAction::Append)]
    pub set: Vec<String>,
    /// A measured stick profile: CSV rows t_s,angle_deg (seconds, degrees), with or without
    /// that header line; replaces the scenario's profile.
    #[arg(long, value_name = "FILE.csv")]
    pub profile: Option<PathBuf>,
    /// Override the brake model's saturation width δ, rad/s (> 0).
    #[arg(long, allow_hyphen_values = true, value_parser = positive, value_name = "D")]
    pub delta: Option<f64>,
    /// Override the battery-voltage variant.
    #[arg(long, value_enum)]
    pub battery_voltage: Option<BatteryVoltage>,
    /// Override the battery-cutoff variant.
    #[arg(long, value_enum)]
    pub cutoff: Option<Cutoff>,
    /// Play the stick profile this many times back to back (1 to 1000000).
    #[arg(long, allow_hyphen_values = true, value_parser = cycles, value_name = "N")]
    pub cycles: Option<u32>,
}

/// How to integrate.
#[derive(Debug, Clone, Args)]
pub struct SolverArgs {
    /// Backend.
    #[arg(long, value_enum, default_value_t = default_solver())]
    pub solver: Solver,
    /// Relative tolerance, in (0, 1).
    #[arg(long, allow_hyphen_values = true, value_parser = unit_interval, default_value_t = 1e-8, value_name = "R")]
    pub rtol: f64,
    /// Absolute tolerance of every state in its SI unit (default: rtol x 1 unit).
    #[arg(long, allow_hyphen_values = true, value_parser = positive, value_name = "A")]
    pub atol: Option<f64>,
    /// CVODE's Jacobian: the model's analytic one or difference quotients.
    #[arg(long, value_enum)]
    pub jacobian: Option<Jacobian>,
    /// Output grid spacing, s.
    #[arg(long, allow_hyphen_values = true, value_parser = positive, default_value_t = 0.1, value_name = "DT")]
    pub output_step: f64,
    /// Most internal steps of the whole run (at most 1e9).
    #[arg(long, allow_hyphen_values = true, value_parser = budget, default_value_t = evsim::sim::DEFAULT_MAX_STEPS, value_name = "N")]
    pub max_steps: u64,
    /// Most brake-band events (each a restart) of the whole run (at most 1e9).
    #[arg(long, allow_hyphen_values = true, value_parser = budget, default_value_t = DEFAULT_MAX_EVENTS, value_name = "N")]
    pub max_events: u64,
    /// Most trajectory rows held in memory, checked before the run (at most 1e9).
    #[arg(long, allow_hyphen_values = true, value_parser = budget, default_value_t = DEFAULT_MAX_ROWS, value_name = "N")]
    pub max_rows: u64,
}

pub fn default_solver() -> Solver {
    Solver::Auto
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[command(flatten)]
    pub solver: SolverArgs,
    /// Write the trajectory (one row per sample, units in the header, after a `#` block with
    /// the version, scenario, solver and sign conventions; - for stdout).
    #[arg(long, value_name = "FILE|-")]
    pub csv: Option<PathBuf>,
    /// The CSV's columns, in this order (names without units: t,speed,battery_current,kind).
    #[arg(long, value_delimiter = ',', value_name = "A,B,...")]
    pub columns: Option<Vec<String>>,
    /// Draw the case study's figures into one SVG or PNG file (by its extension).
    #[arg(long, value_name = "FILE.svg|png")]
    pub plot: Option<PathBuf>,
    /// Outputs to plot, one panel each, comma-separated (CSV column names; default: the
    /// case study's nine).
    #[arg(long, value_delimiter = ',', value_name = "A,B,..")]
    pub plot_vars: Option<Vec<String>>,
    /// Print one JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct StudyArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Study a drive cycle instead of a scenario: a built-in cycle (udds, hwfet, us06,
    /// wltc_3b) or a CSV trace, driven by --vehicle (MODEL.md §11).
    #[arg(long, value_name = "NAME|FILE.csv", conflicts_with_all = ["scenario", "set", "profile"])]
    pub cycle: Option<String>,
    /// The vehicle of --cycle: city-ev or a scenario file.
    #[arg(
        long,
        value_name = "NAME|FILE.toml",
        requires = "cycle",
        default_value = "city-ev"
    )]
    pub vehicle: String,
    /// Solvers to study, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = default_solvers())]
    pub solvers: Vec<Solver>,
    /// Loosest relative tolerance.
    #[arg(long, allow_hyphen_values = true, value_parser = unit_interval, default_value_t = 1e-3, value_name = "R")]
    pub rtol_from: f64,
    /// Tightest relative tolerance.
    #[arg(long, allow_hyphen_values = true, value_parser = unit_interval, default_value_t = 1e-10, value_name = "R")]
    pub rtol_to: f64,
    /// Tolerances per decade.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=20), value_name = "K")]
    pub per_decade: u32,
    /// Fewest timed runs per point; the median time is reported.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1000), value_name = "N")]
    pub repeats: u32,
    /// Repeat each point until its runs took this long in all, s (at most 1000 runs).
    #[arg(long, allow_hyphen_values = true, value_parser = min_time, default_value_t = 0.2, value_name = "S")]
    pub min_time: f64,
    /// Absolute tolerance of every studied run, each state in its SI unit (default: rtol x
    /// 1 unit); the reference keeps its own.
    #[arg(long, allow_hyphen_values = true, value_parser = positive, value_name = "A")]
    pub atol: Option<f64>,
    /// Most internal steps of each run, the reference's included (at most 1e9).
    #[arg(long, allow_hyphen_values = true, value_parser = budget, default_value_t = evsim::sim::DEFAULT_MAX_STEPS, value_name = "N")]
    pub max_steps: u64,
    /// Backend of the reference run (default: the other one).
    #[arg(long, value_enum)]
    pub reference_solver: Option<Solver>,
    /// Tolerance of the reference run.
    #[arg(long, allow_hyphen_values = true, value_parser = unit_interval, default_value_t = 1e-13, value_name = "R")]
    pub reference_rtol: f64,
    /// CVODE's Jacobian.
    #[arg(long, value_enum, default_value_t = Jacobian::Analytic)]
    pub jacobian: Jacobian,
    /// Output grid spacing, s.
    #[arg(long, allow_hyphen_values = true, value_parser = positive, default_value_t = 0.1, value_name = "DT")]
    pub output_step: f64,
    /// Most trajectory rows held in memory (the reference's and one run's), checked before
    /// the study (at most 1e9).
    #[arg(long, allow_hyphen_values = true, value_parser = budget, default_value_t = DEFAULT_MAX_ROWS, value_name = "N")]
    pub max_rows: u64,
    /// Write the points as CSV (- for stdout).
    #[arg(long, value_name = "FILE|-")]
    pub csv: Option<PathBuf>,
    /// Draw the work-precision diagram (error against time, log-log) as SVG or PNG.
    #[arg(long, value_name = "FILE.svg|png")]
    pub plot: Option<PathBuf>,
    /// Print the study as JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

fn default_solvers() -> Vec<Solver> {
    [Solver::Cvode, Solver::Rk45]
        .into_iter()
        .filter(|s| SolverKind::from(*s).available())
        .collect()
}

#[derive(Debug, Args)]
pub struct EventsArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[command(flatten)]
    pub solver: SolverArgs,
    /// Print the events as JSON.
    #[arg(long)]
    pub json: bool,
}

/// How compare's runs are given, for its --help.
const COMPARE_HELP: &str = "Each run is a scenario with its settings. Give them as\n  \
--scenario A --scenario B          (each with the shared flags), and/or\n  \
--solvers cvode,rk45 --rtols 1e-6,1e-9   (every scenario with every solver and rtol), and/or\n  \
--run 'seed --rtol 1e-6' --run 'full-stop --solver rk45 --set parameters.mass=250'\n\
A --run is a scenario followed by its own flags (--solver, --rtol, --atol, --jacobian, --set, \
--profile, --delta, --battery-voltage, --cutoff, --cycles), which override the shared ones; \
quote values with spaces. With no --scenario, the lists (or, without --run, the shared flags) run seed. \
The table shows the summary figures of every run and their differences against the first run.";

#[derive(Debug, Args)]
#[command(after_long_help = COMPARE_HELP)]
pub struct CompareArgs {
    /// Scenarios to compare (repeatable): built-in names, TOML files or - (see simulate --help).
    #[arg(long = "scenario", value_name = "NAME|FILE|-", action = clap::ArgAction::Append)]
    pub scenarios: Vec<String>,
    /// A run with its own flags, e.g. 'seed --rtol 1e-6 --set parameters.mass=250' (repeatable).
    #[arg(long = "run", value_name = "'SCENARIO FLAGS...'", allow_hyphen_values = true, action = clap::ArgAction::Append)]
    pub runs: Vec<String>,
    /// Run each scenario with each of these solvers (default: --solver).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub solvers: Vec<Solver>,
    /// Run each scenario at each of these relative tolerances (default: --rtol).
    #[arg(long, allow_hyphen_values = true, value_delimiter = ',', value_parser = unit_interval, value_name = "R,R,...")]
    pub rtols: Vec<f64>,
    #[command(flatten)]
    pub changes: ScenarioChanges,
    #[command(flatten)]
    pub solver: SolverArgs,
    /// Draw all runs overlaid into one SVG or PNG figure (by its extension).
    #[arg(long, value_name = "FILE.svg|png")]
    pub plot: Option<PathBuf>,
    /// Outputs to plot, one panel each, comma-separated (CSV column names; default: the
    /// case study's nine).
    #[arg(long, value_delimiter = ',', value_name = "A,B,..")]
    pub plot_vars: Option<Vec<String>>,
    /// Write one row per run (its figures and their differences against the first) as CSV (- for stdout).
    #[arg(long, value_name = "FILE|-")]
    pub csv: Option<PathBuf>,
    /// Print the comparison as JSON.
    #[arg(long)]
    pub json: bool,
}

/// One `--run` of compare: a scenario and its own flags, each overriding compare's.
#[derive(Debug, Parser)]
#[command(
    name = "--run",
    no_binary_name = true,
    allow_negative_numbers = true,
    disable_help_flag = true
)]
pub struct RunSpec {
    /// The scenario.
    #[arg(value_name = "SCENARIO")]
    pub scenario: Option<String>,
    #[arg(long = "scenario", value_name = "NAME|FILE|-")]
    pub scenario_flag: Option<String>,
    #[arg(long = "set", value_name = "KEY=VALUE", action = clap::ArgAction::Append)]
    pub set: Vec<String>,
    #[arg(long, value_name = "FILE.csv")]
    pub profile: Option<PathBuf>,
    #[arg(long, allow_hyphen_values = true, value_parser = positive)]
    pub delta: Option<f64>,
    #[arg(long, value_enum)]
    pub battery_voltage: Option<BatteryVoltage>,
    #[arg(long, value_enum)]
    pub cutoff: Option<Cutoff>,
    #[arg(long, allow_hyphen_values = true, value_parser = cycles)]
    pub cycles: Option<u32>,
    #[arg(long, value_enum)]
    pub solver: Option<Solver>,
    #[arg(long, allow_hyphen_values = true, value_parser = unit_interval)]
    pub rtol: Option<f64>,
    #[arg(long, allow_hyphen_values = true, value_parser = positive)]
    pub atol: Option<f64>,
    #[arg(long, value_enum)]
    pub jacobian: Option<Jacobian>,
}

#[derive(Debug, Args)]
pub struct DeltaStudyArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Saturation widths δ to run, comma-separated, rad/s.
    #[arg(long, allow_hyphen_values = true, value_delimiter = ',', value_parser = positive, default_values_t = [1e-1, 1e-2, 1e-3, 1e-4, 1e-5])]
    pub deltas: Vec<f64>,
    /// Solvers, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = default_solvers())]
    pub solvers: Vec<Solver>,
    /// Relative tolerance.
    #[arg(long, allow_hyphen_values = true, value_parser = unit_interval, default_value_t = 1e-8, value_name = "R")]
    pub rtol: f64,
    /// Draw solver cost against δ (log-log) as SVG or PNG.
    #[arg(long, value_name = "FILE.svg|png")]
    pub plot: Option<PathBuf>,
    /// Write the points as CSV (- for stdout).
    #[arg(long, value_name = "FILE|-")]
    pub csv: Option<PathBuf>,
    /// Print as JSON.
    #[arg(long)]
    pub json: bool,
}

fn min_time(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if (0.0..=3600.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is not in [0, 3600] s"))
    }
}

fn number(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a number"))?;
    if !v.is_finite() {
        return Err(format!("{s} is not a finite number"));
    }
    Ok(v)
}

pub fn unit_interval(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v > 0.0 && v < 1.0 {
        Ok(v)
    } else {
        Err(format!("{} must lie strictly between 0 and 1", Short(v)))
    }
}

fn positive(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{} must be > 0", Short(v)))
    }
}

/// A whole number in `1..=max`, with a message that says which rule it breaks.
fn whole(s: &str, max: u64) -> Result<u64, String> {
    let t = s.trim();
    let digits = t.strip_prefix('+').unwrap_or(t);
    if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) {
        // Any length of digits: too many is "too large", not "not a number".
        let v = digits.trim_start_matches('0');
        if v.is_empty() {
            return Err(format!("{t} must be a whole number >= 1"));
        }
        return match v.parse::<u64>() {
            Ok(n) if n <= max => Ok(n),
            _ => Err(format!("{t} is too large: at most {max}")),
        };
    }
    if let Some(d) = digits.strip_prefix('-')
        && !d.is_empty()
        && d.bytes().all(|b| b.is_ascii_digit())
    {
        return Err(format!("{t} must be a whole number >= 1"));
    }
    if t.strip_prefix('-').unwrap_or(t).parse::<f64>().is_ok() {
        return Err(format!("{t} is not a whole number"));
    }
    Err(format!("'{s}' is not a whole number"))
}

fn cycles(s: &str) -> Result<u32, String> {
    let n = whole(s, MAX_CYCLES)?;
    u32::try_from(n).map_err(|_| format!("{n} is too large: at most {MAX_CYCLES}"))
}

fn budget(s: &str) -> Result<u64, String> {
    whole(s, MAX_BUDGET)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whole_numbers_say_which_rule_they_break() {
        assert_eq!(whole("12", 100), Ok(12));
        assert_eq!(whole(" +007 ", 100), Ok(7));
        for (text, needle) in [
            ("0", ">= 1"),
            ("000", ">= 1"),
            ("-3", ">= 1"),
            ("101", "at most 100"),
            ("99999999999999999999999999", "at most 100"),
            ("18446744073709551615", "at most 100"),
            ("1.5", "not a whole number"),
            ("1e6", "not a whole number"),
            ("-inf", "not a whole number"),
            ("many", "not a whole number"),
            ("", "not a whole number"),
        ] {
            let err = whole(text, 100).unwrap_err();
            assert!(err.contains(needle), "{text}: {err}");
        }
        assert!(
            cycles("99999999999")
                .unwrap_err()
                .contains("at most 1000000")
        );
        assert_eq!(
            budget("18446744073709551615").unwrap_err(),
            "18446744073709551615 is too large: at most 1000000000"
        );
    }
}
