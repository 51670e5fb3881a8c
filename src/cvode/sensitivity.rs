//! Forward sensitivity analysis on CVODES: `CVodeSensInit1` (simultaneous, staggered or
//! staggered-1 corrector), the problem's sensitivity right-hand side or CVODES' difference
//! quotients, `CVodeSetSensParams` with `pbar`, the sensitivities' error control and
//! tolerances, and the same for the quadratures (`CVodeQuadSensInit`).
//!
//! A [`Cvode::with_sensitivities`] solver integrates `s_j = ∂y/∂p_j` for the chosen
//! parameters of a [`ParametricSystem`] beside the solution. It answers
//! [`Integrator::sensitivity_output`], so the driver hands the sensitivities to every observer
//! through the views it already builds. At a restart ([`Integrator::reinit`]) the
//! sensitivities carry over unchanged (`CVodeSensReInit`, `CVodeQuadSensReInit`); that is
//! right where the state and the right-hand side are continuous across the restart or the
//! restart's time does not depend on the parameters. Elsewhere
//! [`Cvode::reinit_with_sensitivities`] takes the jumped values.
//!
//! With difference quotients CVODES perturbs the parameters in an array of its own (`p`);
//! the right-hand-side trampolines compare it with the values the problem last got and hand
//! over any change through [`ParametricSystem::set_parameters`] before evaluating, and the
//! solver hands back the nominal values after every `CVode` call, so the problem the caller
//! reads always has them.

use std::cell::UnsafeCell;
use std::os::raw::c_int;

use sundials_sys as sys;

use super::callbacks::{self, QuadratureDq, SensitivityData};
use super::raw::{CvodeMem, NVectorArray, ParameterArray};
use super::{Cvode, CvodeConfig, NonlinearSolverKind, Trampolines};
use crate::ode::{OdeSystem, ParametricSystem, SolverError};

pub use crate::ode::SensitivityOutput;

/// How CVODES corrects the sensitivities in each step (`CVodeSensInit1`'s `ism`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SensitivityMethod {
    /// `CV_SIMULTANEOUS`: states and sensitivities in one nonlinear system.
    #[default]
    Simultaneous,
    /// `CV_STAGGERED`: the states first, then all sensitivities together.
    Staggered,
    /// `CV_STAGGERED1`: the states first, then each sensitivity on its own.
    Staggered1,
}

impl SensitivityMethod {
    fn code(self) -> c_int {
        match self {
            SensitivityMethod::Simultaneous => sys::CV_SIMULTANEOUS,
            SensitivityMethod::Staggered => sys::CV_STAGGERED,
            SensitivityMethod::Staggered1 => sys::CV_STAGGERED1,
        }
    }
}

/// Where the sensitivities' right-hand sides come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SensitivityRhs {
    /// The problem's ([`ParametricSystem::sensitivity_rhs`] and
    /// [`ParametricSystem::quadrature_sensitivity_rhs`]), difference quotients for either
    /// the problem lacks.
    #[default]
    Analytic,
    /// CVODES' difference quotients of `f` (and `g`) in the states and the parameters.
    DifferenceQuotient,
}

/// CVODES' difference quotients (`CVodeSetSensDQMethod`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DifferenceQuotients {
    /// Centered (`CV_CENTERED`, the default) or forward (`CV_FORWARD`) differences.
    pub centered: bool,
    /// `DQrhomax`: above this ratio of the state and parameter increments the two are
    /// perturbed separately; 0 (the default) never separates them.
    pub rho_max: f64,
}

/// Tolerances of the sensitivities (or of the quadratures' sensitivities).
#[derive(Debug, Clone, PartialEq, Default)]
pub enum SensitivityTolerances {
    /// Estimated by CVODES from the solution's tolerances and the parameter scales `pbar`
    /// (`CVodeSensEEtolerances`: rtol, and atol / pbar_j).
    #[default]
    Estimated,
    /// A relative tolerance and one absolute tolerance per sensitivity
    /// (`CVodeSensSStolerances`).
    Scalar {
        /// Relative tolerance.
        rtol: f64,
        /// One absolute tolerance per sensitivity.
        atol: Vec<f64>,
    },
    /// A relative tolerance and one absolute tolerance per sensitivity and component
    /// (`CVodeSensSVtolerances`).
    Vector {
        /// Relative tolerance.
        rtol: f64,
        /// Per sensitivity, one absolute tolerance per component.
        atol: Vec<Vec<f64>>,
    },
}

