//! A safe wrapper around SUNDIALS CVODE (the CVODES library: serial vectors; dense, band or
//! diagonal linear solvers; Newton or fixed-point iteration), for SUNDIALS 6.4 and 7.1 alike.
//!
//! This module is the only place in the crate with `unsafe` code:
//!
//! - `raw.rs` owns every SUNDIALS object and frees it on every path;
//! - `callbacks.rs` holds the trampolines CVODE calls: the [`OdeSystem`]'s methods (and the
//!   optional [`ErrorWeights`] and [`Projection`] traits) run inside `catch_unwind`, a panic is
//!   stored, CVODE is told to stop, and the panic resumes in the caller after CVODE has
//!   returned, so no unwinding ever crosses C frames;
//! - `compat.rs` holds what differs between SUNDIALS 6 and 7: where CVODE's messages go
//!   (never to stderr or stdout) and how a stop time is disarmed;
//! - `stats.rs` reads every counter CVODE keeps into [`CvodeStats`].
//!
//! Every C return code goes through one checking helper. A failure caused by a user callback
//! comes back as [`SolverError::Callback`], the same variant RK45 gives, with CVODE's flag name
//! appended to the callback's message; any other failure as [`SolverError::Backend`] with the
//! function, the flag, its name, the time reached and CVODE's own message.
//!
//! ```
//! use evsim::cvode::{Cvode, CvodeConfig};
//! use evsim::ode::{CallbackResult, OdeSystem, Tolerances};
//!
//! /// y' = -y, y(0) = 1.
//! struct Decay;
//! impl OdeSystem for Decay {
//!     fn dim(&self) -> usize { 1 }
//!     fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
//!         dy[0] = -y[0];
//!         Ok(())
//!     }
//! }
//!
//! let config = CvodeConfig { tolerances: Tolerances::new(1e-10, 1e-12), ..Default::default() };
//! let mut solver = Cvode::new(Decay, 0.0, &[1.0], &config)?;
//! let mut y = [0.0];
//! let (t, _) = solver.solve(1.0, &mut y, evsim::cvode::Task::Normal)?;
//! assert_eq!(t, 1.0);
//! // The global error of BDF is a small multiple of the local tolerance.
//! assert!((y[0] - (-1.0f64).exp()).abs() < 1e-8);
//! # Ok::<(), evsim::ode::SolverError>(())
//! ```

mod callbacks;
mod compat;
mod config;
mod raw;
mod sensitivity;
mod stats;

use std::cell::{Cell, UnsafeCell};
use std::ffi::c_void;
use std::os::raw::{c_int, c_long};
use std::panic::resume_unwind;

use sundials_sys as sys;

use crate::ode::events::Event;
use crate::ode::{
    AbsTol, BackendFailure, CallbackError, Integrator, OdeSystem, QuadratureControl, SolverError,
    Stats, StepOutcome,
};
use callbacks::{CallbackData, DataBox};
use compat::{MAX_WARNINGS, Messages};
use raw::{Context, CvodeMem, LinearSolver, Matrix, NVector, NonlinearSolver};

pub use crate::ode::Direction as RootDirection;
pub use callbacks::{ErrorWeights, Projection};
pub use compat::SUNDIALS_VERSION;
pub use config::{
    Constraint, CvodeConfig, IterationLimits, JacobianSource, LinearSolverKind, Method,
    NonlinearSolverKind, ProjectionOptions,
};
pub use sensitivity::{
    DifferenceQuotients, SensitivityConfig, SensitivityMethod, SensitivityOutput, SensitivityRhs,
    SensitivityTolerances,
};
pub use stats::{CvodeStats, LinearSolverStats, QuadratureStats, SensitivityStats, Workspace};

/// CVODE's stepping mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    /// `CV_NORMAL`: step past `tout` and interpolate back to it.
    Normal,
    /// `CV_ONE_STEP`: take one internal step and return.
    OneStep,
}

/// How a call to [`Cvode::solve`] ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The output time was reached (`Normal`) or one step taken (`OneStep`).
    Reached,
    /// The stop time was reached exactly (also when it is the output time itself).
    StopTime,
    /// One or more root functions crossed zero; the time returned is the root. Each crossing
    /// is the same [`Event`] the driver's event locator reports.
    Roots(Vec<Event>),
}

/// The CVODE integrator over a problem `P`.
///
/// Integration runs forward in time. [`Integrator::stats`] maps CVODE's counters into the
/// shared [`Stats`]; [`Cvode::cvode_stats`] has all of them.
///
/// ```
/// # use evsim::cvode::{Cvode, CvodeConfig};
/// # use evsim::ode::{CallbackResult, OdeSystem, Integrator};
/// struct Oscillator;
/// impl OdeSystem for Oscillator {
///     fn dim(&self) -> usize { 2 }
///     fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
///         dy[0] = y[1];
///         dy[1] = -y[0];
///         Ok(())
///     }
/// }
/// let mut solver = Cvode::new(Oscillator, 0.0, &[1.0, 0.0], &CvodeConfig::default())?;
/// solver.set_stop_time(1.0)?;
/// while solver.step()? != evsim::ode::StepOutcome::StopTime {}
/// assert_eq!(solver.t(), 1.0);
/// assert!((solver.y()[0] - 1f64.cos()).abs() < 1e-5);
/// # Ok::<(), evsim::ode::SolverError>(())
/// ```
pub struct Cvode<P: OdeSystem> {
    // Fields drop top to bottom, and the order is the teardown order SUNDIALS needs: the
    // CVODE memory refers to the solvers, the matrix, the vectors, the parameter array of the
    // sensitivities and the callback data, the solvers to the matrix, every object to the
    // context, and the context to the message channels (its error handler and logger write
    // there).
    mem: CvodeMem,
    _nonlinear_solver: Option<NonlinearSolver>,
    _linear_solver: Option<LinearSolver>,
    _matrix: Option<Matrix>,
    /// Forward sensitivities, when enabled (`sensitivity.rs`).
    sens: Option<sensitivity::Sensitivities>,
    /// Quadratures, when the problem has any.
    quad: Option<Quadratures>,
    y: NVector,
    /// Output vector of `CVodeGetDky`, written through `&self` (see `dense`).
    scratch: UnsafeCell<NVector>,
    ctx: Context,
    messages: Messages,
    data: DataBox<P>,
    /// The states followed by the quadratures at the current point, when there are
    /// quadratures ([`Integrator::y`]); empty otherwise. Filled on first read after a step
    /// (`full_stale`): most steps' quadratures are never read, and CVodeGetQuad costs a
    /// linear combination of the whole history.
    full: UnsafeCell<Vec<f64>>,
    full_stale: Cell<bool>,
    /// f(t, y) at the current point once [`Integrator::derivative`] evaluated it.
    f_now: Vec<f64>,
    f_now_valid: bool,
    /// Right-hand-side evaluations made outside CVODE (by `derivative`).
    extra_rhs_evals: u64,
    /// CVODE's warnings so far (at most [`MAX_WARNINGS`]).
    warnings: Vec<String>,
    method: Method,
    nonlinear_solver: NonlinearSolverKind,
    linear_solver: LinearSolverKind,
    projection: bool,
    t: f64,
    t_start: f64,
    /// The stop time not yet reached.
    tstop: Option<f64>,
    /// Whether CVODE itself has a stop time armed (it may outlive `tstop` on SUNDIALS 6.4,
    /// where reaching it as the output time does not disarm it).
    tstop_in_cvode: bool,
}

