//! The `evsim` commands: parse (clap), call the library, print.
//!
//! Exit codes: 0 success; 2 bad input (one line on stderr naming the problem); 1 a solver
//! failure (CVODE's flag and the time reached on stderr, and whatever was computed still
//! written).

pub mod args;
pub mod sweep;

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};

use evsim::Error;
use evsim::report::{self, Summary};
use evsim::scenario::{BUILTIN_NAMES, Scenario};
use evsim::sim::{CvodeSettings, SimError, SimOptions, Simulation, SolverKind, simulate};
use evsim::study::{self, StudyOptions};

use args::{
    Command, CompareArgs, DeltaStudyArgs, EventsArgs, ScenarioArgs, ScenarioCommand, SimulateArgs,
    SolverArgs, StudyArgs,
};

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
        Command::Sweep(a) => sweep::sweep_cmd(a),
        Command::Merge(a) => sweep::merge_cmd(a),
        Command::Scenario(ScenarioCommand::List) => {
            for name in BUILTIN_NAMES {
                let s = Scenario::builtin(name).expect("built-in names resolve");
                println!("{name:<10} {}", s.description);
            }
            Ok(())
        }
        Command::Scenario(ScenarioCommand::Show { name }) => {
            print!("{}", Scenario::load(&name)?.to_toml());
            Ok(())
        }
    }
}

fn load_scenario(a: &ScenarioArgs) -> Result<Scenario, Failure> {
    let mut s = Scenario::load(&a.scenario)?;
    if let Some(d) = a.delta {
        s.params.delta = d;
    }
    if let Some(v) = a.battery_voltage {
        s.variants.battery_voltage = v;
    }
    if let Some(c) = a.cutoff {
        s.variants.cutoff = c;
    }
    if let Some(n) = a.cycles {
        s.cycles = n;
    }
    s.validate()?;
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
        ..SimOptions::default()
    };
    options.validate()?;
    Ok(options)
}

/// Create an output file up front, so a bad path is reported before any work is done.
fn create(path: &Path) -> Result<File, Failure> {
    File::create(path).map_err(|e| Failure::input(format!("cannot write {}: {e}", path.display())))
}

fn write_with(
    path: &Path,
    file: File,
    f: impl FnOnce(&mut BufWriter<File>) -> Result<(), String>,
) -> CliResult {
    let mut w = BufWriter::new(file);
    f(&mut w)
        .and_then(|_| w.flush().map_err(|e| e.to_string()))
        .map_err(|e| internal(format!("writing {}: {e}", path.display())))
}

fn plot_runs(path: &Path, title: &str, runs: &[(&str, &Simulation)]) -> CliResult {
    evsim::plot::time_histories(path, title, runs).map_err(internal)
}

