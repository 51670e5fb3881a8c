//! The hybrid simulation: the drive split into segments of constant stick sign, the discrete
//! modes frozen on each, the brake's saturation edges located as events inside brake
//! segments and the integration restarted at every discontinuity. Runs on either backend
//! through [`Integrator`]; the model never sees which.

mod budget;

use serde::Serialize;

pub use budget::{Budget, BudgetExceeded, CHATTER_EVENTS, DEFAULT_MAX_EVENTS};

use crate::error::{Error, Result};
use crate::model::{Boundary, CHARGE_DRAWN, EvModel, MOMENTUM, N_STATES, Outputs, Segment};
use crate::ode::events::{Event, EventLocator, EventOptions};
use crate::ode::{
    AbsTol, Direction, Integrator, OdeSystem, SolverError, Stats, StepControl, StepOutcome,
    Tolerances,
};
use crate::report::Short;
use crate::rk45::{Rk45, Rk45Config};
use crate::scenario::Scenario;

/// Which backend integrates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum SolverKind {
    /// SUNDIALS CVODE, BDF with a dense direct linear solver (feature `sundials`).
    Cvode,
    /// Native Dormand–Prince 5(4).
    Rk45,
}

impl SolverKind {
    /// The other backend (the default reference of a tolerance study).
    pub fn other(self) -> SolverKind {
        match self {
            SolverKind::Cvode => SolverKind::Rk45,
            SolverKind::Rk45 => SolverKind::Cvode,
        }
    }

    /// Whether this build has the backend.
    pub fn available(self) -> bool {
        match self {
            SolverKind::Cvode => cfg!(feature = "sundials"),
            SolverKind::Rk45 => true,
        }
    }
}

impl std::fmt::Display for SolverKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SolverKind::Cvode => "cvode",
            SolverKind::Rk45 => "rk45",
        })
    }
}

/// Where CVODE's Newton iteration gets its Jacobian.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Jacobian {
    /// The model's analytic Jacobian.
    #[default]
    Analytic,
    /// CVODE's difference quotients.
    DifferenceQuotient,
}

/// The default step budget of a run: over 25× the most a built-in drive needs at any
/// tolerance (RK45 on the full stop, ~37 000 steps at rtol 1e-13, most of them in the brake
/// band).
pub const DEFAULT_MAX_STEPS: u64 = 1_000_000;

/// The default limit on trajectory rows (about 300 bytes each in memory).
pub const DEFAULT_MAX_ROWS: u64 = 1_000_000;

/// Solver and output options of a simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// Backend.
    pub solver: SolverKind,
    /// Relative tolerance, in (0, 1).
    pub rtol: f64,
    /// Absolute tolerance for every state, in its SI unit (C, kg·m/s, m, J). `None`: `rtol`
    /// times one unit, so the relative tolerance governs wherever a state is not tiny.
    pub atol: Option<f64>,
    /// Jacobian source (CVODE).
    pub jacobian: Jacobian,
    /// Spacing of the output grid, s.
    pub output_step: f64,
    /// Most internal steps of the whole run, over every segment and restart. The default,
    /// [`DEFAULT_MAX_STEPS`], stops a hopeless run (a tolerance the problem cannot meet
    /// takes ever smaller steps) instead of letting it run for hours; `None` removes it.
    pub max_steps: Option<u64>,
    /// Most brake-band events (each a restart) of the whole run; `None`: no limit. Chattering
    /// ends a run whatever this is ([`BudgetExceeded::Chattering`]).
    pub max_events: Option<u64>,
    /// Most trajectory rows the run may store, checked against [`estimated_rows`] before
    /// any work; `None`: no limit.
    pub max_rows: Option<u64>,
    /// Time tolerance of the located saturation-edge events, s.
    pub event_time_tol: f64,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            solver: if cfg!(feature = "sundials") {
                SolverKind::Cvode
            } else {
                SolverKind::Rk45
            },
            rtol: 1e-8,
            atol: None,
            jacobian: Jacobian::Analytic,
            output_step: 0.1,
            max_steps: Some(DEFAULT_MAX_STEPS),
            max_events: Some(DEFAULT_MAX_EVENTS),
            max_rows: Some(DEFAULT_MAX_ROWS),
            event_time_tol: 1e-12,
        }
    }
}

