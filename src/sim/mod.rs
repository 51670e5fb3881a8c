//! The simulation of a scenario: the EV model as a hybrid system (segments of constant stick
//! sign with frozen modes, the brake's saturation edges as events), integrated by the
//! driver of [`crate::ode::driver`] on the backend [`SimOptions`] names, with the observers
//! of [`observers`] recording the trajectory, the event log and the peaks. The model never
//! sees which backend integrates it.
//!
//! - `backend.rs`: which backend, its settings, and the one dispatch to it;
//! - `observers/`: one file per output;
//! - `sensitivity.rs`: [`sensitivities`], the results' derivatives with respect to the
//!   scenario's parameters (CVODES' forward sensitivities through the same driver).

mod backend;
pub mod observers;
mod sensitivity;

use serde::Serialize;

pub use crate::model::{BandEdge, EventKind, StateVec};
pub use crate::ode::JacobianSource;
pub use backend::{
    BackendConfig, BackendSettings, CvodeSettings, Integration, MultistepMethod, Rk45Settings,
    RodasSettings, SolverKind, StepLimits, integrate,
};
pub use observers::Peak;
pub use sensitivity::{
    OutputValue, SENSITIVITY_OUTPUTS, Sensitivities, Sensitivity, SensitivityHistory,
    parameter_indices, sensitivities,
};

use crate::error::{Error, Result};
use crate::model::{ElementsOn, EvModel, Layout, N_STATES, Outputs};
use crate::ode::{AbsTol, DriverOptions, Observer, QuadratureControl, Stats, Tolerances};
use crate::report::Short;
use crate::scenario::Scenario;
use observers::{DenseOutput, EventLog, Peaks, Trajectory};

/// The default step budget of a run: over 25× the most a built-in drive needs at any
/// tolerance (RK45 on the full stop, ~37 000 steps at rtol 1e-13, most of them in the brake
/// band).
pub const DEFAULT_MAX_STEPS: u64 = 1_000_000;

pub use crate::ode::{CHATTER_EVENTS, DEFAULT_MAX_EVENTS};

/// The default limit on trajectory rows (about 300 bytes each in memory).
pub const DEFAULT_MAX_ROWS: u64 = 1_000_000;

/// Solver and output options of a simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// Backend; [`SolverKind::Auto`] (the default) picks one per scenario and tolerance.
    pub solver: SolverKind,
    /// Relative tolerance, in [0, 1).
    pub rtol: f64,
    /// Absolute tolerance for every state, in its SI unit (C, kg·m/s, m, J). `None`: `rtol`
    /// times one unit, so the relative tolerance governs wherever a state is not tiny.
    pub atol: Option<f64>,
    /// Step-size limits (every backend).
    pub step_limits: StepLimits,
    /// What only CVODE understands (used when `solver` is CVODE).
    pub cvode: CvodeSettings,
    /// What only RK45 understands (used when `solver` is RK45).
    pub rk45: Rk45Settings,
    /// What only Rodas understands (used when `solver` is Rodas).
    pub rodas: RodasSettings,
    /// Spacing of the output grid, s.
    pub output_step: f64,
    /// Most internal steps over the whole run. The default, [`DEFAULT_MAX_STEPS`], stops a
    /// hopeless run (a tolerance the problem cannot meet takes ever smaller steps) instead of
    /// letting it run for hours; `None` removes it.
    pub max_steps: Option<u64>,
    /// Most events (each a restart) over the whole run ([`DEFAULT_MAX_EVENTS`]); `None`: no
    /// limit. Chattering ends a run whatever this is ([`crate::ode::BudgetExceeded`]).
    pub max_events: Option<u64>,
    /// Most trajectory rows the run may store, checked against [`estimated_rows`] before any
    /// work; `None`: no limit.
    pub max_rows: Option<u64>,
    /// Time tolerance of the located saturation-edge events, s.
    pub event_time_tol: f64,
    /// Keep the dense output of every step, for [`Simulation::at`] (seven states a step).
    pub dense_output: bool,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            solver: SolverKind::default_kind(),
            rtol: 1e-8,
            atol: None,
            step_limits: StepLimits::default(),
            cvode: CvodeSettings::default(),
            rk45: Rk45Settings::default(),
            rodas: RodasSettings::default(),
            output_step: 0.1,
            max_steps: Some(DEFAULT_MAX_STEPS),
            max_events: Some(DEFAULT_MAX_EVENTS),
            max_rows: Some(DEFAULT_MAX_ROWS),
            event_time_tol: 1e-12,
            dense_output: false,
        }
    }
}

