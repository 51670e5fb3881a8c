//! What an integration can fail with, for every backend.

use std::fmt;

use super::CallbackError;

/// A call into a backend's library (CVODE) that returned a failure code.
#[derive(Debug, Clone, PartialEq)]
pub struct BackendFailure {
    /// The backend, e.g. `cvode`.
    pub backend: &'static str,
    /// The library function that failed, e.g. `CVode`.
    pub function: &'static str,
    /// The return flag, e.g. -1.
    pub flag: i32,
    /// The flag's name from the library, e.g. `CV_TOO_MUCH_WORK`.
    pub flag_name: String,
    /// Integration time reached when it failed.
    pub t: f64,
    /// The library's own error text, captured by its error handler.
    pub message: String,
}

impl fmt::Display for BackendFailure {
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
    /// A call into the backend's library failed.
    #[error("{0}")]
    Backend(BackendFailure),
    /// A user callback failed for good, or kept failing recoverably until the backend gave up.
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
    /// A budget of the run other than its steps ran out, or the run was found hopeless
    /// (chattering, stiffness, a collapsed step size).
    #[error("{0}")]
    Budget(super::budget::BudgetExceeded),
    /// An observer of the run gave up (an output it could not write, say).
    #[error("{what} failed at t = {t}: {message}")]
    Observer {
        /// Which observer.
        what: &'static str,
        /// Time reached.
        t: f64,
        /// Why.
        message: String,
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
            SolverError::Backend(c) => Some(c.t),
            SolverError::Callback { t, .. }
            | SolverError::StepSizeTooSmall { t, .. }
            | SolverError::TooManySteps { t, .. }
            | SolverError::Observer { t, .. }
            | SolverError::NonFinite { t } => Some(*t),
            SolverError::Budget(b) => Some(b.time()),
            SolverError::InvalidOption { .. } | SolverError::TimeOutOfRange { .. } => None,
        }
    }
}
