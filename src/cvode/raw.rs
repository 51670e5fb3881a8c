//! Owning handles for the SUNDIALS objects CVODE needs. Each wraps its pointer the moment it
//! is created, so an early return cannot leak it, and frees it in `Drop`.
//!
//! Everything here is private to [`crate::cvode`]; the public API never shows a raw pointer.

use std::ffi::{CStr, c_void};
use std::ptr::{self, NonNull};

use sundials_sys as sys;

use crate::ode::{BackendFailure, SolverError};

// `CVodeGetReturnFlagName` returns a string allocated with C `malloc`.
unsafe extern "C" {
    fn free(ptr: *mut c_void);
}

/// The name of a CVODE return flag, e.g. `CV_TOO_MUCH_WORK`.
pub(crate) fn flag_name(flag: i32) -> String {
    // SAFETY: CVodeGetReturnFlagName accepts any flag value and returns either NULL or a
    // NUL-terminated string from malloc, which we copy and then free exactly once.
    unsafe {
        let name = sys::CVodeGetReturnFlagName(flag as std::os::raw::c_long);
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
pub(crate) struct Context(NonNull<sys::_SUNContext>);

impl Context {
    pub(crate) fn new() -> Result<Self, SolverError> {
        let mut ctx: sys::SUNContext = ptr::null_mut();
        // SAFETY: SUNContext_Create writes a new context into `ctx` or returns an error; the
        // communicator is null for SUNDIALS 6 built without MPI (sundials-sys' comm_no_mpi).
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
    raw: NonNull<sys::_generic_N_Vector>,
    len: usize,
}

impl NVector {
    pub(crate) fn new(len: usize, ctx: &Context) -> Result<Self, SolverError> {
        let n =
            i64::try_from(len).map_err(|_| SolverError::invalid("dimension", len, "too large"))?;
        // SAFETY: N_VNew_Serial allocates a vector of n doubles owned by the returned object.
        let raw = unsafe { sys::N_VNew_Serial(n, ctx.as_raw()) };
        let raw = NonNull::new(raw).ok_or_else(|| allocation_failure("N_VNew_Serial"))?;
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

/// A dense `SUNMatrix`.
pub(crate) struct DenseMatrix(NonNull<sys::_generic_SUNMatrix>);

impl DenseMatrix {
    pub(crate) fn new(n: usize, ctx: &Context) -> Result<Self, SolverError> {
        let n = n as i64;
        // SAFETY: SUNDenseMatrix allocates an n-by-n matrix or returns NULL.
        let raw = unsafe { sys::SUNDenseMatrix(n, n, ctx.as_raw()) };
        NonNull::new(raw)
            .map(DenseMatrix)
            .ok_or_else(|| allocation_failure("SUNDenseMatrix"))
    }

    pub(crate) fn as_raw(&self) -> sys::SUNMatrix {
        self.0.as_ptr()
    }
}

impl Drop for DenseMatrix {
    fn drop(&mut self) {
        // SAFETY: created by SUNDenseMatrix, destroyed once, after the linear solver and the
        // CVODE memory that refer to it.
        unsafe { sys::SUNMatDestroy(self.as_raw()) };
    }
}

/// A dense direct `SUNLinearSolver`.
pub(crate) struct LinearSolver(NonNull<sys::_generic_SUNLinearSolver>);

impl LinearSolver {
    pub(crate) fn dense(
        template: &NVector,
        matrix: &DenseMatrix,
        ctx: &Context,
    ) -> Result<Self, SolverError> {
        // SAFETY: the template vector and matrix are valid; the solver keeps no reference to
        // the template and is freed before the matrix.
        let raw = unsafe { sys::SUNLinSol_Dense(template.as_raw(), matrix.as_raw(), ctx.as_raw()) };
        NonNull::new(raw)
            .map(LinearSolver)
            .ok_or_else(|| allocation_failure("SUNLinSol_Dense"))
    }

    pub(crate) fn as_raw(&self) -> sys::SUNLinearSolver {
        self.0.as_ptr()
    }
}

impl Drop for LinearSolver {
    fn drop(&mut self) {
        // SAFETY: created by SUNLinSol_Dense, freed once, after the CVODE memory.
        unsafe { sys::SUNLinSolFree(self.as_raw()) };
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
