//! A safe wrapper around SUNDIALS CVODE (serial vectors, dense linear algebra).
//!
//! This module and its `raw` submodule are the only places in the crate with `unsafe` code.
//!
//! - Every SUNDIALS object has an owner that frees it on every path (the private `raw` module).
//! - User callbacks are the [`OdeSystem`]'s methods. They run inside `catch_unwind`: a panic
//!   is stored, CVODE is told to stop (a negative return), and the panic resumes in the caller
//!   after CVODE has returned, so no unwinding ever crosses C frames.
//! - Every C return code goes through one checking helper that records the function, the flag
//!   and its name, the time reached and CVODE's own message, which the error handler captures
//!   instead of printing it to stderr.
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

mod raw;

// SUNDIALS 7 replaced `CVodeSetErrHandlerFn` by `SUNContext_PushErrHandler` and changed the
// communicator type; `build.rs` emits `sundials_major` so that port has a place to go. Until
// it exists, say so at compile time rather than fail on a missing symbol.
#[cfg(sundials_major = "7")]
compile_error!(
    "evsim's CVODE wrapper supports SUNDIALS 6 (Debian's 6.4); SUNDIALS 7's error-handler API is not wrapped yet"
);

use std::any::Any;
use std::cell::UnsafeCell;
use std::ffi::{CStr, c_void};
use std::os::raw::{c_char, c_int, c_long};
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::ptr::NonNull;

use nalgebra::DMatrixViewMut;
use sundials_sys as sys;

pub use crate::ode::Direction as RootDirection;
use crate::ode::{
    AbsTol, BackendFailure, CallbackError, CallbackResult, Integrator, OdeSystem, SolverError, Stats,
    StepControl, StepOutcome, Tolerances,
};
use crate::ode::events::Event;
use raw::{Context, CvodeMem, DenseMatrix, LinearSolver, NVector};

/// Linear multistep method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Backward differentiation formulas, orders 1–5: for stiff problems.
    #[default]
    Bdf,
    /// Adams–Moulton, orders 1–12: for non-stiff problems.
    Adams,
}

pub use crate::ode::JacobianSource;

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
    /// The stop time was reached exactly.
    StopTime,
    /// One or more root functions crossed zero; the time returned is the root. Each crossing
    /// is the same [`Event`] the driver's event locator reports.
    Roots(Vec<Event>),
}

/// Options for [`Cvode::new`]. `Default` is BDF, the analytic Jacobian when the problem has
/// one, rtol 1e-6 / atol 1e-9, CVODE's step defaults, no stop time, no root finding.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CvodeConfig {
    /// BDF or Adams.
    pub method: Method,
    /// Relative and absolute tolerances.
    pub tolerances: Tolerances,
    /// Analytic Jacobian (if the problem has one) or difference quotients.
    pub jacobian: JacobianSource,
    /// Step-size limits and the step budget per call.
    pub step: StepControl,
    /// Highest method order (BDF ≤ 5, Adams ≤ 12).
    pub max_order: Option<u32>,
    /// Never step past this time.
    pub stop_time: Option<f64>,
    /// CVODE's own root finding over the problem's root functions.
    pub native_roots: bool,
    /// Direction filter per root function (with `native_roots`); `None` takes both.
    pub root_directions: Option<Vec<RootDirection>>,
}

