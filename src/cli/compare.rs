//! `evsim compare`: any number of runs, each a scenario with its own settings, side by side.

use std::path::PathBuf;

use clap::Parser;
use serde::Serialize;

use evsim::report::{self, Short, Summary};
use evsim::sim::{EventKind, SimOptions, Simulation, SolverKind, simulate};

use super::args::{CompareArgs, RunSpec, ScenarioChanges, SolverArgs};
use super::input::{self, Loaded, Stdin};
use super::output::emit;
use super::{
    CliResult, Failure, csv_io, internal, json, prepare_outputs, require_available, sim_options,
    solver_failure, stdout_csv,
};

/// The most runs of one comparison.
const MAX_RUNS: usize = 64;

/// One run: what it is called, its scenario and its solver settings.
struct Run {
    label: String,
    /// A --run's label is its text, which may leave out compare's shared settings.
    from_run: bool,
    loaded: Loaded,
    options: SimOptions,
}

/// The summary figures compared, as `simulate --json` names them.
#[derive(Debug, Clone, Copy, Serialize, Default)]
struct Figures {
    v_max: f64,
    t_v_max: f64,
    #[serde(rename = "final")]
    final_state: FinalFigures,
    #[serde(rename = "charge_drawn_C")]
    charge_drawn: f64,
    #[serde(rename = "charge_regenerated_C")]
    charge_regenerated: f64,
    #[serde(rename = "net_charge_drawn_C")]
    net_charge_drawn: f64,
    #[serde(rename = "energy_battery_J")]
    energy_battery: f64,
    #[serde(rename = "peak_motor_current_A")]
    peak_motor_current: f64,
    #[serde(rename = "peak_charging_current_A")]
    peak_charging_current: f64,
    band_entries: f64,
    stats: StatFigures,
}

#[derive(Debug, Clone, Copy, Serialize, Default)]
struct FinalFigures {
    t: f64,
    v: f64,
    x: f64,
}

#[derive(Debug, Clone, Copy, Serialize, Default)]
struct StatFigures {
    steps: f64,
    rhs_evals: f64,
    jac_evals: f64,
}

/// A figure: its text-table name, its CSV name, its decimals in the table, how to read it.
type Figure = (&'static str, &'static str, usize, fn(&Figures) -> f64);

const FIGURES: [Figure; 15] = [
    ("top speed [m/s]", "v_max", 4, |f| f.v_max),
    ("at t [s]", "t_v_max", 3, |f| f.t_v_max),
    ("final time [s]", "final_t", 3, |f| f.final_state.t),
    ("final speed [m/s]", "final_v", 6, |f| f.final_state.v),
    ("distance [m]", "final_x", 3, |f| f.final_state.x),
    ("charge drawn [C]", "charge_drawn_C", 3, |f| f.charge_drawn),
    ("charge regenerated [C]", "charge_regenerated_C", 3, |f| {
        f.charge_regenerated
    }),
    ("net charge drawn [C]", "net_charge_drawn_C", 3, |f| {
        f.net_charge_drawn
    }),
    ("battery energy [J]", "energy_battery_J", 2, |f| {
        f.energy_battery
    }),
    ("peak current [A]", "peak_motor_current_A", 3, |f| {
        f.peak_motor_current
    }),
    ("peak charging [A]", "peak_charging_current_A", 3, |f| {
        f.peak_charging_current
    }),
    ("band entries", "band_entries", 0, |f| f.band_entries),
    ("steps", "steps", 0, |f| f.stats.steps),
    ("RHS evals", "rhs_evals", 0, |f| f.stats.rhs_evals),
    ("Jacobian evals", "jac_evals", 0, |f| f.stats.jac_evals),
];

impl Figures {
    fn new(s: &Summary, sim: &Simulation) -> Self {
        Figures {
            v_max: s.v_max,
            t_v_max: s.t_v_max,
            final_state: FinalFigures {
                t: s.final_state.t,
                v: s.final_state.v,
                x: s.final_state.x,
            },
            charge_drawn: s.charge_drawn,
            charge_regenerated: s.charge_regenerated,
            net_charge_drawn: s.net_charge_drawn,
            energy_battery: s.energy_battery,
            peak_motor_current: s.peak_motor_current,
            peak_charging_current: s.peak_charging_current,
            band_entries: sim
                .events
                .iter()
                .filter(|e| e.kind == EventKind::BandEntry)
                .count() as f64,
            stats: StatFigures {
                steps: s.stats.steps as f64,
                rhs_evals: s.stats.rhs_evals as f64,
                jac_evals: s.stats.jac_evals as f64,
            },
        }
    }

