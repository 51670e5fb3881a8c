//! The ODE layer: what every backend integrates and how it is driven.
//!
//! - [`OdeSystem`] (`system.rs`) is the problem: a right-hand side, optionally an analytic
//!   Jacobian (dense, or band into a [`BandMatrixMut`]), ∂f/∂t and root functions. The EV
//!   model implements it and knows nothing else.
//! - [`Integrator`] (`integrator.rs`) is a backend: CVODE ([`crate::cvode::Cvode`]) or the
//!   native Dormand–Prince ([`crate::rk45::Rk45`]). Each steps, stops exactly at a stop time,
//!   interpolates inside the last step and restarts at a new state.
//! - [`events`] locates root-function crossings on any integrator's dense output, so every
//!   backend sees the same events in the same way.
//! - [`Tolerances`], [`StepControl`], [`Stats`] and [`SolverError`] are shared by all.

mod band;
mod error;
pub mod events;
mod integrator;
mod stats;
mod system;
mod tolerances;

pub use band::BandMatrixMut;
pub use error::{BackendFailure, SolverError};
pub use integrator::{Integrator, StepOutcome};
pub use stats::Stats;
pub use system::{CallbackError, CallbackResult, Direction, OdeSystem};
pub use tolerances::{AbsTol, StepControl, Tolerances};
