//! The `evsim` commands: parse (clap), call the library, print.
//!
//! Exit codes: 0 success; 2 bad input (one line on stderr naming the problem); 1 a solver
//! failure (the reason and the time reached on stderr; a partial trajectory goes to
//! `NAME.partial.EXT` beside each requested file, which is left as it was), a study with
//! failed points (after writing what succeeded), or an output that could not be written. A
//! closed stdout pipe is not an error (see [`output`]).

pub mod args;
mod compare;
pub mod cycle;
mod input;
pub mod output;
pub mod sensitivity;
pub mod sweep;

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use evsim::Error;
use evsim::report::{self, Short, Summary};
use evsim::scenario::{BUILTIN_NAMES, Scenario};
use evsim::sim::{CvodeSettings, SimError, SimOptions, Simulation, SolverKind, simulate};
use evsim::study::{self, StudyOptions};

use args::{
    Command, DeltaStudyArgs, EventsArgs, ScenarioArgs, ScenarioCommand, SimulateArgs, SolverArgs,
    StudyArgs,
};
use input::{Loaded, Stdin};
use output::{Output, check_distinct, emit, emit_with};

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
        Command::Compare(a) => compare::compare_cmd(a),
        Command::DeltaStudy(a) => delta_cmd(a),
        Command::Sensitivity(a) => sensitivity::run(a),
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
        Command::Scenario(ScenarioCommand::Show(a)) => {
            let loaded = input::load(&a.name, &a.changes, &mut Stdin::default())?;
            emit(&annotated_toml(&loaded))
        }
    }
}

/// A scenario's TOML form with each key's unit and meaning as a comment after it (and the
/// overrides that made it in a comment at the top).
fn annotated_toml(loaded: &Loaded) -> String {
    let mut text = String::new();
    if !loaded.overrides.is_empty() {
        text.push_str(&format!(
            "# with {}\n",
            evsim::scenario::sanitize(&loaded.overrides.join(", "))
        ));
    }
    let mut section = String::new();
    for line in loaded.scenario.to_toml().lines() {
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = format!("{name}.");
            text.push_str(line);
            text.push('\n');
            continue;
        }
        let key = line.split_once(" = ").map(|(k, _)| format!("{section}{k}"));
        match key.as_deref().and_then(evsim::scenario_keys::meaning) {
            Some(m) => text.push_str(&format!("{line:<32} # {m}\n")),
            None => {
                text.push_str(line);
                text.push('\n');
            }
        }
    }
    text
}

fn load_scenario(a: &ScenarioArgs) -> Result<Loaded, Failure> {
    input::load(&a.scenario, &a.changes, &mut Stdin::default())
}