/// What the trampolines reach through CVODE's `user_data` pointer.
struct CallbackData<P> {
    problem: P,
    n: usize,
    nroots: usize,
    /// A panic caught inside a callback, resumed once CVODE has returned.
    panic: Option<Box<dyn Any + Send>>,
    /// The latest failure a callback reported, with the time of the evaluation.
    callback_error: Option<(&'static str, f64, CallbackError)>,
    /// CVODE's latest error message (from the error handler).
    message: String,
    /// CVODE's warnings (from the error handler), the first few of them.
    warnings: Vec<String>,
}

const MAX_WARNINGS: usize = 32;

impl<P: OdeSystem> CallbackData<P> {
    /// Run a user callback, catching panics and mapping its result to CVODE's convention
    /// (0 success, > 0 recoverable, < 0 fatal).
    fn call(
        &mut self,
        what: &'static str,
        t: f64,
        f: impl FnOnce(&mut P) -> CallbackResult,
    ) -> c_int {
        if self.panic.is_some() {
            return -1;
        }
        match catch_unwind(AssertUnwindSafe(|| f(&mut self.problem))) {
            Ok(Ok(())) => 0,
            Ok(Err(err)) => {
                let code = match err {
                    CallbackError::Recoverable(_) => 1,
                    CallbackError::Fatal(_) => -1,
                };
                self.callback_error = Some((what, t, err));
                code
            }
            Err(payload) => {
                self.panic = Some(payload);
                -1
            }
        }
    }
}

/// Owns the callback data behind a stable heap address that CVODE holds as `user_data`.
/// All access goes through the raw pointer, so CVODE's copy and ours never conflict.
struct DataBox<P>(NonNull<CallbackData<P>>);

impl<P> DataBox<P> {
    fn new(data: CallbackData<P>) -> Self {
        DataBox(NonNull::from(Box::leak(Box::new(data))))
    }
    fn ptr(&self) -> *mut c_void {
        self.0.as_ptr().cast()
    }
    fn get(&self) -> &CallbackData<P> {
        // SAFETY: the pointer came from Box::leak and is freed only in Drop; no C call is in
        // progress while Rust holds this borrow (C runs only inside `&mut self` methods).
        unsafe { self.0.as_ref() }
    }
    fn get_mut(&mut self) -> &mut CallbackData<P> {
        // SAFETY: as in `get`, with exclusive access through `&mut self`.
        unsafe { self.0.as_mut() }
    }
}

impl<P> Drop for DataBox<P> {
    fn drop(&mut self) {
        // SAFETY: allocated by Box::leak in `new`, freed once; the CVODE memory that points at
        // it has been freed before (field order in `Cvode`).
        drop(unsafe { Box::from_raw(self.0.as_ptr()) });
    }
}

/// The CVODE integrator over a problem `P`.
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
    // CVODE memory refers to the linear solver, the matrix and the callback data, the linear
    // solver to the matrix, and every object to the context, which goes last.
    mem: CvodeMem,
    _linear_solver: LinearSolver,
    _matrix: DenseMatrix,
    y: NVector,
    /// Output vector of `CVodeGetDky`, written through `&self` (see `dense`).
    scratch: UnsafeCell<NVector>,
    /// f(t, y) at the current point once [`Integrator::derivative`] evaluated it.
    f_now: Vec<f64>,
    f_now_valid: bool,
    /// Right-hand-side evaluations made outside CVODE (by `derivative`).
    extra_rhs_evals: u64,
    ctx: Context,
    data: DataBox<P>,
    t: f64,
    t_start: f64,
    tstop: Option<f64>,
}