impl SensitivityTolerances {
    fn validate(&self, what: &str, ns: usize, len: usize) -> Result<(), SolverError> {
        let rtol_ok = |r: f64| r.is_finite() && (0.0..1.0).contains(&r);
        let atol_ok = |a: &f64| a.is_finite() && *a >= 0.0;
        match self {
            SensitivityTolerances::Estimated => Ok(()),
            SensitivityTolerances::Scalar { rtol, atol } => {
                if !rtol_ok(*rtol) {
                    return Err(SolverError::invalid(
                        format!("{what} rtol"),
                        rtol,
                        "must lie in [0, 1)",
                    ));
                }
                if atol.len() != ns || !atol.iter().all(atol_ok) {
                    return Err(SolverError::invalid(
                        format!("{what} atol"),
                        format!("{atol:?}"),
                        format!("needs {ns} finite values >= 0, one per sensitivity"),
                    ));
                }
                Ok(())
            }
            SensitivityTolerances::Vector { rtol, atol } => {
                if !rtol_ok(*rtol) {
                    return Err(SolverError::invalid(
                        format!("{what} rtol"),
                        rtol,
                        "must lie in [0, 1)",
                    ));
                }
                if atol.len() != ns
                    || atol
                        .iter()
                        .any(|v| v.len() != len || !v.iter().all(atol_ok))
                {
                    return Err(SolverError::invalid(
                        format!("{what} atol"),
                        format!("{} rows", atol.len()),
                        format!("needs {ns} rows of {len} finite values >= 0"),
                    ));
                }
                Ok(())
            }
        }
    }
}

/// What [`Cvode::with_sensitivities`] computes and how.
#[derive(Debug, Clone, PartialEq)]
pub struct SensitivityConfig {
    /// The problem's parameters whose sensitivities are integrated (CVODES' `plist`):
    /// distinct indices below [`ParametricSystem::num_parameters`], at least one.
    pub parameters: Vec<usize>,
    /// The corrector.
    pub method: SensitivityMethod,
    /// The problem's sensitivity right-hand sides or difference quotients.
    pub rhs: SensitivityRhs,
    /// How difference quotients are taken, where they are.
    pub difference_quotients: DifferenceQuotients,
    /// Scale `pbar_j` of each parameter chosen (for the estimated tolerances and the
    /// difference quotients' increments); `None`: `|p_j|` (1 where `p_j = 0`).
    pub scales: Option<Vec<f64>>,
    /// The states' sensitivities' tolerances.
    pub tolerances: SensitivityTolerances,
    /// The quadratures' sensitivities' tolerances.
    pub quadrature_tolerances: SensitivityTolerances,
    /// The sensitivities in the error test (`CVodeSetSensErrCon`); the quadratures'
    /// sensitivities then too, wherever their quadratures are in it
    /// (`CVodeSetQuadSensErrCon`).
    pub error_control: bool,
    /// `s_j(t0)`, row after row (states, then quadratures); `None`: zero.
    pub initial: Option<Vec<f64>>,
    /// Most corrector iterations of the staggered methods (`CVodeSetSensMaxNonlinIters`).
    pub max_nonlinear_iters: Option<u32>,
}

impl Default for SensitivityConfig {
    fn default() -> Self {
        SensitivityConfig {
            parameters: Vec::new(),
            method: SensitivityMethod::default(),
            rhs: SensitivityRhs::default(),
            difference_quotients: DifferenceQuotients {
                centered: true,
                rho_max: 0.0,
            },
            scales: None,
            tolerances: SensitivityTolerances::default(),
            quadrature_tolerances: SensitivityTolerances::default(),
            error_control: true,
            initial: None,
            max_nonlinear_iters: None,
        }
    }
}

