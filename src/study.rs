//! Work-precision studies: error against cost over a range of tolerances, per backend.
//!
//! **The error** of a run is the largest, over the rows every run shares (the output grid
//! and the segment boundaries), of three relative errors against a reference run:
//! net charge drawn `q1 − q10`, speed and distance, each divided by the largest magnitude
//! that quantity reaches in the reference. It measures what a user reads, in the units in
//! which they read it. The charge books (drawn and regenerated) are reported beside it, each
//! relative to its own largest value, and kept out of the maximum: they follow the net
//! charge (their runs between crossings of i = 0 are its changes), and a drive that barely
//! regenerates would otherwise measure a tiny book against itself.
//!
//! **The reference** is computed once, at a far tighter tolerance (1e-13 by default), with
//! the *other* backend where the build has both, so that neither backend is judged against
//! itself.

use std::time::Instant;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::ode::JacobianSource;
use crate::scenario::Scenario;
use crate::sim::{CvodeSettings, SimOptions, Simulation, SolverKind, simulate};

/// The most timed runs of one study point.
pub const MAX_RUNS: u32 = 1000;

/// The timed runs of one point.
#[derive(Debug, Clone)]
pub struct Repeated<T> {
    /// Wall time of each run, s, in the order run.
    pub seconds: Vec<f64>,
    /// The last run's result.
    pub last: T,
}

impl<T> Repeated<T> {
    /// The median wall time, s (the upper median of an even count).
    pub fn median(&self) -> f64 {
        let mut t = self.seconds.clone();
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    }

    /// The wall time of all runs, s.
    pub fn total(&self) -> f64 {
        self.seconds.iter().sum()
    }
}

/// Run `f` at least `min_runs` times and until the runs took `min_time` seconds in all, at
/// most `max_runs` times (`min_runs` is raised to 1 and `max_runs` to `min_runs`); a failed
/// run (`Err`) ends the repeats, since a failure's time is not the point's cost.
pub fn repeat_until<T, E>(
    min_runs: u32,
    min_time: f64,
    max_runs: u32,
    mut f: impl FnMut() -> std::result::Result<T, E>,
) -> Repeated<std::result::Result<T, E>> {
    let min_runs = min_runs.max(1);
    let max_runs = max_runs.max(min_runs);
    let mut seconds = Vec::new();
    loop {
        let start = Instant::now();
        let result = f();
        seconds.push(start.elapsed().as_secs_f64());
        let runs = seconds.len() as u32;
        let total: f64 = seconds.iter().sum();
        let enough = runs >= min_runs && total >= min_time;
        if result.is_err() || enough || runs >= max_runs {
            return Repeated {
                seconds,
                last: result,
            };
        }
    }
}

/// Options of a study.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyOptions {
    /// Backends to study.
    pub solvers: Vec<SolverKind>,
    /// Loosest relative tolerance.
    pub rtol_from: f64,
    /// Tightest relative tolerance.
    pub rtol_to: f64,
    /// Tolerances per decade.
    pub per_decade: u32,
    /// Fewest timed runs per point (the median time is reported).
    pub repeats: u32,
    /// Each point is run again until its runs took this long in all, s (and at most
    /// [`MAX_RUNS`] times): sub-millisecond runs get enough repeats for a stable median.
    pub min_time: f64,
    /// Backend of the reference run (`None`: the other backend, or the only one).
    pub reference_solver: Option<SolverKind>,
    /// Tolerance of the reference run.
    pub reference_rtol: f64,
    /// CVODE's Jacobian.
    pub jacobian: JacobianSource,
    /// Output grid spacing, s (the rows the error is measured on).
    pub output_step: f64,
    /// Most trajectory rows of each run ([`SimOptions::max_rows`]).
    pub max_rows: Option<u64>,
    /// Absolute tolerance of the studied runs (default: each run's rtol x 1 unit); the
    /// reference keeps its own.
    pub atol: Option<f64>,
    /// Most internal steps of each run, the reference's included ([`SimOptions::max_steps`]).
    pub max_steps: Option<u64>,
}