impl<P: OdeSystem> Cvode<P> {
    /// Create and configure a solver for `problem` from `(t0, y0)`.
    pub fn new(problem: P, t0: f64, y0: &[f64], config: &CvodeConfig) -> Result<Self, SolverError> {
        let n = problem.dim();
        if n == 0 {
            return Err(SolverError::invalid(
                "dimension",
                0,
                "the problem has no states",
            ));
        }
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
        config.tolerances.validate(n)?;
        config.step.validate()?;
        let (lmm, order_limit) = match config.method {
            Method::Bdf => (sys::CV_BDF, 5),
            Method::Adams => (sys::CV_ADAMS, 12),
        };
        if let Some(q) = config.max_order
            && !(1..=order_limit).contains(&q)
        {
            return Err(SolverError::invalid(
                "max_order",
                q,
                format!("must lie in 1..={order_limit}"),
            ));
        }
        let use_analytic = config.jacobian == JacobianSource::Analytic && problem.has_jacobian();
        let nroots = if config.native_roots {
            problem.num_roots()
        } else {
            0
        };
        if let Some(dirs) = &config.root_directions
            && config.native_roots
            && dirs.len() != nroots
        {
            return Err(SolverError::invalid(
                "root_directions",
                format!("{} entries", dirs.len()),
                format!("needs one per root function ({nroots})"),
            ));
        }

        // Objects are created in dependency order; each is owned at once, so any `?` below
        // frees everything created so far.
        let ctx = Context::new()?;
        let y = NVector::from_slice(y0, &ctx)?;
        let scratch = NVector::new(n, &ctx)?;
        let matrix = DenseMatrix::new(n, &ctx)?;
        let linear_solver = LinearSolver::dense(&y, &matrix, &ctx)?;
        let mem = CvodeMem::new(lmm, &ctx)?;
        let data = DataBox::new(CallbackData {
            problem,
            n,
            nroots,
            panic: None,
            callback_error: None,
            message: String::new(),
            warnings: Vec::new(),
        });
        let mut solver = Cvode {
            mem,
            _linear_solver: linear_solver,
            _matrix: matrix,
            y,
            scratch: UnsafeCell::new(scratch),
            f_now: vec![0.0; n],
            f_now_valid: false,
            extra_rhs_evals: 0,
            ctx,
            data,
            t: t0,
            t_start: t0,
            tstop: None,
        };
        let m = solver.mem.as_raw();
        let ud = solver.data.ptr();
        // SAFETY: valid CVODE memory; the handler is instantiated for this `P` and `ud` outlives the memory (field order).
        solver.check("CVodeSetErrHandlerFn", unsafe {
            sys::CVodeSetErrHandlerFn(m, Some(error_handler::<P>), ud)
        })?;
        // SAFETY: valid memory, the RHS trampoline for this `P`, and `y`, a live serial vector of length n.
        solver.check("CVodeInit", unsafe {
            sys::CVodeInit(m, Some(rhs_trampoline::<P>), t0, solver.y.as_raw())
        })?;
        // SAFETY: valid memory; `ud` stays valid until the memory is freed (field order).
        solver.check("CVodeSetUserData", unsafe { sys::CVodeSetUserData(m, ud) })?;
        match &config.tolerances.atol {
            AbsTol::Scalar(a) => {
                // SAFETY: valid memory; plain values.
                solver.check("CVodeSStolerances", unsafe {
                    sys::CVodeSStolerances(m, config.tolerances.rtol, *a)
                })?;
            }
            AbsTol::Vector(v) => {
                // CVODE copies the vector, so it can be dropped right after the call.
                let abstol = NVector::from_slice(v, &solver.ctx)?;
                // SAFETY: valid memory and a live vector of length n, which CVODE copies.
                solver.check("CVodeSVtolerances", unsafe {
                    sys::CVodeSVtolerances(m, config.tolerances.rtol, abstol.as_raw())
                })?;
            }
        }
        // SAFETY: valid memory, solver and matrix, all owned by `solver` and freed after the memory.
        solver.check("CVodeSetLinearSolver", unsafe {
            sys::CVodeSetLinearSolver(m, solver._linear_solver.as_raw(), solver._matrix.as_raw())
        })?;
        if use_analytic {
            // SAFETY: valid memory; the Jacobian trampoline is instantiated for this `P`.
            solver.check("CVodeSetJacFn", unsafe {
                sys::CVodeSetJacFn(m, Some(jac_trampoline::<P>))
            })?;
        }
        if let Some(steps) = config.step.max_steps {
            let steps = c_long::try_from(steps).unwrap_or(c_long::MAX);
            // SAFETY: valid memory; a plain value.
            solver.check("CVodeSetMaxNumSteps", unsafe {
                sys::CVodeSetMaxNumSteps(m, steps)
            })?;
        }
        if let Some(h) = config.step.initial_step {
            // SAFETY: valid memory; a plain value.
            solver.check("CVodeSetInitStep", unsafe { sys::CVodeSetInitStep(m, h) })?;
        }
        if let Some(h) = config.step.min_step {
            // SAFETY: valid memory; a plain value.
            solver.check("CVodeSetMinStep", unsafe { sys::CVodeSetMinStep(m, h) })?;
        }
        if let Some(h) = config.step.max_step {
            // SAFETY: valid memory; a plain value.
            solver.check("CVodeSetMaxStep", unsafe { sys::CVodeSetMaxStep(m, h) })?;
        }
        if let Some(q) = config.max_order {
            // SAFETY: valid memory; a plain value.
            solver.check("CVodeSetMaxOrd", unsafe {
                sys::CVodeSetMaxOrd(m, q as c_int)
            })?;
        }
        if nroots > 0 {
            solver.init_roots(nroots, config.root_directions.as_deref())?;
        }
        if let Some(tstop) = config.stop_time {
            solver.set_stop_time(tstop)?;
        }
        Ok(solver)
    }

