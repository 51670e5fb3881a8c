//! The seed drive in plain C (`c/ev_seed.c`), for benchmarking evsim's CVODE path against.

/// Totals of one C run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CRun {
    /// Final state (same layout as `evsim::model`).
    pub state: [f64; 9],
    /// Internal steps, summed over restarts.
    pub steps: i64,
    /// RHS evaluations, summed over restarts.
    pub rhs_evals: i64,
    /// Samples recorded (grid, boundaries, events).
    pub samples: i64,
    /// Root returns (band-edge events).
    pub events: i64,
}

#[cfg(has_sundials)]
unsafe extern "C" {
    fn evsim_c_seed_drive(
        rtol: f64,
        output_step: f64,
        final_state: *mut f64,
        counts: *mut std::os::raw::c_long,
    ) -> i32;
}

/// Run the seed drive in C at `rtol` (atol = rtol), sampling every `output_step` seconds.
/// `None` if a SUNDIALS call failed.
#[cfg(has_sundials)]
// `c_long` is 32 bits on some platforms, 64 here: the conversions are not useless everywhere.
#[allow(clippy::useless_conversion)]
pub fn seed_drive(rtol: f64, output_step: f64) -> Option<CRun> {
    let mut run = CRun::default();
    let mut counts: [std::os::raw::c_long; 4] = [0; 4];
    // SAFETY: the C function writes 9 doubles and 4 longs into the buffers given, frees all it
    // allocates before returning, and calls back into nothing of Rust's.
    let flag = unsafe {
        evsim_c_seed_drive(
            rtol,
            output_step,
            run.state.as_mut_ptr(),
            counts.as_mut_ptr(),
        )
    };
    (run.steps, run.rhs_evals, run.samples, run.events) = (
        counts[0].into(),
        counts[1].into(),
        counts[2].into(),
        counts[3].into(),
    );
    (flag == 0).then_some(run)
}

/// Without the C baseline (no SUNDIALS headers, or evsim on its vendored SUNDIALS): `None`.
#[cfg(not(has_sundials))]
pub fn seed_drive(_rtol: f64, _output_step: f64) -> Option<CRun> {
    None
}

/// Whether the C baseline was built (system SUNDIALS headers present, evsim not vendored).
pub const AVAILABLE: bool = cfg!(has_sundials);