impl Default for StudyOptions {
    fn default() -> Self {
        StudyOptions {
            solvers: SolverKind::available_kinds(),
            rtol_from: 1e-3,
            rtol_to: 1e-10,
            per_decade: 1,
            repeats: 1,
            min_time: 0.2,
            reference_solver: None,
            reference_rtol: 1e-13,
            jacobian: JacobianSource::Analytic,
            output_step: 0.1,
            max_rows: SimOptions::default().max_rows,
            atol: None,
            max_steps: SimOptions::default().max_steps,
        }
    }
}

impl StudyOptions {
    /// Check the options.
    pub fn validate(&self) -> Result<()> {
        if self.solvers.is_empty() {
            return Err(Error::invalid(
                "solvers",
                "(none)",
                "name at least one solver",
            ));
        }
        for (name, v) in [
            ("rtol-from", self.rtol_from),
            ("rtol-to", self.rtol_to),
            ("reference rtol", self.reference_rtol),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                return Err(Error::invalid(name, v, "must lie in (0, 1)"));
            }
        }
        if self.rtol_to > self.rtol_from {
            return Err(Error::invalid(
                "rtol-to",
                self.rtol_to,
                format!("must not be looser than rtol-from = {}", self.rtol_from),
            ));
        }
        if self.reference_rtol >= self.rtol_to {
            return Err(Error::invalid(
                "reference rtol",
                self.reference_rtol,
                format!(
                    "must be tighter than the tightest tolerance studied ({})",
                    self.rtol_to
                ),
            ));
        }
        if self.per_decade == 0 || self.per_decade > 20 {
            return Err(Error::invalid(
                "per-decade",
                self.per_decade,
                "must lie in 1..=20",
            ));
        }
        if !(self.min_time.is_finite() && (0.0..=3600.0).contains(&self.min_time)) {
            return Err(Error::invalid(
                "min-time",
                self.min_time,
                "must lie in [0, 3600] s",
            ));
        }
        if self.repeats == 0 || self.repeats > MAX_RUNS {
            return Err(Error::invalid(
                "repeats",
                self.repeats,
                "must lie in 1..=1000",
            ));
        }
        Ok(())
    }

    /// The tolerances studied, loosest first: `per_decade` per decade, both ends included
    /// (two ends less than a step apart are still both studied).
    pub fn tolerances(&self) -> Vec<f64> {
        let (a, b) = (self.rtol_from.log10(), self.rtol_to.log10());
        let steps = ((a - b) * f64::from(self.per_decade)).round().max(0.0) as u32;
        let n = if self.rtol_from > self.rtol_to {
            steps.max(1)
        } else {
            0
        };
        (0..=n)
            .map(|k| {
                if k == 0 {
                    self.rtol_from
                } else if k == n {
                    self.rtol_to
                } else {
                    10f64.powf(a + (b - a) * f64::from(k) / f64::from(n))
                }
            })
            .collect()
    }

    /// The reference backend.
    pub fn reference(&self) -> SolverKind {
        self.reference_solver.unwrap_or_else(|| {
            let first = self.solvers[0];
            first.other().unwrap_or(first)
        })
    }
}

/// One (solver, tolerance) point of a study.
#[derive(Debug, Clone, Serialize)]
pub struct StudyPoint {
    /// Backend.
    pub solver: SolverKind,
    /// Relative tolerance.
    pub rtol: f64,
    /// The error (module docs): the largest of the three below.
    pub error: f64,
    /// Relative error of the net charge drawn.
    pub error_charge: f64,
    /// Relative error of the speed.
    pub error_speed: f64,
    /// Relative error of the distance.
    pub error_distance: f64,
    /// Relative error of the charge drawn (not in [`StudyPoint::error`]).
    pub error_drawn: f64,
    /// Relative error of the charge regenerated (not in [`StudyPoint::error`]).
    pub error_regenerated: f64,
    /// Internal steps.
    pub steps: u64,
    /// Right-hand-side evaluations, every one (CVODE's difference quotients included).
    pub rhs_evals: u64,
    /// Jacobian evaluations.
    pub jac_evals: u64,
    /// Median wall time over the runs, s.
    pub median_seconds: f64,
    /// Timed runs of the point ([`StudyOptions::min_time`]).
    pub runs: u32,
    /// Why the run failed, if it did (its other fields are then NaN or zero).
    pub failure: Option<String>,
}

