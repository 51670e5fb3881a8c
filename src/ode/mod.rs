//! The ODE layer: what every backend integrates and how it is driven.
//!
//! - [`OdeSystem`] is the problem: a right-hand side, optionally an analytic Jacobian and root
//!   functions. The EV model implements it and knows nothing else.
//! - [`Integrator`] is a backend: CVODE ([`crate::cvode::Cvode`]) or the native Dormand–Prince
//!   ([`crate::rk45::Rk45`]). Both step, stop exactly at a stop time, interpolate inside the
//!   last step and restart at a new state.
//! - [`events`] locates root-function crossings on any integrator's dense output, so both
//!   backends see the same events in the same way.

pub mod events;

use std::fmt;

use nalgebra::DMatrixViewMut;

/// Why a user callback (right-hand side, Jacobian, roots) could not be evaluated.
///
/// A [`CallbackError::Recoverable`] failure asks the integrator to retry with a smaller step
/// (CVODE's positive return value); a [`CallbackError::Fatal`] one stops the integration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CallbackError {
    /// The step was too large for the callback (for example it left the model's domain).
    #[error("recoverable callback failure: {0}")]
    Recoverable(String),
    /// The callback cannot go on at all.
    #[error("callback failure: {0}")]
    Fatal(String),
}

/// Result type of user callbacks.
pub type CallbackResult = Result<(), CallbackError>;

/// An ordinary differential equation `y' = f(t, y)`, with optional capabilities.
///
/// Default methods say "not provided": a problem without an analytic Jacobian gets CVODE's
/// difference quotients, a problem without roots gets no events.
pub trait OdeSystem {
    /// Number of states.
    fn dim(&self) -> usize;

    /// The right-hand side: write `f(t, y)` into `dydt`.
    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> CallbackResult;

    /// Whether [`OdeSystem::jacobian`] is implemented.
    fn has_jacobian(&self) -> bool {
        false
    }

    /// The Jacobian ∂f/∂y at `(t, y)` into `jac` (column-major, zeroed before the call).
    /// `fy` is `f(t, y)`, already computed by the integrator.
    fn jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        fy: &[f64],
        jac: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        let _ = (t, y, fy, jac);
        Err(CallbackError::Fatal(
            "this problem has no analytic Jacobian".into(),
        ))
    }

    /// Number of root functions.
    fn num_roots(&self) -> usize {
        0
    }

    /// Root functions `g(t, y)` into `g` (length [`OdeSystem::num_roots`]).
    fn roots(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        let _ = (t, y, g);
        Ok(())
    }
}

impl<P: OdeSystem + ?Sized> OdeSystem for &mut P {
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> CallbackResult {
        (**self).rhs(t, y, dydt)
    }
    fn has_jacobian(&self) -> bool {
        (**self).has_jacobian()
    }
    fn jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        fy: &[f64],
        jac: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        (**self).jacobian(t, y, fy, jac)
    }
    fn num_roots(&self) -> usize {
        (**self).num_roots()
    }
    fn roots(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        (**self).roots(t, y, g)
    }
}

/// Which crossings of a root function count, or which way one went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// Both directions (as a filter).
    #[default]
    Either,
    /// From negative to positive.
    Increasing,
    /// From positive to negative.
    Decreasing,
}

impl Direction {
    /// Whether a crossing going `way` passes this filter.
    pub fn accepts(self, way: Direction) -> bool {
        self == Direction::Either || self == way
    }
}

/// Absolute tolerance: one value for every state, or one per state.
#[derive(Debug, Clone, PartialEq)]
pub enum AbsTol {
    /// The same absolute tolerance for every component.
    Scalar(f64),
    /// One absolute tolerance per component.
    Vector(Vec<f64>),
}

impl AbsTol {
    /// The tolerance of component `i`.
    pub fn get(&self, i: usize) -> f64 {
        match self {
            AbsTol::Scalar(a) => *a,
            AbsTol::Vector(v) => v[i],
        }
    }
}

/// Tolerances and step controls understood by every backend.
#[derive(Debug, Clone, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance, in (0, 1).
    pub rtol: f64,
    /// Absolute tolerance(s), ≥ 0 (strictly positive where a component can vanish).
    pub atol: AbsTol,
}

