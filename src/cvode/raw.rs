//! Owning handles for the SUNDIALS objects CVODE needs. Each wraps its pointer the moment it
//! is created, so an early return cannot leak it, and frees it in `Drop`.
//!
//! Everything here is private to [`crate::cvode`]; the public API never shows a raw pointer.

use std::ffi::{CStr, c_void};
use std::os::raw::{c_int, c_long};
use std::ptr::{self, NonNull};

use sundials_sys as sys;

use crate::ode::{BackendFailure, SolverError};

// `CVodeGetReturnFlagName` returns a string allocated with C `malloc`.
unsafe extern "C" {
    fn free(ptr: *mut c_void);
}

// CVODES' diagonal linear solver: `cvodes/cvodes_diag.h` is not among the headers sundials-sys
// binds, so its four functions are declared here (identical in SUNDIALS 6 and 7).
unsafe extern "C" {
    pub(crate) fn CVDiag(cvode_mem: *mut c_void) -> c_int;
    pub(crate) fn CVDiagGetWorkSpace(
        cvode_mem: *mut c_void,
        lenrw: *mut c_long,
        leniw: *mut c_long,
    ) -> c_int;
    pub(crate) fn CVDiagGetNumRhsEvals(cvode_mem: *mut c_void, nfe: *mut c_long) -> c_int;
}

/// The struct behind one of SUNDIALS' handle typedefs (`SUNContext` is `*mut SUNContext_` on
/// SUNDIALS 7 but `*mut _SUNContext` on 6), so the owners below name no version's spelling.
pub(crate) trait Handle {
    type Target;
}
impl<T> Handle for *mut T {
    type Target = T;
}
type Pointee<H> = <H as Handle>::Target;

/// The name of a CVODE return flag, e.g. `CV_TOO_MUCH_WORK`.
pub(crate) fn flag_name(flag: i32) -> String {
    // SAFETY: CVodeGetReturnFlagName accepts any flag value and returns either NULL or a
    // NUL-terminated string from malloc, which we copy and then free exactly once.
    unsafe {
        let name = sys::CVodeGetReturnFlagName(flag as c_long);
        if name.is_null() {
            return format!("flag {flag}");
        }
        let owned = CStr::from_ptr(name).to_string_lossy().into_owned();
        free(name.cast());
        owned
    }
}

/// A failure of a call that returned NULL instead of an object.
pub(crate) fn allocation_failure(function: &'static str) -> SolverError {
    SolverError::Backend(BackendFailure {
        backend: "cvode",
        function,
        flag: sys::CV_MEM_FAIL,
        flag_name: "CV_MEM_FAIL".into(),
        t: f64::NAN,
        message: "allocation returned NULL".into(),
    })
}

/// A `SUNContext`: every other SUNDIALS object belongs to one and must be freed before it.
pub(crate) struct Context(NonNull<Pointee<sys::SUNContext>>);

impl Context {
    pub(crate) fn new() -> Result<Self, SolverError> {
        let mut ctx: sys::SUNContext = ptr::null_mut();
        // SAFETY: SUNContext_Create writes a new context into `ctx` or returns an error. The
        // communicator is sundials-sys' "no MPI" value for the version bound: NULL on
        // SUNDIALS 6, SUN_COMM_NULL on 7 (where the call returns a SUNErrCode, 0 on success).
        let flag = unsafe { sys::SUNContext_Create(sys::comm_no_mpi(), &mut ctx) };
        match NonNull::new(ctx) {
            Some(ctx) if flag == 0 => Ok(Context(ctx)),
            Some(ctx) => {
                drop(Context(ctx));
                Err(allocation_failure("SUNContext_Create"))
            }
            None => Err(allocation_failure("SUNContext_Create")),
        }
    }

    pub(crate) fn as_raw(&self) -> sys::SUNContext {
        self.0.as_ptr()
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        let mut ctx = self.0.as_ptr();
        // SAFETY: the context was created by SUNContext_Create and every object that used it
        // has been dropped before (field order in `Cvode`).
        unsafe { sys::SUNContext_Free(&mut ctx) };
    }
}