/// A finished study.
#[derive(Debug, Clone, Serialize)]
pub struct Study {
    /// Scenario name.
    pub scenario: String,
    /// Backend of the reference.
    pub reference_solver: SolverKind,
    /// Tolerance of the reference.
    pub reference_rtol: f64,
    /// Every point, solver by solver, loosest tolerance first.
    pub points: Vec<StudyPoint>,
}

/// Relative errors (charge, speed, distance) of `run` against `reference` on their shared rows.
pub fn errors_against(run: &Simulation, reference: &Simulation) -> Result<[f64; 3]> {
    relative_errors(
        run,
        reference,
        [|o| o.net_charge_drawn, |o| o.speed, |o| o.distance],
    )
}

/// Relative errors of the charge books (drawn, regenerated) of `run` against `reference` on
/// their shared rows, each against its own largest value in the reference.
pub fn book_errors_against(run: &Simulation, reference: &Simulation) -> Result<[f64; 2]> {
    relative_errors(
        run,
        reference,
        [|o| o.charge_drawn, |o| o.charge_regenerated],
    )
}

/// Largest |Δ| / max|ref| of each quantity `get` reads, over the shared rows.
fn relative_errors<const N: usize>(
    run: &Simulation,
    reference: &Simulation,
    get: [fn(&crate::model::Outputs) -> f64; N],
) -> Result<[f64; N]> {
    let rows: Vec<_> = run.shared_rows().collect();
    let refs: Vec<_> = reference.shared_rows().collect();
    if rows.len() != refs.len() {
        return Err(Error::Unsupported(format!(
            "runs have different output rows ({} vs {}); compare runs of one scenario and output step",
            rows.len(),
            refs.len()
        )));
    }
    let mut out = [0.0; N];
    for (k, g) in get.iter().enumerate() {
        let scale = refs
            .iter()
            .map(|s| g(&s.out).abs())
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        out[k] = rows
            .iter()
            .zip(&refs)
            .map(|(a, b)| (g(&a.out) - g(&b.out)).abs() / scale)
            .fold(0.0, f64::max);
    }
    Ok(out)
}

/// Run a study; `progress(done, total)` is called after each point.
pub fn run_study(
    scenario: &Scenario,
    options: &StudyOptions,
    mut progress: impl FnMut(u64, u64),
) -> Result<Study> {
    options.validate()?;
    let reference_solver = options.reference();
    let base = SimOptions {
        cvode: CvodeSettings {
            jacobian: options.jacobian,
            ..CvodeSettings::default()
        },
        output_step: options.output_step,
        max_rows: options.max_rows,
        atol: options.atol,
        max_steps: options.max_steps,
        ..SimOptions::default()
    };
    let reference = simulate(
        scenario,
        &SimOptions {
            solver: reference_solver,
            rtol: options.reference_rtol,
            atol: None,
            ..base.clone()
        },
    )
    .map_err(|e| e.error)?;
    let points = study_points(
        options,
        &base,
        |o| simulate(scenario, o),
        |run| {
            let e = errors_against(run, &reference)?;
            let books = book_errors_against(run, &reference)?;
            Ok((e, books, run.stats.clone()))
        },
        &mut progress,
    )?;
    Ok(Study {
        scenario: scenario.name.clone(),
        reference_solver,
        reference_rtol: options.reference_rtol,
        points,
    })
}