impl Tolerances {
    /// Scalar relative and absolute tolerances.
    pub fn new(rtol: f64, atol: f64) -> Self {
        Tolerances {
            rtol,
            atol: AbsTol::Scalar(atol),
        }
    }

    /// Check the tolerances against a problem of dimension `n`.
    pub fn validate(&self, n: usize) -> Result<(), SolverError> {
        if !(self.rtol.is_finite() && self.rtol > 0.0 && self.rtol < 1.0) {
            return Err(SolverError::invalid(
                "rtol",
                self.rtol,
                "must be finite and lie in (0, 1)",
            ));
        }
        match &self.atol {
            AbsTol::Scalar(a) if !(a.is_finite() && *a >= 0.0) => {
                Err(SolverError::invalid("atol", a, "must be finite and >= 0"))
            }
            AbsTol::Vector(v) if v.len() != n => Err(SolverError::invalid(
                "atol",
                format!("{} components", v.len()),
                format!("needs one per state ({n})"),
            )),
            AbsTol::Vector(v) => match v.iter().position(|a| !(a.is_finite() && *a >= 0.0)) {
                Some(i) => Err(SolverError::invalid(
                    format!("atol[{i}]"),
                    v[i],
                    "must be finite and >= 0",
                )),
                None => Ok(()),
            },
            AbsTol::Scalar(_) => Ok(()),
        }
    }
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances::new(1e-6, 1e-9)
    }
}

/// Step-size controls common to both backends. `None` means the backend's default.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepControl {
    /// Most internal steps per call to [`Integrator::advance`] (CVODE's `mxstep`).
    pub max_steps: Option<u64>,
    /// First step to try.
    pub initial_step: Option<f64>,
    /// Smallest step allowed.
    pub min_step: Option<f64>,
    /// Largest step allowed.
    pub max_step: Option<f64>,
}

impl StepControl {
    /// Check that every given value is finite and positive.
    pub fn validate(&self) -> Result<(), SolverError> {
        for (name, value) in [
            ("initial_step", self.initial_step),
            ("min_step", self.min_step),
            ("max_step", self.max_step),
        ] {
            if let Some(h) = value
                && !(h.is_finite() && h > 0.0)
            {
                return Err(SolverError::invalid(name, h, "must be finite and > 0"));
            }
        }
        if self.max_steps == Some(0) {
            return Err(SolverError::invalid("max_steps", 0, "must be at least 1"));
        }
        if let (Some(lo), Some(hi)) = (self.min_step, self.max_step)
            && lo > hi
        {
            return Err(SolverError::invalid(
                "min_step",
                lo,
                format!("exceeds max_step = {hi}"),
            ));
        }
        Ok(())
    }
}

/// How a call to [`Integrator::step`] or [`Integrator::advance`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepOutcome {
    /// One internal step was taken (`step`), or the output time was reached (`advance`).
    Reached,
    /// The stop time was reached exactly; the integrator does not step past it.
    StopTime,
}

/// Counters of an integration, summed over restarts by [`Stats::accumulate`].
///
/// Counters a backend does not have stay zero (RK45 has no Jacobian; CVODE has no stiffness
/// test).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Stats {
    /// Internal steps taken (accepted).
    pub steps: u64,
    /// Step attempts rejected by the error test.
    pub error_test_failures: u64,
    /// Right-hand-side evaluations by the integrator.
    pub rhs_evals: u64,
    /// Right-hand-side evaluations for difference-quotient Jacobians (CVODE).
    pub ls_rhs_evals: u64,
    /// Jacobian evaluations (CVODE).
    pub jac_evals: u64,
    /// Linear-solver setups (CVODE).
    pub ls_setups: u64,
    /// Nonlinear (Newton) iterations (CVODE).
    pub nonlinear_iters: u64,
    /// Nonlinear convergence failures (CVODE).
    pub nonlinear_conv_failures: u64,
    /// Root-function evaluations.
    pub root_evals: u64,
    /// Step attempts, accepted or not (RK45; Hairer's `NSTEP`).
    pub attempted_steps: u64,
    /// Restarts (re-initialisations) after discontinuities.
    pub restarts: u64,
    /// First step size of the latest start.
    pub initial_step: f64,
    /// Last step size taken.
    pub last_step: f64,
    /// Step size to try next.
    pub current_step: f64,
    /// Method order of the last step (5 for RK45).
    pub last_order: u32,
    /// Method order to try next.
    pub current_order: u32,
    /// Times at which the DOPRI5 stiffness test fired (RK45 only).
    pub stiffness_detected_at: Vec<f64>,
}

