//! # evsim
//!
//! An electric vehicle with a continuously-variable transmission (CVT) and regenerative
//! braking, simulated from its bond-graph model (the MCE 503 case study, Eqs. 13–14) to high
//! accuracy, with SUNDIALS CVODE or a native Dormand–Prince RK45.
//!
//! The layers, each in its own module:
//!
//! - [`ode`]: the problem trait ([`ode::OdeSystem`]) and the integrator interface
//!   ([`ode::Integrator`]) that both backends implement, and an event engine
//!   ([`ode::events`]) that locates root crossings on any backend's dense output;
//! - [`cvode`] (feature `sundials`, on by default): a safe wrapper around CVODE — the only
//!   module with `unsafe` code;
//! - [`rk45`]: Hairer's DOPRI5, natively; it needs no C library;
//! - [`model`]: the EV's equations, parameters, stick profile and outputs — an
//!   [`ode::OdeSystem`] that knows nothing about backends;
//! - [`sim`]: the hybrid simulation (segments with frozen modes, brake-band events,
//!   restarts) over either backend; [`study`]: work-precision and δ studies;
//! - [`scenario`]: built-in and TOML scenarios, and [`scenario_keys`], any of their keys set
//!   by name; [`report`] and [`plot`]: CSV, JSON, text and SVG output;
//! - `sweep` (feature `sweep`, on by default): thousands of variants in parallel, their
//!   results as one Parquet or CSV table.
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
//! Every sample carries the full state and every output of MODEL.md's table
//! ([`model::Outputs`]); [`sim::Simulation::events`] is the log of breakpoints, zero
//! crossings of the stick and entries into the brake's saturation band.
#![warn(missing_docs)]
#![warn(clippy::undocumented_unsafe_blocks)]

#[cfg(feature = "sundials")]
pub mod cvode;
pub mod error;
pub mod model;
pub mod ode;
pub mod plot;
pub mod reference;
pub mod report;
pub mod rk45;
pub mod scenario;
pub mod scenario_keys;
pub mod sim;
pub mod study;
#[cfg(feature = "sweep")]
pub mod sweep;

pub use error::{Error, Result};

/// The README's examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