/// A serial `N_Vector` of `len` doubles, owning its data.
pub(crate) struct NVector {
    raw: NonNull<Pointee<sys::N_Vector>>,
    len: usize,
}

impl NVector {
    pub(crate) fn new(len: usize, ctx: &Context) -> Result<Self, SolverError> {
        let n = index(len)?;
        // SAFETY: N_VNew_Serial allocates a vector of n doubles owned by the returned object.
        let raw = unsafe { sys::N_VNew_Serial(n, ctx.as_raw()) };
        let raw = NonNull::new(raw).ok_or_else(|| allocation_failure("N_VNew_Serial"))?;
        // The fused operations (one pass over the data for a linear combination, where
        // SUNDIALS' fallback makes one call per term) go to every clone CVODE makes of it.
        // SAFETY: a live serial vector; the call only sets entries of its operations table.
        unsafe { sys::N_VEnableFusedOps_Serial(raw.as_ptr(), 1) };
        Ok(NVector { raw, len })
    }

    pub(crate) fn from_slice(values: &[f64], ctx: &Context) -> Result<Self, SolverError> {
        let mut v = NVector::new(values.len(), ctx)?;
        v.as_mut_slice().copy_from_slice(values);
        Ok(v)
    }

    pub(crate) fn as_raw(&self) -> sys::N_Vector {
        self.raw.as_ptr()
    }

    pub(crate) fn as_slice(&self) -> &[f64] {
        // SAFETY: a serial vector's data pointer refers to `len` contiguous doubles owned by
        // this vector; the shared borrow of self prevents concurrent mutation from Rust, and
        // CVODE only writes it during calls that take `&mut self` on the owner.
        unsafe { std::slice::from_raw_parts(sys::N_VGetArrayPointer(self.as_raw()), self.len) }
    }

    pub(crate) fn as_mut_slice(&mut self) -> &mut [f64] {
        // SAFETY: as in `as_slice`, with exclusive access through `&mut self`.
        unsafe { std::slice::from_raw_parts_mut(sys::N_VGetArrayPointer(self.as_raw()), self.len) }
    }
}

impl Drop for NVector {
    fn drop(&mut self) {
        // SAFETY: created by N_VNew_Serial, destroyed once.
        unsafe { sys::N_VDestroy(self.as_raw()) };
    }
}

/// `count` serial vectors of `len` doubles each (`N_VCloneVectorArray`), owning them: the
/// sensitivities' arrays CVODES takes as `N_Vector *`.
pub(crate) struct NVectorArray {
    raw: NonNull<sys::N_Vector>,
    count: c_int,
    len: usize,
}

impl NVectorArray {
    /// `count` (≥ 1) vectors shaped like `template`, zeroed.
    pub(crate) fn new(count: usize, template: &NVector) -> Result<Self, SolverError> {
        let count = c_int::try_from(count)
            .ok()
            .filter(|c| *c > 0)
            .ok_or_else(|| {
                SolverError::invalid("vector array", count, "needs 1..=2^31-1 vectors")
            })?;
        // SAFETY: the template is a live serial vector; N_VCloneVectorArray returns `count`
        // new vectors of its length, or NULL (freeing what it made) on failure.
        let raw = unsafe { sys::N_VCloneVectorArray(count, template.as_raw()) };
        let raw = NonNull::new(raw).ok_or_else(|| allocation_failure("N_VCloneVectorArray"))?;
        let mut array = NVectorArray {
            raw,
            count,
            len: template.len,
        };
        for k in 0..array.count() {
            array.vector_mut(k).fill(0.0);
        }
        Ok(array)
    }

    pub(crate) fn count(&self) -> usize {
        self.count as usize
    }

    pub(crate) fn as_raw(&self) -> *mut sys::N_Vector {
        self.raw.as_ptr()
    }