    /// `self − base`, figure by figure.
    fn minus(&self, base: &Figures) -> Figures {
        let d = |a: f64, b: f64| a - b;
        Figures {
            v_max: d(self.v_max, base.v_max),
            t_v_max: d(self.t_v_max, base.t_v_max),
            final_state: FinalFigures {
                t: d(self.final_state.t, base.final_state.t),
                v: d(self.final_state.v, base.final_state.v),
                x: d(self.final_state.x, base.final_state.x),
            },
            charge_drawn: d(self.charge_drawn, base.charge_drawn),
            charge_regenerated: d(self.charge_regenerated, base.charge_regenerated),
            net_charge_drawn: d(self.net_charge_drawn, base.net_charge_drawn),
            energy_battery: d(self.energy_battery, base.energy_battery),
            peak_motor_current: d(self.peak_motor_current, base.peak_motor_current),
            peak_charging_current: d(self.peak_charging_current, base.peak_charging_current),
            band_entries: d(self.band_entries, base.band_entries),
            stats: StatFigures {
                steps: d(self.stats.steps, base.stats.steps),
                rhs_evals: d(self.stats.rhs_evals, base.stats.rhs_evals),
                jac_evals: d(self.stats.jac_evals, base.stats.jac_evals),
            },
        }
    }
}

/// A run in `compare --json`: its number, its label and its `simulate --json` summary.
#[derive(Serialize)]
struct RunJson<'a> {
    run: usize,
    label: &'a str,
    #[serde(flatten)]
    summary: &'a Summary,
}

/// A run's figures less the first run's.
#[derive(Serialize)]
struct DifferenceJson<'a> {
    run: usize,
    label: &'a str,
    against_run: usize,
    #[serde(flatten)]
    figures: Figures,
}

#[derive(Serialize)]
struct CompareJson<'a> {
    runs: Vec<RunJson<'a>>,
    differences: Vec<DifferenceJson<'a>>,
}

/// The changes of a `--run`: its own, and compare's where it gives none (a flag of compare's
/// gives way to the run's --set of the same key).
fn merged_changes(common: &ScenarioChanges, spec: &RunSpec) -> ScenarioChanges {
    let sets = |key: &str| spec.set.iter().any(|s| s.trim_start().starts_with(key));
    ScenarioChanges {
        set: common.set.iter().chain(&spec.set).cloned().collect(),
        profile: spec.profile.clone().or_else(|| {
            (!sets("profile.points"))
                .then(|| common.profile.clone())
                .flatten()
        }),
        delta: spec
            .delta
            .or(common.delta.filter(|_| !sets("parameters.delta"))),
        battery_voltage: spec
            .battery_voltage
            .or(common.battery_voltage.filter(|_| !sets("battery_voltage"))),
        cutoff: spec.cutoff.or(common.cutoff.filter(|_| !sets("cutoff"))),
        cycles: spec.cycles.or(common.cycles.filter(|_| !sets("cycles"))),
    }
}

/// Solver settings with `solver` (the Jacobian choice kept only for CVODE).
fn with_solver(base: &SolverArgs, solver: super::args::Solver, rtol: f64) -> SolverArgs {
    SolverArgs {
        solver,
        rtol,
        jacobian: base
            .jacobian
            .filter(|_| SolverKind::from(solver) == SolverKind::Cvode),
        ..base.clone()
    }
}

