//! Everything that differs between SUNDIALS 6 and 7, in one place: where CVODE's error and
//! warning messages go, and how a stop time is disarmed. `build.rs` emits `sundials_major`;
//! the assertions below check it against the headers sundials-sys actually bound.
//!
//! Messages never reach stderr or stdout on either version. They land in an [`Inbox`], a heap
//! allocation of its own (not inside the callback data, so a handler that fires while a caller
//! holds `&problem` cannot alias it), which the solver drains after each C call.
//!
//! - SUNDIALS 6: `CVodeSetErrHandlerFn` receives errors and warnings alike.
//! - SUNDIALS 7: errors go to the context's error-handler stack; the default handler (which
//!   logs to stderr) is cleared and ours pushed. Warnings do not go through it: CVODE queues
//!   them on the context's `SUNLogger`, whose default writes them to *stdout*. The solver gives
//!   the context a logger of its own whose message hook files warnings into the inbox (see
//!   [`Messages`]).

use std::ffi::{CStr, c_void};
use std::os::raw::{c_char, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::ptr::NonNull;

use sundials_sys as sys;

use super::raw::{Context, CvodeMem};
use crate::ode::SolverError;

#[cfg(sundials_major = "6")]
const _: () = assert!(
    sys::SUNDIALS_VERSION_MAJOR == 6,
    "build.rs found SUNDIALS 6 headers, but sundials-sys bound another version"
);
#[cfg(sundials_major = "7")]
const _: () = assert!(
    sys::SUNDIALS_VERSION_MAJOR == 7,
    "build.rs chose SUNDIALS 7, but sundials-sys bound another version"
);

/// SUNDIALS' version as bound at compile time: (major, minor, patch).
pub const SUNDIALS_VERSION: (u32, u32, u32) = (
    sys::SUNDIALS_VERSION_MAJOR,
    sys::SUNDIALS_VERSION_MINOR,
    sys::SUNDIALS_VERSION_PATCH,
);

/// Warnings kept per solver; CVODE repeats some (t + h = t) up to `mxhnil` times per call.
pub(crate) const MAX_WARNINGS: usize = 32;

/// What CVODE said since the solver last looked.
#[derive(Default)]
pub(crate) struct Inbox {
    /// The latest error message, "function: text".
    pub(crate) message: String,
    /// Warnings, "function: text", at most [`MAX_WARNINGS`].
    pub(crate) warnings: Vec<String>,
}

impl Inbox {
    fn file(&mut self, is_warning: bool, function: String, text: String) {
        let line = format!("{function}: {text}");
        if !is_warning {
            self.message = line;
        } else if self.warnings.len() < MAX_WARNINGS {
            self.warnings.push(line);
        }
    }
}

/// A C string from SUNDIALS, or "" for NULL.
///
/// # Safety
/// `p` is NULL or a NUL-terminated string valid for the duration of the call.
unsafe fn text(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        // SAFETY: non-null per the contract, NUL-terminated and alive during the handler.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }
}

/// File a message into the inbox behind `inbox`.
///
/// # Safety
/// `inbox` is the `Inbox` allocation of a live [`Messages`], and no Rust reference into it
/// exists (Rust touches it only in [`Messages::take`], never during a C call).
unsafe fn file_message(inbox: *mut c_void, is_warning: bool, function: String, text: String) {
    // SAFETY: the handlers run inside C calls, some of which the solver makes through `&self`
    // (the getters of `stats`, `CVodeGetDky`) while a caller may hold `&problem`: that is why
    // the inbox is an allocation of its own. This `&mut` covers the inbox alone, never the
    // callback data with the problem, and no other reference to the inbox exists meanwhile
    // (per the contract).
    let inbox = unsafe { &mut *inbox.cast::<Inbox>() };
    inbox.file(is_warning, function, text);
}

/// `CVErrHandlerFn` (SUNDIALS 6): errors and warnings into the inbox.
#[cfg(sundials_major = "6")]
unsafe extern "C" fn error_handler(
    error_code: c_int,
    _module: *const c_char,
    function: *const c_char,
    msg: *mut c_char,
    inbox: *mut c_void,
) {
    // A panic (allocation failure) must not unwind into C.
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: CVODE passes NUL-terminated strings or NULL; `inbox` is the pointer registered
        // with CVodeSetErrHandlerFn, a live Inbox that Rust does not borrow during C calls.
        unsafe {
            let (function, text) = (text(function), text(msg));
            file_message(inbox, error_code == sys::CV_WARNING, function, text);
        }
    }));
}

