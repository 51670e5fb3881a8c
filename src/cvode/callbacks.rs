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

use crate::ode::{BandMatrixMut, CallbackError, CallbackResult, OdeSystem, ParametricSystem};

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
    /// Number of quadratures.
    pub(crate) nq: usize,
    pub(crate) nroots: usize,
    /// The forward sensitivities' parameters, when they are on.
    pub(crate) sens: Option<SensitivityData<P>>,
    /// A panic caught inside a callback, resumed once CVODE has returned.
    pub(crate) panic: Option<Box<dyn Any + Send>>,
    /// The latest callback failure during the current `CVode` call, with the callback's name
    /// and the time of the evaluation (NaN for the error weights, which have no time).
    pub(crate) callback_error: Option<(&'static str, f64, CallbackError)>,
}

impl<P> CallbackData<P> {
    /// Give the problem the parameter values CVODES perturbs, if it does (see
    /// [`sync_parameters`]). 0, or the failure's CVODE code.
    pub(crate) fn sync(&mut self, t: f64) -> c_int {
        match &self.sens {
            Some(sens) if sens.p.is_some() => {
                let sync = sens.sync;
                sync(self, t)
            }
            _ => 0,
        }
    }

    /// Run a user callback, catching panics and mapping its result to CVODE's convention
    /// (0 success, > 0 recoverable, < 0 fatal).
    pub(crate) fn call(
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

/// What the sensitivity trampolines need: which parameter each sensitivity is for, and for
/// difference quotients the parameter array CVODES perturbs.
pub(crate) struct SensitivityData<P> {
    /// The problem's parameter index of each sensitivity (CVODES' `plist`).
    pub(crate) parameters: Vec<usize>,
    /// The array CVODES perturbs for its difference quotients (`CVodeSetSensParams`' `p`,
    /// owned by the solver, one value per parameter of the problem), when it takes any.
    pub(crate) p: Option<NonNull<f64>>,
    /// The values the problem was last given, one per parameter of the problem.
    pub(crate) given: Vec<f64>,
    /// Hands the problem the array's values when they differ from `given`; `P`'s own
    /// instance of [`sync_parameters`], chosen where `P: ParametricSystem` is known.
    pub(crate) sync: fn(&mut CallbackData<P>, f64) -> c_int,
    /// What the quadrature sensitivities' difference quotients need (see
    /// [`quadrature_sensitivity_dq`]): the CVODE memory (for the error weights), the states'
    /// rtol, each sensitivity's `pbar`, and centered or forward differences.
    pub(crate) dq: Option<QuadratureDq>,
}

/// The settings of [`quadrature_sensitivity_dq`].
pub(crate) struct QuadratureDq {
    pub(crate) mem: *mut c_void,
    pub(crate) rtol: f64,
    pub(crate) pbar: Vec<f64>,
    pub(crate) centered: bool,
}

/// Hand the problem the parameter values CVODES' difference quotients set, when they changed
/// since the last call. 0, or the failure's CVODE code.
pub(crate) fn sync_parameters<P: ParametricSystem>(data: &mut CallbackData<P>, t: f64) -> c_int {
    let Some(sens) = &mut data.sens else {
        return 0;
    };
    let Some(p) = sens.p else {
        return 0;
    };
    let mut changed = false;
    for (i, given) in sens.given.iter_mut().enumerate() {
        // SAFETY: `p` points to `given.len()` doubles owned by the solver for as long as the
        // CVODE memory lives; CVODES writes them only between callbacks, never while this
        // runs, and no Rust reference to them exists.
        let value = unsafe { p.as_ptr().add(i).read() };
        if value.to_bits() != given.to_bits() {
            *given = value;
            changed = true;
        }
    }
    if !changed {
        return 0;
    }
    let values = sens.given.clone();
    data.call("parameters", t, |p| p.set_parameters(&values))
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
    finite_or_recoverable(data, flag, "right-hand side", t, "derivative dy", ydot)
}

/// `CVQuadRhsFn` for problem `P`: the quadratures' integrands.
pub(crate) unsafe extern "C" fn quadrature_rhs<P: OdeSystem>(
    t: f64,
    y: sys::N_Vector,
    yq_dot: sys::N_Vector,
    user_data: *mut c_void,
) -> c_int {
    // SAFETY: CVODES passes our user data, the states (length n) and the quadratures'
    // derivative (length nq), distinct vectors valid for the duration of this call.
    let (data, y, dq) = unsafe {
        let data = data::<P>(user_data);
        let (n, nq) = (data.n, data.nq);
        (data, values(y, n), values_mut(yq_dot, nq))
    };
    let flag = data.call("quadrature integrands", t, |p| p.quadrature_rhs(t, y, dq));
    finite_or_recoverable(data, flag, "quadrature integrands", t, "dQ", dq)
}

/// A non-finite derivative poisons every later step: ask for a smaller step, and let CVODE
/// give up with a clear flag if that does not help.
fn finite_or_recoverable<P>(
    data: &mut CallbackData<P>,
    flag: c_int,
    what: &'static str,
    t: f64,
    name: &str,
    out: &[f64],
) -> c_int {
    if flag == 0
        && let Some(i) = out.iter().position(|v| !v.is_finite())
    {
        let err = CallbackError::Recoverable(format!("non-finite {name}[{i}]/dt = {}", out[i]));
        return data.fail(what, t, err);
    }
    flag
}

/// `CVRhsFn` for problem `P` with sensitivities by difference quotients: the parameter
/// values CVODES perturbs go to the problem first.
pub(crate) unsafe extern "C" fn rhs_synced<P: ParametricSystem>(
    t: f64,
    y: sys::N_Vector,
    ydot: sys::N_Vector,
    user_data: *mut c_void,
) -> c_int {
    {
        // SAFETY: as in `rhs`; this borrow ends before `rhs` takes its own.
        let data = unsafe { data::<P>(user_data) };
        let flag = data.sync(t);
        if flag != 0 {
            return flag;
        }
    }
    // SAFETY: the same arguments CVODE passed us.
    unsafe { rhs::<P>(t, y, ydot, user_data) }
}

/// `CVQuadRhsFn` for problem `P` with sensitivities by difference quotients.
pub(crate) unsafe extern "C" fn quadrature_rhs_synced<P: ParametricSystem>(
    t: f64,
    y: sys::N_Vector,
    yq_dot: sys::N_Vector,
    user_data: *mut c_void,
) -> c_int {
    {
        // SAFETY: as in `quadrature_rhs`; this borrow ends before it takes its own.
        let data = unsafe { data::<P>(user_data) };
        let flag = data.sync(t);
        if flag != 0 {
            return flag;
        }
    }
    // SAFETY: the same arguments CVODES passed us.
    unsafe { quadrature_rhs::<P>(t, y, yq_dot, user_data) }
}

/// `CVSensRhs1Fn` for problem `P`: the right-hand side of sensitivity `i_s`.
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe extern "C" fn sensitivity_rhs<P: ParametricSystem>(
    _ns: c_int,
    t: f64,
    y: sys::N_Vector,
    ydot: sys::N_Vector,
    i_s: c_int,
    ys: sys::N_Vector,
    ys_dot: sys::N_Vector,
    user_data: *mut c_void,
    _tmp1: sys::N_Vector,
    _tmp2: sys::N_Vector,
) -> c_int {
    // SAFETY: CVODES passes our user data, the states, f there, sensitivity `i_s` and its
    // derivative: distinct serial vectors of length n, valid for the duration of this call.
    let (data, y, fy, s, ds) = unsafe {
        let data = data::<P>(user_data);
        let n = data.n;
        (
            data,
            values(y, n),
            values(ydot, n),
            values(ys, n),
            values_mut(ys_dot, n),
        )
    };
    let Some(j) = parameter_of(data, i_s) else {
        let err = CallbackError::Fatal(format!("no sensitivity {i_s}"));
        return data.fail("sensitivity right-hand side", t, err);
    };
    let flag = data.call("sensitivity right-hand side", t, |p| {
        p.sensitivity_rhs(t, y, fy, j, s, ds)
    });
    finite_or_recoverable(data, flag, "sensitivity right-hand side", t, "ds", ds)
}

/// `CVQuadSensRhsFn` for problem `P`: the quadratures' sensitivity integrands, every
/// sensitivity at once.
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe extern "C" fn quadrature_sensitivity_rhs<P: ParametricSystem>(
    ns: c_int,
    t: f64,
    y: sys::N_Vector,
    ys: *mut sys::N_Vector,
    yq_dot: sys::N_Vector,
    yqs_dot: *mut sys::N_Vector,
    user_data: *mut c_void,
    _tmp: sys::N_Vector,
    _tmp_q: sys::N_Vector,
) -> c_int {
    // SAFETY: CVODES passes our user data, the states (length n), g there (length nq), and
    // arrays of `ns` sensitivities (length n) and their quadratures' derivatives (length
    // nq), all distinct and valid for the duration of this call.
    let (data, y, gy) = unsafe {
        let data = data::<P>(user_data);
        let (n, nq) = (data.n, data.nq);
        (data, values(y, n), values(yq_dot, nq))
    };
    let (n, nq) = (data.n, data.nq);
    for i_s in 0..ns.max(0) {
        let Some(j) = parameter_of(data, i_s) else {
            let err = CallbackError::Fatal(format!("no sensitivity {i_s}"));
            return data.fail("quadrature sensitivity integrands", t, err);
        };
        // SAFETY: `i_s < ns`, so both array entries are live vectors (see above).
        let (s, dsq) = unsafe {
            (
                values(*ys.add(i_s as usize), n),
                values_mut(*yqs_dot.add(i_s as usize), nq),
            )
        };
        let flag = data.call("quadrature sensitivity integrands", t, |p| {
            p.quadrature_sensitivity_rhs(t, y, gy, j, s, dsq)
        });
        let flag = finite_or_recoverable(
            data,
            flag,
            "quadrature sensitivity integrands",
            t,
            "dsQ",
            dsq,
        );
        if flag != 0 {
            return flag;
        }
    }
    0
}

/// `CVQuadSensRhsFn` for problem `P` by difference quotients of the quadratures' integrands
/// along each sensitivity: `(g(y + Δ s_j, p + Δ e_j) − g(y − Δ s_j, p − Δ e_j)) / 2Δ` (or the
/// forward difference), with CVODES' own increment `Δ = min(pbar_j √max(rtol, ε),
/// 1 / max(‖s_j‖_WRMS, 1 / (pbar_j √max(rtol, ε))))` — CVODES' `cvQuadSensRhs1InternalDQ`
/// computed here, because CVODES 6.4.1 and 7.1.1 cannot use their own: `cvQuadSensNls` calls
/// it with the user data where it expects the CVODE memory, and crashes.
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe extern "C" fn quadrature_sensitivity_dq<P: ParametricSystem>(
    ns: c_int,
    t: f64,
    y: sys::N_Vector,
    ys: *mut sys::N_Vector,
    yq_dot: sys::N_Vector,
    yqs_dot: *mut sys::N_Vector,
    user_data: *mut c_void,
    tmp: sys::N_Vector,
    tmp_q: sys::N_Vector,
) -> c_int {
    // SAFETY: as in `quadrature_sensitivity_rhs`; `tmp` (length n) and `tmp_q` (length nq)
    // are CVODES' work vectors, distinct from the others, ours for the duration of the call.
    let (data, y, gy, g_minus) = unsafe {
        let data = data::<P>(user_data);
        let (n, nq) = (data.n, data.nq);
        (
            data,
            values(y, n),
            values(yq_dot, nq),
            values_mut(tmp_q, nq),
        )
    };
    let (n, nq) = (data.n, data.nq);
    let Some(sens) = &data.sens else {
        return data.fail(
            "quadrature sensitivity integrands",
            t,
            CallbackError::Fatal("no sensitivities".into()),
        );
    };
    let Some(dq) = &sens.dq else {
        return data.fail(
            "quadrature sensitivity integrands",
            t,
            CallbackError::Fatal("no difference-quotient settings".into()),
        );
    };
    let (mem, rtol, centered) = (dq.mem, dq.rtol, dq.centered);
    let pbar = dq.pbar.clone();
    let nominal = sens.given.clone();
    let parameters = sens.parameters.clone();
    let delta = rtol.max(f64::EPSILON).sqrt();
    for i_s in 0..(ns.max(0) as usize).min(parameters.len()) {
        // SAFETY: `i_s < ns`, so both array entries are live vectors (see above).
        let (s, dsq) = unsafe { (values(*ys.add(i_s), n), values_mut(*yqs_dot.add(i_s), nq)) };
        // The error weights into `tmp` first; it then holds the perturbed state.
        // SAFETY: valid CVODE memory (the solver's, alive while it calls us) and a serial
        // vector of length n that no Rust reference points into yet; the getter copies
        // CVODES' weights and calls no callback.
        unsafe { sys::CVodeGetErrWeights(mem, tmp) };
        // SAFETY: `tmp` is ours for this call (see above), and this is its only view.
        let work = unsafe { values_mut(tmp, n) };
        let norm = (s
            .iter()
            .zip(work.iter())
            .map(|(a, w)| (a * w) * (a * w))
            .sum::<f64>()
            / n as f64)
            .sqrt();
        let (j, pb) = (parameters[i_s], pbar[i_s]);
        let delta_p = pb * delta;
        let delta_y = pb / (norm * pb).max(1.0 / delta);
        let step = delta_p.min(delta_y);
        let mut p = nominal.clone();
        let mut evaluate = |data: &mut CallbackData<P>, h: f64, out: &mut [f64]| {
            for (w, (yk, sk)) in work.iter_mut().zip(y.iter().zip(s)) {
                *w = yk + h * sk;
            }
            p[j] = nominal[j] + h;
            let y_h: &[f64] = work;
            let flag = data.call("quadrature sensitivity integrands", t, |prob| {
                prob.set_parameters(&p)?;
                prob.quadrature_rhs(t, y_h, out)
            });
            finite_or_recoverable(
                data,
                flag,
                "quadrature sensitivity integrands",
                t,
                "dQ",
                out,
            )
        };
        let flag = if centered {
            let flag = evaluate(data, step, dsq);
            if flag != 0 {
                flag
            } else {
                evaluate(data, -step, g_minus)
            }
        } else {
            evaluate(data, step, dsq)
        };
        let restored = data.call("parameters", t, |prob| prob.set_parameters(&nominal));
        if flag != 0 {
            return flag;
        }
        if restored != 0 {
            return restored;
        }
        if centered {
            for (d, m) in dsq.iter_mut().zip(g_minus.iter()) {
                *d = (*d - m) / (2.0 * step);
            }
        } else {
            for (d, g) in dsq.iter_mut().zip(gy) {
                *d = (*d - g) / step;
            }
        }
    }
    0
}

/// The problem's parameter behind sensitivity `i_s`.
fn parameter_of<P>(data: &CallbackData<P>, i_s: c_int) -> Option<usize> {
    let sens = data.sens.as_ref()?;
    usize::try_from(i_s)
        .ok()
        .and_then(|i| sens.parameters.get(i).copied())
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