/// The quadratures' vectors.
struct Quadratures {
    /// The quadratures' values at the (re)start, handed to CVodeQuadInit and CVodeQuadReInit
    /// (the current ones are read on demand: `Cvode::full_view`).
    yq: NVector,
    /// Output vector of `CVodeGetQuadDky`, written through `&self` (see `dense`).
    scratch: UnsafeCell<NVector>,
}

/// The trampolines a solver registers for the right-hand side and the quadratures: the plain
/// ones, or (with sensitivities by difference quotients) ones that first hand the problem
/// the parameter values CVODES perturbs.
#[derive(Clone, Copy)]
struct Trampolines {
    rhs: RhsFn,
    quadratures: RhsFn,
}

type RhsFn = unsafe extern "C" fn(f64, sys::N_Vector, sys::N_Vector, *mut c_void) -> c_int;

/// Absolute tolerance standing for "out of the error test" for a quadrature CVODES has in its
/// error test (an infinite one would make CVODES' weight 0·∞ where the quadrature is ∞).
const UNCONTROLLED_ATOL: f64 = 1e300;

impl<P: OdeSystem> Cvode<P> {
    /// Create and configure a solver for `problem` from `(t0, y0)`; `y0` holds the states
    /// followed by the quadratures ([`OdeSystem::total_dim`] values).
    pub fn new(problem: P, t0: f64, y0: &[f64], config: &CvodeConfig) -> Result<Self, SolverError> {
        let trampolines = Trampolines {
            rhs: callbacks::rhs::<P>,
            quadratures: callbacks::quadrature_rhs::<P>,
        };
        Cvode::build(problem, t0, y0, config, trampolines)
    }

    fn build(
        problem: P,
        t0: f64,
        y0: &[f64],
        config: &CvodeConfig,
        trampolines: Trampolines,
    ) -> Result<Self, SolverError> {
        let n = problem.dim();
        if n == 0 {
            return Err(SolverError::invalid(
                "dimension",
                0,
                "the problem has no states",
            ));
        }
        let nq = problem.num_quadratures();
        check_state(n + nq, t0, y0)?;
        let nroots = if config.native_roots {
            problem.num_roots()
        } else {
            0
        };
        config.validate(n, nroots, nq)?;
        let newton = config.nonlinear_solver == NonlinearSolverKind::Newton;
        let analytic = config.jacobian == JacobianSource::Analytic;
        let jacobian: Option<JacFn> = match config.linear_solver {
            LinearSolverKind::Dense if newton && analytic && problem.has_jacobian() => {
                Some(callbacks::dense_jacobian::<P>)
            }
            LinearSolverKind::Band { .. } if newton && analytic && problem.has_band_jacobian() => {
                Some(callbacks::band_jacobian::<P>)
            }
            _ => None,
        };
        let lmm = match config.method {
            Method::Bdf => sys::CV_BDF,
            Method::Adams => sys::CV_ADAMS,
        };

        // Objects are created in dependency order; each is owned at once, so any `?` below
        // frees everything created so far.
        let mut messages = Messages::new();
        let ctx = Context::new()?;
        messages.attach_to_context(&ctx)?;
        let y = NVector::from_slice(&y0[..n], &ctx)?;
        let scratch = NVector::new(n, &ctx)?;
        let quad = if nq > 0 {
            Some(Quadratures {
                yq: NVector::from_slice(&y0[n..], &ctx)?,
                scratch: UnsafeCell::new(NVector::new(nq, &ctx)?),
            })
        } else {
            None
        };
        let (matrix, linear_solver) = match (newton, config.linear_solver) {
            (true, LinearSolverKind::Dense) => {
                let a = Matrix::dense(n, &ctx)?;
                let ls = LinearSolver::dense(&y, &a, &ctx)?;
                (Some(a), Some(ls))
            }
            (true, LinearSolverKind::Band { upper, lower }) => {
                let a = Matrix::band(n, upper, lower, &ctx)?;
                let ls = LinearSolver::band(&y, &a, &ctx)?;
                (Some(a), Some(ls))
            }
            _ => (None, None),
        };
        let nonlinear_solver = match config.nonlinear_solver {
            NonlinearSolverKind::FixedPoint {
                acceleration_vectors,
            } => Some(NonlinearSolver::fixed_point(
                &y,
                acceleration_vectors,
                &ctx,
            )?),
            NonlinearSolverKind::Newton => None,
        };
        let mem = CvodeMem::new(lmm, &ctx)?;
        let data = DataBox::new(CallbackData {
            problem,
            n,
            nq,
            nroots,
            sens: None,
            panic: None,
            callback_error: None,
        });
        let mut solver = Cvode {
            mem,
            _nonlinear_solver: nonlinear_solver,
            _linear_solver: linear_solver,
            _matrix: matrix,
            sens: None,
            quad,
            y,
            scratch: UnsafeCell::new(scratch),
            ctx,
            messages,
            data,
            full: UnsafeCell::new(if nq > 0 { y0.to_vec() } else { Vec::new() }),
            full_stale: Cell::new(false),
            f_now: vec![0.0; n],
            f_now_valid: false,
            extra_rhs_evals: 0,
            warnings: Vec::new(),
            method: config.method,
            nonlinear_solver: config.nonlinear_solver,
            linear_solver: config.linear_solver,
            projection: false,
            t: t0,
            t_start: t0,
            tstop: None,
            tstop_in_cvode: false,
        };
        solver.configure(config, t0, jacobian, trampolines)?;
        Ok(solver)
    }