impl SimOptions {
    /// Check every option.
    pub fn validate(&self) -> Result<()> {
        if !(self.rtol.is_finite() && self.rtol > 0.0 && self.rtol < 1.0) {
            return Err(Error::invalid(
                "rtol",
                Short(self.rtol),
                "must lie in (0, 1)",
            ));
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
        if self.max_steps == Some(0) {
            return Err(Error::invalid("max steps", 0, "must be at least 1"));
        }
        if self.max_events == Some(0) {
            return Err(Error::invalid("max events", 0, "must be at least 1"));
        }
        if self.max_rows == Some(0) {
            return Err(Error::invalid("max rows", 0, "must be at least 1"));
        }
        if !(self.event_time_tol.is_finite() && self.event_time_tol > 0.0) {
            return Err(Error::invalid(
                "event time tolerance",
                Short(self.event_time_tol),
                "must be finite and > 0",
            ));
        }
        if !self.solver.available() {
            return Err(Error::Unsupported(format!(
                "solver '{}' is not in this build (built without the `sundials` feature); use --solver rk45",
                self.solver
            )));
        }
        Ok(())
    }

    /// The tolerances handed to the backend.
    pub fn tolerances(&self) -> Tolerances {
        Tolerances {
            rtol: self.rtol,
            atol: AbsTol::Scalar(self.atol.unwrap_or(self.rtol)),
        }
    }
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
    /// The state vector (see [`crate::model`]).
    pub state: [f64; N_STATES],
    /// Every output at this point.
    pub out: Outputs,
}

/// What an event is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EventKind {
    /// A breakpoint of the stick profile (the horizon's ends included).
    Breakpoint,
    /// θ crosses zero inside a profile interval.
    ZeroCrossing,
    /// ω_w enters the brake's saturation band |ω_w| < δ.
    BandEntry,
    /// ω_w leaves the saturation band.
    BandExit,
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EventKind::Breakpoint => "breakpoint",
            EventKind::ZeroCrossing => "zero-crossing",
            EventKind::BandEntry => "band-entry",
            EventKind::BandExit => "band-exit",
        })
    }
}

/// An entry of the event log.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EventRecord {
    /// What happened.
    pub kind: EventKind,
    /// When, s.
    pub t: f64,
    /// For band events, the edge crossed: `+1` for ω_w = +δ, `−1` for ω_w = −δ.
    pub edge: i8,
    /// The state there.
    pub state: [f64; N_STATES],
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
    /// Backend.
    pub solver: SolverKind,
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance used.
    pub atol: f64,
    /// Output grid, breakpoints (twice each) and events, in time order.
    pub samples: Vec<Sample>,
    /// Breakpoints, zero crossings and band events, in time order.
    pub events: Vec<EventRecord>,
    /// Solver counters summed over every restart.
    pub stats: Stats,
    /// Highest speed seen at any step end or sample, with its time: `(t, v)`.
    pub top_speed: (f64, f64),
    /// Highest motor current (drawing) seen at any step end or sample: `(t, i)`.
    pub peak_motor_current: (f64, f64),
    /// Highest charging current −i seen at any step end or sample: `(t, −i)`.
    pub peak_charging_current: (f64, f64),
}

impl Simulation {
    fn new(scenario: &Scenario, options: &SimOptions) -> Self {
        Simulation {
            scenario: scenario.name.clone(),
            solver: options.solver,
            rtol: options.rtol,
            atol: options.atol.unwrap_or(options.rtol),
            samples: Vec::new(),
            events: Vec::new(),
            stats: Stats::default(),
            top_speed: (0.0, f64::NEG_INFINITY),
            peak_motor_current: (0.0, f64::NEG_INFINITY),
            peak_charging_current: (0.0, f64::NEG_INFINITY),
        }
    }