impl SensitivityConfig {
    /// Check against a problem of `n` states, `nq` quadratures and `np` parameters.
    fn validate(&self, n: usize, nq: usize, np: usize) -> Result<(), SolverError> {
        let ns = self.parameters.len();
        if ns == 0 || c_int::try_from(ns).is_err() {
            return Err(SolverError::invalid(
                "sensitivity parameters",
                ns,
                "needs at least one parameter",
            ));
        }
        for (k, &j) in self.parameters.iter().enumerate() {
            if j >= np {
                return Err(SolverError::invalid(
                    "sensitivity parameter",
                    j,
                    format!("the problem has {np} parameters"),
                ));
            }
            if self.parameters[..k].contains(&j) {
                return Err(SolverError::invalid(
                    "sensitivity parameter",
                    j,
                    "chosen twice",
                ));
            }
        }
        if let Some(scales) = &self.scales
            && (scales.len() != ns || !scales.iter().all(|s| s.is_finite() && *s != 0.0))
        {
            return Err(SolverError::invalid(
                "sensitivity scales (pbar)",
                format!("{scales:?}"),
                format!("needs {ns} finite non-zero values, one per parameter chosen"),
            ));
        }
        self.tolerances.validate("sensitivity", ns, n)?;
        self.quadrature_tolerances
            .validate("quadrature sensitivity", ns, nq)?;
        let dq = self.difference_quotients.rho_max;
        if !dq.is_finite() {
            return Err(SolverError::invalid("DQrhomax", dq, "must be finite"));
        }
        if let Some(s0) = &self.initial {
            check_matrix(s0, ns * (n + nq))?;
        }
        if self.max_nonlinear_iters == Some(0) {
            return Err(SolverError::invalid(
                "sensitivity max_nonlinear_iters",
                0,
                "must be at least 1",
            ));
        }
        Ok(())
    }
}

/// A sensitivity matrix's length and finiteness.
fn check_matrix(s: &[f64], len: usize) -> Result<(), SolverError> {
    if s.len() != len {
        return Err(SolverError::invalid(
            "sensitivities",
            format!("{} values", s.len()),
            format!("needs {len} (one row per parameter: the states, then the quadratures)"),
        ));
    }
    if let Some(i) = s.iter().position(|v| !v.is_finite()) {
        return Err(SolverError::invalid(
            format!("sensitivities[{i}]"),
            s[i],
            "must be finite",
        ));
    }
    Ok(())
}

/// The sensitivities' C objects and their values at the current point.
pub(crate) struct Sensitivities {
    ism: c_int,
    parameters: Vec<usize>,
    n: usize,
    nq: usize,
    /// The states' sensitivities at the current point (`CVodeGetSens`' output, and the
    /// initial values handed to CVODES).
    ys: NVectorArray,
    /// The quadratures' sensitivities likewise.
    yqs: Option<NVectorArray>,
    /// Outputs of `CVodeGetSensDky` and `CVodeGetQuadSensDky`, written through `&self`.
    scratch: UnsafeCell<(NVectorArray, Option<NVectorArray>)>,
    /// Every sensitivity at the current point, row after row (states, then quadratures).
    now: Vec<f64>,
    /// The parameter array CVODES perturbs (difference quotients only); CVODES holds a
    /// pointer to it, so it is dropped after the CVODE memory (field order in `Cvode`).
    _p: Option<ParameterArray>,
}

impl Sensitivities {
    fn width(&self) -> usize {
        self.n + self.nq
    }

    pub(crate) fn ism(&self) -> c_int {
        self.ism
    }

    /// Number of sensitivities.
    pub(crate) fn count(&self) -> usize {
        self.parameters.len()
    }

    pub(crate) fn len(&self) -> usize {
        self.parameters.len() * self.width()
    }

    pub(crate) fn check_initial(&self, s0: &[f64]) -> Result<(), SolverError> {
        check_matrix(s0, self.len())
    }