    /// Vector `k` (< count).
    pub(crate) fn vector(&self, k: usize) -> &[f64] {
        assert!(k < self.count(), "vector {k} of {}", self.count);
        // SAFETY: `k` is in range, so the entry is a live serial vector of `len` doubles
        // owned by this array; the shared borrow of self prevents mutation from Rust, and
        // CVODES writes the vectors only during calls that take `&mut` of the owner.
        unsafe {
            let v = *self.raw.as_ptr().add(k);
            std::slice::from_raw_parts(sys::N_VGetArrayPointer(v), self.len)
        }
    }

    /// Vector `k` (< count), writable.
    pub(crate) fn vector_mut(&mut self, k: usize) -> &mut [f64] {
        assert!(k < self.count(), "vector {k} of {}", self.count);
        // SAFETY: as in `vector`, with exclusive access through `&mut self`.
        unsafe {
            let v = *self.raw.as_ptr().add(k);
            std::slice::from_raw_parts_mut(sys::N_VGetArrayPointer(v), self.len)
        }
    }
}

impl Drop for NVectorArray {
    fn drop(&mut self) {
        // SAFETY: created by N_VCloneVectorArray with `count` vectors, destroyed once (each
        // vector and the array), after the CVODE memory that copied from it.
        unsafe { sys::N_VDestroyVectorArray(self.raw.as_ptr(), self.count) };
    }
}

/// An array of doubles at a stable address that C code may read and write: the parameter
/// array CVODES perturbs for its difference quotients. Rust reads it only through the raw
/// pointer ([`super::callbacks::sync_parameters`]), never while C runs.
pub(crate) struct ParameterArray(NonNull<[f64]>);

impl ParameterArray {
    pub(crate) fn new(values: &[f64]) -> Self {
        ParameterArray(NonNull::from(Box::leak(values.to_vec().into_boxed_slice())))
    }

    pub(crate) fn as_ptr(&self) -> NonNull<f64> {
        self.0.cast()
    }
}

impl Drop for ParameterArray {
    fn drop(&mut self) {
        // SAFETY: allocated by Box::leak in `new`, freed once, after the CVODE memory that
        // points at it (field order in `Cvode`).
        drop(unsafe { Box::from_raw(self.0.as_ptr()) });
    }
}

/// A length or bandwidth as SUNDIALS' `sunindextype` (i64, checked by build.rs).
fn index(value: usize) -> Result<i64, SolverError> {
    i64::try_from(value).map_err(|_| SolverError::invalid("dimension", value, "too large"))
}

/// A `SUNMatrix`: dense, or band with the storage LU factorisation needs.
pub(crate) struct Matrix(NonNull<Pointee<sys::SUNMatrix>>);

impl Matrix {
    pub(crate) fn dense(n: usize, ctx: &Context) -> Result<Self, SolverError> {
        let n = index(n)?;
        // SAFETY: SUNDenseMatrix allocates an n-by-n matrix or returns NULL.
        let raw = unsafe { sys::SUNDenseMatrix(n, n, ctx.as_raw()) };
        NonNull::new(raw)
            .map(Matrix)
            .ok_or_else(|| allocation_failure("SUNDenseMatrix"))
    }

    /// An n-by-n band matrix with `upper` super- and `lower` sub-diagonals; SUNDIALS stores
    /// `min(n - 1, upper + lower)` rows above the diagonal for the band LU's fill-in.
    pub(crate) fn band(
        n: usize,
        upper: usize,
        lower: usize,
        ctx: &Context,
    ) -> Result<Self, SolverError> {
        let (n, mu, ml) = (index(n)?, index(upper)?, index(lower)?);
        // SAFETY: SUNBandMatrix allocates the band matrix or returns NULL.
        let raw = unsafe { sys::SUNBandMatrix(n, mu, ml, ctx.as_raw()) };
        NonNull::new(raw)
            .map(Matrix)
            .ok_or_else(|| allocation_failure("SUNBandMatrix"))
    }

    pub(crate) fn as_raw(&self) -> sys::SUNMatrix {
        self.0.as_ptr()
    }
}

impl Drop for Matrix {
    fn drop(&mut self) {
        // SAFETY: created by SUNDenseMatrix or SUNBandMatrix, destroyed once, after the linear
        // solver and the CVODE memory that refer to it.
        unsafe { sys::SUNMatDestroy(self.as_raw()) };
    }
}