    /// The last sample.
    pub fn last(&self) -> Option<&Sample> {
        self.samples.last()
    }

    /// Samples on the regular grid and at boundaries: the rows every run of a scenario shares
    /// at identical times, whatever the solver and tolerance.
    pub fn shared_rows(&self) -> impl Iterator<Item = &Sample> {
        self.samples
            .iter()
            .filter(|s| matches!(s.kind, SampleKind::Grid | SampleKind::Boundary))
    }

    fn observe(&mut self, t: f64, speed: f64, motor_current: f64) {
        if speed > self.top_speed.1 {
            self.top_speed = (t, speed);
        }
        if motor_current > self.peak_motor_current.1 {
            self.peak_motor_current = (t, motor_current);
        }
        if -motor_current > self.peak_charging_current.1 {
            self.peak_charging_current = (t, -motor_current);
        }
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
/// Band events add one row each, at most [`SimOptions::max_events`]. `inf` when the grid
/// alone cannot be counted.
pub fn estimated_rows(scenario: &Scenario, output_step: f64) -> Result<f64> {
    let profile = scenario.drive_profile()?;
    let (t0, t_end) = scenario.horizon()?;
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

/// Run a scenario.
///
/// ```
/// use evsim::{scenario::Scenario, sim::{simulate, SimOptions, SolverKind}};
/// let options = SimOptions { solver: SolverKind::Rk45, rtol: 1e-6, ..SimOptions::default() };
/// let run = simulate(&Scenario::seed(), &options)?;
/// assert!((run.top_speed.1 - 10.5).abs() < 0.1);
/// # Ok::<(), evsim::sim::SimError>(())
/// ```
pub fn simulate(
    scenario: &Scenario,
    options: &SimOptions,
) -> std::result::Result<Simulation, SimError> {
    scenario.validate()?;
    options.validate()?;
    let rows = estimated_rows(scenario, options.output_step)?;
    check_rows(rows, options.max_rows, || {
        let (t0, t_end) = scenario.horizon().unwrap_or((0.0, 0.0));
        format!(
            "a {} s horizon at an output step of {} s",
            Short(t_end - t0),
            Short(options.output_step)
        )
    })?;
    let profile = scenario.drive_profile()?;
    let (t0, t_end) = scenario.horizon()?;
    let segments = profile.segments(t_end);
    let mut model = EvModel::new(scenario.params.clone(), scenario.variants, &profile)?;
    model.set_segment(&segments[0]);
    let y0 = model.initial_state();
    let step = StepControl {
        max_steps: options.max_steps,
        ..StepControl::default()
    };
    let mut sim = Simulation::new(scenario, options);
    let tolerances = options.tolerances();
    match options.solver {
        SolverKind::Rk45 => {
            let config = Rk45Config {
                tolerances,
                step,
                ..Rk45Config::default()
            };
            let mut integ = Rk45::new(model, t0, &y0, &config).map_err(Error::from)?;
            finish(
                drive(&mut integ, &segments, options, &mut sim),
                &mut integ,
                sim,
            )
        }
        #[cfg(feature = "sundials")]
        SolverKind::Cvode => {
            use crate::cvode::{Cvode, CvodeConfig, JacobianSource};
            let jacobian = match options.jacobian {
                Jacobian::Analytic => JacobianSource::Analytic,
                Jacobian::DifferenceQuotient => JacobianSource::DifferenceQuotient,
            };
            let config = CvodeConfig {
                tolerances,
                step,
                jacobian,
                ..CvodeConfig::default()
            };
            let mut integ = Cvode::new(model, t0, &y0, &config).map_err(Error::from)?;
            finish(
                drive(&mut integ, &segments, options, &mut sim),
                &mut integ,
                sim,
            )
        }
        #[cfg(not(feature = "sundials"))]
        SolverKind::Cvode => unreachable!("rejected by SimOptions::validate"),
    }
}

fn finish<I: Integrator<Problem = EvModel>>(
    result: Result<()>,
    integ: &mut I,
    mut sim: Simulation,
) -> std::result::Result<Simulation, SimError> {
    match result {
        Ok(()) => Ok(sim),
        Err(error) => {
            sim.stats.accumulate(&integ.stats());
            let mut state = [0.0; N_STATES];
            state.copy_from_slice(integ.y());
            let out = integ.problem().outputs(integ.t(), &state);
            sim.samples.push(Sample {
                kind: SampleKind::Failure,
                state,
                out,
            });
            Err(SimError {
                error,
                partial: Some(Box::new(sim)),
            })
        }
    }
}

/// The regular output grid `t0 + k·dt`, computed by multiplication so every run of a
/// scenario has identical grid times.
struct Grid {
    t0: f64,
    dt: f64,
    next: u64,
}

impl Grid {
    fn time(&self) -> f64 {
        self.t0 + self.dt * self.next as f64
    }

    /// Near a boundary or event, which gets its own sample.
    fn near(&self, a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * self.dt
    }
}

/// Recorder of samples and events during a run.
struct Run<'a> {
    sim: &'a mut Simulation,
    grid: Grid,
    y: [f64; N_STATES],
}

impl Run<'_> {
    fn sample<I: Integrator<Problem = EvModel>>(
        &mut self,
        integ: &I,
        kind: SampleKind,
        t: f64,
        state: &[f64],
    ) {
        let mut s = [0.0; N_STATES];
        s.copy_from_slice(state);
        let out = integ.problem().outputs(t, &s);
        self.sim.observe(t, out.speed, out.motor_current);
        self.sim.samples.push(Sample {
            kind,
            state: s,
            out,
        });
    }

    fn event<I: Integrator<Problem = EvModel>>(
        &mut self,
        integ: &I,
        kind: EventKind,
        edge: i8,
        t: f64,
        state: &[f64],
    ) {
        let mut s = [0.0; N_STATES];
        s.copy_from_slice(state);
        let out = integ.problem().outputs(t, &s);
        self.sim.events.push(EventRecord {
            kind,
            t,
            edge,
            state: s,
            speed: out.speed,
            stick_angle: out.stick_angle,
        });
    }

    /// Grid samples in `(last, t_hi]`, skipping those that coincide with `avoid` times.
    fn grid_until<I: Integrator<Problem = EvModel>>(
        &mut self,
        integ: &mut I,
        t_hi: f64,
        avoid: [f64; 3],
    ) -> std::result::Result<(), SolverError> {
        let mut buf = [0.0; N_STATES];
        loop {
            let g = self.grid.time();
            if g > t_hi {
                return Ok(());
            }
            self.grid.next += 1;
            if avoid.iter().any(|&a| self.grid.near(g, a)) {
                continue;
            }
            if g == integ.t() {
                buf.copy_from_slice(integ.y());
            } else {
                integ.dense(g, 0, &mut buf)?;
            }
            self.sample(integ, SampleKind::Grid, g, &buf);
        }
    }
}

fn drive<I: Integrator<Problem = EvModel>>(
    integ: &mut I,
    segments: &[Segment],
    options: &SimOptions,
    sim: &mut Simulation,
) -> Result<()> {
    let t_start = segments[0].t0;
    let mut run = Run {
        sim,
        grid: Grid {
            t0: t_start,
            dt: options.output_step,
            next: 0,
        },
        y: [0.0; N_STATES],
    };
    run.y.copy_from_slice(integ.y());
    // Grid rows, two boundary rows per segment, and room for a few events: no regrowth.
    let t_end = segments[segments.len() - 1].t1;
    let rows = ((t_end - t_start) / options.output_step).ceil() as usize + 2 * segments.len() + 16;
    run.sim.samples.reserve(rows.min(10_000_000));
    let mut locator = EventLocator::new(
        vec![Direction::Either; 2],
        EventOptions {
            time_tol: options.event_time_tol,
            interior_checks: 0,
        },
    );
    let mut budget = Budget::new(options.max_steps, options.max_events);
    let mut buf = [0.0; N_STATES];
    for (k, seg) in segments.iter().enumerate() {
        budget.new_segment();
        integ.problem_mut().set_segment(seg);
        if k > 0 {
            run.sim.stats.accumulate(&integ.stats());
            integ.reinit(seg.t0, &run.y)?;
            run.sim.stats.restarts += 1;
        }
        integ.set_stop_time(seg.t1)?;
        let y = run.y;
        let kind = if seg.starts_at == Boundary::ZeroCrossing {
            EventKind::ZeroCrossing
        } else {
            EventKind::Breakpoint
        };
        run.event(integ, kind, 0, seg.t0, &y);
        run.sample(integ, SampleKind::Boundary, seg.t0, &y);
        run.grid_until(integ, seg.t0, [seg.t0, seg.t1, seg.t0])?;
        let brakes = integ.problem().mode().brakes_applied;
        if brakes {
            locator.start(integ)?;
        }
        let mut last_event = seg.t0;
        let (mut v_prev, _, mut accel_prev) = step_end(integ, seg.t0, &run.y)?;
        loop {
            budget.step(integ.t(), t_end)?;
            let outcome = integ.step()?;
            budget.check_progress(integ.t(), seg.t1)?;
            if budget.stiffness_check_due() {
                budget.check_stiffness(&integ.stats(), integ.t(), seg.t1)?;
            }
            if brakes && let Some(events) = locator.next_event(integ)? {
                let te = events[0].t;
                run.grid_until(integ, te, [seg.t0, seg.t1, te])?;
                if te == integ.t() {
                    buf.copy_from_slice(integ.y());
                } else {
                    integ.dense(te, 0, &mut buf)?;
                }
                for e in &events {
                    record_band_event(&mut run, integ, e, &buf);
                }
                run.sample(integ, SampleKind::Event, te, &buf);
                for e in &events {
                    budget.band_event(e.t)?;
                }
                last_event = te;
                if te < seg.t1 {
                    // The brake's derivative jumps at the edge: restart there, with fresh
                    // step-size and order history.
                    run.sim.stats.accumulate(&integ.stats());
                    integ.reinit(te, &buf)?;
                    integ.set_stop_time(seg.t1)?;
                    locator.start(integ)?;
                    run.sim.stats.restarts += 1;
                    (v_prev, _, accel_prev) = step_end(integ, te, &buf)?;
                    continue;
                }
            }
            let t = integ.t();
            run.grid_until(integ, t, [seg.t0, seg.t1, last_event])?;
            buf.copy_from_slice(integ.y());
            let (v, i, accel) = step_end(integ, t, &buf)?;
            run.sim.observe(t, v, i);
            // A speed maximum inside the step: the grid and the step ends alone would miss the
            // top by O(h²). The sign of dp/dt at the step end comes from the model itself (the
            // same RHS that gave the current; CVODE's interpolated derivative costs ~25 times
            // that); only when it turns negative is the interpolant searched.
            if accel_prev > 0.0 && accel <= 0.0 {
                // Search only where the step's maximum could beat the top speed so far: it is
                // at most max(v_a, v_b) + h |dv/dt(a)| (creeping speeds turn up and down
                // without mattering).
                let h = t - integ.last_step_start();
                let bound = v.max(v_prev) + h * accel_prev.abs() / integ.problem().params().mass;
                if bound > run.sim.top_speed.1 {
                    locate_top_speed(integ, &mut run)?;
                }
            }
            v_prev = v;
            accel_prev = accel;
            if outcome == StepOutcome::StopTime {
                break;
            }
        }
        run.y.copy_from_slice(integ.y());
        let y = run.y;
        run.sample(integ, SampleKind::Boundary, seg.t1, &y);
    }
    let last = segments[segments.len() - 1];
    let y = run.y;
    run.event(integ, EventKind::Breakpoint, 0, last.t1, &y);
    run.sim.stats.accumulate(&integ.stats());
    run.sim.stats.root_evals += locator.evals();
    Ok(())
}

/// Speed, motor current and dp11/dt at `(t, y)` from one evaluation of the model's right-hand
/// side (dq1/dt is the motor current).
fn step_end<I: Integrator<Problem = EvModel>>(
    integ: &mut I,
    t: f64,
    y: &[f64],
) -> Result<(f64, f64, f64), SolverError> {
    let mut dy = [0.0; N_STATES];
    let model = integ.problem_mut();
    model
        .rhs(t, y, &mut dy)
        .map_err(|source| SolverError::Callback {
            what: "right-hand side",
            t,
            source,
        })?;
    Ok((model.speed(y), dy[CHARGE_DRAWN], dy[MOMENTUM]))
}

/// dp11/dt changed sign from + to − in the last step: bisect on the interpolant's derivative
/// for the maximum, and record the speed there.
fn locate_top_speed<I: Integrator<Problem = EvModel>>(
    integ: &mut I,
    run: &mut Run<'_>,
) -> Result<(), SolverError> {
    let mut d = [0.0; N_STATES];
    let (mut a, mut b) = (integ.last_step_start(), integ.t());
    integ.dense(a, 1, &mut d)?;
    if d[MOMENTUM] <= 0.0 {
        return Ok(()); // the interpolant puts the maximum at the step's start, already observed
    }
    while b - a > 4.0 * f64::EPSILON * b.abs().max(1.0) {
        let mid = 0.5 * (a + b);
        if mid <= a || mid >= b {
            break;
        }
        integ.dense(mid, 1, &mut d)?;
        if d[MOMENTUM] > 0.0 { a = mid } else { b = mid }
    }
    let t = 0.5 * (a + b);
    integ.dense(t, 0, &mut d)?;
    let (v, i) = integ.problem().speed_and_current(t, &d);
    run.sim.observe(t, v, i);
    Ok(())
}

fn record_band_event<I: Integrator<Problem = EvModel>>(
    run: &mut Run<'_>,
    integ: &I,
    e: &Event,
    state: &[f64],
) {
    // Root 0 is ω_w − δ (the upper edge), root 1 is ω_w + δ (the lower edge).
    let (edge, entering) = match (e.index, e.direction) {
        (0, Direction::Decreasing) => (1, true),
        (0, _) => (1, false),
        (_, Direction::Increasing) => (-1, true),
        (_, _) => (-1, false),
    };
    let kind = if entering {
        EventKind::BandEntry
    } else {
        EventKind::BandExit
    };
    run.event(integ, kind, edge, e.t, state);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::StickProfile;

    /// The estimate bounds the rows a run stores, and exceeds them at most by the grid rows
    /// that fall on boundaries (each stored once, as boundary rows) and the failure row.
    #[test]
    fn estimated_rows_bound_the_rows_stored() {
        let crossing = Scenario {
            profile: StickProfile::new(&[(0.0, 30.0), (3.0, -15.0), (4.0, -15.0), (5.0, 0.0)])
                .unwrap(),
            ..Scenario::seed()
        };
        for scenario in [Scenario::seed(), Scenario::full_stop(), crossing] {
            for output_step in [0.1, 0.37, 1.0, 100.0] {
                let options = SimOptions {
                    solver: SolverKind::Rk45,
                    output_step,
                    ..SimOptions::default()
                };
                let run = simulate(&scenario, &options).unwrap();
                let band = run
                    .events
                    .iter()
                    .filter(|e| matches!(e.kind, EventKind::BandEntry | EventKind::BandExit))
                    .count();
                let stored = (run.samples.len() - band) as f64;
                let boundaries = run
                    .samples
                    .iter()
                    .filter(|s| s.kind == SampleKind::Boundary)
                    .count() as f64;
                let estimate = estimated_rows(&scenario, output_step).unwrap();
                assert!(
                    stored <= estimate && estimate <= stored + boundaries / 2.0 + 2.0,
                    "{}: {stored} rows, estimate {estimate}",
                    scenario.name
                );
            }
        }
        let options = SimOptions {
            output_step: 1e-6,
            ..SimOptions::default()
        };
        let err = simulate(&Scenario::seed(), &options).unwrap_err().error;
        assert!(
            matches!(
                err,
                Error::TooManyRows {
                    limit: DEFAULT_MAX_ROWS,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.is_input_error());
    }
}
