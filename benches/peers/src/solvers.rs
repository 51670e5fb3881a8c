//! Every solver the bench runs — evsim's backends through its library, and the peers — behind
//! one name and one `run`, and the error measure of `evsim study` over a [`Run`]'s boundaries.

use evsim::scenario::Scenario;
use evsim::sim::{EventKind, SampleKind, SimOptions, SolverKind, simulate};

use crate::diffsol_port;
use crate::drive::{CHARGE, DISTANCE, Drive, N, State};
use crate::ode_solvers_port;
use crate::run::Run;

/// A solver of the bench.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solver {
    /// An evsim backend, through `evsim::sim::simulate`.
    Evsim(SolverKind),
    /// A diffsol method.
    Diffsol(diffsol_port::Method),
    /// An ode_solvers method.
    OdeSolvers(ode_solvers_port::Method),
}

impl Solver {
    /// Every evsim backend of this build, then every peer.
    pub fn all() -> Vec<Solver> {
        let mut v: Vec<Solver> = SolverKind::available_kinds()
            .into_iter()
            .map(Solver::Evsim)
            .collect();
        v.extend(diffsol_port::Method::ALL.map(Solver::Diffsol));
        v.extend(ode_solvers_port::Method::ALL.map(Solver::OdeSolvers));
        v
    }

    /// The name in reports.
    pub fn name(self) -> String {
        match self {
            Solver::Evsim(k) => format!("evsim-{}", k.name()),
            Solver::Diffsol(m) => m.name().into(),
            Solver::OdeSolvers(m) => m.name().into(),
        }
    }

    /// An evsim backend, not a peer.
    pub fn is_evsim(self) -> bool {
        matches!(self, Solver::Evsim(_))
    }
}

/// A drive prepared for every solver: the scenario for evsim, the port's drive for the peers.
pub struct Prepared {
    /// The evsim scenario.
    pub scenario: Scenario,
    /// The same drive, read for the ports.
    pub drive: Drive,
}

impl Prepared {
    /// A built-in scenario by name.
    pub fn builtin(name: &str) -> Result<Prepared, String> {
        let scenario =
            Scenario::builtin(name).ok_or_else(|| format!("no built-in scenario '{name}'"))?;
        let drive = Drive::from_scenario(&scenario)?;
        Ok(Prepared { scenario, drive })
    }
}

/// The reference backend: CVODE where the build has it (the brief's choice), else RK45.
pub fn reference_kind() -> SolverKind {
    if SolverKind::Cvode.available() {
        SolverKind::Cvode
    } else {
        SolverKind::Rk45
    }
}

/// evsim's options for a bench run: atol = rtol and no output grid to speak of (one row at
/// the start; the boundary rows are always recorded).
pub fn evsim_options(kind: SolverKind, tol: f64) -> SimOptions {
    SimOptions {
        output_step: 1e3,
        ..SimOptions::new(kind, tol)
    }
}

/// Run one drive on one solver at rtol = atol = `tol`.
pub fn run(solver: Solver, prepared: &Prepared, tol: f64) -> Result<Run, String> {
    match solver {
        Solver::Evsim(kind) => run_evsim(&prepared.scenario, kind, tol),
        Solver::Diffsol(m) => diffsol_port::run(&prepared.drive, tol, m),
        Solver::OdeSolvers(m) => ode_solvers_port::run(&prepared.drive, tol, m),
    }
}

/// evsim's run in the bench's terms: the boundary rows (each interior boundary is recorded
/// twice, with the same state), the band events, the top speed and the counters.
pub fn run_evsim(scenario: &Scenario, kind: SolverKind, tol: f64) -> Result<Run, String> {
    let sim = simulate(scenario, &evsim_options(kind, tol)).map_err(|e| e.to_string())?;
    let mut boundaries: Vec<(f64, State)> = Vec::new();
    for s in sim
        .samples
        .iter()
        .filter(|s| s.kind == SampleKind::Boundary)
    {
        if boundaries.last().is_none_or(|(t, _)| *t != s.out.t) {
            let mut y = [0.0; N];
            y.copy_from_slice(&s.state);
            boundaries.push((s.out.t, y));
        }
    }
    let events = sim
        .events
        .iter()
        .filter(|e| matches!(e.kind, EventKind::BandEntry | EventKind::BandExit))
        .map(|e| (e.t, e.edge.map_or(0, |edge| edge.sign())))
        .collect();
    Ok(Run {
        boundaries,
        events,
        top_speed: (sim.top_speed.t, sim.top_speed.value),
        steps: sim.stats.steps,
        rhs_evals: sim.stats.rhs_evals,
        jac_evals: Some(sim.stats.jac_evals).filter(|&j| j > 0),
    })
}

/// The error of a run against a reference, as `evsim study` measures it, on the segment
/// boundaries: for net charge, speed and distance, the largest |run − reference| over the
/// boundaries divided by the largest magnitude the quantity reaches there in the reference.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Errors {
    /// The largest of the three.
    pub max: f64,
    /// Net charge Δ.
    pub charge: f64,
    /// Speed.
    pub speed: f64,
    /// Distance.
    pub distance: f64,
    /// |top speed − reference top speed| / reference top speed (not part of `max`).
    pub top_speed: f64,
}

/// [`Errors`] of `run` against `reference`; their boundaries must be at the same times.
pub fn errors(run: &Run, reference: &Run, mass: f64) -> Result<Errors, String> {
    if run.boundaries.len() != reference.boundaries.len() {
        return Err(format!(
            "{} boundaries against the reference's {}",
            run.boundaries.len(),
            reference.boundaries.len()
        ));
    }
    for ((ta, _), (tb, _)) in run.boundaries.iter().zip(&reference.boundaries) {
        if (ta - tb).abs() > 1e-12 * tb.abs().max(1.0) {
            return Err(format!("boundary at {ta} s against the reference's {tb} s"));
        }
    }
    let quantities: [&dyn Fn(&State) -> f64; 3] = [
        &|y| y[CHARGE],
        &|y| y[crate::drive::MOMENTUM] / mass,
        &|y| y[DISTANCE],
    ];
    let mut e = [0.0; 3];
    for (k, q) in quantities.iter().enumerate() {
        let scale = reference
            .boundaries
            .iter()
            .map(|(_, y)| q(y).abs())
            .fold(f64::MIN_POSITIVE, f64::max);
        e[k] = run
            .boundaries
            .iter()
            .zip(&reference.boundaries)
            .map(|((_, a), (_, b))| (q(a) - q(b)).abs() / scale)
            .fold(0.0, f64::max);
    }
    let max = if e.iter().any(|x| x.is_nan()) {
        f64::NAN
    } else {
        e.iter().copied().fold(0.0, f64::max)
    };
    Ok(Errors {
        max,
        charge: e[0],
        speed: e[1],
        distance: e[2],
        top_speed: (run.top_speed.1 - reference.top_speed.1).abs() / reference.top_speed.1,
    })
}