/// Every (solver, tolerance) point of a study: `run` at each, timed (repeated), and `measure`d
/// against the reference (the three relative errors, the two charge books' errors, NaN where
/// a run has no such books, and the solver's counts).
fn study_points<R, E: std::fmt::Display>(
    options: &StudyOptions,
    base: &SimOptions,
    mut run: impl FnMut(&SimOptions) -> std::result::Result<R, E>,
    measure: impl Fn(&R) -> Result<([f64; 3], [f64; 2], crate::ode::Stats)>,
    progress: &mut impl FnMut(u64, u64),
) -> Result<Vec<StudyPoint>> {
    let tolerances = options.tolerances();
    let total = (options.solvers.len() * tolerances.len()) as u64;
    let mut done = 0;
    let mut points = Vec::new();
    for &solver in &options.solvers {
        for &rtol in &tolerances {
            let sim_options = SimOptions {
                solver,
                rtol,
                ..base.clone()
            };
            let repeated = repeat_until(options.repeats, options.min_time, MAX_RUNS, || {
                run(&sim_options)
            });
            let median = repeated.median();
            let runs = repeated.seconds.len() as u32;
            done += 1;
            progress(done, total);
            let point = match repeated.last {
                Ok(r) => {
                    let (e, books, stats) = measure(&r)?;
                    StudyPoint {
                        solver,
                        rtol,
                        error: e.iter().copied().fold(0.0, f64::max),
                        error_charge: e[0],
                        error_speed: e[1],
                        error_distance: e[2],
                        error_drawn: books[0],
                        error_regenerated: books[1],
                        steps: stats.steps,
                        rhs_evals: stats.rhs_evals,
                        jac_evals: stats.jac_evals,
                        median_seconds: median,
                        runs,
                        failure: None,
                    }
                }
                Err(err) => StudyPoint {
                    solver,
                    rtol,
                    error: f64::NAN,
                    error_charge: f64::NAN,
                    error_speed: f64::NAN,
                    error_distance: f64::NAN,
                    error_drawn: f64::NAN,
                    error_regenerated: f64::NAN,
                    steps: 0,
                    rhs_evals: 0,
                    jac_evals: 0,
                    median_seconds: median,
                    runs,
                    failure: Some(err.to_string()),
                },
            };
            points.push(point);
        }
    }
    Ok(points)
}

/// Relative errors (net charge drawn, speed, distance) of a cycle run against a reference
/// run, over their samples (the 0.1 s grid every run of one trace shares), each divided by the
/// largest magnitude that quantity reaches in the reference, as [`errors_against`] does.
pub fn cycle_errors_against(
    run: &crate::cycle::CycleRun,
    reference: &crate::cycle::CycleRun,
    capacity: f64,
) -> Result<[f64; 3]> {
    let (a, b) = (&run.samples, &reference.samples);
    if a.len() != b.len() {
        return Err(Error::Unsupported(format!(
            "cycle runs have different output rows ({} vs {})",
            a.len(),
            b.len()
        )));
    }
    // Net charge drawn from the SOC: Δ = (SOC0 − SOC) Q, and SOC0 is shared.
    let get: [&dyn Fn(&crate::cycle::CycleSample) -> f64; 3] =
        [&|s| -s.soc * capacity, &|s| s.v, &|s| s.x];
    let first = b.first().map(|s| get[0](s)).unwrap_or(0.0);
    let mut out = [0.0; 3];
    for (k, g) in get.iter().enumerate() {
        let base = if k == 0 { first } else { 0.0 };
        let scale = b
            .iter()
            .map(|s| (g(s) - base).abs())
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        out[k] = a
            .iter()
            .zip(b)
            .map(|(x, y)| (g(x) - g(y)).abs() / scale)
            .fold(0.0, f64::max);
    }
    Ok(out)
}