    /// Take `s` (checked) as the values at the current point, also in the vectors handed
    /// to CVODES at a (re)start.
    pub(crate) fn set_now(&mut self, s: &[f64]) {
        let (n, w) = (self.n, self.width());
        self.now.copy_from_slice(s);
        for (k, row) in s.chunks(w).enumerate() {
            self.ys.vector_mut(k).copy_from_slice(&row[..n]);
            if let Some(yqs) = &mut self.yqs {
                yqs.vector_mut(k).copy_from_slice(&row[n..]);
            }
        }
    }

    /// `CVodeSensReInit` and `CVodeQuadSensReInit` from the current values; the failing
    /// function and its flag.
    pub(crate) fn reinit(&mut self, mem: &CvodeMem) -> Result<(), (&'static str, c_int)> {
        let m = mem.as_raw();
        // SAFETY: valid memory with sensitivities; `ys` holds Ns live vectors of length n,
        // which CVODES copies.
        let flag = unsafe { sys::CVodeSensReInit(m, self.ism, self.ys.as_raw()) };
        if flag < 0 {
            return Err(("CVodeSensReInit", flag));
        }
        if let Some(yqs) = &self.yqs {
            // SAFETY: valid memory with quadrature sensitivities; Ns live vectors of length
            // nq, which CVODES copies.
            let flag = unsafe { sys::CVodeQuadSensReInit(m, yqs.as_raw()) };
            if flag < 0 {
                return Err(("CVodeQuadSensReInit", flag));
            }
        }
        Ok(())
    }

    /// The sensitivities at the time CVODE last returned (at least one step taken since the
    /// (re)start), into `now`.
    pub(crate) fn fetch(&mut self, mem: &CvodeMem) {
        let m = mem.as_raw();
        let mut t = 0.0;
        // SAFETY: valid memory with sensitivities and Ns live vectors of length n; a step
        // was taken, so the interpolant exists at the time last returned.
        unsafe { sys::CVodeGetSens(m, &mut t, self.ys.as_raw()) };
        if let Some(yqs) = &mut self.yqs {
            // SAFETY: as above, for the quadratures' sensitivities (length nq).
            unsafe { sys::CVodeGetQuadSens(m, &mut t, yqs.as_raw()) };
        }
        let (n, w) = (self.n, self.width());
        for (k, row) in self.now.chunks_mut(w).enumerate() {
            row[..n].copy_from_slice(self.ys.vector(k));
            if let Some(yqs) = &self.yqs {
                row[n..].copy_from_slice(yqs.vector(k));
            }
        }
    }
}

impl<P: ParametricSystem> Cvode<P> {
    /// A solver that integrates the forward sensitivities of `problem`'s solution to the
    /// parameters `sensitivities.parameters`, beside it. Newton iteration only (CVODES'
    /// fixed-point sensitivity solvers are not wrapped).
    pub fn with_sensitivities(
        problem: P,
        t0: f64,
        y0: &[f64],
        config: &CvodeConfig,
        sensitivities: &SensitivityConfig,
    ) -> Result<Self, SolverError> {
        let (n, nq, np) = (
            problem.dim(),
            problem.num_quadratures(),
            problem.num_parameters(),
        );
        sensitivities.validate(n, nq, np)?;
        if let NonlinearSolverKind::FixedPoint { .. } = config.nonlinear_solver {
            return Err(SolverError::invalid(
                "nonlinear solver",
                "fixed point",
                "sensitivities need Newton iteration",
            ));
        }
        let analytic = sensitivities.rhs == SensitivityRhs::Analytic;
        let dq_states = !(analytic && problem.has_sensitivity_rhs());
        let dq_quadratures = nq > 0 && !(analytic && problem.has_quadrature_sensitivity_rhs());
        let mut p = vec![0.0; np];
        problem.parameters(&mut p);
        if let Some(i) = p.iter().position(|v| !v.is_finite()) {
            return Err(SolverError::invalid(
                format!("parameter {i}"),
                p[i],
                "must be finite",
            ));
        }
        let trampolines = if dq_states || dq_quadratures {
            Trampolines {
                rhs: callbacks::rhs_synced::<P>,
                quadratures: callbacks::quadrature_rhs_synced::<P>,
            }
        } else {
            Trampolines {
                rhs: callbacks::rhs::<P>,
                quadratures: callbacks::quadrature_rhs::<P>,
            }
        };
        let mut solver = Cvode::build(problem, t0, y0, config, trampolines)?;
        solver.init_sensitivities(config, sensitivities, &p, dq_states, dq_quadratures)?;
        Ok(solver)
    }

