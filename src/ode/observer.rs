//! Observers: everything a run produces besides the final state — samples on a grid, the
//! event log, peaks, books — is an [`Observer`] of the driver's steps, events and restarts.
//! A new output is a new observer, not an edit of the driver's loop.

use super::events::Event;
use super::{SensitivityOutput, SolverError};

/// The integrator's interpolant over its last step.
pub trait DenseOutput {
    /// The `k`-th derivative of the interpolant at `t` inside the last step (the states and
    /// quadratures, or the states alone into an `out` of only their length).
    fn dense(&self, t: f64, k: usize, out: &mut [f64]) -> Result<(), SolverError>;
    /// The states, then the quadratures, at the step's end.
    fn y_end(&self) -> &[f64];
}

impl<I: super::Integrator + ?Sized> DenseOutput for I {
    fn dense(&self, t: f64, k: usize, out: &mut [f64]) -> Result<(), SolverError> {
        super::Integrator::dense(self, t, k, out)
    }
    fn y_end(&self) -> &[f64] {
        super::Integrator::y(self)
    }
}

/// The system at one point: a piece's start or end, a restart, the end of the run.
pub struct PointView<'a, S> {
    /// The piece of the schedule the point belongs to.
    pub piece: usize,
    /// Time.
    pub t: f64,
    /// State.
    pub y: &'a [f64],
    /// `f(t, y)` in the system's current mode, when an observer asked for derivatives
    /// ([`Observer::wants_derivative`]) and the point starts an integration.
    pub f: Option<&'a [f64]>,
    /// The system, in the mode that holds at this point.
    pub system: &'a S,
    /// The forward sensitivities at `t` (through [`SensitivityOutput::sensitivities`]), when
    /// the backend integrates them; `None` otherwise.
    pub sensitivities: Option<&'a dyn SensitivityOutput>,
}

/// One accepted step, or the part of it up to an event.
pub struct StepView<'a, S> {
    /// The piece of the schedule.
    pub piece: usize,
    /// Start of the step, or of its rest after an event that let it stand: the views of one
    /// step partition it.
    pub t_start: f64,
    /// End of the step, or the event that cut it short.
    pub t: f64,
    /// The states at `t`, without the quadratures ([`StepView::y`] has both).
    pub states: &'a [f64],
    /// The states and quadratures at `t` when the driver has them (an event's point);
    /// `None`: the integrator's current point, read on demand (CVODES interpolates its
    /// quadratures for it).
    pub(crate) at_event: Option<&'a [f64]>,
    /// `f(t, y)` at a full step's end, when an observer asked for derivatives; `None` when
    /// the step was cut short by an event.
    pub f: Option<&'a [f64]>,
    /// The system.
    pub system: &'a S,
    /// The interpolant, valid on `[t_start, t]`.
    pub dense: &'a dyn DenseOutput,
    /// The forward sensitivities and their interpolant on `[t_start, t]`, when the backend
    /// integrates them; `None` otherwise.
    pub sensitivities: Option<&'a dyn SensitivityOutput>,
    /// Whether an event at `t` cut the step short (the event's own view follows).
    pub cut_by_event: bool,
}

impl<'a, S> StepView<'a, S> {
    /// The states, then the quadratures, at `t`.
    pub fn y(&self) -> &'a [f64] {
        self.at_event.unwrap_or_else(|| self.dense.y_end())
    }
}

/// Root-function crossings located at one time.
pub struct EventView<'a, S> {
    /// The piece of the schedule.
    pub piece: usize,
    /// Time of the crossings.
    pub t: f64,
    /// State there.
    pub y: &'a [f64],
    /// The crossings (root-function indices of the mode before the event).
    pub events: &'a [Event],
    /// The system, still in the mode before the event.
    pub system: &'a S,
    /// The forward sensitivities at `t`, when the backend integrates them.
    pub sensitivities: Option<&'a dyn SensitivityOutput>,
}

/// Watches a run. Every method has a default that does nothing, so an observer implements
/// only what it needs. An error stops the run, like a solver failure.
#[allow(unused_variables)]
pub trait Observer<S> {
    /// Whether this observer needs `f(t, y)` at step ends and starts (the driver then asks the
    /// integrator, which costs one counted evaluation per step on backends without FSAL).
    fn wants_derivative(&self) -> bool {
        false
    }
    /// A piece of the schedule starts (the first one, or at a boundary).
    fn piece_start(&mut self, at: &PointView<'_, S>) -> Result<(), SolverError> {
        Ok(())
    }
    /// A step was accepted (or cut short by an event).
    fn step(&mut self, step: &StepView<'_, S>) -> Result<(), SolverError> {
        Ok(())
    }
    /// Root functions crossed zero (before the system handles them).
    fn events(&mut self, at: &EventView<'_, S>) -> Result<(), SolverError> {
        Ok(())
    }
    /// The integration restarts after an event, in the system's new mode.
    fn restart(&mut self, at: &PointView<'_, S>) -> Result<(), SolverError> {
        Ok(())
    }
    /// A piece ends at its boundary (still in its mode).
    fn piece_end(&mut self, at: &PointView<'_, S>) -> Result<(), SolverError> {
        Ok(())
    }
    /// The run failed at this point (where the backend stopped); what was observed so far is
    /// kept. Errors here are ignored: the run's own error is what the caller gets.
    fn failed(&mut self, at: &PointView<'_, S>, error: &SolverError) {}
    /// The run reached the end of the horizon.
    fn finish(&mut self, at: &PointView<'_, S>) -> Result<(), SolverError> {
        Ok(())
    }
}