impl Stats {
    /// Add the counters of a later integration piece (after a restart) to these.
    pub fn accumulate(&mut self, later: &Stats) {
        // The first step size of the whole run is the first piece's.
        if self.steps == 0 {
            self.initial_step = later.initial_step;
        }
        self.steps += later.steps;
        self.error_test_failures += later.error_test_failures;
        self.rhs_evals += later.rhs_evals;
        self.ls_rhs_evals += later.ls_rhs_evals;
        self.jac_evals += later.jac_evals;
        self.ls_setups += later.ls_setups;
        self.nonlinear_iters += later.nonlinear_iters;
        self.nonlinear_conv_failures += later.nonlinear_conv_failures;
        self.root_evals += later.root_evals;
        self.attempted_steps += later.attempted_steps;
        self.restarts += later.restarts;
        self.last_step = later.last_step;
        self.current_step = later.current_step;
        self.last_order = later.last_order;
        self.current_order = later.current_order;
        self.stiffness_detected_at
            .extend_from_slice(&later.stiffness_detected_at);
    }
}

impl fmt::Display for Stats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "Steps                        = {}", self.steps)?;
        writeln!(
            f,
            "Error test fails             = {}",
            self.error_test_failures
        )?;
        writeln!(f, "RHS fn evals                 = {}", self.rhs_evals)?;
        writeln!(f, "LS RHS fn evals              = {}", self.ls_rhs_evals)?;
        writeln!(f, "Jac fn evals                 = {}", self.jac_evals)?;
        writeln!(f, "LS setups                    = {}", self.ls_setups)?;
        writeln!(f, "NLS iters                    = {}", self.nonlinear_iters)?;
        writeln!(
            f,
            "NLS fails                    = {}",
            self.nonlinear_conv_failures
        )?;
        writeln!(f, "Root fn evals                = {}", self.root_evals)?;
        if self.attempted_steps > 0 {
            writeln!(f, "Attempted steps              = {}", self.attempted_steps)?;
        }
        writeln!(f, "Restarts                     = {}", self.restarts)?;
        writeln!(f, "Initial step size            = {:e}", self.initial_step)?;
        writeln!(f, "Last step size               = {:e}", self.last_step)?;
        writeln!(f, "Current step size            = {:e}", self.current_step)?;
        writeln!(f, "Last method order            = {}", self.last_order)?;
        write!(f, "Current method order         = {}", self.current_order)?;
        if !self.stiffness_detected_at.is_empty() {
            write!(
                f,
                "\nStiffness detected at t      = {:?}",
                self.stiffness_detected_at
            )?;
        }
        Ok(())
    }
}

/// A CVODE function that returned a failure flag.
#[derive(Debug, Clone, PartialEq)]
pub struct CvodeFailure {
    /// The C function that failed, e.g. `CVode`.
    pub function: &'static str,
    /// The return flag, e.g. -1.
    pub flag: i32,
    /// The flag's name from `CVodeGetReturnFlagName`, e.g. `CV_TOO_MUCH_WORK`.
    pub flag_name: String,
    /// Integration time reached when it failed.
    pub t: f64,
    /// CVODE's own error text, captured by the error handler.
    pub message: String,
}

impl fmt::Display for CvodeFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} failed with {} ({}) at t = {}",
            self.function, self.flag_name, self.flag, self.t
        )?;
        if !self.message.is_empty() {
            write!(f, ": {}", self.message)?;
        }
        Ok(())
    }
}