/// `SUNErrHandlerFn` (SUNDIALS 7): errors into the inbox.
#[cfg(sundials_major = "7")]
unsafe extern "C" fn error_handler(
    _line: c_int,
    function: *const c_char,
    _file: *const c_char,
    msg: *const c_char,
    err_code: sys::SUNErrCode,
    inbox: *mut c_void,
    _ctx: sys::SUNContext,
) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: as in SUNDIALS 6's handler; `inbox` is the pointer given to
        // SUNContext_PushErrHandler. A NULL message means "the code's standard text".
        unsafe {
            let function = text(function);
            let mut message = text(msg);
            if message.is_empty() {
                message = text(sys::SUNGetErrMsg(err_code));
            }
            file_message(inbox, false, function, message);
        }
    }));
}

/// The message channels of one solver: the inbox and, on SUNDIALS 7, the logger that feeds it.
/// Created before the context and dropped after it (field order in `Cvode`).
pub(crate) struct Messages {
    // Drop order: the logger refers to the inbox.
    #[cfg(sundials_major = "7")]
    logger: Option<logger::Logger>,
    inbox: NonNull<Inbox>,
}

impl Messages {
    pub(crate) fn new() -> Self {
        Messages {
            #[cfg(sundials_major = "7")]
            logger: None,
            inbox: NonNull::from(Box::leak(Box::default())),
        }
    }

    fn inbox_ptr(&self) -> *mut c_void {
        self.inbox.as_ptr().cast()
    }

    /// Route the context's errors and warnings here (SUNDIALS 7; nothing to do on 6).
    #[cfg_attr(sundials_major = "6", allow(clippy::unnecessary_wraps))]
    pub(crate) fn attach_to_context(&mut self, ctx: &Context) -> Result<(), SolverError> {
        #[cfg(sundials_major = "7")]
        {
            let c = ctx.as_raw();
            // SAFETY: a live context. Clearing frees the default handler (which logs to
            // stderr); ours gets the inbox, which outlives the context (field order in `Cvode`).
            let flag = unsafe {
                let cleared = sys::SUNContext_ClearErrHandlers(c);
                if cleared == 0 {
                    sys::SUNContext_PushErrHandler(c, Some(error_handler), self.inbox_ptr())
                } else {
                    cleared
                }
            };
            if flag != 0 {
                return Err(context_failure("SUNContext_PushErrHandler", flag));
            }
            let logger = logger::Logger::new(self.inbox_ptr())?;
            // SAFETY: both live; the context does not take ownership of the logger, which is
            // destroyed after the context (field order here and in `Cvode`).
            let flag = unsafe { sys::SUNContext_SetLogger(c, logger.as_raw()) };
            if flag != 0 {
                return Err(context_failure("SUNContext_SetLogger", flag));
            }
            self.logger = Some(logger);
        }
        #[cfg(sundials_major = "6")]
        let _ = ctx;
        Ok(())
    }

    /// Route CVODE's messages here (SUNDIALS 6; nothing to do on 7). Returns the C flag.
    pub(crate) fn attach_to_memory(&self, mem: &CvodeMem) -> c_int {
        #[cfg(sundials_major = "6")]
        {
            // SAFETY: valid memory; the inbox outlives it (field order in `Cvode`).
            unsafe {
                sys::CVodeSetErrHandlerFn(mem.as_raw(), Some(error_handler), self.inbox_ptr())
            }
        }
        #[cfg(sundials_major = "7")]
        {
            let _ = mem;
            0
        }
    }