/// A direct `SUNLinearSolver` (dense or band LU).
pub(crate) struct LinearSolver(NonNull<Pointee<sys::SUNLinearSolver>>);

impl LinearSolver {
    pub(crate) fn dense(
        template: &NVector,
        matrix: &Matrix,
        ctx: &Context,
    ) -> Result<Self, SolverError> {
        // SAFETY: the template vector and dense matrix are valid; the solver keeps no
        // reference to the template and is freed before the matrix.
        let raw = unsafe { sys::SUNLinSol_Dense(template.as_raw(), matrix.as_raw(), ctx.as_raw()) };
        NonNull::new(raw)
            .map(LinearSolver)
            .ok_or_else(|| allocation_failure("SUNLinSol_Dense"))
    }

    pub(crate) fn band(
        template: &NVector,
        matrix: &Matrix,
        ctx: &Context,
    ) -> Result<Self, SolverError> {
        // SAFETY: as in `dense`, with a band matrix (SUNLinSol_Band checks its storage).
        let raw = unsafe { sys::SUNLinSol_Band(template.as_raw(), matrix.as_raw(), ctx.as_raw()) };
        NonNull::new(raw)
            .map(LinearSolver)
            .ok_or_else(|| allocation_failure("SUNLinSol_Band"))
    }

    pub(crate) fn as_raw(&self) -> sys::SUNLinearSolver {
        self.0.as_ptr()
    }
}

impl Drop for LinearSolver {
    fn drop(&mut self) {
        // SAFETY: created by SUNLinSol_Dense or SUNLinSol_Band, freed once, after the CVODE
        // memory.
        unsafe { sys::SUNLinSolFree(self.as_raw()) };
    }
}

/// A `SUNNonlinearSolver` attached by the wrapper (CVODE frees only the Newton solver it
/// creates itself).
pub(crate) struct NonlinearSolver(NonNull<Pointee<sys::SUNNonlinearSolver>>);

impl NonlinearSolver {
    /// Fixed-point (functional) iteration with `m` Anderson acceleration vectors (0: none).
    pub(crate) fn fixed_point(
        template: &NVector,
        m: usize,
        ctx: &Context,
    ) -> Result<Self, SolverError> {
        let m = c_int::try_from(m)
            .map_err(|_| SolverError::invalid("acceleration vectors", m, "too many"))?;
        // SAFETY: the template is a valid serial vector; the solver clones it and keeps no
        // reference to it.
        let raw = unsafe { sys::SUNNonlinSol_FixedPoint(template.as_raw(), m, ctx.as_raw()) };
        NonNull::new(raw)
            .map(NonlinearSolver)
            .ok_or_else(|| allocation_failure("SUNNonlinSol_FixedPoint"))
    }

    pub(crate) fn as_raw(&self) -> sys::SUNNonlinearSolver {
        self.0.as_ptr()
    }
}

impl Drop for NonlinearSolver {
    fn drop(&mut self) {
        // SAFETY: created by SUNNonlinSol_FixedPoint, freed once, after the CVODE memory that
        // uses it.
        unsafe { sys::SUNNonlinSolFree(self.as_raw()) };
    }
}

/// The CVODE integrator memory.
pub(crate) struct CvodeMem(NonNull<c_void>);

impl CvodeMem {
    pub(crate) fn new(lmm: i32, ctx: &Context) -> Result<Self, SolverError> {
        // SAFETY: CVodeCreate allocates solver memory or returns NULL.
        let raw = unsafe { sys::CVodeCreate(lmm, ctx.as_raw()) };
        NonNull::new(raw)
            .map(CvodeMem)
            .ok_or_else(|| allocation_failure("CVodeCreate"))
    }

    pub(crate) fn as_raw(&self) -> *mut c_void {
        self.0.as_ptr()
    }
}

impl Drop for CvodeMem {
    fn drop(&mut self) {
        let mut mem = self.as_raw();
        // SAFETY: created by CVodeCreate and freed once; CVodeFree calls no user callback.
        unsafe { sys::CVodeFree(&mut mem) };
    }
}
