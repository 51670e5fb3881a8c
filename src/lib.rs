//! # evsim
//!
//! An electric vehicle with a continuously-variable transmission (CVT) and regenerative
//! braking, simulated from its bond-graph model (the MCE 503 case study, Eqs. 13–14) to high
//! accuracy, with SUNDIALS CVODE or a native Dormand–Prince RK45.
//!
//! The layers, each in its own module:
//!
//! - [`ode`]: what every backend shares. [`ode::OdeSystem`] is a problem,
//!   [`ode::HybridSystem`] one with discrete modes it owns (a schedule of pieces, root
//!   functions per mode, what an event does), [`ode::Integrator`] is a backend, and
//!   [`ode::driver::run`] is the one loop that integrates a hybrid system on any backend:
//!   it starts, restarts and counts (every model evaluation goes through
//!   [`ode::Counted`]); [`ode::events`] locates root crossings on any backend's dense output;
//!   [`ode::Observer`]s watch the steps, events and restarts and produce every output.
//! - Backends: [`cvode`] (feature `sundials`, on by default), a safe wrapper around CVODE —
//!   the only module with `unsafe` code; [`rk45`], Hairer's DOPRI5, natively; [`rodas`],
//!   Rodas5P, a native L-stable Rosenbrock method of order 5 for stiff problems. The native
//!   ones keep vectors and LU on fixed-size arrays for small systems ([`storage`]).
//! - [`model`]: the EV's equations, parameters, stick profile and outputs, and its modes
//!   (`model/hybrid.rs`) — a hybrid system that knows nothing about backends.
//! - [`sim`]: a scenario run end to end — the backend chosen and configured
//!   (`sim/backend.rs`), the observers that record the trajectory, the event log and the
//!   peaks (`sim/observers/`); [`study`]: work-precision and δ studies.
//! - [`scenario`]: built-in and TOML scenarios, and [`scenario_keys`], any of their keys set
//!   by name; [`report`] and `plot` (feature `plots`): CSV, JSON, text and SVG output;
//! - `sweep` (feature `sweep`, on by default): thousands of variants in parallel, their
//!   results as one Parquet or CSV table.
//!
//! Where to add things: a backend is a module implementing [`ode::Integrator`] plus its arm
//! in `sim/backend.rs`; an output is an [`ode::Observer`] in `sim/observers/`; a model mode
//! is a root function and an [`ode::HybridSystem::on_events`] branch in `model/hybrid.rs`.
//!
//! ## A high-accuracy run
//!
//! The default drive with CVODE at rtol 1e-10, then the speed and battery charge:
//!
//! ```
//! use evsim::scenario::Scenario;
//! use evsim::sim::{simulate, SimOptions, SolverKind};
//!
//! # if !SolverKind::Cvode.available() { return Ok(()); }
//! let options = SimOptions { solver: SolverKind::Cvode, rtol: 1e-10, ..SimOptions::default() };
//! let run = simulate(&Scenario::seed(), &options)?;
//!
//! let end = run.last().unwrap().out;
//! println!("top speed {:.3} m/s at t = {:.1} s", run.top_speed.value, run.top_speed.t);
//! println!("at {} s: v = {:.4} m/s, battery {:.2} C", end.t, end.speed, end.battery_charge);
//! assert!((end.speed - 0.1349).abs() < 1e-3);             // creeping against the brakes
//! assert!((end.net_charge_drawn - 411.05).abs() < 0.01);  // coulombs drawn overall
//! # Ok::<(), evsim::sim::SimError>(())
//! ```
//!
//! Every sample carries the full state and every output of docs/MODEL.md's table
//! ([`model::Outputs`]); [`sim::Simulation::events`] is the log of breakpoints, zero
//! crossings of the stick and entries into the brake's saturation band.
#![warn(missing_docs)]
#![warn(clippy::undocumented_unsafe_blocks)]

#[cfg(feature = "sundials")]
pub mod cvode;
pub mod cycle;
pub mod error;
pub mod model;
pub mod ode;
#[cfg(feature = "plots")]
pub mod plot;
pub mod reference;
pub mod report;
pub mod rk45;
pub mod rodas;
pub mod scenario;
pub mod scenario_keys;
pub mod sim;
pub mod storage;
pub mod study;
#[cfg(feature = "sweep")]
pub mod sweep;

pub use error::{Error, Result};

/// The README's examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
