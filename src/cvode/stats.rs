//! Every counter CVODE keeps, read through its `CVodeGet*` functions.

use std::fmt;
use std::os::raw::{c_int, c_long};

use sundials_sys as sys;

use super::config::{LinearSolverKind, NonlinearSolverKind};
use super::raw::{self, CvodeMem};

/// Workspace of a CVODE module, in the units CVODE reports: `real` words of `sunrealtype`
/// and `integer` words of `sunindextype` (`CVodeGetWorkSpace` and its linear-solver peers).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Workspace {
    /// Real words.
    pub real: u64,
    /// Integer words.
    pub integer: u64,
}

/// The linear solver the counters of [`CvodeStats`] come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum LinearSolverStats {
    /// No linear solver (fixed-point iteration).
    None,
    /// A matrix-based solver of CVODE's linear solver interface (dense or band).
    Matrix,
    /// CVODE's diagonal approximation (`CVDiag`).
    Diagonal,
}

/// All of CVODE's counters and step data since the last (re)initialisation, as
/// `CVodePrintAllStats` prints them (its table is this type's `Display`), plus the nonlinear
/// solver's step failures and the workspace sizes.
///
/// These are CVODE's own counts. [`crate::ode::Integrator::stats`] maps them into the shared
/// [`crate::ode::Stats`], adding the right-hand-side evaluations the wrapper makes itself
/// (for [`crate::ode::Integrator::derivative`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CvodeStats {
    /// CVODE's internal time `tn` (the end of the last step).
    pub current_time: f64,
    /// Internal steps (`nst`).
    pub steps: u64,
    /// Error-test failures (`netf`).
    pub error_test_failures: u64,
    /// Step attempts that failed because the nonlinear solver did not converge (`ncfn`,
    /// `CVodeGetNumStepSolveFails`; "NLS step fails").
    pub step_solve_failures: u64,
    /// Step size actually used on the first step (`h0u`).
    pub initial_step: f64,
    /// Last step size (`hu`).
    pub last_step: f64,
    /// Step size to try next.
    pub current_step: f64,
    /// Order of the last step (`qu`).
    pub last_order: u32,
    /// Order to try next.
    pub current_order: u32,
    /// Order reductions by BDF stability limit detection (`nor`).
    pub stab_lim_order_reductions: u64,
    /// Right-hand-side evaluations by the integrator (`nfe`).
    pub rhs_evals: u64,
    /// Nonlinear iterations (`nni`).
    pub nonlinear_iters: u64,
    /// Nonlinear convergence failures (`nnf`, "NLS fails").
    pub nonlinear_conv_failures: u64,
    /// Linear solver setups (`nsetups`).
    pub ls_setups: u64,
    /// Which linear solver's counters follow.
    pub linear_solver: LinearSolverStats,
    /// Jacobian evaluations (`nje`; matrix-based solvers).
    pub jac_evals: u64,
    /// Right-hand-side evaluations for difference-quotient Jacobians (`nfeDQ`; for the
    /// diagonal solver, its own evaluations).
    pub ls_rhs_evals: u64,
    /// Preconditioner setups (`npe`).
    pub prec_evals: u64,
    /// Preconditioner solves (`nps`).
    pub prec_solves: u64,
    /// Linear iterations (`nli`).
    pub lin_iters: u64,
    /// Linear convergence failures (`ncfl`).
    pub lin_conv_failures: u64,
    /// Jacobian-times-vector setups (`njtsetup`).
    pub jtimes_setups: u64,
    /// Jacobian-times-vector evaluations (`njtimes`).
    pub jtimes_evals: u64,
    /// Root-function evaluations (`nge`).
    pub root_evals: u64,
    /// Projection counters, when projection is enabled: (evaluations, failures).
    pub projection: Option<(u64, u64)>,
    /// Tolerance scale factor CVODE suggests after `CV_TOO_MUCH_ACC` (1 otherwise).
    pub tol_scale_factor: f64,
    /// CVODE's integrator workspace.
    pub workspace: Workspace,
    /// The linear solver's workspace (none for fixed-point iteration).
    pub linear_solver_workspace: Option<Workspace>,
}

fn count(v: c_long) -> u64 {
    v.max(0) as u64
}