    /// Every CVODE call of [`Cvode::new`] after the objects exist.
    fn configure(
        &mut self,
        config: &CvodeConfig,
        t0: f64,
        jacobian: Option<JacFn>,
        trampolines: Trampolines,
    ) -> Result<(), SolverError> {
        let m = self.mem.as_raw();
        let ud = self.data.ptr();
        let flag = self.messages.attach_to_memory(&self.mem);
        self.check("CVodeSetErrHandlerFn", flag)?;
        // SAFETY: valid memory, the RHS trampoline for this `P`, and `y`, a live serial vector
        // of length n, which CVodeInit copies.
        self.check("CVodeInit", unsafe {
            sys::CVodeInit(m, Some(trampolines.rhs), t0, self.y.as_raw())
        })?;
        // SAFETY: valid memory; `ud` stays valid until the memory is freed (field order).
        self.check("CVodeSetUserData", unsafe { sys::CVodeSetUserData(m, ud) })?;
        let rtol = config.tolerances.rtol;
        match &config.tolerances.atol {
            AbsTol::Scalar(a) => {
                // SAFETY: valid memory; plain values.
                self.check("CVodeSStolerances", unsafe {
                    sys::CVodeSStolerances(m, rtol, *a)
                })?;
            }
            AbsTol::Vector(v) => {
                // CVODE copies the vector, so it can be dropped right after the call.
                let abstol = NVector::from_slice(v, &self.ctx)?;
                // SAFETY: valid memory and a live vector of length n, which CVODE copies.
                self.check("CVodeSVtolerances", unsafe {
                    sys::CVodeSVtolerances(m, rtol, abstol.as_raw())
                })?;
            }
        }
        if let Some(quad) = &self.quad {
            // SAFETY: valid memory, the quadrature trampoline for this `P` (it reads `nq`
            // from the callback data), and a live vector of length nq, which CVODES copies.
            let flag =
                unsafe { sys::CVodeQuadInit(m, Some(trampolines.quadratures), quad.yq.as_raw()) };
            self.check("CVodeQuadInit", flag)?;
            self.set_quadrature_control(&config.quadratures, rtol)?;
        }
        if let Some(nls) = &self._nonlinear_solver {
            // SAFETY: valid memory and solver; the solver outlives the memory (field order).
            let flag = unsafe { sys::CVodeSetNonlinearSolver(m, nls.as_raw()) };
            self.check("CVodeSetNonlinearSolver", flag)?;
        }
        if let (Some(ls), Some(a)) = (&self._linear_solver, &self._matrix) {
            // SAFETY: valid memory, solver and matrix, all owned by `self` and freed after the
            // memory.
            let flag = unsafe { sys::CVodeSetLinearSolver(m, ls.as_raw(), a.as_raw()) };
            self.check("CVodeSetLinearSolver", flag)?;
            if let Some(jac) = jacobian {
                // SAFETY: valid memory; the trampoline matches the attached matrix's kind and
                // is instantiated for this `P`.
                self.check("CVodeSetJacFn", unsafe { sys::CVodeSetJacFn(m, Some(jac)) })?;
            }
        } else if self.nonlinear_solver == NonlinearSolverKind::Newton
            && self.linear_solver == LinearSolverKind::Diagonal
        {
            // SAFETY: valid memory; CVDiag allocates its own memory, which CVodeFree frees.
            self.check("CVDiag", unsafe { raw::CVDiag(m) })?;
        }
        self.set_options(config)?;
        if let Some(constraints) = &config.constraints {
            let codes: Vec<f64> = constraints.iter().map(|c| c.code()).collect();
            let v = NVector::from_slice(&codes, &self.ctx)?;
            // SAFETY: valid memory and a live vector of length n, which CVODE copies.
            self.check("CVodeSetConstraints", unsafe {
                sys::CVodeSetConstraints(m, v.as_raw())
            })?;
        }
        let nroots = self.data.get().nroots;
        if nroots > 0 {
            self.init_roots(nroots, config.root_directions.as_deref())?;
        }
        if let Some(tstop) = config.stop_time {
            self.set_stop_time(tstop)?;
        }
        Ok(())
    }

    /// The quadratures' error control (`CVodeSetQuadErrCon`) and tolerances
    /// (`CVodeQuadSStolerances`/`SVtolerances`, the states' `rtol`). A component whose
    /// absolute tolerance is infinite stays out of the error test through a huge finite one;
    /// with none in the test the error control is off. The tolerances are set either way:
    /// CVODES derives the quadrature sensitivities' tolerances from them.
    fn set_quadrature_control(
        &mut self,
        control: &QuadratureControl,
        rtol: f64,
    ) -> Result<(), SolverError> {
        let m = self.mem.as_raw();
        let nq = self.data.get().nq;
        let on = (0..nq).any(|i| control.controls(i));
        let finite = |a: f64| if a.is_finite() { a } else { UNCONTROLLED_ATOL };
        match control {
            QuadratureControl::Off => {
                // SAFETY: valid memory with quadratures; plain values.
                self.check("CVodeQuadSStolerances", unsafe {
                    sys::CVodeQuadSStolerances(m, rtol, UNCONTROLLED_ATOL)
                })?;
            }
            QuadratureControl::On(AbsTol::Scalar(a)) => {
                // SAFETY: as above.
                self.check("CVodeQuadSStolerances", unsafe {
                    sys::CVodeQuadSStolerances(m, rtol, finite(*a))
                })?;
            }
            QuadratureControl::On(AbsTol::Vector(v)) => {
                let atol: Vec<f64> = v.iter().map(|a| finite(*a)).collect();
                let abstol = NVector::from_slice(&atol, &self.ctx)?;
                // SAFETY: valid memory with quadratures and a live vector of length nq, which
                // CVODES copies.
                self.check("CVodeQuadSVtolerances", unsafe {
                    sys::CVodeQuadSVtolerances(m, rtol, abstol.as_raw())
                })?;
            }
        }
        // SAFETY: valid memory with quadratures; a plain value.
        self.check("CVodeSetQuadErrCon", unsafe {
            sys::CVodeSetQuadErrCon(m, c_int::from(on))
        })
        .map(drop)
    }