/// A work-precision study of a drive cycle (`evsim study --cycle`): `vehicle` driving `trace`
/// with the driver model (MODEL.md §11) at each tolerance on each backend, against one
/// reference run; the error is [`cycle_errors_against`]'s. `output_step` is unused (the
/// cycle's grid is 0.1 s).
pub fn run_cycle_study(
    vehicle: &crate::cycle::Vehicle,
    trace: &crate::cycle::Trace,
    options: &StudyOptions,
    mut progress: impl FnMut(u64, u64),
) -> Result<Study> {
    options.validate()?;
    let reference_solver = options.reference();
    let base = SimOptions {
        max_rows: options.max_rows,
        atol: options.atol,
        max_steps: options.max_steps,
        ..SimOptions::default()
    };
    let cycle = |o: &SimOptions| -> Result<crate::cycle::CycleRun> {
        let run = crate::cycle::run_cycle(vehicle.clone(), trace.clone(), o)?;
        match run.error {
            Some(e) => Err(Error::Solver(e)),
            None => Ok(run),
        }
    };
    let reference = cycle(&SimOptions {
        solver: reference_solver,
        rtol: options.reference_rtol,
        atol: None,
        ..base.clone()
    })?;
    let points = study_points(
        options,
        &base,
        cycle,
        |run| {
            let e = cycle_errors_against(run, &reference, vehicle.capacity)?;
            // A cycle keeps no charge books (its energies are in Wh).
            Ok((e, [f64::NAN; 2], run.summary.stats.clone()))
        },
        &mut progress,
    )?;
    Ok(Study {
        scenario: format!("{} with {}", trace.name, vehicle.name),
        reference_solver,
        reference_rtol: options.reference_rtol,
        points,
    })
}

impl Study {
    /// The study as a table.
    pub fn table(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "work-precision on '{}': error = max over the output grid of |Δ| / max|ref| for net charge drawn, speed and distance (drawn, regen: the charge books, not in the max)",
            self.scenario
        );
        let _ = writeln!(
            s,
            "reference: {} at rtol {:e}",
            self.reference_solver, self.reference_rtol
        );
        let _ = writeln!(
            s,
            "{:<7} {:>8} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8} {:>9} {:>6} {:>12} {:>5}",
            "solver",
            "rtol",
            "error",
            "charge",
            "speed",
            "distance",
            "drawn",
            "regen",
            "steps",
            "rhs",
            "jac",
            "median [ms]",
            "runs"
        );
        for p in &self.points {
            if let Some(f) = &p.failure {
                let _ = writeln!(
                    s,
                    "{:<7} {:>8.1e} failed: {f}",
                    p.solver.to_string(),
                    p.rtol
                );
                continue;
            }
            let _ = writeln!(
                s,
                "{:<7} {:>8.1e} {:>10.2e} {:>10.2e} {:>10.2e} {:>10.2e} {:>10} {:>10} {:>8} {:>9} {:>6} {:>12.3} {:>5}",
                p.solver.to_string(),
                p.rtol,
                p.error,
                p.error_charge,
                p.error_speed,
                p.error_distance,
                book(p.error_drawn),
                book(p.error_regenerated),
                p.steps,
                p.rhs_evals,
                p.jac_evals,
                p.median_seconds * 1e3,
                p.runs
            );
        }
        s
    }

    /// Work-precision lines: `(median seconds, error)` per solver, failed points by their time.
    #[cfg(feature = "plots")]
    pub fn series(&self) -> Vec<crate::plot::Series> {
        let mut solvers: Vec<SolverKind> = Vec::new();
        for p in &self.points {
            if !solvers.contains(&p.solver) {
                solvers.push(p.solver);
            }
        }
        solvers
            .into_iter()
            .map(|solver| {
                let of_solver = || self.points.iter().filter(move |p| p.solver == solver);
                crate::plot::Series {
                    label: solver.to_string(),
                    points: of_solver()
                        .filter(|p| p.failure.is_none())
                        .map(|p| (p.median_seconds, p.error))
                        .collect(),
                    failed: of_solver()
                        .filter(|p| p.failure.is_some())
                        .map(|p| p.median_seconds)
                        .collect(),
                }
            })
            .collect()
    }

    /// Write the points as CSV.
    pub fn write_csv<W: std::io::Write>(&self, out: W) -> csv::Result<()> {
        let mut w = csv::Writer::from_writer(out);
        w.write_record([
            "solver",
            "rtol",
            "error",
            "error_charge",
            "error_speed",
            "error_distance",
            "steps",
            "rhs_evals",
            "jac_evals",
            "median_seconds",
            "failure",
            "runs",
            "error_drawn",
            "error_regenerated",
        ])?;
        for p in &self.points {
            w.write_record([
                p.solver.to_string(),
                format!("{}", p.rtol),
                format!("{}", p.error),
                format!("{}", p.error_charge),
                format!("{}", p.error_speed),
                format!("{}", p.error_distance),
                p.steps.to_string(),
                p.rhs_evals.to_string(),
                p.jac_evals.to_string(),
                format!("{}", p.median_seconds),
                p.failure.clone().unwrap_or_default(),
                p.runs.to_string(),
                format!("{}", p.error_drawn),
                format!("{}", p.error_regenerated),
            ])?;
        }
        w.flush()?;
        Ok(())
    }
}