impl CvodeStats {
    /// Read every counter. Only getters that apply to the attached solvers are called, so
    /// none fails (and none calls the error handler).
    pub(crate) fn read(
        mem: &CvodeMem,
        nonlinear: NonlinearSolverKind,
        linear: LinearSolverKind,
        projection: bool,
    ) -> CvodeStats {
        let m = mem.as_raw();
        let linear_solver = match (nonlinear, linear) {
            (NonlinearSolverKind::FixedPoint { .. }, _) => LinearSolverStats::None,
            (_, LinearSolverKind::Diagonal) => LinearSolverStats::Diagonal,
            _ => LinearSolverStats::Matrix,
        };
        let (mut nst, mut nfe, mut nsetups, mut netf) = (0, 0, 0, 0);
        let (mut qlast, mut qcur): (c_int, c_int) = (0, 0);
        let (mut h0, mut hlast, mut hcur, mut tcur) = (0.0, 0.0, 0.0, 0.0);
        let (mut nni, mut nnf, mut ncfn, mut nor, mut nge) = (0, 0, 0, 0, 0);
        let (mut lenrw, mut leniw, mut tolsf) = (0, 0, 1.0);
        let mut ls = [0 as c_long; 8];
        let (mut lenrw_ls, mut leniw_ls) = (0, 0);
        let (mut nproj, mut nprf) = (0, 0);
        // SAFETY: valid memory; every getter only writes its outputs, and each is one that
        // applies to the attached solvers (CVLS getters only with a matrix solver, CVDiag's
        // only with the diagonal one, projection's only with projection on).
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
            sys::CVodeGetNonlinSolvStats(m, &mut nni, &mut nnf);
            sys::CVodeGetNumStepSolveFails(m, &mut ncfn);
            sys::CVodeGetNumStabLimOrderReds(m, &mut nor);
            sys::CVodeGetNumGEvals(m, &mut nge);
            sys::CVodeGetWorkSpace(m, &mut lenrw, &mut leniw);
            sys::CVodeGetTolScaleFactor(m, &mut tolsf);
            match linear_solver {
                LinearSolverStats::Matrix => {
                    let [nje, nfeq, npe, nps, nli, ncfl, njts, njt] = &mut ls;
                    sys::CVodeGetNumJacEvals(m, nje);
                    sys::CVodeGetNumLinRhsEvals(m, nfeq);
                    sys::CVodeGetNumPrecEvals(m, npe);
                    sys::CVodeGetNumPrecSolves(m, nps);
                    sys::CVodeGetNumLinIters(m, nli);
                    sys::CVodeGetNumLinConvFails(m, ncfl);
                    sys::CVodeGetNumJTSetupEvals(m, njts);
                    sys::CVodeGetNumJtimesEvals(m, njt);
                    sys::CVodeGetLinWorkSpace(m, &mut lenrw_ls, &mut leniw_ls);
                }
                LinearSolverStats::Diagonal => {
                    raw::CVDiagGetNumRhsEvals(m, &mut ls[1]);
                    raw::CVDiagGetWorkSpace(m, &mut lenrw_ls, &mut leniw_ls);
                }
                LinearSolverStats::None => {}
            }
            if projection {
                sys::CVodeGetNumProjEvals(m, &mut nproj);
                sys::CVodeGetNumProjFails(m, &mut nprf);
            }
        }
        let [nje, nfeq, npe, nps, nli, ncfl, njts, njt] = ls.map(count);
        CvodeStats {
            current_time: tcur,
            steps: count(nst),
            error_test_failures: count(netf),
            step_solve_failures: count(ncfn),
            initial_step: h0,
            last_step: hlast,
            current_step: hcur,
            last_order: qlast.max(0) as u32,
            current_order: qcur.max(0) as u32,
            stab_lim_order_reductions: count(nor),
            rhs_evals: count(nfe),
            nonlinear_iters: count(nni),
            nonlinear_conv_failures: count(nnf),
            ls_setups: count(nsetups),
            linear_solver,
            jac_evals: nje,
            ls_rhs_evals: nfeq,
            prec_evals: npe,
            prec_solves: nps,
            lin_iters: nli,
            lin_conv_failures: ncfl,
            jtimes_setups: njts,
            jtimes_evals: njt,
            root_evals: count(nge),
            projection: projection.then_some((count(nproj), count(nprf))),
            tol_scale_factor: tolsf,
            workspace: Workspace {
                real: count(lenrw),
                integer: count(leniw),
            },
            linear_solver_workspace: (linear_solver != LinearSolverStats::None).then_some(
                Workspace {
                    real: count(lenrw_ls),
                    integer: count(leniw_ls),
                },
            ),
        }
    }
}