impl SimOptions {
    /// The defaults on `solver` at `rtol`.
    pub fn new(solver: SolverKind, rtol: f64) -> Self {
        SimOptions {
            solver,
            rtol,
            ..SimOptions::default()
        }
    }

    /// The tolerances handed to the backend.
    pub fn tolerances(&self) -> Tolerances {
        Tolerances {
            rtol: self.rtol,
            atol: AbsTol::Scalar(self.atol.unwrap_or(self.rtol)),
        }
    }

    /// These options with [`SolverKind::Auto`] resolved for `scenario` (the backend that
    /// runs it).
    pub fn resolved(&self, scenario: &Scenario) -> SimOptions {
        SimOptions {
            solver: self.solver.resolve(scenario, self.rtol),
            ..self.clone()
        }
    }

    /// Check every option and build the backend's configuration: the one validation a run
    /// does. With [`SolverKind::Auto`], not yet resolved for a scenario, the configuration
    /// is the one the rule picks for a drive that may enter the brake band (Rodas): every
    /// option is checked all the same.
    pub fn validate(&self) -> Result<BackendConfig> {
        if !self.solver.available() {
            return Err(Error::Unsupported(format!(
                "solver '{}' is not in this build (built without the `sundials` feature); use --solver rk45",
                self.solver
            )));
        }
        if let Some(a) = self.atol
            && !(a.is_finite() && a > 0.0)
        {
            return Err(Error::invalid("atol", Short(a), "must be finite and > 0"));
        }
        if !(self.output_step.is_finite() && self.output_step > 0.0) {
            return Err(Error::invalid(
                "output step",
                Short(self.output_step),
                "must be finite and > 0",
            ));
        }
        for (name, limit) in [
            ("max steps", self.max_steps),
            ("max events", self.max_events),
            ("max rows", self.max_rows),
        ] {
            if limit == Some(0) {
                return Err(Error::invalid(name, 0, "must be at least 1"));
            }
        }
        if !(self.event_time_tol.is_finite() && self.event_time_tol > 0.0) {
            return Err(Error::invalid(
                "event time tolerance",
                Short(self.event_time_tol),
                "must be finite and > 0",
            ));
        }
        let solver = match self.solver {
            SolverKind::Auto => SolverKind::auto_choice(self.rtol, true),
            kind => kind,
        };
        let config = BackendConfig::new(
            solver,
            self.tolerances(),
            self.step_limits,
            BackendSettings {
                cvode: &self.cvode,
                rk45: &self.rk45,
                rodas: &self.rodas,
            },
            N_STATES,
        )?;
        Ok(config.with_quadratures(self.quadrature_control(&Layout::base())))
    }

    /// [`quadrature_control`] for a model laid out as `layout`, at these tolerances.
    fn quadrature_control(&self, layout: &Layout) -> QuadratureControl {
        quadrature_control(layout, self.atol.unwrap_or(self.rtol))
    }

    fn driver_options(&self) -> DriverOptions {
        DriverOptions {
            event_time_tol: self.event_time_tol,
            max_steps: self.max_steps,
            max_events: self.max_events,
        }
    }
}

/// The error control of the EV model's quadratures, the one place it is chosen.
///
/// Distance and every energy book are results a user reads (the summary, the study's errors,
/// the energy balance of docs/MODEL.md §2.5 and §8.8): they are in the error test, with the
/// states' absolute tolerance `atol`, so the energy balance closes to the tolerance, in the
/// brake band too. The two quadratures of `max(±i, 0)` stay out of it: the charge books a
/// run reports are summed between the crossings of `i = 0` from the net charge, a state
/// ([`crate::model::ChargeBooks`]), and the kinked integrands would only make the error test
/// reject steps across every sign change of the current.
pub fn quadrature_control(layout: &Layout, atol: f64) -> QuadratureControl {
    let unread = [layout.drawn, layout.regenerated];
    QuadratureControl::On(AbsTol::Vector(
        (layout.states..layout.len)
            .map(|i| {
                if unread.contains(&i) {
                    f64::INFINITY
                } else {
                    atol
                }
            })
            .collect(),
    ))
}

/// What a trajectory sample is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SampleKind {
    /// A point of the regular output grid.
    Grid,
    /// A segment boundary (recorded twice, with the modes of either side).
    Boundary,
    /// A located event.
    Event,
    /// Where the solver stopped after a failure.
    Failure,
}

/// One row of the trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    /// What the row is.
    pub kind: SampleKind,
    /// The state vector, laid out as [`Simulation::layout`] says (see [`crate::model`]).
    pub state: StateVec,
    /// Every output at this point.
    pub out: Outputs,
}