/// A solver failure: exit code 1 (2 if the solver rejected an option), with the time reached
/// and the files the partial trajectory went to.
fn solver_failure(error: &Error, reached: Option<f64>, saved: &[&PathBuf]) -> Failure {
    let reached = reached
        .map(|t| format!("; reached t = {t}"))
        .unwrap_or_default();
    let kept = if saved.is_empty() {
        String::new()
    } else {
        let names: Vec<String> = saved.iter().map(|p| p.display().to_string()).collect();
        format!("; trajectory so far written to {}", names.join(", "))
    };
    Failure {
        code: if error.is_input_error() { 2 } else { 1 },
        message: format!("{error}{reached}{kept}"),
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

fn print_json(value: &impl serde::Serialize) -> CliResult {
    println!("{}", serde_json::to_string_pretty(value).map_err(internal)?);
    Ok(())
}

fn simulate_cmd(a: SimulateArgs) -> CliResult {
    let scenario = load_scenario(&a.scenario)?;
    let options = sim_options(&a.solver)?;
    let csv_file = a.csv.as_deref().map(create).transpose()?;
    let plot_file = a.plot.as_deref().map(create).transpose()?;
    drop(plot_file); // plotters writes the file itself; creating it checked the path
    let (sim, error) = run_keeping_partial(&scenario, &options)?;
    let mut saved = Vec::new();
    if let (Some(path), Some(file)) = (&a.csv, csv_file) {
        write_with(path, file, |w| {
            report::write_csv(&sim, w).map_err(|e| e.to_string())
        })?;
        saved.push(path);
    }
    if let Some(path) = &a.plot {
        let title = format!(
            "evsim: scenario '{}', {} at rtol {:e}",
            scenario.name, sim.solver, sim.rtol
        );
        plot_runs(path, &title, &[(scenario.name.as_str(), &sim)])?;
        saved.push(path);
    }
    if a.json {
        let summary = Summary::new(&sim, error.as_ref().map(|e| e.to_string()));
        print_json(&summary)?;
    } else {
        print!("{}", report::human_summary(&scenario, &sim));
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
        print_json(&events)?;
    } else {
        print!("{}", report::event_table(&sim));
    }
    match error {
        None => Ok(()),
        Some(err) => Err(solver_failure(&err, sim.last().map(|x| x.out.t), &[])),
    }
}

fn study_cmd(a: StudyArgs) -> CliResult {
    let scenario = load_scenario(&a.scenario)?;
    for s in &a.solvers {
        if !s.available() {
            return Err(Failure::input(format!(
                "solver '{s}' is not in this build (no `sundials` feature)"
            )));
        }
    }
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
    };
    options.validate()?;
    if !options.reference().available() {
        return Err(Failure::input(format!(
            "reference solver '{}' is not in this build",
            options.reference()
        )));
    }
    let csv_file = a.csv.as_deref().map(create).transpose()?;
    drop(a.plot.as_deref().map(create).transpose()?);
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
    if let (Some(path), Some(file)) = (&a.csv, csv_file) {
        write_with(path, file, |w| {
            study.write_csv(w).map_err(|e| e.to_string())
        })?;
    }
    if let Some(path) = &a.plot {
        let title = format!(
            "work-precision on '{}' (reference: {} at rtol {:e})",
            study.scenario, study.reference_solver, study.reference_rtol
        );
        evsim::plot::log_log(
            path,
            &title,
            "median wall time [s]",
            "error (max relative, charge/speed/distance)",
            &study.series(),
        )
        .map_err(internal)?;
    }
    if a.json {
        print_json(&study)?;
    } else {
        print!("{}", study.table());
    }
    Ok(())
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
    drop(a.plot.as_deref().map(create).transpose()?);
    let mut runs = Vec::new();
    for s in &scenarios {
        runs.push(simulate(s, &options).map_err(|e| {
            let reached = e.partial.as_ref().and_then(|p| p.last()).map(|x| x.out.t);
            solver_failure(&e.error, reached, &[])
        })?);
    }
    if let Some(path) = &a.plot {
        let labelled: Vec<(&str, &Simulation)> = scenarios
            .iter()
            .map(|s| s.name.as_str())
            .zip(runs.iter())
            .collect();
        let title = format!(
            "evsim: {} compared, {} at rtol {:e}",
            a.scenarios.join(" vs "),
            options.solver,
            options.rtol
        );
        plot_runs(path, &title, &labelled)?;
    }
    let summaries: Vec<Summary> = runs.iter().map(|r| Summary::new(r, None)).collect();
    if a.json {
        print_json(&summaries)?;
        return Ok(());
    }
    type Row = (&'static str, fn(&Summary) -> String);
    let rows: [Row; 10] = [
        ("top speed [m/s]", |s| format!("{:.4}", s.v_max)),
        ("final speed [m/s]", |s| format!("{:.6}", s.final_state.v)),
        ("distance [m]", |s| format!("{:.3}", s.final_state.x)),
        ("charge drawn [C]", |s| format!("{:.3}", s.charge_drawn)),
        ("charge regenerated [C]", |s| {
            format!("{:.3}", s.charge_regenerated)
        }),
        ("net charge drawn [C]", |s| {
            format!("{:.3}", s.net_charge_drawn)
        }),
        ("battery energy [J]", |s| format!("{:.2}", s.energy_battery)),
        ("peak current [A]", |s| {
            format!("{:.3}", s.peak_motor_current)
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
    print!("{:<24}", "");
    for s in &summaries {
        print!("{:>20}", s.scenario);
    }
    println!();
    for (name, get) in rows {
        print!("{name:<24}");
        for s in &summaries {
            print!("{:>20}", get(s));
        }
        println!();
    }
    Ok(())
}

fn delta_cmd(a: DeltaStudyArgs) -> CliResult {
    let scenario = load_scenario(&a.scenario)?;
    for s in &a.solvers {
        if !s.available() {
            return Err(Failure::input(format!(
                "solver '{s}' is not in this build (no `sundials` feature)"
            )));
        }
    }
    drop(a.plot.as_deref().map(create).transpose()?);
    let solvers: Vec<SolverKind> = a.solvers.iter().map(|&s| s.into()).collect();
    let points = study::delta_study(&scenario, &a.deltas, &solvers, a.rtol)?;
    if let Some(path) = &a.plot {
        let series: Vec<evsim::plot::Series> = a
            .solvers
            .iter()
            .map(|&s| {
                (
                    format!("{s} RHS evals"),
                    points
                        .iter()
                        .filter(|p| p.solver == s.into())
                        .map(|p| (p.delta, p.rhs_evals as f64))
                        .collect(),
                )
            })
            .collect();
        let title = format!(
            "solver cost against the saturation width, '{}' at rtol {:e}",
            scenario.name, a.rtol
        );
        evsim::plot::log_log(path, &title, "delta [rad/s]", "RHS evaluations", &series)
            .map_err(internal)?;
    }
    if a.json {
        print_json(&points)?;
    } else {
        print!("{}", study::delta_table(&scenario.name, a.rtol, &points));
    }
    Ok(())
}