/// One run of a δ study.
#[derive(Debug, Clone, Serialize)]
pub struct DeltaPoint {
    /// Backend.
    pub solver: SolverKind,
    /// Saturation width δ, rad/s.
    pub delta: f64,
    /// Final speed, m/s.
    pub final_speed: f64,
    /// Distance, m.
    pub distance: f64,
    /// Net charge drawn, C.
    pub net_charge_drawn: f64,
    /// When ω_w entered the band |ω_w| < δ, if it did, s.
    pub band_entry: Option<f64>,
    /// Internal steps.
    pub steps: u64,
    /// RHS evaluations, every one (difference-quotient ones included).
    pub rhs_evals: u64,
    /// Jacobian evaluations.
    pub jac_evals: u64,
    /// Wall time of the run, s.
    pub seconds: f64,
    /// Why it failed, if it did.
    pub failure: Option<String>,
}

/// The RHS evaluations of `solver`'s runs against δ, labelled `label`; failed runs by their δ.
#[cfg(feature = "plots")]
pub fn delta_series(
    label: impl Into<String>,
    solver: SolverKind,
    points: &[DeltaPoint],
) -> crate::plot::Series {
    let of_solver = || points.iter().filter(move |p| p.solver == solver);
    crate::plot::Series {
        label: label.into(),
        points: of_solver()
            .filter(|p| p.failure.is_none())
            .map(|p| (p.delta, p.rhs_evals as f64))
            .collect(),
        failed: of_solver()
            .filter(|p| p.failure.is_some())
            .map(|p| p.delta)
            .collect(),
    }
}

/// Run a scenario for each saturation width δ and each solver.
pub fn delta_study(
    scenario: &Scenario,
    deltas: &[f64],
    solvers: &[SolverKind],
    rtol: f64,
) -> Result<Vec<DeltaPoint>> {
    if deltas.is_empty() || solvers.is_empty() {
        return Err(Error::invalid(
            "deltas/solvers",
            "(none)",
            "name at least one of each",
        ));
    }
    let mut out = Vec::new();
    for &solver in solvers {
        for &delta in deltas {
            let s = scenario.with(|s| s.params.delta = delta)?;
            let options = SimOptions {
                solver,
                rtol,
                ..SimOptions::default()
            };
            let start = Instant::now();
            let result = simulate(&s, &options);
            let seconds = start.elapsed().as_secs_f64();
            out.push(match result {
                Ok(run) => {
                    let o = run.last().map(|x| x.out).unwrap_or_default();
                    DeltaPoint {
                        solver,
                        delta,
                        final_speed: o.speed,
                        distance: o.distance,
                        net_charge_drawn: o.net_charge_drawn,
                        band_entry: run
                            .events
                            .iter()
                            .find(|e| e.kind == crate::sim::EventKind::BandEntry)
                            .map(|e| e.t),
                        steps: run.stats.steps,
                        rhs_evals: run.stats.rhs_evals,
                        jac_evals: run.stats.jac_evals,
                        seconds,
                        failure: None,
                    }
                }
                Err(e) => DeltaPoint {
                    solver,
                    delta,
                    final_speed: f64::NAN,
                    distance: f64::NAN,
                    net_charge_drawn: f64::NAN,
                    band_entry: None,
                    steps: 0,
                    rhs_evals: 0,
                    jac_evals: 0,
                    seconds,
                    failure: Some(e.to_string()),
                },
            });
        }
    }
    Ok(out)
}

