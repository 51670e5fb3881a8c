//! The user callbacks CVODE calls, and the data they reach through CVODE's `user_data`.
//!
//! Each trampoline is generic over the problem type, recovers the [`CallbackData`], runs the
//! user's method inside `catch_unwind` and maps its result to CVODE's convention (0 success,
//! positive recoverable, negative fatal). A panic is stored and resumed by the solver once
//! CVODE has returned, so no unwinding crosses C frames.
//!
//! CVODE calls these only from inside `CVode` (and `CVodeWFtolerances`-set weights from its
//! step setup), which the solver enters through `&mut self`: while one runs, no Rust borrow of
//! the problem is alive, so a trampoline may take `&mut CallbackData` as a whole.

use std::any::Any;
use std::ffi::c_void;
use std::os::raw::c_int;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::ptr::NonNull;

use nalgebra::DMatrixViewMut;
use sundials_sys as sys;

use crate::ode::{BandMatrixMut, CallbackError, CallbackResult, OdeSystem};

/// A problem that chooses CVODE's error weights itself (`CVodeWFtolerances`), instead of
/// `1 / (rtol·|y_i| + atol_i)`. Enable it with [`super::Cvode::use_error_weights`].
pub trait ErrorWeights: OdeSystem {
    /// The weights `ewt` for the state `y`: CVODE's local error test is
    /// `‖e·ewt‖_rms ≤ 1`. Every weight must be finite and > 0.
    fn error_weights(&mut self, y: &[f64], ewt: &mut [f64]) -> CallbackResult;
}

/// A problem whose solution lies on a constraint manifold (an invariant, an algebraic
/// constraint), projected back onto it after each step (`CVodeSetProjFn`; BDF only). Enable
/// it with [`super::Cvode::set_projection`].
pub trait Projection: OdeSystem {
    /// Compute the correction `corr` that projects `y` onto the manifold (the new state is
    /// `y + corr`), solving to tolerance `eps`. With error projection on, `err` is the
    /// local error estimate, to be replaced by its projection.
    fn project(
        &mut self,
        t: f64,
        y: &[f64],
        corr: &mut [f64],
        eps: f64,
        err: Option<&mut [f64]>,
    ) -> CallbackResult;
}

/// What the trampolines reach through CVODE's `user_data` pointer.
pub(crate) struct CallbackData<P> {
    pub(crate) problem: P,
    pub(crate) n: usize,
    pub(crate) nroots: usize,
    /// A panic caught inside a callback, resumed once CVODE has returned.
    pub(crate) panic: Option<Box<dyn Any + Send>>,
    /// The latest callback failure during the current `CVode` call, with the callback's name
    /// and the time of the evaluation (NaN for the error weights, which have no time).
    pub(crate) callback_error: Option<(&'static str, f64, CallbackError)>,
}

impl<P> CallbackData<P> {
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
            Ok(Err(err)) => self.fail(what, t, err),
            Err(payload) => {
                self.panic = Some(payload);
                -1
            }
        }
    }

    fn fail(&mut self, what: &'static str, t: f64, err: CallbackError) -> c_int {
        let code = match err {
            CallbackError::Recoverable(_) => 1,
            CallbackError::Fatal(_) => -1,
        };
        self.callback_error = Some((what, t, err));
        code
    }
}

/// Owns the callback data behind a stable heap address that CVODE holds as `user_data`.
/// All access goes through the raw pointer, so CVODE's copy and ours never conflict.
pub(crate) struct DataBox<P>(NonNull<CallbackData<P>>);

