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
//! - [`HybridSystem`] (`hybrid.rs`) adds discrete modes the system owns: a schedule of
//!   pieces, root functions per mode, and what an event does.
//! - [`driver::run`] (`driver.rs`) integrates a hybrid system on any backend: the one loop that
//!   starts, restarts and adds up counters. [`Observer`]s (`observer.rs`) see its steps,
//!   events and restarts and produce every output; [`Counted`] (`counting.rs`) counts every
//!   model evaluation.
//! - [`Tolerances`], [`StepControl`], [`Stats`] and [`SolverError`] are shared by all.

mod band;
pub mod budget;
pub mod counting;
pub mod driver;
mod error;
pub mod events;
pub mod hybrid;
mod integrator;
pub mod observer;
mod quadrature;
mod stats;
mod system;
mod tolerances;

pub use band::BandMatrixMut;
pub use budget::{BudgetExceeded, CHATTER_EVENTS, DEFAULT_MAX_EVENTS};
pub use counting::{Counted, Evaluations};
pub use driver::DriverOptions;
pub use error::{BackendFailure, SolverError};
pub use hybrid::{EventAction, HybridSystem};
pub use integrator::{Integrator, StepOutcome};
pub use observer::{DenseOutput, EventView, Observer, PointView, StepView};
pub use quadrature::QuadratureControl;
pub use stats::Stats;
pub use system::{CallbackError, CallbackResult, Direction, JacobianSource, OdeSystem};
pub use tolerances::{AbsTol, StepControl, Tolerances};