/// A δ study as a table.
pub fn delta_table(scenario: &str, rtol: f64, points: &[DeltaPoint]) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "saturation width study on '{scenario}' at rtol {rtol:e}");
    let _ = writeln!(
        s,
        "{:<7} {:>8} {:>14} {:>12} {:>12} {:>12} {:>8} {:>9} {:>6} {:>10}",
        "solver",
        "delta",
        "final v [m/s]",
        "distance [m]",
        "charge [C]",
        "band entry",
        "steps",
        "rhs",
        "jac",
        "time [ms]"
    );
    for p in points {
        if let Some(f) = &p.failure {
            let _ = writeln!(
                s,
                "{:<7} {:>8.0e} failed: {f}",
                p.solver.to_string(),
                p.delta
            );
            continue;
        }
        let entry = p
            .band_entry
            .map(|t| format!("{t:.6}"))
            .unwrap_or_else(|| "-".into());
        let _ = writeln!(
            s,
            "{:<7} {:>8.0e} {:>14.4e} {:>12.4} {:>12.4} {:>12} {:>8} {:>9} {:>6} {:>10.2}",
            p.solver.to_string(),
            p.delta,
            p.final_speed,
            p.distance,
            p.net_charge_drawn,
            entry,
            p.steps,
            p.rhs_evals,
            p.jac_evals,
            p.seconds * 1e3
        );
    }
    s
}

/// A book's error in the table: "–" where the runs keep no such book (cycles).
fn book(e: f64) -> String {
    if e.is_nan() {
        "–".into()
    } else {
        format!("{e:.2e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Some work whose time is not known in advance.
    fn work(n: u64) -> std::result::Result<u64, ()> {
        Ok((0..n).fold(0u64, |a, b| a.wrapping_mul(31).wrapping_add(b)))
    }

    #[test]
    fn repeats_until_the_minimum_time_by_its_own_clock() {
        for (min_runs, min_time) in [(1, 0.0), (1, 0.01), (5, 0.0), (3, 0.005)] {
            let r = repeat_until(min_runs, min_time, MAX_RUNS, || {
                work(std::hint::black_box(20_000))
            });
            let runs = r.seconds.len() as u32;
            assert!(runs >= min_runs && runs <= MAX_RUNS);
            // Either the time was reached or the count ran out.
            assert!(r.total() >= min_time || runs == MAX_RUNS);
            // And it stopped at the first run that reached both.
            let before: f64 = r.seconds[..r.seconds.len() - 1].iter().sum();
            assert!(
                runs == min_runs || before < min_time,
                "{runs} runs, {before} s before the last"
            );
            assert!(r.last.is_ok());
        }
        // Zero minimum time: exactly the minimum count.
        assert_eq!(repeat_until(4, 0.0, MAX_RUNS, || work(10)).seconds.len(), 4);
        // The cap holds whatever the time asked for.
        assert_eq!(repeat_until(1, 1e9, 7, || work(10)).seconds.len(), 7);
    }

    #[test]
    fn a_failed_run_ends_the_repeats() {
        let mut calls = 0;
        let r = repeat_until(5, 1.0, MAX_RUNS, || {
            calls += 1;
            if calls == 2 { Err("failed") } else { Ok(calls) }
        });
        assert_eq!(r.seconds.len(), 2);
        assert_eq!(r.last, Err("failed"));
    }

    #[test]
    fn the_median_is_the_middle_time() {
        let r = Repeated {
            seconds: vec![3.0, 1.0, 2.0, 10.0],
            last: (),
        };
        assert_eq!(r.median(), 3.0);
        assert_eq!(r.total(), 16.0);
    }
}