    /// The latest error message and the warnings since the last call, emptying the inbox.
    /// Call only between C calls.
    pub(crate) fn take(&mut self) -> Inbox {
        // SAFETY: `&mut self` and no C call in progress: nothing else accesses the inbox now.
        std::mem::take(unsafe { self.inbox.as_mut() })
    }
}

impl Drop for Messages {
    fn drop(&mut self) {
        #[cfg(sundials_major = "7")]
        drop(self.logger.take());
        // SAFETY: allocated by Box::leak in `new`, freed once; the context and logger that
        // pointed at it are gone (the logger just above, the context before `Messages`).
        drop(unsafe { Box::from_raw(self.inbox.as_ptr()) });
    }
}

#[cfg(sundials_major = "7")]
fn context_failure(function: &'static str, flag: c_int) -> SolverError {
    SolverError::Backend(crate::ode::BackendFailure {
        backend: "cvode",
        function,
        flag,
        // SAFETY: SUNGetErrMsg returns a static string for any code.
        flag_name: unsafe { text(sys::SUNGetErrMsg(flag)) },
        t: f64::NAN,
        message: String::new(),
    })
}

/// Disarm a stop time set with `CVodeSetStopTime`. Returns the C flag.
///
/// SUNDIALS 7 has `CVodeClearStopTime`. 6.4 does not: there the stop time moves to +∞, which
/// every test CVODE makes against it (`(tstop − tn)·h`, `|tn − tstop|`, `tn + h − tstop`)
/// then passes as if none were set, for forward integration, the only direction the wrapper
/// takes.
pub(crate) fn clear_stop_time(mem: &CvodeMem) -> c_int {
    #[cfg(sundials_major = "7")]
    {
        // SAFETY: valid memory.
        unsafe { sys::CVodeClearStopTime(mem.as_raw()) }
    }
    #[cfg(sundials_major = "6")]
    {
        // SAFETY: valid memory; +∞ is never behind tn.
        unsafe { sys::CVodeSetStopTime(mem.as_raw(), f64::INFINITY) }
    }
}

/// SUNDIALS 7's logger, with CVODE's warnings routed into the inbox.
///
/// `SUNLogger` has no public API for a custom sink, but its struct carries a `content` pointer
/// and an overridable `queuemsg` operation for exactly that ("content for custom
/// implementations", `sundials_logger_impl.h`). The layout below mirrors that struct, which
/// is the same in every release from 7.0.0 to 7.5.0. It is checked field by field on a freshly
/// created logger before anything is written; if the check fails (a later layout), the logger
/// instead writes to the null device: warnings are then lost, but still never printed.
#[cfg(sundials_major = "7")]
mod logger {
    use super::*;

    /// `struct SUNLogger_` of SUNDIALS 7 (`src/sundials/sundials_logger_impl.h`).
    #[repr(C)]
    struct Layout {
        comm: sys::SUNComm,
        output_rank: c_int,
        debug_fp: *mut c_void,
        warning_fp: *mut c_void,
        info_fp: *mut c_void,
        error_fp: *mut c_void,
        filenames: *mut c_void,
        format: *const c_char,
        content: *mut c_void,
        queuemsg: Option<QueueMsg>,
        flush: Option<unsafe extern "C" fn(sys::SUNLogger, sys::SUNLogLevel) -> sys::SUNErrCode>,
        destroy: Option<unsafe extern "C" fn(*mut sys::SUNLogger) -> sys::SUNErrCode>,
    }

    /// `queuemsg`'s type. The last argument is a C `va_list`, which every supported ABI passes
    /// as one pointer-sized value (x86-64 SysV: pointer to the array; AArch64: a 32-byte
    /// struct passed by reference; Apple and Windows: `char *`). It is never read: CVODE
    /// formats its warnings before queueing them, with no arguments left.
    type QueueMsg = unsafe extern "C" fn(
        sys::SUNLogger,
        sys::SUNLogLevel,
        *const c_char,
        *const c_char,
        *const c_char,
        *mut c_void,
    ) -> sys::SUNErrCode;

    /// An output rank no default would have, to find the field.
    const PROBE_RANK: c_int = 0x5eed;

    pub(super) struct Logger(NonNull<sys::SUNLogger_>);