    fn init_sensitivities(
        &mut self,
        config: &CvodeConfig,
        cfg: &SensitivityConfig,
        p: &[f64],
        dq_states: bool,
        dq_quadratures: bool,
    ) -> Result<(), SolverError> {
        let (n, nq) = (self.data.get().n, self.data.get().nq);
        let ns = cfg.parameters.len();
        let dq = dq_states || dq_quadratures;
        let ys = NVectorArray::new(ns, &self.y)?;
        let scratch = NVectorArray::new(ns, &self.y)?;
        let (yqs, scratch_q) = match &self.quad {
            Some(q) => (
                Some(NVectorArray::new(ns, &q.yq)?),
                Some(NVectorArray::new(ns, &q.yq)?),
            ),
            None => (None, None),
        };
        let mut sens = Sensitivities {
            ism: cfg.method.code(),
            parameters: cfg.parameters.clone(),
            n,
            nq,
            ys,
            yqs,
            scratch: UnsafeCell::new((scratch, scratch_q)),
            now: vec![0.0; ns * (n + nq)],
            _p: dq.then(|| ParameterArray::new(p)),
        };
        if let Some(s0) = &cfg.initial {
            sens.set_now(s0);
        }
        let p_ptr = sens._p.as_ref().map(ParameterArray::as_ptr);
        let (ys_raw, yqs_raw) = (
            sens.ys.as_raw(),
            sens.yqs.as_ref().map(NVectorArray::as_raw),
        );
        // Owned by the solver from here on: the parameter array must outlive the memory.
        self.sens = Some(sens);
        let m = self.mem.as_raw();
        let pbar: Vec<f64> = match &cfg.scales {
            Some(s) => s.clone(),
            None => cfg
                .parameters
                .iter()
                .map(|&j| if p[j] == 0.0 { 1.0 } else { p[j].abs() })
                .collect(),
        };
        self.data.get_mut().sens = Some(SensitivityData {
            parameters: cfg.parameters.clone(),
            p: p_ptr,
            given: p.to_vec(),
            sync: callbacks::sync_parameters::<P>,
            dq: dq_quadratures.then(|| QuadratureDq {
                mem: m,
                rtol: config.tolerances.rtol,
                pbar: pbar.clone(),
                centered: cfg.difference_quotients.centered,
            }),
        });
        let ns_c = ns as c_int; // checked by validate
        let fs1: sys::CVSensRhs1Fn = if dq_states {
            None
        } else {
            Some(callbacks::sensitivity_rhs::<P>)
        };
        // SAFETY: valid memory; `ys_raw` is Ns live vectors of length n owned by
        // `self.sens`, which CVODES copies; the trampoline is instantiated for this `P` and
        // reads the parameter list from the callback data set above.
        self.check("CVodeSensInit1", unsafe {
            sys::CVodeSensInit1(m, ns_c, cfg.method.code(), fs1, ys_raw)
        })?;
        self.set_sensitivity_tolerances(&cfg.tolerances, false)?;
        // SAFETY: valid memory with sensitivities; a plain value.
        self.check("CVodeSetSensErrCon", unsafe {
            sys::CVodeSetSensErrCon(m, c_int::from(cfg.error_control))
        })?;
        let mut pbar = pbar;
        let mut plist: Vec<c_int> = cfg.parameters.iter().map(|&j| j as c_int).collect();
        let p_raw = p_ptr.map_or(std::ptr::null_mut(), |p| p.as_ptr());
        // SAFETY: valid memory with sensitivities; `pbar` and `plist` hold Ns values, which
        // CVODES copies; `p_raw` is NULL or the parameter array owned by `self.sens`, which
        // outlives the memory (field order) and which CVODES reads and writes only inside
        // CVode, between callbacks.
        self.check("CVodeSetSensParams", unsafe {
            sys::CVodeSetSensParams(m, p_raw, pbar.as_mut_ptr(), plist.as_mut_ptr())
        })?;
        if dq {
            let dq = cfg.difference_quotients;
            let kind = if dq.centered {
                sys::CV_CENTERED
            } else {
                sys::CV_FORWARD
            };
            // SAFETY: valid memory with sensitivities; plain values.
            self.check("CVodeSetSensDQMethod", unsafe {
                sys::CVodeSetSensDQMethod(m, kind, dq.rho_max)
            })?;
        }
        if let Some(iters) = cfg.max_nonlinear_iters {
            let iters = c_int::try_from(iters).unwrap_or(c_int::MAX);
            // SAFETY: valid memory with sensitivities; a plain value.
            self.check("CVodeSetSensMaxNonlinIters", unsafe {
                sys::CVodeSetSensMaxNonlinIters(m, iters)
            })?;
        }
        if let Some(yqs_raw) = yqs_raw {
            // Never NULL: CVODES' own difference quotients here crash (see
            // `callbacks::quadrature_sensitivity_dq`).
            let fqs: sys::CVQuadSensRhsFn = if dq_quadratures {
                Some(callbacks::quadrature_sensitivity_dq::<P>)
            } else {
                Some(callbacks::quadrature_sensitivity_rhs::<P>)
            };
            // SAFETY: valid memory with quadratures and sensitivities; Ns live vectors of
            // length nq owned by `self.sens`, which CVODES copies; the trampoline is this
            // `P`'s.
            self.check("CVodeQuadSensInit", unsafe {
                sys::CVodeQuadSensInit(m, fqs, yqs_raw)
            })?;
            self.set_sensitivity_tolerances(&cfg.quadrature_tolerances, true)?;
            let quadratures_controlled = (0..nq).any(|i| config.quadratures.controls(i));
            let on = cfg.error_control && quadratures_controlled;
            // SAFETY: valid memory with quadrature sensitivities; a plain value.
            self.check("CVodeSetQuadSensErrCon", unsafe {
                sys::CVodeSetQuadSensErrCon(m, c_int::from(on))
            })?;
        }
        Ok(())
    }