/// C's `%.16g`, as `CVodePrintAllStats` prints reals.
fn g16(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return if x.is_nan() {
            "nan".into()
        } else if x.is_infinite() {
            if x > 0.0 { "inf" } else { "-inf" }.into()
        } else {
            "0".into()
        };
    }
    const P: i32 = 16;
    let sci = format!("{:.*e}", (P - 1) as usize, x);
    let (mantissa, exponent) = sci.split_once('e').unwrap_or((&sci, "0"));
    let exponent: i32 = exponent.parse().unwrap_or(0);
    let strip = |s: &str| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s.to_string()
        }
    };
    if !(-4..P).contains(&exponent) {
        let sign = if exponent < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", strip(mantissa), exponent.abs())
    } else {
        let decimals = (P - 1 - exponent).max(0) as usize;
        strip(&format!("{x:.decimals$}"))
    }
}

impl fmt::Display for CvodeStats {
    /// `CVodePrintAllStats(…, SUN_OUTPUTFORMAT_TABLE)`'s table, line for line. The diagonal
    /// solver's only counter is shown as "LS RHS fn evals" (CVODE prints CVLS fields there,
    /// which do not apply).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let int = |f: &mut fmt::Formatter<'_>, label: &str, v: u64| writeln!(f, "{label:<29}= {v}");
        let real = |f: &mut fmt::Formatter<'_>, label: &str, v: f64| {
            writeln!(f, "{label:<29}= {}", g16(v))
        };
        real(f, "Current time", self.current_time)?;
        int(f, "Steps", self.steps)?;
        int(f, "Error test fails", self.error_test_failures)?;
        int(f, "NLS step fails", self.step_solve_failures)?;
        real(f, "Initial step size", self.initial_step)?;
        real(f, "Last step size", self.last_step)?;
        real(f, "Current step size", self.current_step)?;
        int(f, "Last method order", self.last_order.into())?;
        int(f, "Current method order", self.current_order.into())?;
        int(
            f,
            "Stab. lim. order reductions",
            self.stab_lim_order_reductions,
        )?;
        int(f, "RHS fn evals", self.rhs_evals)?;
        int(f, "NLS iters", self.nonlinear_iters)?;
        int(f, "NLS fails", self.nonlinear_conv_failures)?;
        let per = |a: u64, b: u64| a as f64 / b as f64;
        if self.steps > 0 {
            real(
                f,
                "NLS iters per step",
                per(self.nonlinear_iters, self.steps),
            )?;
        }
        int(f, "LS setups", self.ls_setups)?;
        match self.linear_solver {
            LinearSolverStats::Matrix => {
                int(f, "Jac fn evals", self.jac_evals)?;
                int(f, "LS RHS fn evals", self.ls_rhs_evals)?;
                int(f, "Prec setup evals", self.prec_evals)?;
                int(f, "Prec solves", self.prec_solves)?;
                int(f, "LS iters", self.lin_iters)?;
                int(f, "LS fails", self.lin_conv_failures)?;
                int(f, "Jac-times setups", self.jtimes_setups)?;
                int(f, "Jac-times evals", self.jtimes_evals)?;
                if self.nonlinear_iters > 0 {
                    let nni = self.nonlinear_iters;
                    real(f, "LS iters per NLS iter", per(self.lin_iters, nni))?;
                    real(f, "Jac evals per NLS iter", per(self.jac_evals, nni))?;
                    real(f, "Prec evals per NLS iter", per(self.prec_evals, nni))?;
                }
            }
            LinearSolverStats::Diagonal => int(f, "LS RHS fn evals", self.ls_rhs_evals)?,
            LinearSolverStats::None => {}
        }
        write!(f, "{:<29}= {}", "Root fn evals", self.root_evals)?;
        if let Some((evals, fails)) = self.projection {
            write!(f, "\n{:<29}= {evals}", "Projection fn evals")?;
            write!(f, "\n{:<29}= {fails}", "Projection fails")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::g16;

    #[test]
    fn reals_print_as_c_percent_16g() {
        // Values and their printf("%.16g") text.
        for (x, c) in [
            (41154661313.59952, "41154661313.59952"),
            (8.236259832589498e-14, "8.236259832589498e-14"),
            (1.385608856088561, "1.385608856088561"),
            (0.01464713715046605, "0.01464713715046605"),
            (0.0, "0"),
            (1.0, "1"),
            (1e16, "1e+16"),
            (1e15, "1000000000000000"),
            (-2.5e-5, "-2.5e-05"),
        ] {
            assert_eq!(g16(x), c, "{x:e}");
        }
    }
}