/// An entry of the event log.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EventRecord {
    /// What happened.
    pub kind: EventKind,
    /// When, s.
    pub t: f64,
    /// For band events, the edge crossed; for current-limit events the side (upper:
    /// traction), for wheel reversals and releases the new sense (upper: forward).
    pub edge: Option<BandEdge>,
    /// The state there.
    pub state: StateVec,
    /// Vehicle speed there, m/s.
    pub speed: f64,
    /// Stick angle there, degrees.
    pub stick_angle: f64,
}

/// A completed (or, inside [`SimError`], partial) simulation.
#[derive(Debug, Clone, Serialize)]
pub struct Simulation {
    /// Scenario name.
    pub scenario: String,
    /// The backend that ran ([`SolverKind::Auto`] resolved).
    pub solver: SolverKind,
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance used.
    pub atol: f64,
    /// The elements that were on.
    pub elements: ElementsOn,
    /// Where each quantity sits in the samples' state vectors.
    pub layout: Layout,
    /// Output grid, breakpoints (twice each) and events, in time order.
    pub samples: Vec<Sample>,
    /// Breakpoints, zero crossings and band events, in time order.
    pub events: Vec<EventRecord>,
    /// Solver counters summed over every restart; every model evaluation counted.
    pub stats: Stats,
    /// Highest speed, located inside steps, m/s.
    pub top_speed: Peak,
    /// Highest motor current drawn, seen at step ends, boundaries and events, A.
    pub peak_motor_current: Peak,
    /// Highest charging current −i, seen at step ends, boundaries and events, A.
    pub peak_charging_current: Peak,
    /// The steps' dense output, when [`SimOptions::dense_output`] asked for it.
    #[serde(skip)]
    pub dense: Option<DenseOutput>,
}

/// The solution at one instant: the state and every output.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point {
    /// The state vector, laid out as [`Simulation::layout`] says.
    pub state: StateVec,
    /// Every output there.
    pub out: Outputs,
}

impl Simulation {
    /// The last sample.
    pub fn last(&self) -> Option<&Sample> {
        self.samples.last()
    }

    /// The state and outputs at any `t` the run covered: a sample's own values where there
    /// is one at `t` (the later of a boundary's two), else the backend's interpolant of the
    /// step containing `t`, kept when the run had [`SimOptions::dense_output`]. Without it,
    /// or outside the run, an error ([`sample_at`] re-runs a scenario for one `t`).
    ///
    /// ```
    /// use evsim::{scenario::Scenario, sim::{simulate, SimOptions, SolverKind}};
    /// let options = SimOptions { dense_output: true, ..SimOptions::new(SolverKind::Rk45, 1e-8) };
    /// let run = simulate(&Scenario::seed(), &options)?;
    /// let p = run.at(41.234)?;
    /// assert!(p.out.t == 41.234 && (p.out.speed - 10.5).abs() < 0.1);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn at(&self, t: f64) -> Result<Point> {
        if let Some(s) = self.samples.iter().rev().find(|s| s.out.t == t) {
            return Ok(Point {
                state: s.state,
                out: s.out,
            });
        }
        let outside = || {
            Error::invalid(
                "time",
                Short(t),
                match (self.samples.first(), self.last()) {
                    (Some(a), Some(b)) => {
                        format!(
                            "is outside the run, [{}, {}] s",
                            Short(a.out.t),
                            Short(b.out.t)
                        )
                    }
                    _ => "is outside the run, which has no samples".into(),
                },
            )
        };
        let (first, last) = match (self.samples.first(), self.last()) {
            (Some(a), Some(b)) => (a.out.t, b.out.t),
            _ => return Err(outside()),
        };
        if !(first..=last).contains(&t) {
            return Err(outside());
        }
        let dense = self.dense.as_ref().ok_or_else(|| {
            Error::Unsupported(
                "the run kept no dense output: simulate with SimOptions::dense_output, or use sim::sample_at"
                    .into(),
            )
        })?;
        let (state, model) = dense.state_at(t).ok_or_else(outside)?;
        Ok(Point {
            state,
            out: model.outputs(t, &state),
        })
    }

    /// Samples on the regular grid and at boundaries: the rows every run of a scenario shares
    /// at identical times, whatever the solver and tolerance.
    pub fn shared_rows(&self) -> impl Iterator<Item = &Sample> {
        self.samples
            .iter()
            .filter(|s| matches!(s.kind, SampleKind::Grid | SampleKind::Boundary))
    }
}