fn runs(a: &CompareArgs) -> Result<Vec<Run>, Failure> {
    let mut stdin = Stdin::default();
    let mut runs = Vec::new();
    // The lists apply to seed when no scenario is named.
    let lists = !a.solvers.is_empty() || !a.rtols.is_empty();
    let scenarios: Vec<String> = if a.scenarios.is_empty() && (a.runs.is_empty() || lists) {
        vec!["seed".into()]
    } else {
        a.scenarios.clone()
    };
    require_available(&a.solvers)?;
    let solvers = if a.solvers.is_empty() {
        vec![a.solver.solver]
    } else {
        a.solvers.clone()
    };
    let rtols = if a.rtols.is_empty() {
        vec![a.solver.rtol]
    } else {
        a.rtols.clone()
    };
    if a.solver.jacobian.is_some() && !solvers.contains(&super::args::Solver::Cvode) {
        return Err(Failure::input("--jacobian applies to --solver cvode only"));
    }
    for name in &scenarios {
        let loaded = input::load(name, &a.changes, &mut stdin)?;
        for &solver in &solvers {
            for &rtol in &rtols {
                let mut label = loaded.described();
                if solvers.len() > 1 {
                    label.push_str(&format!(", {solver}"));
                }
                if rtols.len() > 1 {
                    label.push_str(&format!(", rtol {}", Short(rtol)));
                }
                runs.push(Run {
                    label,
                    from_run: false,
                    loaded: loaded.clone(),
                    options: sim_options(&with_solver(&a.solver, solver, rtol))?,
                });
            }
        }
    }
    for text in &a.runs {
        let words = input::split_words(text)?;
        let shown = evsim::scenario::sanitize(text.trim());
        let spec = RunSpec::try_parse_from(&words).map_err(|e| {
            let first = e.to_string();
            let first = first
                .lines()
                .next()
                .unwrap_or("")
                .trim_start_matches("error: ");
            Failure::input(format!("--run '{shown}': {first}"))
        })?;
        if spec.scenario.is_some() && spec.scenario_flag.is_some() {
            return Err(Failure::input(format!(
                "--run '{shown}' names its scenario twice"
            )));
        }
        let name = spec
            .scenario
            .clone()
            .or(spec.scenario_flag.clone())
            .unwrap_or_else(|| "seed".into());
        let loaded = input::load(&name, &merged_changes(&a.changes, &spec), &mut stdin)?;
        let solver = spec.solver.unwrap_or(a.solver.solver);
        if !solver.available() {
            return Err(Failure::input(format!(
                "--run '{shown}': solver '{solver}' is not in this build (no `sundials` feature)"
            )));
        }
        let mut solver_args = with_solver(&a.solver, solver, spec.rtol.unwrap_or(a.solver.rtol));
        solver_args.atol = spec.atol.or(a.solver.atol);
        if spec.jacobian.is_some() {
            solver_args.jacobian = spec.jacobian;
        }
        runs.push(Run {
            label: shown,
            from_run: true,
            loaded,
            options: sim_options(&solver_args)?,
        });
    }
    if runs.len() < 2 {
        return Err(Failure::input(
            "compare needs two or more runs: --scenario A --scenario B, --solvers a,b, --rtols x,y or --run '…' (see compare --help)",
        ));
    }
    if runs.len() > MAX_RUNS {
        return Err(Failure::input(format!(
            "compare has {} runs, more than {MAX_RUNS}",
            runs.len()
        )));
    }
    Ok(runs)
}

pub fn compare_cmd(a: CompareArgs) -> CliResult {
    let csv_to_stdout = stdout_csv(a.csv.as_deref(), a.json)?;
    let runs = runs(&a)?;
    // All runs are held at once.
    let mut rows = 0.0;
    for r in &runs {
        rows += evsim::sim::estimated_rows(&r.loaded.scenario, r.options.output_step)?;
    }
    evsim::sim::check_rows(rows, runs[0].options.max_rows, || {
        format!(
            "{} runs compared at an output step of {} s",
            runs.len(),
            Short(runs[0].options.output_step)
        )
    })?;
    let inputs: Vec<PathBuf> = runs.iter().flat_map(|r| r.loaded.inputs.clone()).collect();
    let outputs = prepare_outputs(
        &[("--plot", a.plot.as_deref()), ("--csv", a.csv.as_deref())],
        &inputs,
    )?;
    let mut sims = Vec::new();
    for r in &runs {
        sims.push(simulate(&r.loaded.scenario, &r.options).map_err(|e| {
            let reached = e.partial.as_ref().and_then(|p| p.last()).map(|x| x.out.t);
            let mut f = solver_failure(&e.error, reached, &[]);
            f.message = format!("run '{}': {}", r.label, f.message);
            f
        })?);
    }
    if let Some(out) = &outputs[0] {
        let labelled: Vec<(&str, &Simulation)> = runs
            .iter()
            .map(|r| r.label.as_str())
            .zip(sims.iter())
            .collect();
        let title = if runs.iter().all(|r| {
            r.options.solver == runs[0].options.solver && r.options.rtol == runs[0].options.rtol
        }) {
            format!(
                "evsim: {} compared, {} at rtol {:e}",
                runs.len(),
                runs[0].options.solver,
                runs[0].options.rtol
            )
        } else {
            format!("evsim: {} runs compared", runs.len())
        };
        let svg = evsim::plot::time_histories_svg(&title, &labelled).map_err(internal)?;
        out.write_str(&svg)?;
    }
    let summaries: Vec<Summary> = sims.iter().map(|r| Summary::new(r, None)).collect();
    let figures: Vec<Figures> = summaries
        .iter()
        .zip(&sims)
        .map(|(s, sim)| Figures::new(s, sim))
        .collect();
    let write_csv = |w: &mut dyn std::io::Write| {
        write_compare_csv(&runs, &summaries, &figures, w).map_err(csv_io)
    };
    if let Some(out) = &outputs[1] {
        out.write(write_csv)?;
    }
    if csv_to_stdout {
        return super::output::emit_with(write_csv);
    }
    if a.json {
        let doc = CompareJson {
            runs: runs
                .iter()
                .zip(&summaries)
                .enumerate()
                .map(|(k, (r, s))| RunJson {
                    run: k + 1,
                    label: &r.label,
                    summary: s,
                })
                .collect(),
            differences: runs
                .iter()
                .zip(&figures)
                .enumerate()
                .skip(1)
                .map(|(k, (r, f))| DifferenceJson {
                    run: k + 1,
                    label: &r.label,
                    against_run: 1,
                    figures: f.minus(&figures[0]),
                })
                .collect(),
        };
        return emit(&json(&doc)?);
    }
    emit(&table(&runs, &figures))
}