    impl Logger {
        pub(super) fn new(inbox: *mut c_void) -> Result<Self, SolverError> {
            let mut raw: sys::SUNLogger = std::ptr::null_mut();
            // SAFETY: SUNLogger_Create writes a new logger or returns an error.
            let flag = unsafe { sys::SUNLogger_Create(sys::SUN_COMM_NULL, PROBE_RANK, &mut raw) };
            let Some(ptr) = NonNull::new(raw) else {
                return Err(context_failure("SUNLogger_Create", flag));
            };
            let logger = Logger(ptr);
            if flag != 0 {
                return Err(context_failure("SUNLogger_Create", flag));
            }
            if logger.layout_matches() {
                let layout = ptr.as_ptr().cast::<Layout>();
                // SAFETY: the checks just made confirm the struct has this layout; the
                // logger is ours alone, and the inbox outlives it (`Messages`' drop order).
                unsafe {
                    (*layout).content = inbox;
                    (*layout).queuemsg = Some(queue_message);
                }
            } else {
                let null_device = if cfg!(windows) { c"NUL" } else { c"/dev/null" };
                // SAFETY: a live logger and a NUL-terminated path; SUNDIALS opens the file and
                // closes it when the logger is destroyed.
                unsafe {
                    sys::SUNLogger_SetWarningFilename(raw, null_device.as_ptr());
                    sys::SUNLogger_SetErrorFilename(raw, null_device.as_ptr());
                }
            }
            Ok(logger)
        }

        /// Whether the struct behind the handle has [`Layout`]: the field values a new
        /// logger has (SUNLogger_Create sets every one we check).
        fn layout_matches(&self) -> bool {
            let mut rank = 0;
            // SAFETY: a live logger; the getter only reads it.
            let flag = unsafe { sys::SUNLogger_GetOutputRank(self.as_raw(), &mut rank) };
            if flag != 0 || rank != PROBE_RANK {
                return false;
            }
            // SAFETY: SUNLogger_Create malloc'd at least the 7.1 struct: every field up to
            // `output_rank` is known to be there (the getter agrees on its value); reading the
            // rest as plain words only compares them, nothing is dereferenced.
            let l = unsafe { &*self.0.as_ptr().cast::<Layout>() };
            l.output_rank == PROBE_RANK
                && l.debug_fp.is_null()
                && l.info_fp.is_null()
                && !l.warning_fp.is_null()
                && !l.error_fp.is_null()
                && l.warning_fp != l.error_fp
                && !l.filenames.is_null()
                && l.content.is_null()
                && l.queuemsg.is_none()
                && l.flush.is_none()
                && l.destroy.is_none()
        }

        pub(super) fn as_raw(&self) -> sys::SUNLogger {
            self.0.as_ptr()
        }
    }

    impl Drop for Logger {
        fn drop(&mut self) {
            let mut raw = self.as_raw();
            // SAFETY: created by SUNLogger_Create, destroyed once, after the context that used
            // it; with `destroy` unset SUNDIALS frees it with its default routine.
            unsafe { sys::SUNLogger_Destroy(&mut raw) };
        }
    }

    /// The logger's `queuemsg`: warnings into the inbox, everything else dropped (errors come
    /// through the error handler; info and debug only exist in SUNDIALS built for logging).
    unsafe extern "C" fn queue_message(
        logger: sys::SUNLogger,
        level: sys::SUNLogLevel,
        _scope: *const c_char,
        label: *const c_char,
        msg: *const c_char,
        _args: *mut c_void,
    ) -> sys::SUNErrCode {
        let _ = catch_unwind(AssertUnwindSafe(|| {
            if level != sys::SUNLogLevel_SUN_LOGLEVEL_WARNING {
                return;
            }
            // SAFETY: `logger` is ours (the hook is only installed on it), with the checked
            // layout and `content` = the inbox; the strings are NUL-terminated or NULL.
            unsafe {
                let inbox = (*logger.cast::<Layout>()).content;
                file_message(inbox, true, text(label), text(msg));
            }
        }));
        0
    }
}