/// A failed simulation: why, and what was computed before it failed.
#[derive(Debug, thiserror::Error)]
#[error("{error}")]
pub struct SimError {
    /// The cause.
    pub error: Error,
    /// The trajectory up to the failure (`None` when the input was rejected up front).
    pub partial: Option<Box<Simulation>>,
}

impl From<Error> for SimError {
    fn from(error: Error) -> Self {
        SimError {
            error,
            partial: None,
        }
    }
}

/// An upper bound on the rows a run of `scenario` stores at `output_step`, from the scenario
/// alone, before any work: the output grid over the horizon, two rows per segment boundary
/// (a profile interval and its zero crossing count as two segments) and the failure row.
/// Events add one row each, at most [`SimOptions::max_events`]. `inf` when the grid alone
/// cannot be counted.
pub fn estimated_rows(scenario: &Scenario, output_step: f64) -> Result<f64> {
    let (t0, t_end) = scenario.horizon();
    let profile = scenario.drive_profile();
    let grid = ((t_end - t0) / output_step).floor() + 1.0;
    let mut segments = 0u64;
    let mut points = profile.points().peekable();
    while let (Some((ta, a0)), Some(&(_, a1))) = (points.next(), points.peek()) {
        if ta >= t_end {
            break;
        }
        segments += if a0 * a1 < 0.0 { 2 } else { 1 };
    }
    Ok(grid + 2.0 * segments as f64 + 1.0)
}

/// [`Error::TooManyRows`] if `rows` (for `what`) exceed `max_rows`.
pub fn check_rows(rows: f64, max_rows: Option<u64>, what: impl FnOnce() -> String) -> Result<()> {
    match max_rows {
        Some(limit) if rows.is_nan() || rows > limit as f64 => Err(Error::TooManyRows {
            rows,
            limit,
            detail: what(),
        }),
        _ => Ok(()),
    }
}

/// The state and outputs of `scenario` at `t`, by a run that keeps its dense output up to
/// `t` (see [`Simulation::at`]).
pub fn sample_at(scenario: &Scenario, options: &SimOptions, t: f64) -> Result<Point> {
    let (t0, t_end) = scenario.horizon();
    if !(t0..=t_end).contains(&t) {
        return Err(Error::invalid(
            "time",
            Short(t),
            format!("is outside the horizon [{}, {}] s", Short(t0), Short(t_end)),
        ));
    }
    let shortened = scenario.with(|s| s.t_end = Some(t))?;
    let options = SimOptions {
        dense_output: true,
        ..options.clone()
    };
    simulate(&shortened, &options).map_err(|e| e.error)?.at(t)
}

/// Run a scenario, handing each trajectory sample to `sink` as it is made instead of storing
/// it: the run's memory stays bounded whatever its length, and [`SimOptions::max_rows`]
/// does not apply. The returned run has no samples; its events, peaks and counters are
/// complete.
///
/// ```
/// use evsim::{scenario::Scenario, sim::{simulate_with, SimOptions, SolverKind}};
/// let mut fastest = 0.0f64;
/// let mut rows = 0;
/// let run = simulate_with(&Scenario::seed(), &SimOptions::new(SolverKind::Rk45, 1e-6), |s| {
///     fastest = fastest.max(s.out.speed);
///     rows += 1;
/// })?;
/// assert!(run.samples.is_empty() && rows > 600);
/// assert!((fastest - run.top_speed.value).abs() < 0.05);
/// # Ok::<(), evsim::sim::SimError>(())
/// ```
pub fn simulate_with(
    scenario: &Scenario,
    options: &SimOptions,
    sink: impl FnMut(&Sample),
) -> std::result::Result<Simulation, SimError> {
    let options = SimOptions {
        max_rows: None,
        ..options.clone()
    };
    run(scenario, &options, Some(Box::new(sink)))
}

/// Where streamed samples go.
type Sink<'a> = Box<dyn FnMut(&Sample) + 'a>;

/// A [`Trajectory`] that hands its samples on as they are made.
struct Streamed<'a> {
    trajectory: Trajectory,
    sink: Sink<'a>,
}

impl Streamed<'_> {
    fn flush(&mut self) {
        for s in self.trajectory.take_samples() {
            (self.sink)(&s);
        }
    }
}

