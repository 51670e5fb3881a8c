//! The `evsim` commands: parse (clap), call the library, print.
//!
//! Exit codes: 0 success; 2 bad input (one line on stderr naming the problem); 1 a solver
//! failure (the reason and the time reached on stderr; a partial trajectory goes to
//! `NAME.partial.EXT` beside each requested file, which is left as it was), a study with
//! failed points (after writing what succeeded), or an output that could not be written. A
//! closed stdout pipe is not an error (see [`output`]).

pub mod args;
pub mod cycle;
pub mod output;
pub mod sweep;

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use evsim::Error;
use evsim::report::{self, Short, Summary};
use evsim::scenario::{BUILTIN_NAMES, Scenario};
use evsim::sim::{CvodeSettings, SimError, SimOptions, Simulation, SolverKind, simulate};
use evsim::study::{self, StudyOptions};

use args::{
    Command, CompareArgs, DeltaStudyArgs, EventsArgs, ScenarioArgs, ScenarioCommand, SimulateArgs,
    SolverArgs, StudyArgs,
};
use output::{Output, check_distinct, emit};

/// A failed command: its exit code and its one-line message.
#[derive(Debug)]
pub struct Failure {
    pub code: u8,
    pub message: String,
}

impl Failure {
    pub fn input(message: impl std::fmt::Display) -> Self {
        Failure {
            code: 2,
            message: message.to_string(),
        }
    }
}

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        Failure {
            code: if e.is_input_error() { 2 } else { 1 },
            message: e.to_string(),
        }
    }
}

type CliResult = Result<(), Failure>;

pub fn run(command: Command) -> CliResult {
    match command {
        Command::Simulate(a) => simulate_cmd(a),
        Command::Study(a) => study_cmd(a),
        Command::Events(a) => events_cmd(a),
        Command::Compare(a) => compare_cmd(a),
        Command::DeltaStudy(a) => delta_cmd(a),
        Command::Cycle(a) => cycle::cycle_cmd(a),
        Command::Sweep(a) => sweep::sweep_cmd(a),
        Command::Merge(a) => sweep::merge_cmd(a),
        Command::Scenario(ScenarioCommand::List) => {
            let mut text = String::new();
            for name in BUILTIN_NAMES {
                if let Some(s) = Scenario::builtin(name) {
                    text.push_str(&format!("{name:<10} {}\n", s.description));
                }
            }
            emit(&text)
        }
        Command::Scenario(ScenarioCommand::Show { name }) => {
            emit(&Scenario::load(&name)?.to_toml())
        }
    }
}

/// The file behind a `--scenario` value, if it is not a built-in name.
fn scenario_file(name: &str) -> Option<PathBuf> {
    Scenario::builtin(name)
        .is_none()
        .then(|| PathBuf::from(name))
}

fn load_scenario(a: &ScenarioArgs) -> Result<Scenario, Failure> {
    let loaded = Scenario::load(&a.scenario)?;
    let s = loaded.with(|s| {
        if let Some(d) = a.delta {
            s.params.delta = d;
        }
        if let Some(v) = a.battery_voltage {
            s.variants.battery_voltage = v.into();
        }
        if let Some(c) = a.cutoff {
            s.variants.cutoff = c.into();
        }
        if let Some(n) = a.cycles {
            s.cycles = n;
        }
    })?;
    Ok(s)
}

fn sim_options(a: &SolverArgs) -> Result<SimOptions, Failure> {
    let solver = SolverKind::from(a.solver);
    if a.jacobian.is_some() && solver != SolverKind::Cvode {
        return Err(Failure::input("--jacobian applies to --solver cvode only"));
    }
    let options = SimOptions {
        solver,
        rtol: a.rtol,
        atol: a.atol,
        cvode: CvodeSettings {
            jacobian: a.jacobian.map(Into::into).unwrap_or_default(),
            ..CvodeSettings::default()
        },
        output_step: a.output_step,
        max_steps: Some(a.max_steps),
        max_events: Some(a.max_events),
        max_rows: Some(a.max_rows),
        ..SimOptions::default()
    };
    options.validate()?;
    Ok(options)
}