    /// The plain-value options: step control, order, iteration limits.
    fn set_options(&mut self, config: &CvodeConfig) -> Result<(), SolverError> {
        let m = self.mem.as_raw();
        let int = |v: u32| c_int::try_from(v).unwrap_or(c_int::MAX);
        type Setter = unsafe extern "C" fn(*mut c_void, c_int) -> c_int;
        type RealSetter = unsafe extern "C" fn(*mut c_void, f64) -> c_int;
        let step = &config.step;
        let limits = &config.limits;
        let ints: [(&'static str, Setter, Option<c_int>); 5] = [
            (
                "CVodeSetMaxOrd",
                sys::CVodeSetMaxOrd,
                config.max_order.map(int),
            ),
            (
                "CVodeSetMaxNonlinIters",
                sys::CVodeSetMaxNonlinIters,
                limits.max_nonlinear_iters.map(int),
            ),
            (
                "CVodeSetMaxConvFails",
                sys::CVodeSetMaxConvFails,
                limits.max_convergence_failures.map(int),
            ),
            (
                "CVodeSetMaxErrTestFails",
                sys::CVodeSetMaxErrTestFails,
                limits.max_error_test_failures.map(int),
            ),
            // CVODE takes 0 for "the default" and a negative value for "never".
            (
                "CVodeSetMaxHnilWarns",
                sys::CVodeSetMaxHnilWarns,
                limits
                    .max_hnil_warnings
                    .map(|v| if v == 0 { -1 } else { int(v) }),
            ),
        ];
        for (name, setter, value) in ints {
            if let Some(v) = value {
                // SAFETY: valid memory; a plain value.
                self.check(name, unsafe { setter(m, v) })?;
            }
        }
        let reals: [(&'static str, RealSetter, Option<f64>); 4] = [
            ("CVodeSetInitStep", sys::CVodeSetInitStep, step.initial_step),
            ("CVodeSetMinStep", sys::CVodeSetMinStep, step.min_step),
            ("CVodeSetMaxStep", sys::CVodeSetMaxStep, step.max_step),
            (
                "CVodeSetNonlinConvCoef",
                sys::CVodeSetNonlinConvCoef,
                limits.nonlinear_convergence_coefficient,
            ),
        ];
        for (name, setter, value) in reals {
            if let Some(v) = value {
                // SAFETY: valid memory; a plain value.
                self.check(name, unsafe { setter(m, v) })?;
            }
        }
        if let Some(steps) = step.max_steps {
            let steps = c_long::try_from(steps).unwrap_or(c_long::MAX);
            // SAFETY: valid memory; a plain value.
            self.check("CVodeSetMaxNumSteps", unsafe {
                sys::CVodeSetMaxNumSteps(m, steps)
            })?;
        }
        if config.stability_limit_detection {
            // SAFETY: valid memory; a plain value.
            self.check("CVodeSetStabLimDet", unsafe {
                sys::CVodeSetStabLimDet(m, 1)
            })?;
        }
        Ok(())
    }

    /// (Re)initialise CVODE's root finding with the problem's current root functions, e.g.
    /// after changing how many there are (`CVodeRootInit` again). `0` turns it off.
    pub fn init_roots(
        &mut self,
        nroots: usize,
        directions: Option<&[RootDirection]>,
    ) -> Result<(), SolverError> {
        let available = self.data.get().problem.num_roots();
        if nroots > available {
            return Err(SolverError::invalid(
                "nroots",
                nroots,
                format!("the problem has {available} root functions"),
            ));
        }
        if let Some(d) = directions
            && d.len() != nroots
        {
            return Err(SolverError::invalid(
                "root_directions",
                d.len(),
                format!("needs {nroots} entries"),
            ));
        }
        let m = self.mem.as_raw();
        let g = if nroots > 0 {
            Some(callbacks::roots::<P> as RootFn)
        } else {
            None
        };
        self.data.get_mut().nroots = nroots;
        // SAFETY: valid memory; the trampoline reads `nroots` from the callback data, set
        // above, before CVODE can call it.
        self.check("CVodeRootInit", unsafe {
            sys::CVodeRootInit(m, nroots as c_int, g)
        })?;
        if let Some(dirs) = directions {
            let mut raw: Vec<c_int> = dirs
                .iter()
                .map(|d| match d {
                    RootDirection::Either => 0,
                    RootDirection::Increasing => 1,
                    RootDirection::Decreasing => -1,
                })
                .collect();
            // SAFETY: `raw` holds `nroots` ints; CVODE copies them.
            self.check("CVodeSetRootDirection", unsafe {
                sys::CVodeSetRootDirection(m, raw.as_mut_ptr())
            })?;
        }
        Ok(())
    }

    /// Advance: to `tout` (`Task::Normal`) or by one internal step (`Task::OneStep`).
    /// `y_out` receives the solution at the returned time: the states, then the quadratures.
    ///
    /// On failure, [`Integrator::t`] and [`Integrator::y`] are where CVODE stopped (the last
    /// successful step), as C's `CVode` hands them back.
    pub fn solve(
        &mut self,
        tout: f64,
        y_out: &mut [f64],
        task: Task,
    ) -> Result<(f64, Outcome), SolverError> {
        let total = self.data.get().n + self.data.get().nq;
        if y_out.len() != total {
            return Err(SolverError::invalid(
                "y_out",
                format!("{} values", y_out.len()),
                format!("needs {total} (the states, then the quadratures)"),
            ));
        }
        let result = self.solve_in_place(tout, task);
        y_out.copy_from_slice(Integrator::y(self));
        result
    }

    /// [`Cvode::solve`] leaving the solution in [`Integrator::y`].
    fn solve_in_place(&mut self, tout: f64, task: Task) -> Result<(f64, Outcome), SolverError> {
        if !tout.is_finite() {
            return Err(SolverError::invalid("tout", tout, "must be finite"));
        }
        // Forward only: behind the last step would be a backward integration (or, for
        // CVODE, an error); inside it `Normal` mode interpolates.
        let lo = self.last_step_start();
        if tout < lo {
            return Err(SolverError::TimeOutOfRange {
                t: tout,
                lo,
                hi: f64::INFINITY,
            });
        }
        // A stop time at (or, after a restart, behind) the current time is reached at once;
        // CVODE would reject it before its first step.
        if let Some(ts) = self.tstop
            && self.t >= ts
        {
            self.disarm_stop_time()?;
            return Ok((self.t, Outcome::StopTime));
        }
        let itask = match task {
            Task::Normal => sys::CV_NORMAL,
            Task::OneStep => sys::CV_ONE_STEP,
        };
        let mut tret = self.t;
        self.data.get_mut().callback_error = None;
        // SAFETY: valid memory and output vector; user callbacks run inside and catch their
        // own panics (the trampolines), so no unwinding crosses this call.
        let flag =
            unsafe { sys::CVode(self.mem.as_raw(), tout, self.y.as_raw(), &mut tret, itask) };
        if let Some(payload) = self.data.get_mut().panic.take() {
            resume_unwind(payload);
        }
        // On failure CVODE returns tn and the solution there: keep both readable.
        self.t = tret;
        self.f_now_valid = false;
        if self.sens.is_some() {
            self.restore_parameters()?;
        }
        self.fetch_quadratures_and_sensitivities();
        let flag = self.check("CVode", flag)?;
        // Failures CVODE recovered from are not the cause of anything later.
        self.data.get_mut().callback_error = None;
        let outcome = match flag {
            sys::CV_TSTOP_RETURN => {
                self.tstop = None;
                self.tstop_in_cvode = false;
                Outcome::StopTime
            }
            sys::CV_ROOT_RETURN => Outcome::Roots(self.root_info(tret)?),
            // SUNDIALS 6.4 returns CV_SUCCESS, and keeps the stop time armed, when the output
            // time is the stop time; SUNDIALS 7 returns CV_TSTOP_RETURN.
            _ if self.tstop == Some(tret) => {
                self.disarm_stop_time()?;
                Outcome::StopTime
            }
            _ => Outcome::Reached,
        };
        Ok((tret, outcome))
    }

    /// Whether CVODE has stepped since the (re)start. Before its first step the quadratures
    /// and sensitivities are the initial values, already in place (CVODES' history arrays
    /// hold nothing to interpolate yet).
    fn has_stepped(&self) -> bool {
        let mut nst: c_long = 0;
        // SAFETY: valid memory; the getter only reads it.
        unsafe { sys::CVodeGetNumSteps(self.mem.as_raw(), &mut nst) };
        nst > 0
    }

    /// After CVODE returned: the quadratures go stale (read on demand, `full_view`), the
    /// sensitivities are fetched into their matrix.
    fn fetch_quadratures_and_sensitivities(&mut self) {
        if self.quad.is_some() {
            self.full_stale.set(true);
        }
        if self.has_stepped()
            && let Some(sens) = &mut self.sens
        {
            sens.fetch(&self.mem);
        }
    }

    /// The states, then the quadratures at the time CVODE returned (`full`), filled from
    /// CVODES' interpolant at the first read since it went stale.
    fn full_view(&self) -> &[f64] {
        if self.full_stale.get() {
            self.full_stale.set(false);
            if let (Some(quad), true) = (&self.quad, self.has_stepped()) {
                let n = self.data.get().n;
                // SAFETY: `full` is written only here, while stale, and through `&mut self`.
                // Every slice handed out of it came from this method after it was last
                // marked stale, which only `&mut self` methods do, so none is alive now;
                // `Cvode` is not `Sync`, so no other call runs concurrently.
                let full = unsafe { &mut *self.full.get() };
                full[..n].copy_from_slice(self.y.as_slice());
                // SAFETY: as in `dense`: the scratch vector is private to a call.
                let scratch = unsafe { &*quad.scratch.get() };
                // SAFETY: valid memory with quadratures and a scratch vector of length nq;
                // at least one step was taken, so the interpolant exists at the time last
                // returned (what CVodeGetQuad interpolates at); no user callback runs.
                unsafe { sys::CVodeGetQuadDky(self.mem.as_raw(), self.t, 0, scratch.as_raw()) };
                full[n..].copy_from_slice(scratch.as_slice());
            }
        }
        // SAFETY: not written again before the next `&mut self` call (see above).
        unsafe { &*self.full.get() }
    }

    /// Restart at `(t0, y0)` with the sensitivities `s0` (when they are on): CVodeReInit,
    /// then the quadratures', the sensitivities' and the quadrature sensitivities' ReInit.
    pub(crate) fn restart(
        &mut self,
        t0: f64,
        y0: &[f64],
        s0: Option<&[f64]>,
    ) -> Result<(), SolverError> {
        let (n, nq) = (self.data.get().n, self.data.get().nq);
        check_state(n + nq, t0, y0)?;
        if let (Some(sens), Some(s0)) = (&self.sens, s0) {
            sens.check_initial(s0)?;
        }
        self.y.as_mut_slice().copy_from_slice(&y0[..n]);
        let m = self.mem.as_raw();
        // SAFETY: valid memory and vector; CVodeReInit copies y0 and calls no callback.
        self.check("CVodeReInit", unsafe {
            sys::CVodeReInit(m, t0, self.y.as_raw())
        })?;
        if let Some(quad) = &mut self.quad {
            quad.yq.as_mut_slice().copy_from_slice(&y0[n..]);
            self.full.get_mut().copy_from_slice(y0);
            self.full_stale.set(false);
            // SAFETY: valid memory with quadratures; CVODES copies the vector of length nq.
            let flag = unsafe { sys::CVodeQuadReInit(m, quad.yq.as_raw()) };
            self.check("CVodeQuadReInit", flag)?;
        }
        if let (Some(sens), Some(s0)) = (&mut self.sens, s0) {
            sens.set_now(s0);
            if let Err((function, flag)) = sens.reinit(&self.mem) {
                return self.check(function, flag).map(drop);
            }
        }
        self.t = t0;
        self.t_start = t0;
        self.f_now_valid = false;
        self.extra_rhs_evals = 0;
        // CVodeReInit keeps a stop time armed; a restart has no memory of the past.
        self.disarm_stop_time()
    }

    /// CVodeGetDky's own range test for `(t, k)`, made here so that CVODE never reports an
    /// error (harmless to the problem, the handler writes only the message inbox) for a time
    /// the caller got wrong.
    pub(crate) fn check_dense_time(&self, t: f64, k: usize) -> Result<(), SolverError> {
        let (mut tcur, mut hu) = (self.t, 0.0);
        // SAFETY: valid memory; the getters only read it.
        unsafe {
            sys::CVodeGetCurrentTime(self.mem.as_raw(), &mut tcur);
            sys::CVodeGetLastStep(self.mem.as_raw(), &mut hu);
        }
        let fuzz = 100.0 * f64::EPSILON * (tcur.abs() + hu.abs());
        let (lo, hi) = (tcur - hu.abs() - fuzz, tcur + fuzz);
        if !(t >= lo && t <= hi) || k > 5 {
            return Err(self.out_of_range(t));
        }
        Ok(())
    }

    pub(crate) fn out_of_range(&self, t: f64) -> SolverError {
        SolverError::TimeOutOfRange {
            t,
            lo: self.last_step_start(),
            hi: self.t,
        }
    }

    /// The quadratures at the current point.
    pub fn quadratures(&self) -> &[f64] {
        match &self.quad {
            Some(_) => &self.full_view()[self.data.get().n..],
            None => &[],
        }
    }

    /// Forget the stop time, in CVODE too.
    fn disarm_stop_time(&mut self) -> Result<(), SolverError> {
        self.tstop = None;
        if self.tstop_in_cvode {
            let flag = compat::clear_stop_time(&self.mem);
            self.check("CVodeClearStopTime", flag)?;
            self.tstop_in_cvode = false;
        }
        Ok(())
    }

    fn root_info(&mut self, t: f64) -> Result<Vec<Event>, SolverError> {
        let nroots = self.data.get().nroots;
        let mut info: Vec<c_int> = vec![0; nroots];
        // SAFETY: `info` has room for the `nroots` flags CVODE writes.
        self.check("CVodeGetRootInfo", unsafe {
            sys::CVodeGetRootInfo(self.mem.as_raw(), info.as_mut_ptr())
        })?;
        Ok(info
            .iter()
            .enumerate()
            .filter(|(_, v)| **v != 0)
            .map(|(index, v)| Event {
                t,
                index,
                direction: if *v > 0 {
                    RootDirection::Increasing
                } else {
                    RootDirection::Decreasing
                },
            })
            .collect())
    }

    /// CVODE's warnings so far (at most the first 32), which it would otherwise print.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Every counter CVODE keeps, since the last (re)initialisation.
    pub fn cvode_stats(&self) -> CvodeStats {
        let modules = stats::Modules {
            projection: self.projection,
            quadratures: self.quad.is_some(),
            sensitivities: self.sens.as_ref().map(|s| (s.ism(), s.count())),
        };
        CvodeStats::read(
            &self.mem,
            self.nonlinear_solver,
            self.linear_solver,
            modules,
        )
    }

    /// CVODE's internal time `tn`: the end of the last internal step, which in `Normal` mode
    /// (and after a root) can lie beyond the time returned.
    pub fn internal_time(&self) -> f64 {
        let mut tcur = self.t;
        // SAFETY: valid memory; the getter only reads it.
        unsafe { sys::CVodeGetCurrentTime(self.mem.as_raw(), &mut tcur) };
        tcur
    }

    /// The raw CVODE memory, for options this wrapper does not cover.
    ///
    /// # Safety
    /// The pointer is valid while `self` lives. The caller must not free it, must not change
    /// the user data, error handler, linear or nonlinear solver or callbacks, and must not
    /// call `CVode` through it.
    pub unsafe fn as_raw(&self) -> *mut c_void {
        self.mem.as_raw()
    }

    /// Drain CVODE's messages, then turn a C return flag into an error.
    ///
    /// The failure is a callback's ([`SolverError::Callback`], CVODE's flag appended to the
    /// callback's message) when CVODE says so by its flag, or when the latest callback failure
    /// happened at or beyond the time CVODE stopped at: the step it could not complete is the
    /// one the callback refused (a recoverable failure CVODE cannot step around ends in
    /// `CV_TOO_MUCH_WORK` or `CV_CONV_FAILURE`, a failing error-weight function in
    /// `CV_ILL_INPUT`). Otherwise it is CVODE's own ([`SolverError::Backend`]).
    fn check(&mut self, function: &'static str, flag: c_int) -> Result<c_int, SolverError> {
        let inbox = self.messages.take();
        let room = MAX_WARNINGS.saturating_sub(self.warnings.len());
        self.warnings.extend(inbox.warnings.into_iter().take(room));
        if flag >= 0 {
            return Ok(flag);
        }
        let t = self.internal_time();
        let flag_name = raw::flag_name(flag);
        let mut message = inbox.message;
        if let Some((what, tc, source)) = self.data.get_mut().callback_error.take() {
            let by_flag = CALLBACK_FLAGS.contains(&flag);
            if by_flag || tc.is_nan() || tc >= t {
                let tag = |m: String| format!("{m} ({function} returned {flag_name})");
                return Err(SolverError::Callback {
                    what,
                    t: if tc.is_nan() { t } else { tc },
                    source: match source {
                        CallbackError::Recoverable(m) => CallbackError::Recoverable(tag(m)),
                        CallbackError::Fatal(m) => CallbackError::Fatal(tag(m)),
                    },
                });
            }
            // An earlier failure CVODE recovered from: worth knowing, not the cause.
            if !message.is_empty() {
                message.push_str("; ");
            }
            message.push_str(&format!("earlier, {what} at t = {tc}: {source}"));
        }
        Err(SolverError::Backend(BackendFailure {
            backend: "cvode",
            function,
            flag,
            flag_name,
            t,
            message,
        }))
    }
}

impl<P: ErrorWeights> Cvode<P> {
    /// Let the problem choose the error weights ([`ErrorWeights`], `CVodeWFtolerances`) in
    /// place of the configured tolerances, from now on (restarts included).
    pub fn use_error_weights(&mut self) -> Result<(), SolverError> {
        // SAFETY: valid memory; the trampoline is instantiated for this `P` and reaches the
        // user data registered with CVodeSetUserData.
        self.check("CVodeWFtolerances", unsafe {
            sys::CVodeWFtolerances(self.mem.as_raw(), Some(callbacks::error_weights::<P>))
        })
        .map(drop)
    }
}

impl<P: Projection> Cvode<P> {
    /// Project the solution onto the problem's constraint manifold after each step
    /// ([`Projection`], `CVodeSetProjFn` and its options). BDF only.
    pub fn set_projection(&mut self, options: &ProjectionOptions) -> Result<(), SolverError> {
        if self.method != Method::Bdf {
            return Err(SolverError::invalid(
                "projection",
                "on",
                "CVODE projects with BDF only",
            ));
        }
        options.validate()?;
        let m = self.mem.as_raw();
        // SAFETY: valid memory; the trampoline is instantiated for this `P`.
        self.check("CVodeSetProjFn", unsafe {
            sys::CVodeSetProjFn(m, Some(callbacks::projection::<P>))
        })?;
        self.projection = true;
        // SAFETY: valid memory; plain values (validated above).
        self.check("CVodeSetProjErrEst", unsafe {
            sys::CVodeSetProjErrEst(m, c_int::from(options.project_error))
        })?;
        let frequency = c_long::try_from(options.frequency).unwrap_or(c_long::MAX);
        // SAFETY: as above.
        self.check("CVodeSetProjFrequency", unsafe {
            sys::CVodeSetProjFrequency(m, frequency)
        })?;
        if let Some(fails) = options.max_failures {
            let fails = c_int::try_from(fails).unwrap_or(c_int::MAX);
            // SAFETY: as above.
            self.check("CVodeSetMaxNumProjFails", unsafe {
                sys::CVodeSetMaxNumProjFails(m, fails)
            })?;
        }
        if let Some(eps) = options.eps {
            // SAFETY: as above.
            self.check("CVodeSetEpsProj", unsafe { sys::CVodeSetEpsProj(m, eps) })?;
        }
        if let Some(eta) = options.fail_eta {
            // SAFETY: as above.
            self.check("CVodeSetProjFailEta", unsafe {
                sys::CVodeSetProjFailEta(m, eta)
            })?;
        }
        Ok(())
    }
}

/// CVODE flags that name a user callback as the cause.
const CALLBACK_FLAGS: [c_int; 21] = [
    sys::CV_QRHSFUNC_FAIL,
    sys::CV_FIRST_QRHSFUNC_ERR,
    sys::CV_REPTD_QRHSFUNC_ERR,
    sys::CV_UNREC_QRHSFUNC_ERR,
    sys::CV_SRHSFUNC_FAIL,
    sys::CV_FIRST_SRHSFUNC_ERR,
    sys::CV_REPTD_SRHSFUNC_ERR,
    sys::CV_UNREC_SRHSFUNC_ERR,
    sys::CV_QSRHSFUNC_FAIL,
    sys::CV_FIRST_QSRHSFUNC_ERR,
    sys::CV_REPTD_QSRHSFUNC_ERR,
    sys::CV_UNREC_QSRHSFUNC_ERR,
    sys::CV_LSETUP_FAIL,
    sys::CV_LSOLVE_FAIL,
    sys::CV_RHSFUNC_FAIL,
    sys::CV_FIRST_RHSFUNC_ERR,
    sys::CV_REPTD_RHSFUNC_ERR,
    sys::CV_UNREC_RHSFUNC_ERR,
    sys::CV_RTFUNC_FAIL,
    sys::CV_PROJFUNC_FAIL,
    sys::CV_REPTD_PROJFUNC_ERR,
];

type RootFn = unsafe extern "C" fn(f64, sys::N_Vector, *mut f64, *mut c_void) -> c_int;
type JacFn = unsafe extern "C" fn(
    f64,
    sys::N_Vector,
    sys::N_Vector,
    sys::SUNMatrix,
    *mut c_void,
    sys::N_Vector,
    sys::N_Vector,
    sys::N_Vector,
) -> c_int;

/// The checks every backend makes on a (re)start: the length, a finite `t0`, a finite `y0`.
fn check_state(n: usize, t0: f64, y0: &[f64]) -> Result<(), SolverError> {
    if y0.len() != n {
        return Err(SolverError::invalid(
            "y0",
            format!("{} values", y0.len()),
            format!("needs {n}"),
        ));
    }
    if !t0.is_finite() {
        return Err(SolverError::invalid("t0", t0, "must be finite"));
    }
    if let Some(i) = y0.iter().position(|v| !v.is_finite()) {
        return Err(SolverError::invalid(
            format!("y0[{i}]"),
            y0[i],
            "must be finite",
        ));
    }
    Ok(())
}

impl<P: OdeSystem> Integrator for Cvode<P> {
    type Problem = P;

    fn name(&self) -> &'static str {
        "cvode"
    }

    fn problem(&self) -> &P {
        &self.data.get().problem
    }

    fn problem_mut(&mut self) -> &mut P {
        &mut self.data.get_mut().problem
    }

    fn t(&self) -> f64 {
        self.t
    }

    /// The states, then the quadratures.
    fn y(&self) -> &[f64] {
        if self.quad.is_some() {
            self.full_view()
        } else {
            self.y.as_slice()
        }
    }

    fn states(&self) -> &[f64] {
        self.y.as_slice()
    }

    /// Restart at `(t0, y0)` (states, then quadratures). Forward sensitivities carry over:
    /// they restart from their values at `t0`, which must then be the current time or lie
    /// inside the last step ([`Cvode::reinit_with_sensitivities`] sets them explicitly).
    fn reinit(&mut self, t0: f64, y0: &[f64]) -> Result<(), SolverError> {
        let carried = match &self.sens {
            Some(sens) => {
                let mut s0 = vec![0.0; sens.len()];
                sensitivity::SensitivityOutput::sensitivities(&*self, t0, &mut s0).map_err(
                    |_| {
                        SolverError::invalid(
                            "reinit time",
                            t0,
                            format!(
                                "must lie in the last step [{}, {}] to carry the sensitivities over (or use reinit_with_sensitivities)",
                                self.last_step_start(),
                                self.t
                            ),
                        )
                    },
                )?;
                Some(s0)
            }
            None => None,
        };
        self.restart(t0, y0, carried.as_deref())
    }

    fn sensitivity_output(&self) -> Option<&dyn crate::ode::SensitivityOutput> {
        self.sens
            .as_ref()
            .map(|_| self as &dyn crate::ode::SensitivityOutput)
    }

    /// Never step past `tstop`. It must not lie behind the current time, nor behind the end
    /// of CVODE's last internal step when that is ahead (after `advance`, or a root).
    fn set_stop_time(&mut self, tstop: f64) -> Result<(), SolverError> {
        let tn = self.internal_time();
        if !tstop.is_finite() || tstop < self.t {
            return Err(SolverError::invalid(
                "stop time",
                tstop,
                format!("must be finite and >= t = {}", self.t),
            ));
        }
        if tstop < tn {
            return Err(SolverError::invalid(
                "stop time",
                tstop,
                format!("must be >= {tn}, where CVODE's last internal step ended"),
            ));
        }
        if tstop == self.t {
            // Reached at once by the next call; CVODE itself would reject it as no interval.
            self.disarm_stop_time()?;
        } else {
            // SAFETY: valid memory; a plain value, not behind tn (checked above).
            self.check("CVodeSetStopTime", unsafe {
                sys::CVodeSetStopTime(self.mem.as_raw(), tstop)
            })?;
            self.tstop_in_cvode = true;
        }
        self.tstop = Some(tstop);
        Ok(())
    }

    /// One internal step. After [`StepOutcome::Events`] the next call returns the rest of
    /// the same internal step ([`StepOutcome::Step`] at [`Cvode::internal_time`]), so it
    /// adds nothing to [`Stats::steps`]; any later roots inside that step come first.
    fn step(&mut self) -> Result<StepOutcome, SolverError> {
        // In one-step mode `tout` only tells CVODE the direction and bounds its first step.
        let tout = self.tstop.unwrap_or(self.t + self.t.abs().max(1.0));
        match self.solve_in_place(tout, Task::OneStep)? {
            (_, Outcome::StopTime) => Ok(StepOutcome::StopTime),
            (_, Outcome::Roots(events)) => Ok(StepOutcome::Events(events)),
            (_, Outcome::Reached) => Ok(StepOutcome::Step),
        }
    }

    /// To `tout` or the stop time; with CVODE's own root finding, to the first root on the
    /// way ([`StepOutcome::Events`] at the root's time; call again to go on to `tout`).
    fn advance(&mut self, tout: f64, y_out: &mut [f64]) -> Result<(f64, StepOutcome), SolverError> {
        if tout < self.t {
            return Err(SolverError::TimeOutOfRange {
                t: tout,
                lo: self.t,
                hi: f64::INFINITY,
            });
        }
        Ok(match self.solve(tout, y_out, Task::Normal)? {
            (t, Outcome::StopTime) => (t, StepOutcome::StopTime),
            (t, Outcome::Reached) => (t, StepOutcome::Step),
            (t, Outcome::Roots(events)) => (t, StepOutcome::Events(events)),
        })
    }

    /// The states, then the quadratures (or the states alone, into `dim` entries).
    fn dense(&self, t: f64, k: usize, out: &mut [f64]) -> Result<(), SolverError> {
        let (n, nq) = (self.data.get().n, self.data.get().nq);
        if out.len() != n + nq && out.len() != n {
            return Err(SolverError::invalid("out", out.len(), "wrong length"));
        }
        self.check_dense_time(t, k)?;
        // SAFETY: `scratch` is private to this method: no reference into its data outlives a
        // call, and `Cvode` is not `Sync`, so no other call runs concurrently.
        let scratch = unsafe { &*self.scratch.get() };
        // SAFETY: valid memory and a scratch vector of length n; `t` and `k` are in range
        // (checked above), and CVodeGetDky calls no user callback.
        let flag = unsafe { sys::CVodeGetDky(self.mem.as_raw(), t, k as c_int, scratch.as_raw()) };
        if flag < 0 {
            return Err(self.out_of_range(t));
        }
        out[..n].copy_from_slice(scratch.as_slice());
        if let (Some(quad), true) = (&self.quad, out.len() > n) {
            // SAFETY: as for `scratch`.
            let scratch = unsafe { &*quad.scratch.get() };
            // SAFETY: valid memory with quadratures and a scratch vector of length nq; `t`
            // and `k` in range; CVodeGetQuadDky calls no user callback.
            let flag =
                unsafe { sys::CVodeGetQuadDky(self.mem.as_raw(), t, k as c_int, scratch.as_raw()) };
            if flag < 0 {
                return Err(self.out_of_range(t));
            }
            out[n..].copy_from_slice(scratch.as_slice());
        }
        Ok(())
    }

    fn derivative(&mut self) -> Result<&[f64], SolverError> {
        if !self.f_now_valid {
            let t = self.t;
            let data = self.data.get_mut();
            let y = self.y.as_slice();
            self.extra_rhs_evals += 1;
            data.problem
                .rhs(t, y, &mut self.f_now)
                .map_err(|source| SolverError::Callback {
                    what: "right-hand side",
                    t,
                    source,
                })?;
            self.f_now_valid = true;
        }
        Ok(&self.f_now)
    }

    fn last_step_start(&self) -> f64 {
        let (mut tcur, mut hlast) = (self.t, 0.0);
        // SAFETY: valid memory; the getters only read it.
        unsafe {
            sys::CVodeGetCurrentTime(self.mem.as_raw(), &mut tcur);
            sys::CVodeGetLastStep(self.mem.as_raw(), &mut hlast);
        }
        if tcur == self.t_start {
            self.t_start
        } else {
            tcur - hlast
        }
    }

    fn stats(&self) -> Stats {
        let s = self.cvode_stats();
        Stats {
            steps: s.steps,
            error_test_failures: s.error_test_failures,
            rhs_evals: s.rhs_evals + self.extra_rhs_evals,
            quadrature_evals: s.quadratures.map_or(0, |q| q.rhs_evals),
            ls_rhs_evals: s.ls_rhs_evals,
            jac_evals: s.jac_evals,
            ls_setups: s.ls_setups,
            nonlinear_iters: s.nonlinear_iters,
            nonlinear_conv_failures: s.nonlinear_conv_failures,
            root_evals: s.root_evals,
            attempted_steps: 0,
            restarts: 0,
            initial_step: s.initial_step,
            last_step: s.last_step,
            current_step: s.current_step,
            last_order: s.last_order,
            current_order: s.current_order,
            stiffness_detected_at: Vec::new(),
        }
    }
}