    /// (Re)initialise CVODE's root finding with the problem's current root functions, e.g.
    /// after changing how many there are (`CVodeRootInit` again). `0` turns it off.
    pub fn init_roots(
        &mut self,
        nroots: usize,
        directions: Option<&[RootDirection]>,
    ) -> Result<(), SolverError> {
        if nroots > self.data.get().problem.num_roots() {
            return Err(SolverError::invalid(
                "nroots",
                nroots,
                format!(
                    "the problem has {} root functions",
                    self.data.get().problem.num_roots()
                ),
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
            Some(root_trampoline::<P> as RootFn)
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
    /// `y_out` receives the solution at the returned time.
    pub fn solve(
        &mut self,
        tout: f64,
        y_out: &mut [f64],
        task: Task,
    ) -> Result<(f64, Outcome), SolverError> {
        let n = self.data.get().n;
        if y_out.len() != n {
            return Err(SolverError::invalid(
                "y_out",
                format!("{} values", y_out.len()),
                format!("needs {n}"),
            ));
        }
        let result = self.solve_in_place(tout, task)?;
        y_out.copy_from_slice(self.y.as_slice());
        Ok(result)
    }

    /// [`Cvode::solve`] leaving the solution in [`Integrator::y`].
    fn solve_in_place(&mut self, tout: f64, task: Task) -> Result<(f64, Outcome), SolverError> {
        if !tout.is_finite() {
            return Err(SolverError::invalid("tout", tout, "must be finite"));
        }
        let itask = match task {
            Task::Normal => sys::CV_NORMAL,
            Task::OneStep => sys::CV_ONE_STEP,
        };
        let mut tret = self.t;
        {
            let data = self.data.get_mut();
            data.callback_error = None;
            data.message.clear();
        }
        // SAFETY: valid memory and output vector; user callbacks run inside and catch their
        // own panics (the trampolines), so no unwinding crosses this call.
        let flag =
            unsafe { sys::CVode(self.mem.as_raw(), tout, self.y.as_raw(), &mut tret, itask) };
        if let Some(payload) = self.data.get_mut().panic.take() {
            resume_unwind(payload);
        }
        let flag = self.check("CVode", flag)?;
        self.t = tret;
        self.f_now_valid = false;
        let outcome = match flag {
            sys::CV_TSTOP_RETURN => {
                self.tstop = None;
                Outcome::StopTime
            }
            sys::CV_ROOT_RETURN => Outcome::Roots(self.root_info(tret)?),
            _ => Outcome::Reached,
        };
        Ok((tret, outcome))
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

    /// CVODE's warnings so far (at most the first few), which it would otherwise print.
    pub fn warnings(&self) -> &[String] {
        &self.data.get().warnings
    }

    /// The raw CVODE memory, for options this wrapper does not cover.
    ///
    /// # Safety
    /// The pointer is valid while `self` lives. The caller must not free it, must not change
    /// the user data, error handler or callbacks, and must not call `CVode` through it.
    pub unsafe fn as_raw(&self) -> *mut c_void {
        self.mem.as_raw()
    }

    /// Turn a C return flag into an error, with the function, the flag's name, the time
    /// reached and the messages captured from CVODE and from the callbacks.
    fn check(&mut self, function: &'static str, flag: c_int) -> Result<c_int, SolverError> {
        if flag >= 0 {
            return Ok(flag);
        }
        let mut t = f64::NAN;
        // SAFETY: valid memory; CVodeGetCurrentTime only reads it.
        unsafe { sys::CVodeGetCurrentTime(self.mem.as_raw(), &mut t) };
        let data = self.data.get_mut();
        let mut message = std::mem::take(&mut data.message);
        if let Some((what, tc, err)) = data.callback_error.take() {
            if !message.is_empty() {
                message.push_str("; ");
            }
            message.push_str(&format!("{what} at t = {tc}: {err}"));
        }
        Err(SolverError::Backend(BackendFailure {
            backend: "cvode",
            function,
            flag,
            flag_name: raw::flag_name(flag),
            t,
            message,
        }))
    }
}

type RootFn = unsafe extern "C" fn(f64, sys::N_Vector, *mut f64, *mut c_void) -> c_int;

/// `CVRhsFn` for problem `P`.
unsafe extern "C" fn rhs_trampoline<P: OdeSystem>(
    t: f64,
    y: sys::N_Vector,
    ydot: sys::N_Vector,
    user_data: *mut c_void,
) -> c_int {
    // SAFETY: `user_data` is the CallbackData<P> this solver registered; CVODE calls back only
    // from inside `CVode`, while no Rust borrow of the data is alive. `y` and `ydot` are
    // distinct serial vectors of length n.
    let data = unsafe { &mut *user_data.cast::<CallbackData<P>>() };
    let n = data.n;
    // SAFETY: CVODE passes serial vectors of length n (the problem's dimension), valid for the
    // duration of this call.
    let (y, ydot) = unsafe {
        (
            std::slice::from_raw_parts(sys::N_VGetArrayPointer(y), n),
            std::slice::from_raw_parts_mut(sys::N_VGetArrayPointer(ydot), n),
        )
    };
    let flag = data.call("right-hand side", t, |p| p.rhs(t, y, ydot));
    if flag == 0
        && let Some(i) = ydot.iter().position(|v| !v.is_finite())
    {
        // A non-finite derivative poisons every later step; ask for a smaller step, and let
        // CVODE give up with a clear flag if that does not help.
        data.callback_error = Some((
            "right-hand side",
            t,
            CallbackError::Recoverable(format!("non-finite derivative dy[{i}]/dt = {}", ydot[i])),
        ));
        return 1;
    }
    flag
}

/// `CVLsJacFn` for problem `P`.
unsafe extern "C" fn jac_trampoline<P: OdeSystem>(
    t: f64,
    y: sys::N_Vector,
    fy: sys::N_Vector,
    jac: sys::SUNMatrix,
    user_data: *mut c_void,
    _tmp1: sys::N_Vector,
    _tmp2: sys::N_Vector,
    _tmp3: sys::N_Vector,
) -> c_int {
    // SAFETY: as in `rhs_trampoline`; `jac` is the dense n-by-n matrix attached to the linear
    // solver, stored column-major with leading dimension n.
    let data = unsafe { &mut *user_data.cast::<CallbackData<P>>() };
    let n = data.n;
    // SAFETY: serial vectors of length n and the dense matrix's n·n column-major entries, valid
    // for the duration of this call.
    let (y, fy, entries) = unsafe {
        (
            std::slice::from_raw_parts(sys::N_VGetArrayPointer(y), n),
            std::slice::from_raw_parts(sys::N_VGetArrayPointer(fy), n),
            std::slice::from_raw_parts_mut(sys::SUNDenseMatrix_Data(jac), n * n),
        )
    };
    entries.fill(0.0);
    data.call("Jacobian", t, |p| {
        p.jacobian(t, y, fy, DMatrixViewMut::from_slice(entries, n, n))
    })
}

/// `CVRootFn` for problem `P`.
unsafe extern "C" fn root_trampoline<P: OdeSystem>(
    t: f64,
    y: sys::N_Vector,
    gout: *mut f64,
    user_data: *mut c_void,
) -> c_int {
    // SAFETY: as in `rhs_trampoline`; `gout` has room for the `nroots` values registered with
    // CVodeRootInit.
    let data = unsafe { &mut *user_data.cast::<CallbackData<P>>() };
    let (n, nroots) = (data.n, data.nroots);
    // SAFETY: `y` is a serial vector of length n and `gout` holds `nroots` values, valid for
    // the duration of this call.
    let (y, g) = unsafe {
        (
            std::slice::from_raw_parts(sys::N_VGetArrayPointer(y), n),
            std::slice::from_raw_parts_mut(gout, nroots),
        )
    };
    data.call("root functions", t, |p| p.roots(t, y, g))
}

/// `CVErrHandlerFn`: keep CVODE's messages in the callback data instead of printing them.
unsafe extern "C" fn error_handler<P>(
    error_code: c_int,
    _module: *const c_char,
    function: *const c_char,
    msg: *mut c_char,
    user_data: *mut c_void,
) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: `user_data` is this solver's CallbackData<P> (registered with the handler);
        // CVODE passes NUL-terminated strings or NULL.
        let data = unsafe { &mut *user_data.cast::<CallbackData<P>>() };
        let text = |p: *const c_char| {
            if p.is_null() {
                String::new()
            } else {
                // SAFETY: non-null strings from CVODE are NUL-terminated and outlive the call.
                unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
            }
        };
        let line = format!("{}: {}", text(function), text(msg));
        if error_code == sys::CV_WARNING {
            if data.warnings.len() < MAX_WARNINGS {
                data.warnings.push(line);
            }
        } else {
            data.message = line;
        }
    }));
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

    fn y(&self) -> &[f64] {
        self.y.as_slice()
    }

    fn reinit(&mut self, t0: f64, y0: &[f64]) -> Result<(), SolverError> {
        let n = self.data.get().n;
        if y0.len() != n {
            return Err(SolverError::invalid(
                "y0",
                format!("{} values", y0.len()),
                format!("needs {n}"),
            ));
        }
        self.y.as_mut_slice().copy_from_slice(y0);
        // SAFETY: valid memory and vector; CVodeReInit copies y0 and calls no callback.
        self.check("CVodeReInit", unsafe {
            sys::CVodeReInit(self.mem.as_raw(), t0, self.y.as_raw())
        })?;
        self.t = t0;
        self.t_start = t0;
        self.tstop = None;
        self.f_now_valid = false;
        self.extra_rhs_evals = 0;
        Ok(())
    }

    fn set_stop_time(&mut self, tstop: f64) -> Result<(), SolverError> {
        if !tstop.is_finite() {
            return Err(SolverError::invalid("stop time", tstop, "must be finite"));
        }
        // SAFETY: valid memory.
        self.check("CVodeSetStopTime", unsafe {
            sys::CVodeSetStopTime(self.mem.as_raw(), tstop)
        })?;
        self.tstop = Some(tstop);
        Ok(())
    }

    fn step(&mut self) -> Result<StepOutcome, SolverError> {
        // In one-step mode `tout` only tells CVODE the direction and bounds its first step.
        let tout = self.tstop.unwrap_or(self.t + self.t.abs().max(1.0));
        match self.solve_in_place(tout, Task::OneStep)? {
            (_, Outcome::StopTime) => Ok(StepOutcome::StopTime),
            (_, Outcome::Roots(events)) => Ok(StepOutcome::Events(events)),
            (_, Outcome::Reached) => Ok(StepOutcome::Step),
        }
    }

    fn advance(&mut self, tout: f64, y_out: &mut [f64]) -> Result<(f64, StepOutcome), SolverError> {
        if tout < self.t {
            return Err(SolverError::TimeOutOfRange {
                t: tout,
                lo: self.t,
                hi: f64::INFINITY,
            });
        }
        loop {
            match self.solve(tout, y_out, Task::Normal)? {
                (t, Outcome::StopTime) => return Ok((t, StepOutcome::StopTime)),
                (t, Outcome::Reached) => return Ok((t, StepOutcome::Step)),
                // Native roots are reported through `solve`; here they are only waypoints.
                (_, Outcome::Roots(_)) => continue,
            }
        }
    }

    fn dense(&self, t: f64, k: usize, out: &mut [f64]) -> Result<(), SolverError> {
        if out.len() != self.data.get().n {
            return Err(SolverError::invalid("out", out.len(), "wrong length"));
        }
        // CVodeGetDky's own range test, made here so that CVODE never calls the error handler
        // (which writes the callback data) while a caller may hold `&self.problem()`.
        let (mut tcur, mut hu) = (self.t, 0.0);
        // SAFETY: valid memory; the getters only read it.
        unsafe {
            sys::CVodeGetCurrentTime(self.mem.as_raw(), &mut tcur);
            sys::CVodeGetLastStep(self.mem.as_raw(), &mut hu);
        }
        let fuzz = 100.0 * f64::EPSILON * (tcur.abs() + hu.abs());
        let (lo, hi) = (tcur - hu.abs() - fuzz, tcur + fuzz);
        if !(t >= lo && t <= hi) || k > 5 {
            return Err(SolverError::TimeOutOfRange {
                t,
                lo: self.last_step_start(),
                hi: self.t,
            });
        }
        // SAFETY: `scratch` is private to this method: no reference into its data outlives a
        // call, and `Cvode` is not `Sync`, so no other call runs concurrently.
        let scratch = unsafe { &*self.scratch.get() };
        // SAFETY: valid memory and a scratch vector of length n; `t` and `k` are in range
        // (checked above), so CVODE neither fails nor calls the error handler.
        let flag = unsafe { sys::CVodeGetDky(self.mem.as_raw(), t, k as c_int, scratch.as_raw()) };
        if flag < 0 {
            return Err(SolverError::TimeOutOfRange {
                t,
                lo: self.last_step_start(),
                hi: self.t,
            });
        }
        out.copy_from_slice(scratch.as_slice());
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
        let m = self.mem.as_raw();
        let (mut nst, mut nfe, mut nsetups, mut netf) =
            (0 as c_long, 0 as c_long, 0 as c_long, 0 as c_long);
        let (mut qlast, mut qcur) = (0 as c_int, 0 as c_int);
        let (mut h0, mut hlast, mut hcur, mut tcur) = (0.0, 0.0, 0.0, 0.0);
        let (mut nni, mut nncf, mut nje, mut nfels, mut nge) = (
            0 as c_long,
            0 as c_long,
            0 as c_long,
            0 as c_long,
            0 as c_long,
        );
        // SAFETY: valid memory; the getters only write their outputs. A getter that does not
        // apply (no linear solver, no roots) returns an error and leaves its output at 0.
        unsafe {
            sys::CVodeGetIntegratorStats(
                m,
                &mut nst,
                &mut nfe,
                &mut nsetups,
                &mut netf,
                &mut qlast,
                &mut qcur,
                &mut h0,
                &mut hlast,
                &mut hcur,
                &mut tcur,
            );
            sys::CVodeGetNonlinSolvStats(m, &mut nni, &mut nncf);
            sys::CVodeGetNumJacEvals(m, &mut nje);
            sys::CVodeGetNumLinRhsEvals(m, &mut nfels);
            sys::CVodeGetNumGEvals(m, &mut nge);
        }
        let count = |v: c_long| v.max(0) as u64;
        Stats {
            steps: count(nst),
            error_test_failures: count(netf),
            rhs_evals: count(nfe) + self.extra_rhs_evals,
            ls_rhs_evals: count(nfels),
            jac_evals: count(nje),
            ls_setups: count(nsetups),
            nonlinear_iters: count(nni),
            nonlinear_conv_failures: count(nncf),
            root_evals: count(nge),
            attempted_steps: 0,
            restarts: 0,
            initial_step: h0,
            last_step: hlast,
            current_step: hcur,
            last_order: qlast.max(0) as u32,
            current_order: qcur.max(0) as u32,
            stiffness_detected_at: Vec::new(),
        }
    }
}

impl<P: OdeSystem> Cvode<P> {
    /// CVODE's internal time `tn`: the end of the last internal step, which in `Normal` mode
    /// can lie beyond the output time returned.
    pub fn internal_time(&self) -> f64 {
        let mut tcur = self.t;
        // SAFETY: valid memory; the getter only reads it.
        unsafe { sys::CVodeGetCurrentTime(self.mem.as_raw(), &mut tcur) };
        tcur
    }
}
