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
    /// Quadrature counters, when the problem has quadratures.
    pub quadratures: Option<QuadratureStats>,
    /// Forward sensitivity counters, when sensitivities are on.
    pub sensitivities: Option<SensitivityStats>,
    /// The quadratures' sensitivity counters, when both are on.
    pub quadrature_sensitivities: Option<QuadratureStats>,
}

/// Counters of the quadratures (or of their sensitivities): `CVodeGetQuadStats`,
/// `CVodeGetQuadSensStats`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct QuadratureStats {
    /// Integrand evaluations (`nfQe`, `nfQSe`).
    pub rhs_evals: u64,
    /// Error-test failures caused by them (`netfQ`, `netfQS`).
    pub error_test_failures: u64,
}

/// Counters of the forward sensitivities: `CVodeGetSensStats` and the staggered
/// correctors' getters.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct SensitivityStats {
    /// Sensitivity right-hand-side evaluations, one per sensitivity (`nfSe`, "Sens fn
    /// evals").
    pub rhs_evals: u64,
    /// Right-hand-side evaluations of the difference quotients (`nfeS`, "Sens RHS fn
    /// evals").
    pub dq_rhs_evals: u64,
    /// Error-test failures caused by the sensitivities (`netfS`).
    pub error_test_failures: u64,
    /// Linear solver setups caused by them (`nsetupsS`).
    pub ls_setups: u64,
    /// The staggered correctors' iterations, convergence failures and step failures
    /// (`nniS`, `nnfS`, `ncfnS`); none for the simultaneous corrector.
    pub staggered: Option<(u64, u64, u64)>,
    /// The staggered-1 corrector's iterations, convergence failures and step failures per
    /// sensitivity.
    pub staggered1: Option<Vec<(u64, u64, u64)>>,
}

/// Which optional CVODES modules are on, so that only their getters are called.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Modules {
    pub(crate) projection: bool,
    pub(crate) quadratures: bool,
    /// The sensitivity method's `ism` and the number of sensitivities.
    pub(crate) sensitivities: Option<(c_int, usize)>,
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
        modules: Modules,
    ) -> CvodeStats {
        let projection = modules.projection;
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
        let quadratures = modules.quadratures.then(|| {
            let (mut nfqe, mut netfq) = (0, 0);
            // SAFETY: valid memory with quadratures; the getter only writes its outputs.
            unsafe { sys::CVodeGetQuadStats(m, &mut nfqe, &mut netfq) };
            QuadratureStats {
                rhs_evals: count(nfqe),
                error_test_failures: count(netfq),
            }
        });
        let sensitivities = modules
            .sensitivities
            .map(|(ism, ns)| read_sensitivity_stats(mem, ism, ns));
        let quadrature_sensitivities = (modules.quadratures && modules.sensitivities.is_some())
            .then(|| {
                let (mut nfqse, mut netfqs) = (0, 0);
                // SAFETY: valid memory with quadrature sensitivities; the getter only writes
                // its outputs.
                unsafe { sys::CVodeGetQuadSensStats(m, &mut nfqse, &mut netfqs) };
                QuadratureStats {
                    rhs_evals: count(nfqse),
                    error_test_failures: count(netfqs),
                }
            });
        CvodeStats {
            quadratures,
            sensitivities,
            quadrature_sensitivities,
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

/// The sensitivity counters of a solver with `ns` sensitivities corrected by method `ism`.
fn read_sensitivity_stats(mem: &CvodeMem, ism: c_int, ns: usize) -> SensitivityStats {
    let m = mem.as_raw();
    let (mut nfse, mut nfes, mut netfs, mut nsetups) = (0, 0, 0, 0);
    // SAFETY: valid memory with sensitivities; the getter only writes its outputs.
    unsafe { sys::CVodeGetSensStats(m, &mut nfse, &mut nfes, &mut netfs, &mut nsetups) };
    let staggered = (ism != sys::CV_SIMULTANEOUS).then(|| {
        let (mut nnis, mut nnfs, mut ncfns) = (0, 0, 0);
        // SAFETY: valid memory with a staggered corrector; the getters only write outputs.
        unsafe {
            sys::CVodeGetSensNonlinSolvStats(m, &mut nnis, &mut nnfs);
            sys::CVodeGetNumStepSensSolveFails(m, &mut ncfns);
        }
        (count(nnis), count(nnfs), count(ncfns))
    });
    let staggered1 = (ism == sys::CV_STAGGERED1).then(|| {
        let (mut iters, mut fails, mut step_fails) = (
            vec![0 as c_long; ns],
            vec![0 as c_long; ns],
            vec![0 as c_long; ns],
        );
        // SAFETY: valid memory with the staggered-1 corrector; each array has room for the
        // Ns counters the getter writes.
        unsafe {
            sys::CVodeGetStgrSensNumNonlinSolvIters(m, iters.as_mut_ptr());
            sys::CVodeGetStgrSensNumNonlinSolvConvFails(m, fails.as_mut_ptr());
            sys::CVodeGetNumStepStgrSensSolveFails(m, step_fails.as_mut_ptr());
        }
        (0..ns)
            .map(|k| (count(iters[k]), count(fails[k]), count(step_fails[k])))
            .collect()
    });
    SensitivityStats {
        rhs_evals: count(nfse),
        dq_rhs_evals: count(nfes),
        error_test_failures: count(netfs),
        ls_setups: count(nsetups),
        staggered,
        staggered1,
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
        let line = |f: &mut fmt::Formatter<'_>, label: &str, v: &dyn fmt::Display| {
            write!(f, "\n{label:<29}= {v}")
        };
        if let Some(q) = &self.quadratures {
            line(f, "Quad fn evals", &q.rhs_evals)?;
            line(f, "Quad error test fails", &q.error_test_failures)?;
        }
        if let Some(s) = &self.sensitivities {
            line(f, "Sens fn evals", &s.rhs_evals)?;
            line(f, "Sens RHS fn evals", &s.dq_rhs_evals)?;
            line(f, "Sens error test fails", &s.error_test_failures)?;
            if let Some((iters, fails, step_fails)) = s.staggered {
                line(f, "Sens NLS iters", &iters)?;
                line(f, "Sens NLS fails", &fails)?;
                line(f, "Sens NLS step fails", &step_fails)?;
            }
            if let Some(per) = &s.staggered1 {
                let join = |pick: fn(&(u64, u64, u64)) -> u64| {
                    per.iter()
                        .map(|c| pick(c).to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                line(f, "Sens stgr1 NLS iters", &join(|c| c.0))?;
                line(f, "Sens stgr1 NLS fails", &join(|c| c.1))?;
                line(f, "Sens stgr1 NLS step fails", &join(|c| c.2))?;
            }
            line(f, "Sens LS setups", &s.ls_setups)?;
        }
        if let Some(q) = &self.quadrature_sensitivities {
            line(f, "QuadSens fn evals", &q.rhs_evals)?;
            line(f, "QuadSens error test fails", &q.error_test_failures)?;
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
