//! Counters of an integration.

use std::fmt;

/// Counters of an integration, summed over restarts by [`Stats::accumulate`].
///
/// Counters a backend does not have stay zero (RK45 has no Jacobian; CVODE has no stiffness
/// test).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Stats {
    /// Internal steps taken (accepted).
    pub steps: u64,
    /// Step attempts rejected by the error test.
    pub error_test_failures: u64,
    /// Right-hand-side evaluations by the integrator.
    pub rhs_evals: u64,
    /// Right-hand-side evaluations for difference-quotient Jacobians (CVODE).
    pub ls_rhs_evals: u64,
    /// Jacobian evaluations (CVODE).
    pub jac_evals: u64,
    /// Linear-solver setups (CVODE).
    pub ls_setups: u64,
    /// Nonlinear (Newton) iterations (CVODE).
    pub nonlinear_iters: u64,
    /// Nonlinear convergence failures (CVODE).
    pub nonlinear_conv_failures: u64,
    /// Root-function evaluations.
    pub root_evals: u64,
    /// Step attempts, accepted or not (RK45; Hairer's `NSTEP`).
    pub attempted_steps: u64,
    /// Restarts (re-initialisations) after discontinuities.
    pub restarts: u64,
    /// First step size of the latest start.
    pub initial_step: f64,
    /// Last step size taken.
    pub last_step: f64,
    /// Step size to try next.
    pub current_step: f64,
    /// Method order of the last step (5 for RK45).
    pub last_order: u32,
    /// Method order to try next.
    pub current_order: u32,
    /// Times at which the DOPRI5 stiffness test fired (RK45 only).
    pub stiffness_detected_at: Vec<f64>,
}

impl Stats {
    /// Add the counters of a later integration piece (after a restart) to these.
    pub fn accumulate(&mut self, later: &Stats) {
        // The first step size of the whole run is the first piece's.
        if self.steps == 0 {
            self.initial_step = later.initial_step;
        }
        self.steps += later.steps;
        self.error_test_failures += later.error_test_failures;
        self.rhs_evals += later.rhs_evals;
        self.ls_rhs_evals += later.ls_rhs_evals;
        self.jac_evals += later.jac_evals;
        self.ls_setups += later.ls_setups;
        self.nonlinear_iters += later.nonlinear_iters;
        self.nonlinear_conv_failures += later.nonlinear_conv_failures;
        self.root_evals += later.root_evals;
        self.attempted_steps += later.attempted_steps;
        self.restarts += later.restarts;
        self.last_step = later.last_step;
        self.current_step = later.current_step;
        self.last_order = later.last_order;
        self.current_order = later.current_order;
        self.stiffness_detected_at
            .extend_from_slice(&later.stiffness_detected_at);
    }
}

impl fmt::Display for Stats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "Steps                        = {}", self.steps)?;
        writeln!(
            f,
            "Error test fails             = {}",
            self.error_test_failures
        )?;
        writeln!(f, "RHS fn evals                 = {}", self.rhs_evals)?;
        writeln!(f, "LS RHS fn evals              = {}", self.ls_rhs_evals)?;
        writeln!(f, "Jac fn evals                 = {}", self.jac_evals)?;
        writeln!(f, "LS setups                    = {}", self.ls_setups)?;
        writeln!(f, "NLS iters                    = {}", self.nonlinear_iters)?;
        writeln!(
            f,
            "NLS fails                    = {}",
            self.nonlinear_conv_failures
        )?;
        writeln!(f, "Root fn evals                = {}", self.root_evals)?;
        if self.attempted_steps > 0 {
            writeln!(f, "Attempted steps              = {}", self.attempted_steps)?;
        }
        writeln!(f, "Restarts                     = {}", self.restarts)?;
        writeln!(f, "Initial step size            = {:e}", self.initial_step)?;
        writeln!(f, "Last step size               = {:e}", self.last_step)?;
        writeln!(f, "Current step size            = {:e}", self.current_step)?;
        writeln!(f, "Last method order            = {}", self.last_order)?;
        write!(f, "Current method order         = {}", self.current_order)?;
        if !self.stiffness_detected_at.is_empty() {
            write!(
                f,
                "\nStiffness detected at t      = {:?}",
                self.stiffness_detected_at
            )?;
        }
        Ok(())
    }
}