fn number(x: f64, decimals: usize) -> String {
    report::fixed(x, decimals)
}

/// The side-by-side table: a legend of the runs, their figures, then each run's differences
/// against the first.
fn table(runs: &[Run], figures: &[Figures]) -> String {
    let mut text = String::new();
    for (k, r) in runs.iter().enumerate() {
        text.push_str(&format!("run {}: {}", k + 1, r.label));
        if r.from_run
            || !(r.label.contains(", rtol") || r.label.contains(&format!(", {}", r.options.solver)))
        {
            text.push_str(&format!(
                " ({} at rtol {:e})",
                r.options.solver, r.options.rtol
            ));
        }
        text.push('\n');
    }
    let width = |cells: &dyn Fn(usize) -> String| {
        (0..runs.len())
            .map(|k| cells(k).len())
            .max()
            .unwrap_or(0)
            .max(8)
            + 2
    };
    text.push('\n');
    let name_w = 24;
    let block =
        |text: &mut String, title: &str, ks: &[usize], value: &dyn Fn(usize, &Figure) -> String| {
            let col_w = FIGURES
                .iter()
                .map(|f| width(&|k| value(k, f)))
                .max()
                .unwrap_or(10);
            text.push_str(&format!("{title:<name_w$}"));
            for &k in ks {
                text.push_str(&format!("{:>col_w$}", format!("run {}", k + 1)));
            }
            text.push('\n');
            for f in &FIGURES {
                text.push_str(&format!("  {:<w$}", f.0, w = name_w - 2));
                for &k in ks {
                    text.push_str(&format!("{:>col_w$}", value(k, f)));
                }
                text.push('\n');
            }
        };
    let all: Vec<usize> = (0..runs.len()).collect();
    block(&mut text, "figures", &all, &|k, f| {
        number((f.3)(&figures[k]), f.2)
    });
    text.push('\n');
    let rest: Vec<usize> = (1..runs.len()).collect();
    block(&mut text, "difference from run 1", &rest, &|k, f| {
        let d = (f.3)(&figures[k]) - (f.3)(&figures[0]);
        let s = number(d, f.2);
        if d > 0.0 { format!("+{s}") } else { s }
    });
    text
}

/// One row per run: its settings, its figures, and their differences against the first run
/// (`diff_` columns).
fn write_compare_csv(
    runs: &[Run],
    summaries: &[Summary],
    figures: &[Figures],
    out: &mut dyn std::io::Write,
) -> csv::Result<()> {
    let mut w = csv::Writer::from_writer(out);
    let mut header: Vec<String> = [
        "run", "label", "scenario", "solver", "rtol", "atol", "status",
    ]
    .map(String::from)
    .to_vec();
    header.extend(FIGURES.iter().map(|f| f.1.to_string()));
    header.extend(FIGURES.iter().map(|f| format!("diff_{}", f.1)));
    w.write_record(&header)?;
    for (k, ((r, s), f)) in runs.iter().zip(summaries).zip(figures).enumerate() {
        let mut row = vec![
            (k + 1).to_string(),
            r.label.clone(),
            s.scenario.clone(),
            s.solver.clone(),
            Short(s.rtol).to_string(),
            Short(s.atol).to_string(),
            s.status.to_string(),
        ];
        row.extend(FIGURES.iter().map(|g| Short((g.3)(f)).to_string()));
        row.extend(
            FIGURES
                .iter()
                .map(|g| Short((g.3)(f) - (g.3)(&figures[0])).to_string()),
        );
        w.write_record(&row)?;
    }
    w.flush()?;
    Ok(())
}