impl<P> DataBox<P> {
    pub(crate) fn new(data: CallbackData<P>) -> Self {
        DataBox(NonNull::from(Box::leak(Box::new(data))))
    }
    pub(crate) fn ptr(&self) -> *mut c_void {
        self.0.as_ptr().cast()
    }
    pub(crate) fn get(&self) -> &CallbackData<P> {
        // SAFETY: the pointer came from Box::leak and is freed only in Drop; callbacks write
        // through it only inside `CVode`, which runs under `&mut self` of the solver, so no
        // callback runs while this shared borrow lives.
        unsafe { self.0.as_ref() }
    }
    pub(crate) fn get_mut(&mut self) -> &mut CallbackData<P> {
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

/// The callback data behind CVODE's `user_data`.
///
/// # Safety
/// `user_data` is the `CallbackData<P>` the solver registered, and the caller is a trampoline
/// running inside `CVode` (no other borrow of the data is alive).
unsafe fn data<'a, P>(user_data: *mut c_void) -> &'a mut CallbackData<P> {
    // SAFETY: per the contract.
    unsafe { &mut *user_data.cast::<CallbackData<P>>() }
}

/// A serial vector's `n` values.
///
/// # Safety
/// `v` is a live serial vector of length `n`, not written during the returned borrow.
unsafe fn values<'a>(v: sys::N_Vector, n: usize) -> &'a [f64] {
    // SAFETY: per the contract.
    unsafe { std::slice::from_raw_parts(sys::N_VGetArrayPointer(v), n) }
}

/// A serial vector's `n` values, writable.
///
/// # Safety
/// As for [`values`], and no other view of `v` is alive during the borrow.
unsafe fn values_mut<'a>(v: sys::N_Vector, n: usize) -> &'a mut [f64] {
    // SAFETY: per the contract.
    unsafe { std::slice::from_raw_parts_mut(sys::N_VGetArrayPointer(v), n) }
}

/// `CVRhsFn` for problem `P`.
pub(crate) unsafe extern "C" fn rhs<P: OdeSystem>(
    t: f64,
    y: sys::N_Vector,
    ydot: sys::N_Vector,
    user_data: *mut c_void,
) -> c_int {
    // SAFETY: CVODE passes our user data and distinct serial vectors of length n, valid for
    // the duration of this call.
    let (data, y, ydot) = unsafe {
        let data = data::<P>(user_data);
        let n = data.n;
        (data, values(y, n), values_mut(ydot, n))
    };
    let flag = data.call("right-hand side", t, |p| p.rhs(t, y, ydot));
    if flag == 0
        && let Some(i) = ydot.iter().position(|v| !v.is_finite())
    {
        // A non-finite derivative poisons every later step; ask for a smaller step, and let
        // CVODE give up with a clear flag if that does not help.
        let err =
            CallbackError::Recoverable(format!("non-finite derivative dy[{i}]/dt = {}", ydot[i]));
        return data.fail("right-hand side", t, err);
    }
    flag
}

/// `CVLsJacFn` for problem `P` with a dense matrix.
pub(crate) unsafe extern "C" fn dense_jacobian<P: OdeSystem>(
    t: f64,
    y: sys::N_Vector,
    fy: sys::N_Vector,
    jac: sys::SUNMatrix,
    user_data: *mut c_void,
    _tmp1: sys::N_Vector,
    _tmp2: sys::N_Vector,
    _tmp3: sys::N_Vector,
) -> c_int {
    // SAFETY: as in `rhs`; `jac` is the dense n-by-n matrix attached to the linear solver,
    // stored column-major with leading dimension n, valid for the duration of this call.
    let (data, y, fy, entries) = unsafe {
        let data = data::<P>(user_data);
        let n = data.n;
        let entries = std::slice::from_raw_parts_mut(sys::SUNDenseMatrix_Data(jac), n * n);
        (data, values(y, n), values(fy, n), entries)
    };
    let n = data.n;
    entries.fill(0.0);
    data.call("Jacobian", t, |p| {
        p.jacobian(t, y, fy, DMatrixViewMut::from_slice(entries, n, n))
    })
}

/// `CVLsJacFn` for problem `P` with a band matrix.
pub(crate) unsafe extern "C" fn band_jacobian<P: OdeSystem>(
    t: f64,
    y: sys::N_Vector,
    fy: sys::N_Vector,
    jac: sys::SUNMatrix,
    user_data: *mut c_void,
    _tmp1: sys::N_Vector,
    _tmp2: sys::N_Vector,
    _tmp3: sys::N_Vector,
) -> c_int {
    // SAFETY: as in `rhs`; `jac` is the band matrix attached to the linear solver, whose data
    // is n columns of `ldim` values each, valid for the duration of this call.
    let (data, y, fy, view) = unsafe {
        let data = data::<P>(user_data);
        let n = data.n;
        let width = |w: i64| usize::try_from(w).unwrap_or(usize::MAX);
        let (mu, ml, smu, ldim) = (
            width(sys::SUNBandMatrix_UpperBandwidth(jac)),
            width(sys::SUNBandMatrix_LowerBandwidth(jac)),
            width(sys::SUNBandMatrix_StoredUpperBandwidth(jac)),
            width(sys::SUNBandMatrix_LDim(jac)),
        );
        let storage = std::slice::from_raw_parts_mut(sys::SUNBandMatrix_Data(jac), n * ldim);
        let view =
            BandMatrixMut::with_storage(storage, n, mu, ml, smu).filter(|_| ldim == smu + ml + 1);
        (data, values(y, n), values(fy, n), view)
    };
    let Some(mut view) = view else {
        let err = CallbackError::Fatal("band matrix with an unexpected storage layout".into());
        return data.fail("Jacobian", t, err);
    };
    view.fill_zero();
    data.call("Jacobian", t, |p| p.band_jacobian(t, y, fy, view))
}

/// `CVRootFn` for problem `P`.
pub(crate) unsafe extern "C" fn roots<P: OdeSystem>(
    t: f64,
    y: sys::N_Vector,
    gout: *mut f64,
    user_data: *mut c_void,
) -> c_int {
    // SAFETY: as in `rhs`; `gout` has room for the `nroots` values registered with
    // CVodeRootInit, valid for the duration of this call.
    let (data, y, g) = unsafe {
        let data = data::<P>(user_data);
        let (n, nroots) = (data.n, data.nroots);
        (
            data,
            values(y, n),
            std::slice::from_raw_parts_mut(gout, nroots),
        )
    };
    data.call("root functions", t, |p| p.roots(t, y, g))
}

/// `CVEwtFn` for problem `P`. CVODE knows no recoverable failure here: any failure stops it.
pub(crate) unsafe extern "C" fn error_weights<P: ErrorWeights>(
    y: sys::N_Vector,
    ewt: sys::N_Vector,
    user_data: *mut c_void,
) -> c_int {
    // SAFETY: as in `rhs`; `y` and `ewt` are distinct serial vectors of length n.
    let (data, y, ewt) = unsafe {
        let data = data::<P>(user_data);
        let n = data.n;
        (data, values(y, n), values_mut(ewt, n))
    };
    // The weights have no time argument; the failure is reported at CVODE's time.
    let t = f64::NAN;
    let flag = data.call("error weights", t, |p| p.error_weights(y, ewt));
    if flag == 0
        && let Some(i) = ewt.iter().position(|w| !(w.is_finite() && *w > 0.0))
    {
        let err = CallbackError::Fatal(format!(
            "error weight ewt[{i}] = {} must be finite and > 0",
            ewt[i]
        ));
        return data.fail("error weights", t, err);
    }
    if flag == 0 { 0 } else { -1 }
}

/// `CVProjFn` for problem `P`.
pub(crate) unsafe extern "C" fn projection<P: Projection>(
    t: f64,
    ycur: sys::N_Vector,
    corr: sys::N_Vector,
    eps: f64,
    err: sys::N_Vector,
    user_data: *mut c_void,
) -> c_int {
    // SAFETY: as in `rhs`; `ycur`, `corr` and (when not NULL) `err` are distinct serial
    // vectors of length n.
    let (data, y, corr, err) = unsafe {
        let data = data::<P>(user_data);
        let n = data.n;
        let err = if err.is_null() {
            None
        } else {
            Some(values_mut(err, n))
        };
        (data, values(ycur, n), values_mut(corr, n), err)
    };
    data.call("projection", t, |p| p.project(t, y, corr, eps, err))
}