    /// `CVodeSensEEtolerances`/`SStolerances`/`SVtolerances`, or the quadratures' own.
    fn set_sensitivity_tolerances(
        &mut self,
        tolerances: &SensitivityTolerances,
        quadratures: bool,
    ) -> Result<(), SolverError> {
        let m = self.mem.as_raw();
        match tolerances {
            SensitivityTolerances::Estimated => {
                let (name, flag) = if quadratures {
                    // SAFETY: valid memory with quadrature sensitivities.
                    ("CVodeQuadSensEEtolerances", unsafe {
                        sys::CVodeQuadSensEEtolerances(m)
                    })
                } else {
                    // SAFETY: valid memory with sensitivities.
                    ("CVodeSensEEtolerances", unsafe {
                        sys::CVodeSensEEtolerances(m)
                    })
                };
                self.check(name, flag).map(drop)
            }
            SensitivityTolerances::Scalar { rtol, atol } => {
                let mut atol = atol.clone();
                let (name, flag) = if quadratures {
                    // SAFETY: valid memory; `atol` holds Ns values, which CVODES copies.
                    ("CVodeQuadSensSStolerances", unsafe {
                        sys::CVodeQuadSensSStolerances(m, *rtol, atol.as_mut_ptr())
                    })
                } else {
                    // SAFETY: as above.
                    ("CVodeSensSStolerances", unsafe {
                        sys::CVodeSensSStolerances(m, *rtol, atol.as_mut_ptr())
                    })
                };
                self.check(name, flag).map(drop)
            }
            SensitivityTolerances::Vector { rtol, atol } => {
                let template = match (&self.quad, quadratures) {
                    (Some(q), true) => &q.yq,
                    _ => &self.y,
                };
                let mut vectors = NVectorArray::new(atol.len(), template)?;
                for (k, row) in atol.iter().enumerate() {
                    vectors.vector_mut(k).copy_from_slice(row);
                }
                let (name, flag) = if quadratures {
                    // SAFETY: valid memory; Ns live vectors of length nq, which CVODES
                    // copies before `vectors` is dropped.
                    ("CVodeQuadSensSVtolerances", unsafe {
                        sys::CVodeQuadSensSVtolerances(m, *rtol, vectors.as_raw())
                    })
                } else {
                    // SAFETY: as above, vectors of length n.
                    ("CVodeSensSVtolerances", unsafe {
                        sys::CVodeSensSVtolerances(m, *rtol, vectors.as_raw())
                    })
                };
                self.check(name, flag).map(drop)
            }
        }
    }