impl Observer<EvModel> for Streamed<'_> {
    fn wants_derivative(&self) -> bool {
        self.trajectory.wants_derivative()
    }
    fn piece_start(
        &mut self,
        at: &crate::ode::PointView<'_, EvModel>,
    ) -> std::result::Result<(), crate::ode::SolverError> {
        self.trajectory.piece_start(at)?;
        self.flush();
        Ok(())
    }
    fn step(
        &mut self,
        step: &crate::ode::StepView<'_, EvModel>,
    ) -> std::result::Result<(), crate::ode::SolverError> {
        self.trajectory.step(step)?;
        self.flush();
        Ok(())
    }
    fn events(
        &mut self,
        at: &crate::ode::EventView<'_, EvModel>,
    ) -> std::result::Result<(), crate::ode::SolverError> {
        self.trajectory.events(at)?;
        self.flush();
        Ok(())
    }
    fn restart(
        &mut self,
        at: &crate::ode::PointView<'_, EvModel>,
    ) -> std::result::Result<(), crate::ode::SolverError> {
        self.trajectory.restart(at)?;
        self.flush();
        Ok(())
    }
    fn piece_end(
        &mut self,
        at: &crate::ode::PointView<'_, EvModel>,
    ) -> std::result::Result<(), crate::ode::SolverError> {
        self.trajectory.piece_end(at)?;
        self.flush();
        Ok(())
    }
    fn failed(&mut self, at: &crate::ode::PointView<'_, EvModel>, error: &crate::ode::SolverError) {
        self.trajectory.failed(at, error);
        self.flush();
    }
    fn finish(
        &mut self,
        at: &crate::ode::PointView<'_, EvModel>,
    ) -> std::result::Result<(), crate::ode::SolverError> {
        self.trajectory.finish(at)?;
        self.flush();
        Ok(())
    }
}

/// Run a scenario.
///
/// ```
/// use evsim::{scenario::Scenario, sim::{simulate, SimOptions, SolverKind}};
/// let run = simulate(&Scenario::seed(), &SimOptions::new(SolverKind::Rk45, 1e-6))?;
/// assert!((run.top_speed.value - 10.5).abs() < 0.1);
/// # Ok::<(), evsim::sim::SimError>(())
/// ```
pub fn simulate(
    scenario: &Scenario,
    options: &SimOptions,
) -> std::result::Result<Simulation, SimError> {
    run(scenario, options, None)
}

/// [`simulate`], the samples stored or, with a `sink`, streamed to it.
fn run<'a>(
    scenario: &Scenario,
    options: &SimOptions,
    sink: Option<Sink<'a>>,
) -> std::result::Result<Simulation, SimError> {
    let options = &options.resolved(scenario);
    let backend = options.validate()?;
    let rows = estimated_rows(scenario, options.output_step)?;
    check_rows(rows, options.max_rows, || {
        let (t0, t_end) = scenario.horizon();
        format!(
            "a {} s horizon at an output step of {} s",
            Short(t_end - t0),
            Short(options.output_step)
        )
    })?;
    let (t0, t_end) = scenario.horizon();
    let model = EvModel::with_elements(
        scenario.params.clone(),
        scenario.variants,
        scenario.elements.clone(),
        scenario.drive_profile(),
        t_end,
    )?;
    let layout = *model.layout();
    // The elements on add books: each its error control.
    let backend = backend.with_quadratures(options.quadrature_control(&layout));
    let y0 = model.initial_state();
    let streaming = sink.is_some();
    let mut trajectory = Trajectory::new(
        t0,
        options.output_step,
        if streaming { 0 } else { rows as usize },
    );
    let mut streamed = sink.map(|sink| Streamed {
        trajectory: Trajectory::new(t0, options.output_step, 64),
        sink,
    });
    let mut log = EventLog::default();
    let mut peaks = Peaks::default();
    let mut dense = options.dense_output.then(DenseOutput::default);
    let mut observers: Vec<&mut dyn Observer<EvModel>> = match streamed.as_mut() {
        Some(s) => vec![s],
        None => vec![&mut trajectory],
    };
    observers.push(&mut log);
    observers.push(&mut peaks);
    if let Some(d) = dense.as_mut() {
        observers.push(d);
    }
    let run = integrate(
        &backend,
        model,
        &y0,
        &options.driver_options(),
        &mut observers,
    )
    .map_err(Error::from)?;
    drop(streamed);

    let sim = Simulation {
        scenario: scenario.name.clone(),
        solver: options.solver,
        rtol: options.rtol,
        atol: options.atol.unwrap_or(options.rtol),
        elements: ElementsOn::from(&scenario.elements),
        layout,
        samples: trajectory.into_samples(),
        events: log.into_events(),
        stats: run.stats,
        top_speed: peaks.top_speed,
        peak_motor_current: peaks.motor_current,
        peak_charging_current: peaks.charging_current,
        dense,
    };
    match run.error {
        None => Ok(sim),
        Some(error) => Err(SimError {
            error: Error::Solver(error),
            partial: Some(Box::new(sim)),
        }),
    }
}