pub(crate) fn sim_options(a: &SolverArgs) -> Result<SimOptions, Failure> {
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

/// The arguments that name existing files (a cycle or vehicle may also be a built-in name):
/// the inputs no output may overwrite.
pub(crate) fn existing_files(args: &[&str]) -> Vec<PathBuf> {
    args.iter()
        .filter(|s| Path::new(s).exists())
        .map(PathBuf::from)
        .collect()
}

/// Check the optional output files of a command: each writable, none the same file as a
/// scenario or as another output.
pub(crate) fn prepare_outputs(
    requested: &[(&'static str, Option<&Path>)],
    inputs: &[PathBuf],
) -> Result<Vec<Option<Output>>, Failure> {
    // `-` is stdout: nothing to prepare.
    let prepared: Vec<Option<Output>> = requested
        .iter()
        .map(|(_, p)| p.filter(|p| !is_stdout(p)).map(Output::prepare).transpose())
        .collect::<Result<_, _>>()?;
    let named: Vec<(&str, &Output)> = requested
        .iter()
        .zip(&prepared)
        .filter_map(|((flag, _), o)| o.as_ref().map(|o| (*flag, o)))
        .collect();
    check_distinct(&named, inputs)?;
    Ok(prepared)
}

/// Whether an output path is `-`, stdout.
fn is_stdout(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// At most one output on stdout: `--csv -` and `--json` (or the text that stdout would
/// otherwise carry) cannot share it.
pub(crate) fn stdout_csv(csv: Option<&Path>, json: bool) -> Result<bool, Failure> {
    let to_stdout = csv.is_some_and(is_stdout);
    if to_stdout && json {
        return Err(Failure::input(
            "--csv - and --json both write to stdout; give --csv a file",
        ));
    }
    Ok(to_stdout)
}

/// A csv writer's error as the I/O error it wraps (so a closed stdout pipe is recognised).
pub(crate) fn csv_io(e: csv::Error) -> std::io::Error {
    match e.into_kind() {
        csv::ErrorKind::Io(e) => e,
        other => std::io::Error::other(format!("{other:?}")),
    }
}

/// A solver failure: exit code 1 (2 if the solver rejected an option), with the time reached
/// and the files the partial trajectory went to.
pub(crate) fn solver_failure(error: &Error, reached: Option<f64>, saved: &[PathBuf]) -> Failure {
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

/// The figure format of `--plot`, refused (exit 2) unless `.svg` or `.png`.
pub(crate) fn plot_format(path: Option<&Path>) -> Result<Option<evsim::plot::Format>, Failure> {
    path.map(|p| {
        evsim::plot::Format::from_path(p).map_err(|_| {
            Failure::input(format!(
                "--plot {}: the file must end in .svg or .png",
                p.display()
            ))
        })
    })
    .transpose()
}

/// `--plot` of a figure drawn as SVG only (the cycle's panels, the tornado chart).
pub(crate) fn svg_only(path: Option<&Path>) -> Result<(), Failure> {
    match (plot_format(path)?, path) {
        (Some(evsim::plot::Format::Png), Some(p)) => Err(Failure::input(format!(
            "--plot {}: this figure is drawn as SVG only; name the file .svg",
            p.display()
        ))),
        _ => Ok(()),
    }
}

/// The panels of `--plot-vars` (default: the case study's nine).
pub(crate) fn plot_panels(names: Option<&[String]>) -> Result<Vec<evsim::plot::Panel>, Failure> {
    match names {
        None => Ok(evsim::plot::default_panels()),
        Some(names) => evsim::plot::panels(names).map_err(Failure::from),
    }
}

/// A failure of evsim's own output (plot, JSON): exit code 1.
pub(crate) fn internal(e: impl std::fmt::Display) -> Failure {
    Failure {
        code: 1,
        message: e.to_string(),
    }
}

pub(crate) fn json(value: &impl serde::Serialize) -> Result<String, Failure> {
    let mut text = serde_json::to_string_pretty(value).map_err(internal)?;
    text.push('\n');
    Ok(text)
}

/// The title of a run's figure: the scenario, every override, the solver and tolerance.
fn run_title(loaded: &Loaded, options: &SimOptions) -> String {
    format!(
        "evsim: scenario '{}'\n{}",
        loaded.described(),
        evsim::plot::solver_description(&options.resolved(&loaded.scenario))
    )
}

fn simulate_cmd(a: SimulateArgs) -> CliResult {
    let loaded = load_scenario(&a.scenario)?;
    let scenario = &loaded.scenario;
    let options = sim_options(&a.solver)?;
    let panels = plot_panels(a.plot_vars.as_deref())?;
    let csv_to_stdout = stdout_csv(a.csv.as_deref(), a.json)?;
    let on = evsim::model::ElementsOn::from(&scenario.elements);
    let columns = match &a.columns {
        None => None,
        Some(_) if a.csv.is_none() => {
            return Err(Failure::input(
                "--columns chooses the CSV's columns; give --csv too",
            ));
        }
        Some(names) => Some(report::select_columns(on, names).map_err(Failure::input)?),
    };
    let outputs = prepare_outputs(
        &[("--csv", a.csv.as_deref()), ("--plot", a.plot.as_deref())],
        &loaded.inputs,
    )?;
    // After the file checks, which say more (the same file twice, the scenario file).
    let format = plot_format(a.plot.as_deref())?;
    let (sim, error) = run_keeping_partial(scenario, &options)?;
    // A partial run goes beside the requested files, which keep what they had.
    let destination = |o: &Output| {
        if error.is_some() {
            o.partial()
        } else {
            Ok(o.clone())
        }
    };
    let provenance = report::Provenance {
        command: "evsim simulate".into(),
        overrides: loaded.overrides.clone(),
    };
    let write_csv = |w: &mut dyn std::io::Write| {
        report::write_csv_documented(&sim, &provenance, columns.as_deref(), w).map_err(csv_io)
    };
    let mut saved = Vec::new();
    if let Some(out) = &outputs[0] {
        let dest = destination(out)?;
        dest.write(write_csv)?;
        saved.push(dest.shown().to_path_buf());
    }
    if let Some(out) = &outputs[1] {
        let dest = destination(out)?;
        let bytes = evsim::plot::render_time_histories(
            format.unwrap_or(evsim::plot::Format::Svg),
            &run_title(&loaded, &options),
            &[(scenario.name.as_str(), &sim)],
            &panels,
        )
        .map_err(internal)?;
        dest.write_bytes(&bytes)?;
        saved.push(dest.shown().to_path_buf());
    }
    if csv_to_stdout {
        // Stdout carries the CSV alone.
        emit_with(write_csv)?;
    } else if a.json {
        let summary = Summary::new(&sim, error.as_ref().map(|e| e.to_string()));
        emit(&json(&summary)?)?;
    } else {
        let mut text = report::human_summary(scenario, &sim);
        if !loaded.overrides.is_empty() {
            // Right after the heading line.
            let at = text.find('\n').map_or(text.len(), |i| i + 1);
            text.insert_str(
                at,
                &format!("  {:<22}{}\n", "changes", loaded.overrides.join(", ")),
            );
        }
        emit(&text)?;
    }
    match error {
        None => Ok(()),
        Some(err) => Err(solver_failure(&err, sim.last().map(|x| x.out.t), &saved)),
    }
}

fn events_cmd(a: EventsArgs) -> CliResult {
    let loaded = load_scenario(&a.scenario)?;
    let options = sim_options(&a.solver)?;
    let (sim, error) = run_keeping_partial(&loaded.scenario, &options)?;
    if a.json {
        emit(&json(&report::event_records(&sim))?)?;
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
pub(crate) fn require_available(solvers: &[args::Solver]) -> CliResult {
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
    if let Some(cycle) = a.cycle.clone() {
        return cycle_study_cmd(a, &cycle);
    }
    let loaded = load_scenario(&a.scenario)?;
    let scenario = &loaded.scenario;
    let csv_to_stdout = stdout_csv(a.csv.as_deref(), a.json)?;
    require_available(&a.solvers)?;
    let options = study_options(&a, a.output_step)?;
    // The reference and one run are held at a time.
    let rows = evsim::sim::estimated_rows(scenario, options.output_step)?;
    evsim::sim::check_rows(2.0 * rows, Some(a.max_rows), || {
        format!(
            "the reference and one run at an output step of {} s",
            Short(options.output_step)
        )
    })?;
    let outputs = prepare_outputs(
        &[("--csv", a.csv.as_deref()), ("--plot", a.plot.as_deref())],
        &loaded.inputs,
    )?;
    // After the file checks, which say more (the same file twice, the scenario file).
    let format = plot_format(a.plot.as_deref())?;
    let total = (options.solvers.len() * options.tolerances().len()) as u64;
    let bar = if std::io::stderr().is_terminal() {
        let bar = indicatif::ProgressBar::new(total);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {pos}/{len} points, {elapsed}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_message("study");
        Some(bar)
    } else {
        None
    };
    let result = study::run_study(scenario, &options, |done, _| {
        if let Some(b) = &bar {
            b.set_position(done);
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let study = result?;
    if let Some(out) = &outputs[0] {
        out.write(|w| study.write_csv(w).map_err(csv_io))?;
    }
    if let Some(out) = &outputs[1] {
        let jacobian = if options.jacobian == evsim::sim::JacobianSource::DifferenceQuotient {
            ", difference-quotient Jacobian"
        } else {
            ""
        };
        let grid = if options.output_step == StudyOptions::default().output_step {
            String::new()
        } else {
            format!(", output step {} s", Short(options.output_step))
        };
        let title = format!(
            "work-precision on '{}'\nreference: {} at rtol {:e}{jacobian}{grid}",
            loaded.described(),
            study.reference_solver,
            study.reference_rtol
        );
        out.write_bytes(&study_figure(&study, &title, format)?)?;
    }
    study_report(&a, &study, &options, csv_to_stdout)
}

/// The study's options from its flags (`output_step`: the flag's, or a cycle's grid), checked.
fn study_options(a: &StudyArgs, output_step: f64) -> Result<StudyOptions, Failure> {
    let options = StudyOptions {
        solvers: a.solvers.iter().map(|&s| s.into()).collect(),
        rtol_from: a.rtol_from,
        rtol_to: a.rtol_to,
        per_decade: a.per_decade,
        repeats: a.repeats,
        min_time: a.min_time,
        reference_solver: a.reference_solver.map(Into::into),
        reference_rtol: a.reference_rtol,
        jacobian: a.jacobian.into(),
        output_step,
        max_rows: Some(a.max_rows),
        atol: a.atol,
        max_steps: Some(a.max_steps),
    };
    options.validate()?;
    if !options.reference().available() {
        return Err(Failure::input(format!(
            "reference solver '{}' is not in this build",
            options.reference()
        )));
    }
    Ok(options)
}

/// The work-precision diagram of a study, as SVG unless `format` says PNG.
fn study_figure(
    study: &study::Study,
    title: &str,
    format: Option<evsim::plot::Format>,
) -> Result<Vec<u8>, Failure> {
    evsim::plot::render_log_log(
        format.unwrap_or(evsim::plot::Format::Svg),
        title,
        "median wall time [s]",
        "error (max relative, charge/speed/distance)",
        &study.series(),
    )
    .map_err(internal)
}

/// A study's stdout (CSV, JSON or the table) and its exit status (failed points).
fn study_report(
    a: &StudyArgs,
    study: &study::Study,
    options: &StudyOptions,
    csv_to_stdout: bool,
) -> CliResult {
    if csv_to_stdout {
        emit_with(|w| study.write_csv(w).map_err(csv_io))?;
    } else if a.json {
        emit(&json(&report::StudyJson::new(study, options.atol))?)?;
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

/// `evsim study --cycle`: the work-precision study of a drive cycle.
fn cycle_study_cmd(a: StudyArgs, cycle: &str) -> CliResult {
    let trace = evsim::cycle::Trace::load(cycle)?;
    let vehicle = evsim::cycle::Vehicle::load(&a.vehicle)?;
    let csv_to_stdout = stdout_csv(a.csv.as_deref(), a.json)?;
    require_available(&a.solvers)?;
    let options = study_options(&a, evsim::cycle::GRID)?;
    let inputs = existing_files(&[cycle, a.vehicle.as_str()]);
    let outputs = prepare_outputs(
        &[("--csv", a.csv.as_deref()), ("--plot", a.plot.as_deref())],
        &inputs,
    )?;
    let format = plot_format(a.plot.as_deref())?;
    let study = study::run_cycle_study(&vehicle, &trace, &options, |_, _| {})?;
    if let Some(out) = &outputs[0] {
        out.write(|w| study.write_csv(w).map_err(csv_io))?;
    }
    if let Some(out) = &outputs[1] {
        let title = format!(
            "work-precision on the cycle '{}'\nreference: {} at rtol {:e}",
            study.scenario, study.reference_solver, study.reference_rtol
        );
        out.write_bytes(&study_figure(&study, &title, format)?)?;
    }
    study_report(&a, &study, &options, csv_to_stdout)
}

fn delta_cmd(a: DeltaStudyArgs) -> CliResult {
    if a.scenario.changes.delta.is_some()
        || a.scenario
            .changes
            .set
            .iter()
            .any(|s| s.trim_start().starts_with("parameters.delta"))
    {
        return Err(Failure::input(
            "--delta does not apply to delta-study, which runs every δ of --deltas",
        ));
    }
    let loaded = load_scenario(&a.scenario)?;
    let scenario = &loaded.scenario;
    let csv_to_stdout = stdout_csv(a.csv.as_deref(), a.json)?;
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
    let outputs = prepare_outputs(
        &[("--plot", a.plot.as_deref()), ("--csv", a.csv.as_deref())],
        &loaded.inputs,
    )?;
    // After the file checks, which say more (the same file twice, the scenario file).
    let format = plot_format(a.plot.as_deref())?;
    let solvers: Vec<SolverKind> = a.solvers.iter().map(|&s| s.into()).collect();
    let points = study::delta_study(scenario, &a.deltas, &solvers, a.rtol)?;
    if let Some(out) = &outputs[0] {
        let series: Vec<evsim::plot::Series> = a
            .solvers
            .iter()
            .map(|&s| study::delta_series(format!("{s} RHS evals"), s.into(), &points))
            .collect();
        let title = format!(
            "solver cost against the saturation width\n'{}', rtol {:e}",
            loaded.described(),
            a.rtol
        );
        let bytes = evsim::plot::render_log_log(
            format.unwrap_or(evsim::plot::Format::Svg),
            &title,
            "delta [rad/s]",
            "RHS evaluations",
            &series,
        )
        .map_err(internal)?;
        out.write_bytes(&bytes)?;
    }
    let records: Vec<report::DeltaJson> = points.iter().map(report::DeltaJson::from).collect();
    if let Some(out) = &outputs[1] {
        out.write(|w| report::write_delta_csv(&records, w).map_err(csv_io))?;
    }
    if csv_to_stdout {
        emit_with(|w| report::write_delta_csv(&records, w).map_err(csv_io))?;
    } else if a.json {
        emit(&json(&records)?)?;
    } else {
        emit(&study::delta_table(&loaded.described(), a.rtol, &points))?;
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