/// Check the optional output files of a command: each writable, none the same file as a
/// scenario or as another output.
fn prepare_outputs(
    requested: &[(&'static str, Option<&Path>)],
    scenarios: &[&str],
) -> Result<Vec<Option<Output>>, Failure> {
    let prepared: Vec<Option<Output>> = requested
        .iter()
        .map(|(_, p)| p.map(Output::prepare).transpose())
        .collect::<Result<_, _>>()?;
    let named: Vec<(&str, &Output)> = requested
        .iter()
        .zip(&prepared)
        .filter_map(|((flag, _), o)| o.as_ref().map(|o| (*flag, o)))
        .collect();
    let inputs: Vec<PathBuf> = scenarios.iter().filter_map(|s| scenario_file(s)).collect();
    check_distinct(&named, &inputs)?;
    Ok(prepared)
}

/// A solver failure: exit code 1 (2 if the solver rejected an option), with the time reached
/// and the files the partial trajectory went to.
fn solver_failure(error: &Error, reached: Option<f64>, saved: &[PathBuf]) -> Failure {
    let text = error.to_string();
    // Most failures say where they happened; the others get the time reached.
    let reached = match reached {
        Some(t) if !text.contains("at t = ") => format!("; reached t = {}", Short(t)),
        _ => String::new(),
    };
    let kept = if saved.is_empty() {
        String::new()
    } else {
        let names: Vec<String> = saved.iter().map(|p| p.display().to_string()).collect();
        format!("; the partial trajectory is in {}", names.join(", "))
    };
    Failure {
        code: if error.is_input_error() { 2 } else { 1 },
        // Room for the files at the end of the one line.
        message: format!("{}{reached}{kept}", clip(&text, 230)),
    }
}

/// The first `n` characters of `text`, with an ellipsis if there were more.
fn clip(text: &str, n: usize) -> String {
    match text.char_indices().nth(n) {
        Some((i, _)) => format!("{}…", &text[..i]),
        None => text.to_string(),
    }
}

/// Simulate, keeping what was computed if the solver fails: the run (complete or partial) and
/// the failure, or an input error (nothing computed).
fn run_keeping_partial(
    scenario: &Scenario,
    options: &SimOptions,
) -> Result<(Simulation, Option<Error>), Failure> {
    match simulate(scenario, options) {
        Ok(sim) => Ok((sim, None)),
        Err(SimError {
            error,
            partial: Some(partial),
        }) => Ok((*partial, Some(error))),
        Err(SimError {
            error,
            partial: None,
        }) => Err(error.into()),
    }
}

/// A failure of evsim's own output (plot, JSON): exit code 1.
fn internal(e: impl std::fmt::Display) -> Failure {
    Failure {
        code: 1,
        message: e.to_string(),
    }
}

fn json(value: &impl serde::Serialize) -> Result<String, Failure> {
    let mut text = serde_json::to_string_pretty(value).map_err(internal)?;
    text.push('\n');
    Ok(text)
}

fn simulate_cmd(a: SimulateArgs) -> CliResult {
    let scenario = load_scenario(&a.scenario)?;
    let options = sim_options(&a.solver)?;
    let outputs = prepare_outputs(
        &[("--csv", a.csv.as_deref()), ("--plot", a.plot.as_deref())],
        &[&a.scenario.scenario],
    )?;
    let (sim, error) = run_keeping_partial(&scenario, &options)?;
    // A partial run goes beside the requested files, which keep what they had.
    let destination = |o: &Output| {
        if error.is_some() {
            o.partial()
        } else {
            Ok(o.clone())
        }
    };
    let mut saved = Vec::new();
    if let Some(out) = &outputs[0] {
        let dest = destination(out)?;
        dest.write(|w| report::write_csv(&sim, w).map_err(std::io::Error::other))?;
        saved.push(dest.shown().to_path_buf());
    }
    if let Some(out) = &outputs[1] {
        let dest = destination(out)?;
        let title = format!(
            "evsim: scenario '{}', {} at rtol {:e}",
            scenario.name, sim.solver, sim.rtol
        );
        let svg = evsim::plot::time_histories_svg(&title, &[(scenario.name.as_str(), &sim)])
            .map_err(internal)?;
        dest.write_str(&svg)?;
        saved.push(dest.shown().to_path_buf());
    }
    if a.json {
        let summary = Summary::new(&sim, error.as_ref().map(|e| e.to_string()));
        emit(&json(&summary)?)?;
    } else {
        emit(&report::human_summary(&scenario, &sim))?;
    }
    match error {
        None => Ok(()),
        Some(err) => Err(solver_failure(&err, sim.last().map(|x| x.out.t), &saved)),
    }
}

fn events_cmd(a: EventsArgs) -> CliResult {
    let scenario = load_scenario(&a.scenario)?;
    let options = sim_options(&a.solver)?;
    let (sim, error) = run_keeping_partial(&scenario, &options)?;
    if a.json {
        let events = Summary::new(&sim, None).events;
        emit(&json(&events)?)?;
    } else {
        emit(&report::event_table(&sim))?;
    }
    match error {
        None => Ok(()),
        Some(err) => Err(solver_failure(&err, sim.last().map(|x| x.out.t), &[])),
    }
}

/// The most δ values of one δ study.
const MAX_DELTAS: usize = 100;

/// Every solver of `--solvers` in this build, and each named once (a repeat would only
/// repeat the work).
fn require_available(solvers: &[args::Solver]) -> CliResult {
    for (k, s) in solvers.iter().enumerate() {
        if !s.available() {
            return Err(Failure::input(format!(
                "solver '{s}' is not in this build (no `sundials` feature)"
            )));
        }
        if solvers[..k].contains(s) {
            return Err(Failure::input(format!("--solvers names '{s}' twice")));
        }
    }
    Ok(())
}

/// Exit code 1 if any point of a study failed (what succeeded is already written).
fn failed_points<'a>(
    what: &str,
    parameter: &str,
    failures: impl Iterator<Item = (SolverKind, f64, &'a str)>,
    total: usize,
) -> CliResult {
    let failed: Vec<_> = failures.collect();
    match failed.first() {
        None => Ok(()),
        Some((solver, value, why)) => Err(Failure {
            code: 1,
            message: format!(
                "{} of {total} {what} points failed; the first, {solver} at {parameter} {}: {why}",
                failed.len(),
                Short(*value)
            ),
        }),
    }
}

fn study_cmd(a: StudyArgs) -> CliResult {
    let scenario = load_scenario(&a.scenario)?;
    require_available(&a.solvers)?;
    let options = StudyOptions {
        solvers: a.solvers.iter().map(|&s| s.into()).collect(),
        rtol_from: a.rtol_from,
        rtol_to: a.rtol_to,
        per_decade: a.per_decade,
        repeats: a.repeats,
        reference_solver: a.reference_solver.map(Into::into),
        reference_rtol: a.reference_rtol,
        jacobian: a.jacobian.into(),
        output_step: a.output_step,
        max_rows: Some(a.max_rows),
    };
    options.validate()?;
    if !options.reference().available() {
        return Err(Failure::input(format!(
            "reference solver '{}' is not in this build",
            options.reference()
        )));
    }
    // The reference and one run are held at a time.
    let rows = evsim::sim::estimated_rows(&scenario, options.output_step)?;
    evsim::sim::check_rows(2.0 * rows, Some(a.max_rows), || {
        format!(
            "the reference and one run at an output step of {} s",
            Short(options.output_step)
        )
    })?;
    let outputs = prepare_outputs(
        &[("--csv", a.csv.as_deref()), ("--plot", a.plot.as_deref())],
        &[&a.scenario.scenario],
    )?;
    let total =
        (options.solvers.len() * options.tolerances().len()) as u64 * u64::from(options.repeats);
    let bar = if std::io::stderr().is_terminal() {
        let bar = indicatif::ProgressBar::new(total);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} runs, {elapsed}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_message("study");
        Some(bar)
    } else {
        None
    };
    let result = study::run_study(&scenario, &options, |done, _| {
        if let Some(b) = &bar {
            b.set_position(done);
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let study = result?;
    if let Some(out) = &outputs[0] {
        out.write(|w| study.write_csv(w).map_err(std::io::Error::other))?;
    }
    if let Some(out) = &outputs[1] {
        let title = format!(
            "work-precision on '{}' (reference: {} at rtol {:e})",
            study.scenario, study.reference_solver, study.reference_rtol
        );
        let svg = evsim::plot::log_log_svg(
            &title,
            "median wall time [s]",
            "error (max relative, charge/speed/distance)",
            &study.series(),
        )
        .map_err(internal)?;
        out.write_str(&svg)?;
    }
    if a.json {
        emit(&json(&study)?)?;
    } else {
        emit(&study.table())?;
    }
    failed_points(
        "study",
        "rtol",
        study
            .points
            .iter()
            .filter_map(|p| p.failure.as_deref().map(|f| (p.solver, p.rtol, f))),
        study.points.len(),
    )
}

fn compare_cmd(a: CompareArgs) -> CliResult {
    if a.scenarios.len() < 2 {
        return Err(Failure::input("compare needs two or more --scenario"));
    }
    let options = sim_options(&a.solver)?;
    let scenarios: Vec<Scenario> = a
        .scenarios
        .iter()
        .map(|s| Scenario::load(s))
        .collect::<Result<_, _>>()?;
    // All runs are held at once.
    let mut rows = 0.0;
    for s in &scenarios {
        rows += evsim::sim::estimated_rows(s, options.output_step)?;
    }
    evsim::sim::check_rows(rows, options.max_rows, || {
        format!(
            "{} runs compared at an output step of {} s",
            scenarios.len(),
            Short(options.output_step)
        )
    })?;
    let names: Vec<&str> = a.scenarios.iter().map(String::as_str).collect();
    let outputs = prepare_outputs(&[("--plot", a.plot.as_deref())], &names)?;
    let mut runs = Vec::new();
    for s in &scenarios {
        runs.push(simulate(s, &options).map_err(|e| {
            let reached = e.partial.as_ref().and_then(|p| p.last()).map(|x| x.out.t);
            solver_failure(&e.error, reached, &[])
        })?);
    }
    if let Some(out) = &outputs[0] {
        let labelled: Vec<(&str, &Simulation)> = scenarios
            .iter()
            .map(|s| s.name.as_str())
            .zip(runs.iter())
            .collect();
        let shown: Vec<String> = a
            .scenarios
            .iter()
            .map(|s| evsim::scenario::sanitize(s))
            .collect();
        let title = format!(
            "evsim: {} compared, {} at rtol {:e}",
            shown.join(" vs "),
            options.solver,
            options.rtol
        );
        let svg = evsim::plot::time_histories_svg(&title, &labelled).map_err(internal)?;
        out.write_str(&svg)?;
    }
    let summaries: Vec<Summary> = runs.iter().map(|r| Summary::new(r, None)).collect();
    if a.json {
        return emit(&json(&summaries)?);
    }
    type Row = (&'static str, fn(&Summary) -> String);
    let rows: [Row; 10] = [
        ("top speed [m/s]", |s| report::fixed(s.v_max, 4)),
        ("final speed [m/s]", |s| report::fixed(s.final_state.v, 6)),
        ("distance [m]", |s| report::fixed(s.final_state.x, 3)),
        ("charge drawn [C]", |s| report::fixed(s.charge_drawn, 3)),
        ("charge regenerated [C]", |s| {
            report::fixed(s.charge_regenerated, 3)
        }),
        ("net charge drawn [C]", |s| {
            report::fixed(s.net_charge_drawn, 3)
        }),
        ("battery energy [J]", |s| report::fixed(s.energy_battery, 2)),
        ("peak current [A]", |s| {
            report::fixed(s.peak_motor_current, 3)
        }),
        ("band entries", |s| {
            s.events
                .iter()
                .filter(|e| e.kind == evsim::sim::EventKind::BandEntry)
                .count()
                .to_string()
        }),
        ("steps / RHS evals", |s| {
            format!("{} / {}", s.stats.steps, s.stats.rhs_evals)
        }),
    ];
    let mut text = format!("{:<24}", "");
    for s in &summaries {
        text.push_str(&format!("{:>20}", s.scenario));
    }
    text.push('\n');
    for (name, get) in rows {
        text.push_str(&format!("{name:<24}"));
        for s in &summaries {
            text.push_str(&format!("{:>20}", get(s)));
        }
        text.push('\n');
    }
    emit(&text)
}

fn delta_cmd(a: DeltaStudyArgs) -> CliResult {
    if a.scenario.delta.is_some() {
        return Err(Failure::input(
            "--delta does not apply to delta-study, which runs every δ of --deltas",
        ));
    }
    let scenario = load_scenario(&a.scenario)?;
    require_available(&a.solvers)?;
    if a.deltas.len() > MAX_DELTAS {
        return Err(Failure::input(format!(
            "--deltas has {} values, more than {MAX_DELTAS}",
            a.deltas.len()
        )));
    }
    // Every δ must make a valid scenario before any run.
    for &d in &a.deltas {
        scenario.with(|s| s.params.delta = d)?;
    }
    let outputs = prepare_outputs(&[("--plot", a.plot.as_deref())], &[&a.scenario.scenario])?;
    let solvers: Vec<SolverKind> = a.solvers.iter().map(|&s| s.into()).collect();
    let points = study::delta_study(&scenario, &a.deltas, &solvers, a.rtol)?;
    if let Some(out) = &outputs[0] {
        let series: Vec<evsim::plot::Series> = a
            .solvers
            .iter()
            .map(|&s| {
                (
                    format!("{s} RHS evals"),
                    points
                        .iter()
                        .filter(|p| p.solver == s.into() && p.failure.is_none())
                        .map(|p| (p.delta, p.rhs_evals as f64))
                        .collect(),
                )
            })
            .collect();
        let title = format!(
            "solver cost against the saturation width, '{}' at rtol {:e}",
            scenario.name, a.rtol
        );
        let svg = evsim::plot::log_log_svg(&title, "delta [rad/s]", "RHS evaluations", &series)
            .map_err(internal)?;
        out.write_str(&svg)?;
    }
    if a.json {
        emit(&json(&points)?)?;
    } else {
        emit(&study::delta_table(&scenario.name, a.rtol, &points))?;
    }
    failed_points(
        "delta-study",
        "delta",
        points
            .iter()
            .filter_map(|p| p.failure.as_deref().map(|f| (p.solver, p.delta, f))),
        points.len(),
    )
}