/// Everything an integration can fail with, for either backend.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SolverError {
    /// An option is out of its range.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidOption {
        /// The option.
        name: String,
        /// Its value, as given.
        value: String,
        /// The rule it breaks.
        reason: String,
    },
    /// A CVODE call failed.
    #[error("{0}")]
    Cvode(CvodeFailure),
    /// A user callback failed for good (RK45; CVODE reports it as [`SolverError::Cvode`]).
    #[error("{what} failed at t = {t}: {source}")]
    Callback {
        /// Which callback: "right-hand side", "root functions".
        what: &'static str,
        /// Time of the failing evaluation.
        t: f64,
        /// What the callback said.
        source: CallbackError,
    },
    /// The step size fell below what the floating-point time can resolve, or below the
    /// minimum step.
    #[error("step size {h:e} too small at t = {t}")]
    StepSizeTooSmall {
        /// Time reached.
        t: f64,
        /// The step size that was too small.
        h: f64,
    },
    /// More internal steps than allowed before reaching the output time.
    #[error("more than {max_steps} steps taken before reaching t = {tout}, at t = {t}")]
    TooManySteps {
        /// Time reached.
        t: f64,
        /// Output time that was asked for.
        tout: f64,
        /// The limit.
        max_steps: u64,
    },
    /// The solution or its derivative stopped being finite.
    #[error("the solution is no longer finite at t = {t}")]
    NonFinite {
        /// Time reached.
        t: f64,
    },
    /// A time outside what the integrator can answer (dense output outside the last step,
    /// an output time behind the current time).
    #[error("t = {t} is outside the valid interval [{lo}, {hi}]")]
    TimeOutOfRange {
        /// Time asked for.
        t: f64,
        /// Start of the valid interval.
        lo: f64,
        /// End of the valid interval.
        hi: f64,
    },
}

impl SolverError {
    /// An [`SolverError::InvalidOption`] for `name = value`.
    pub fn invalid(
        name: impl Into<String>,
        value: impl fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        SolverError::InvalidOption {
            name: name.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// The time the solver had reached when it failed, where one is known.
    pub fn time(&self) -> Option<f64> {
        match self {
            SolverError::Cvode(c) => Some(c.t),
            SolverError::Callback { t, .. }
            | SolverError::StepSizeTooSmall { t, .. }
            | SolverError::TooManySteps { t, .. }
            | SolverError::NonFinite { t } => Some(*t),
            SolverError::InvalidOption { .. } | SolverError::TimeOutOfRange { .. } => None,
        }
    }
}

/// A backend that integrates an [`OdeSystem`].
///
/// The contract both backends follow:
/// - [`Integrator::step`] takes one accepted internal step and never passes the stop time;
///   on reaching it, it lands on it exactly and returns [`StepOutcome::StopTime`].
/// - [`Integrator::dense`] answers for any `t` inside the last step `[t - h_last, t]`.
/// - [`Integrator::reinit`] restarts from `(t0, y0)` with no memory of the past (the method
///   order and step-size history are reset, the counters of [`Integrator::stats`] too).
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
    /// Current state.
    fn y(&self) -> &[f64];
    /// Restart at `(t0, y0)`.
    fn reinit(&mut self, t0: f64, y0: &[f64]) -> Result<(), SolverError>;
    /// Never step past `tstop`; land on it exactly.
    fn set_stop_time(&mut self, tstop: f64) -> Result<(), SolverError>;
    /// Take one internal step.
    fn step(&mut self) -> Result<StepOutcome, SolverError>;
    /// Step until `tout` (interpolating there) or the stop time, whichever comes first.
    /// `y_out` receives the solution at the time returned.
    fn advance(&mut self, tout: f64, y_out: &mut [f64]) -> Result<(f64, StepOutcome), SolverError>;
    /// The `k`-th derivative of the interpolant at `t` inside the last step (`k` = 0 for the
    /// solution, 1 for its derivative).
    fn dense(&mut self, t: f64, k: usize, out: &mut [f64]) -> Result<(), SolverError>;
    /// Start of the last step (`t` itself before the first step).
    fn last_step_start(&self) -> f64;
    /// Counters since the last (re)initialisation.
    fn stats(&self) -> Stats;
}