    /// Restart at `(t0, y0)` with the sensitivities `s0` (row after row: the states, then the
    /// quadratures), e.g. after an event that makes them jump.
    pub fn reinit_with_sensitivities(
        &mut self,
        t0: f64,
        y0: &[f64],
        s0: &[f64],
    ) -> Result<(), SolverError> {
        self.restart(t0, y0, Some(s0))
    }
}

impl<P: OdeSystem> Cvode<P> {
    /// Hand the problem the nominal parameter values back after CVODES' difference quotients
    /// (which restore their array, but may have left the problem with a perturbed value).
    pub(crate) fn restore_parameters(&mut self) -> Result<(), SolverError> {
        let t = self.t;
        let data = self.data.get_mut();
        if data.sync(t) != 0 {
            return Err(match data.callback_error.take() {
                Some((what, t, source)) => SolverError::Callback { what, t, source },
                None => SolverError::invalid("parameters", "(panic)", "could not be restored"),
            });
        }
        Ok(())
    }
}

impl<P: OdeSystem> SensitivityOutput for Cvode<P> {
    fn sensitivity_parameters(&self) -> &[usize] {
        self.sens.as_ref().map_or(&[], |s| &s.parameters)
    }

    fn width(&self) -> usize {
        self.data.get().n + self.data.get().nq
    }

    fn sensitivities(&self, t: f64, out: &mut [f64]) -> Result<(), SolverError> {
        let sens = self.sens.as_ref().ok_or_else(no_sensitivities)?;
        if out.len() != sens.len() {
            return Err(SolverError::invalid("out", out.len(), "wrong length"));
        }
        if t == self.t {
            out.copy_from_slice(&sens.now);
            return Ok(());
        }
        self.sensitivity_dense(t, 0, out)
    }

    fn sensitivity_dense(&self, t: f64, k: usize, out: &mut [f64]) -> Result<(), SolverError> {
        let sens = self.sens.as_ref().ok_or_else(no_sensitivities)?;
        if out.len() != sens.len() {
            return Err(SolverError::invalid("out", out.len(), "wrong length"));
        }
        self.check_dense_time(t, k)?;
        // SAFETY: the scratch arrays are private to this method: no reference into them
        // outlives a call, and `Cvode` is not `Sync`.
        let (scratch, scratch_q) = unsafe { &*sens.scratch.get() };
        let m = self.mem.as_raw();
        // SAFETY: valid memory with sensitivities, Ns live vectors of length n; `t` and `k`
        // are in range (checked above); CVodeGetSensDky calls no user callback.
        let flag = unsafe { sys::CVodeGetSensDky(m, t, k as c_int, scratch.as_raw()) };
        if flag < 0 {
            return Err(self.out_of_range(t));
        }
        if let Some(q) = scratch_q {
            // SAFETY: as above, for the quadratures' sensitivities (length nq).
            let flag = unsafe { sys::CVodeGetQuadSensDky(m, t, k as c_int, q.as_raw()) };
            if flag < 0 {
                return Err(self.out_of_range(t));
            }
        }
        let (n, w) = (sens.n, sens.width());
        for (row_k, row) in out.chunks_mut(w).enumerate() {
            row[..n].copy_from_slice(scratch.vector(row_k));
            if let Some(q) = scratch_q {
                row[n..].copy_from_slice(q.vector(row_k));
            }
        }
        Ok(())
    }
}

fn no_sensitivities() -> SolverError {
    SolverError::invalid(
        "sensitivities",
        "off",
        "this solver was not built with Cvode::with_sensitivities",
    )
}
