//! The backend interface: what every integrator (CVODE, RK45, …) offers the driver.

use super::events::Event;
use super::{OdeSystem, SensitivityOutput, SolverError, Stats};

/// How a call to [`Integrator::step`] or [`Integrator::advance`] ended.
#[derive(Debug, Clone, PartialEq)]
pub enum StepOutcome {
    /// One internal step was taken (`step`), or the output time was reached (`advance`).
    Step,
    /// The stop time was reached exactly; the integrator does not step past it.
    StopTime,
    /// Root functions crossed zero inside the step, located by the backend itself (CVODE's
    /// own root finding, when configured). [`Integrator::t`] and [`Integrator::y`] are at the
    /// (earliest) crossing; the next call hands out the rest of the same internal step.
    /// The driver's [`super::events::EventLocator`] reports crossings with the same [`Event`].
    Events(Vec<Event>),
}

/// A backend that integrates an [`OdeSystem`].
///
/// The contract every backend follows:
/// - [`Integrator::step`] takes one accepted internal step and never passes the stop time;
///   on reaching it, it lands on it exactly and returns [`StepOutcome::StopTime`].
/// - [`Integrator::dense`] answers for any `t` inside the last step `[t - h_last, t]`; it
///   takes `&self`, so observers can interpolate while they read the problem.
/// - [`Integrator::derivative`] is `f(t, y)` at the current point: free where the method
///   already has it (RK45's FSAL stage), one evaluation otherwise, counted like any other.
/// - [`Integrator::reinit`] restarts from `(t0, y0)` with no memory of the past (the method
///   order, step-size history and stop time are reset, the counters of
///   [`Integrator::stats`] too).
pub trait Integrator {
    /// The problem type integrated.
    type Problem: OdeSystem;

    /// Backend name, for reports ("cvode", "rk45").
    fn name(&self) -> &'static str;
    /// The problem.
    fn problem(&self) -> &Self::Problem;
    /// The problem, to change its parameters between restarts.
    fn problem_mut(&mut self) -> &mut Self::Problem;
    /// Current time.
    fn t(&self) -> f64;
    /// Current state: the states, then the quadratures.
    fn y(&self) -> &[f64];
    /// The states alone at the current point (the first [`OdeSystem::dim`] entries of
    /// [`Integrator::y`]; a backend that keeps its quadratures apart may give them cheaper).
    fn states(&self) -> &[f64] {
        &self.y()[..self.problem().dim()]
    }
    /// Restart at `(t0, y0)`.
    fn reinit(&mut self, t0: f64, y0: &[f64]) -> Result<(), SolverError>;
    /// Never step past `tstop`; land on it exactly.
    fn set_stop_time(&mut self, tstop: f64) -> Result<(), SolverError>;
    /// Take one internal step.
    fn step(&mut self) -> Result<StepOutcome, SolverError>;
    /// Step until `tout` (interpolating there) or the stop time, whichever comes first, or a
    /// root the backend locates itself ([`StepOutcome::Events`]; call again to go on).
    /// `y_out` receives the solution at the time returned.
    fn advance(&mut self, tout: f64, y_out: &mut [f64]) -> Result<(f64, StepOutcome), SolverError>;
    /// The `k`-th derivative of the interpolant at `t` inside the last step (`k` = 0 for the
    /// solution, 1 for its derivative): the states, then the quadratures, or the states
    /// alone when `out` has room for only them.
    fn dense(&self, t: f64, k: usize, out: &mut [f64]) -> Result<(), SolverError>;
    /// `f(t, y)` at the current point ([`Integrator::t`], [`Integrator::y`]).
    fn derivative(&mut self) -> Result<&[f64], SolverError>;
    /// Start of the last step (`t` itself before the first step).
    fn last_step_start(&self) -> f64;
    /// Counters since the last (re)initialisation.
    fn stats(&self) -> Stats;
    /// The forward sensitivities the backend integrates beside the solution, if any (CVODES
    /// configured with them); `None` by default. [`Integrator::reinit`] carries them over
    /// unchanged.
    fn sensitivity_output(&self) -> Option<&dyn SensitivityOutput> {
        None
    }
}
