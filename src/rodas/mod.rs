//! Native Rodas5P: a Rosenbrock–Wanner method of order 5 with an embedded method of order 4,
//! L-stable, stiffly accurate, with a dense output of order 4 (Steinebach 2023; the tableau
//! and its sources are in `tableau.rs`, with the order conditions tested there).
//!
//! A one-step method with no Newton iteration: each step evaluates the Jacobian (and ∂f/∂t)
//! once, factors `W = I/(hγ) − J` once, and solves eight linear systems, one per stage. A
//! restart therefore costs nothing beyond a first step size: no history to rebuild, no order
//! to climb back up. Stiff and non-stiff parts are treated alike.
//!
//! Quadratures ([`OdeSystem::num_quadratures`]) are integrated natively, by the method
//! applied to the whole system `(y, Q)' = (f, g)`. Nothing depends on a quadrature, so the
//! LU is only n × n and the quadratures' rows of the stage equations are explicit: the
//! stages keep each `g_i`, and the new quadratures, their error estimate and their dense
//! output are one weighted sum per step (`tableau::QUADRATURE`, Γᵀ times the increments'
//! weights), with ∂g/∂y and ∂g/∂t from the problem where it has them, forward differences
//! otherwise. They enter the error test (and the initial-step heuristic) only as
//! [`RodasConfig::quadratures`] says. The arithmetic equals the quadratures' integrated as
//! states but for rounding.
//!
//! Per step: f, g and every derivative in one call where the problem fuses them
//! ([`OdeSystem::rhs_and_jacobian`]; evaluated already when the driver asks for f at the
//! step's end), the eight stages unrolled (constant coefficients, loops of known length),
//! and one power for the step-size controller.
//!
//! Storage is generic ([`crate::storage`]): [`Rodas::new_fixed`] and [`Rodas::with_storage`]
//! keep every vector and matrix in arrays of const-generic sizes (no heap allocation in a
//! step, loops of known length), [`Rodas::new`] keeps them on the heap for any n. The
//! arithmetic is the same.
//!
//! The step-size control follows Hairer's `rodas.f`: the error of the embedded solution in
//! Hairer's weighted RMS norm, `h_new = h / clamp(err^(1/5) / 0.9, 1/6, 5)` (so
//! `0.2 ≤ h_new/h ≤ 6`), Gustafsson's predictive controller on accepted steps, no increase
//! right after a rejection, the step halved when `W` is singular (at most five times in a
//! row), and the Jacobian kept across rejections of the same step (it depends only on the
//! step's start). The exponent is 1/5, not `rodas.f`'s 1/4, because the embedded method
//! here has order 4, not 3. The first step comes from Hairer's `HINIT` heuristic (as in
//! `dopri5.f`, with order 5) unless one is given.
//!
//! Jacobian: [`OdeSystem::jacobian`] where the problem has one, else forward differences as
//! `rodas.f` takes them; ∂f/∂t: [`OdeSystem::time_derivative`] where given, else a forward
//! difference in t. Integration runs forward in time.

mod lu;
mod tableau;

pub use tableau::{DENSE_ORDER, EMBEDDED_ORDER, ORDER};

use std::cell::RefCell;

use nalgebra::{Const, DMatrixViewMut, Dyn};

use crate::ode::{
    BackendFailure, CallbackError, Integrator, OdeSystem, QuadratureControl, SolverError, Stats,
    StepControl, StepOutcome, Tolerances,
};
use crate::storage::{
    Buffer, Fixed, Heap, IndexBuffer, Storage, error_weights, eval_rhs, non_finite,
};
use tableau::{A, C, D, GAMMA, H, NODES, QUADRATURE, STAGES};

const UROUND: f64 = f64::EPSILON;

/// `0.01^(1/5)`: the floor of the error Gustafsson's controller remembers (`rodas.f` floors
/// it at 1e-2), to the power the controller takes.
const ERR_FLOOR_POW: f64 = 0.398_107_170_553_497_26;

/// Options for [`Rodas::new`]; `Default` is `rodas.f`'s.
#[derive(Debug, Clone, PartialEq)]
pub struct RodasConfig {
    /// Relative and absolute tolerances.
    pub tolerances: Tolerances,
    /// Step-size limits and the step budget per [`Integrator::advance`].
    pub step: StepControl,
    /// Safety factor of the step-size prediction (0.9).
    pub safety: f64,
    /// Lower bound of `h_new / h` (0.2).
    pub fac_min: f64,
    /// Upper bound of `h_new / h` (6).
    pub fac_max: f64,
    /// Gustafsson's predictive controller on accepted steps (`rodas.f`'s default); without
    /// it the step follows the error of the current step alone.
    pub predictive: bool,
    /// Error control of the problem's quadratures (off: they never shrink a step).
    pub quadratures: QuadratureControl,
}

impl Default for RodasConfig {
    fn default() -> Self {
        RodasConfig {
            tolerances: Tolerances::default(),
            step: StepControl::default(),
            safety: 0.9,
            fac_min: 0.2,
            fac_max: 6.0,
            predictive: true,
            quadratures: QuadratureControl::Off,
        }
    }
}

impl RodasConfig {
    fn validate(&self, n: usize, nq: usize) -> Result<(), SolverError> {
        self.tolerances.validate(n)?;
        self.quadratures.validate(nq)?;
        self.step.validate()?;
        for (name, v) in [("safety", self.safety), ("fac_min", self.fac_min)] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                return Err(SolverError::invalid(name, v, "must lie in (0, 1)"));
            }
        }
        if !(self.fac_max.is_finite() && self.fac_max > 1.0) {
            return Err(SolverError::invalid(
                "fac_max",
                self.fac_max,
                "must be finite and > 1",
            ));
        }
        Ok(())
    }
}

/// The Rodas5P integrator over a problem `P`, with vectors in storage `S`
/// ([`Heap`] by default; [`Fixed<N>`] through [`Rodas::new_fixed`], any [`Fixed<S, W>`]
/// through [`Rodas::with_storage`]).
pub struct Rodas<P: OdeSystem, S: Storage = Heap> {
    problem: P,
    config: RodasConfig,
    /// States and quadratures.
    n: usize,
    nq: usize,
    t: f64,
    /// States then quadratures (then zero padding, in fixed storage).
    y: S::Vector,
    /// f(t, y) and g(t, y) at the current point, valid while `f_fresh`.
    f: S::Vector,
    f_fresh: bool,
    /// `jac`, `dfdt` and the active columns are those of the current point.
    jac_fresh: bool,
    /// ∂f/∂t and ∂g/∂t, and the state columns of ∂(f, g)/∂y (leading dimension the vector
    /// width), at the start of the step being attempted.
    dfdt: S::Vector,
    jac: S::Jacobian,
    /// The factors of W's block on the active columns (r × r, leading dimension r).
    lu: S::Matrix,
    pivots: S::Pivots,
    /// State columns of J that are not identically zero at this step (`active[..n_active]`),
    /// and the rest (`passive[..n - n_active]`). A component nothing depends on — a passive
    /// state, or any quadrature — has `W[:, q] = e_q / (hγ)`, so its increment follows from
    /// the active ones by one multiply-add each, without entering the factorisation.
    active: S::Pivots,
    passive: S::Pivots,
    n_active: usize,
    /// hγ of the factored W.
    h_gamma: f64,
    /// The active part of a right-hand side, solved in place.
    reduced: S::Vector,
    /// Stage increments u_i; those of the last accepted step stay for the dense output
    /// until the next attempt.
    u: [S::Vector; STAGES],
    /// Stage point (its states; every lane at the last stage), stage f and g.
    stage_y: S::Vector,
    stage_f: S::Vector,
    y_new: S::Vector,
    /// The error estimate's quadrature lanes (the states' is `u_8`).
    err: S::Vector,
    /// `jac` and `dfdt` of the last accepted step's start, for its dense output's
    /// quadrature lanes (the next point's derivatives replace them before it is read).
    step_jac: S::Jacobian,
    step_dfdt: S::Vector,
    /// y at the start of the last accepted step.
    y_old: S::Vector,
    /// Absolute tolerance per lane; infinite for a quadrature out of the error test.
    atol: S::Vector,
    /// Components in the error test: the states and the controlled quadratures.
    n_controlled: usize,
    quadratures_controlled: bool,
    /// The dense output's `k_r = Σ_s H_rs u_s` of the last accepted step, computed on the
    /// first request.
    dense: RefCell<DenseCache<S::Vector>>,
    t_old: f64,
    /// Size of the last accepted step; 0 while there is none to interpolate on.
    h_old: f64,
    /// Step size to try next; 0 before the first step (then `HINIT` picks it).
    h: f64,
    /// Gustafsson's memory: the last accepted step and its error to the power 1/5.
    h_acc: f64,
    err_acc_pow: f64,
    reject: bool,
    tstop: Option<f64>,
    stats: Stats,
}

#[derive(Debug, Clone)]
struct DenseCache<V> {
    k: [V; 3],
    ready: bool,
}

impl<P: OdeSystem> Rodas<P, Heap> {
    /// Create an integrator for `problem` from `(t0, y0)` (the states, then the
    /// quadratures), any dimension, on the heap.
    pub fn new(problem: P, t0: f64, y0: &[f64], config: &RodasConfig) -> Result<Self, SolverError> {
        Self::build(problem, t0, y0, config)
    }
}

impl<P: OdeSystem, const N: usize> Rodas<P, Fixed<N>> {
    /// Create an integrator for a problem of exactly `N` states and no quadratures from
    /// `(t0, y0)`, with every vector and matrix in arrays of length N (no heap allocation
    /// while stepping).
    pub fn new_fixed(
        problem: P,
        t0: f64,
        y0: &[f64; N],
        config: &RodasConfig,
    ) -> Result<Self, SolverError> {
        Self::build(problem, t0, y0, config)
    }
}

/// A failed right-hand-side evaluation inside a step.
enum StageFailure {
    /// Retry with a smaller step.
    Recoverable(f64, CallbackError),
    /// Stop.
    Fatal(SolverError),
}

fn callback(what: &'static str, t: f64) -> impl FnOnce(CallbackError) -> SolverError {
    move |source| SolverError::Callback { what, t, source }
}

impl<P: OdeSystem, S: Storage> Rodas<P, S> {
    /// Create an integrator in storage `S` (for [`Fixed<S, W>`]: exactly S states, and
    /// states plus quadratures at most W) from `(t0, y0)`, `y0` the states then the
    /// quadratures.
    pub fn with_storage(
        problem: P,
        t0: f64,
        y0: &[f64],
        config: &RodasConfig,
    ) -> Result<Self, SolverError> {
        Self::build(problem, t0, y0, config)
    }

    fn build(problem: P, t0: f64, y0: &[f64], config: &RodasConfig) -> Result<Self, SolverError> {
        let (n, nq) = (problem.dim(), problem.num_quadratures());
        if n == 0 {
            return Err(SolverError::invalid(
                "dimension",
                0,
                "the problem has no states",
            ));
        }
        if let Some((s, w)) = S::FIXED
            && !S::fits(n, nq)
        {
            return Err(SolverError::invalid(
                "dimension",
                format!("{n} states and {nq} quadratures"),
                format!("this integrator holds exactly {s} states and {w} values"),
            ));
        }
        config.validate(n, nq)?;
        let width = S::width(n, nq);
        let v = || S::Vector::zeroed(width);
        let (atol, n_controlled) =
            error_weights(&config.tolerances.atol, &config.quadratures, n, nq, width);
        let mut me = Rodas {
            problem,
            config: config.clone(),
            n,
            nq,
            t: t0,
            y: v(),
            f: v(),
            f_fresh: false,
            jac_fresh: false,
            dfdt: v(),
            jac: S::Jacobian::zeroed(width * n),
            lu: S::Matrix::zeroed(n * n),
            pivots: S::Pivots::zeroed(n),
            active: S::Pivots::zeroed(n),
            passive: S::Pivots::zeroed(n),
            n_active: 0,
            h_gamma: 0.0,
            reduced: v(),
            u: std::array::from_fn(|_| v()),
            stage_y: v(),
            stage_f: v(),
            y_new: v(),
            err: v(),
            step_jac: S::Jacobian::zeroed(width * n),
            step_dfdt: v(),
            y_old: v(),
            atol,
            n_controlled,
            quadratures_controlled: n_controlled > n,
            dense: RefCell::new(DenseCache {
                k: std::array::from_fn(|_| v()),
                ready: false,
            }),
            t_old: t0,
            h_old: 0.0,
            h: 0.0,
            h_acc: 0.0,
            err_acc_pow: 0.0,
            reject: false,
            tstop: None,
            stats: Stats::default(),
        };
        me.reinit(t0, y0)?;
        Ok(me)
    }

    /// The number of states, a compile-time constant for [`Fixed`].
    #[inline(always)]
    fn dim(&self) -> usize {
        S::states(self.n)
    }

    /// The vector width, a compile-time constant for [`Fixed`].
    #[inline(always)]
    fn width(&self) -> usize {
        S::width(self.n, self.nq)
    }

    /// The lanes the error test reads: the states, and every lane where a quadrature is
    /// controlled (the uncontrolled ones weigh nothing).
    #[inline(always)]
    fn error_width(&self) -> usize {
        if self.quadratures_controlled {
            self.width()
        } else {
            self.dim()
        }
    }

    /// States and quadratures.
    fn total(&self) -> usize {
        self.n + self.nq
    }

    /// f(t, y) and g(t, y) into `self.f`, counted.
    fn eval_f(&mut self) -> Result<(), SolverError> {
        let (t, n, nq) = (self.t, self.dim(), self.nq);
        self.stats.rhs_evals += 1;
        eval_rhs(
            &mut self.problem,
            t,
            self.y.as_slice(),
            self.f.as_mut_slice(),
            n,
            nq,
        )
        .map_err(callback("right-hand side", t))?;
        if non_finite(self.f.as_slice(), n + nq).is_some() {
            return Err(SolverError::NonFinite { t });
        }
        self.f_fresh = true;
        Ok(())
    }

    /// Largest step: the step bound, else the distance to the stop time (`rodas.f`'s
    /// `HMAXN` without a bound).
    fn h_max(&self) -> f64 {
        match (self.config.step.max_step, self.tstop) {
            (Some(h), _) => h,
            (None, Some(ts)) => (ts - self.t).abs().max(f64::MIN_POSITIVE),
            (None, None) => f64::INFINITY,
        }
    }

    /// Hairer's `HINIT` (order 5): an explicit Euler step estimates the second derivative,
    /// and `h^5 · max(‖f‖, ‖y''‖) = 0.01`, in the norm of the error test (the quadratures out
    /// of it weigh nothing). Uses `stage_y` and `stage_f` as scratch.
    fn initial_step(&mut self) -> Result<f64, SolverError> {
        let (n, nq, ew) = (self.dim(), self.nq, self.error_width());
        let rtol = self.config.tolerances.rtol;
        let h_max = self.h_max();
        let (mut dnf, mut dny) = (0.0, 0.0);
        {
            let (y, f, atol) = (self.y.as_slice(), self.f.as_slice(), self.atol.as_slice());
            for i in 0..ew {
                let sk = atol[i] + rtol * y[i].abs();
                dnf += (f[i] / sk).powi(2);
                dny += (y[i] / sk).powi(2);
            }
        }
        let mut h = if dnf <= 1e-10 || dny <= 1e-10 {
            1e-6
        } else {
            (dny / dnf).sqrt() * 0.01
        };
        h = h.min(h_max);
        {
            let (y, f, ys) = (
                self.y.as_slice(),
                self.f.as_slice(),
                self.stage_y.as_mut_slice(),
            );
            for i in 0..n {
                ys[i] = y[i] + h * f[i];
            }
        }
        let t1 = self.t + h;
        self.stats.rhs_evals += 1;
        eval_rhs(
            &mut self.problem,
            t1,
            self.stage_y.as_slice(),
            self.stage_f.as_mut_slice(),
            n,
            nq,
        )
        .map_err(callback("right-hand side", t1))?;
        let mut der2: f64 = 0.0;
        {
            let (y, f, f1, atol) = (
                self.y.as_slice(),
                self.f.as_slice(),
                self.stage_f.as_slice(),
                self.atol.as_slice(),
            );
            for i in 0..ew {
                let sk = atol[i] + rtol * y[i].abs();
                der2 += ((f1[i] - f[i]) / sk).powi(2);
            }
        }
        let der2 = der2.sqrt() / h;
        let der12 = der2.abs().max(dnf.sqrt());
        let h1 = if der12 <= 1e-15 {
            (h.abs() * 1e-3).max(1e-6)
        } else {
            (0.01 / der12).powf(1.0 / (ORDER as f64))
        };
        let h = (100.0 * h.abs()).min(h1).min(h_max);
        if !(h.is_finite() && h > 0.0) {
            return Err(SolverError::StepSizeTooSmall { t: self.t, h });
        }
        Ok(h)
    }

    /// ∂(f, g)/∂y and ∂(f, g)/∂t at the current point (f is fresh): analytic where the problem
    /// has them, forward differences (one evaluation per state column, one in t) for the
    /// parts it lacks.
    fn differentiate(&mut self) -> Result<(), SolverError> {
        let (n, nq, w) = (self.dim(), self.nq, self.width());
        let t = self.t;
        self.stats.jac_evals += 1;
        let (has_jac, has_qjac) = (
            self.problem.has_jacobian(),
            nq == 0 || self.problem.has_quadrature_jacobian(),
        );
        let jac = self.jac.as_mut_slice();
        jac.fill(0.0);
        if has_jac {
            let view = DMatrixViewMut::from_slice_with_strides_generic(
                jac,
                Dyn(n),
                Dyn(n),
                Const::<1>,
                Dyn(w),
            );
            self.problem
                .jacobian(t, &self.y.as_slice()[..n], &self.f.as_slice()[..n], view)
                .map_err(callback("Jacobian", t))?;
        }
        if nq > 0 && has_qjac {
            let view = DMatrixViewMut::from_slice_with_strides_generic(
                &mut jac[n..],
                Dyn(nq),
                Dyn(n),
                Const::<1>,
                Dyn(w),
            );
            self.problem
                .quadrature_jacobian(t, &self.y.as_slice()[..n], view)
                .map_err(callback("quadrature Jacobian", t))?;
        }
        if !(has_jac && has_qjac) {
            // rodas.f's forward differences, column by column: one evaluation of f and g
            // where ∂f/∂y is missing, of g alone where only ∂g/∂y is.
            let rows = if has_jac { n..n + nq } else { 0..n + nq };
            let y = self.y.as_mut_slice();
            for col in 0..n {
                let saved = y[col];
                let delta = (UROUND * saved.abs().max(1e-5)).sqrt();
                y[col] = saved + delta;
                self.stats.ls_rhs_evals += 1;
                let fp = self.stage_f.as_mut_slice();
                let r = if has_jac {
                    self.problem.quadrature_rhs(t, &y[..n], &mut fp[n..n + nq])
                } else {
                    eval_rhs(&mut self.problem, t, y, fp, n, nq)
                };
                y[col] = saved;
                r.map_err(callback("right-hand side", t))?;
                let (fp, f0) = (self.stage_f.as_slice(), self.f.as_slice());
                for row in rows.clone() {
                    jac[col * w + row] = (fp[row] - f0[row]) / delta;
                }
            }
        }
        let (has_dt, has_qdt) = (
            self.problem.has_time_derivative(),
            nq == 0 || self.problem.has_quadrature_time_derivative(),
        );
        let dfdt = self.dfdt.as_mut_slice();
        dfdt.fill(0.0);
        if has_dt {
            self.problem
                .time_derivative(
                    t,
                    &self.y.as_slice()[..n],
                    &self.f.as_slice()[..n],
                    &mut dfdt[..n],
                )
                .map_err(callback("time derivative", t))?;
        }
        if nq > 0 && has_qdt {
            self.problem
                .quadrature_time_derivative(t, &self.y.as_slice()[..n], &mut dfdt[n..n + nq])
                .map_err(callback("quadrature time derivative", t))?;
        }
        if !(has_dt && has_qdt) {
            let delta = (UROUND * t.abs().max(1e-5)).sqrt();
            let rows = match (has_dt, has_qdt) {
                (true, _) => n..n + nq,
                (false, true) => 0..n,
                (false, false) => 0..n + nq,
            };
            self.stats.ls_rhs_evals += 1;
            let (y, fp) = (self.y.as_slice(), self.stage_f.as_mut_slice());
            if has_dt {
                self.problem
                    .quadrature_rhs(t + delta, &y[..n], &mut fp[n..n + nq])
            } else {
                eval_rhs(&mut self.problem, t + delta, y, fp, n, nq)
            }
            .map_err(callback("right-hand side", t + delta))?;
            let (fp, f0) = (self.stage_f.as_slice(), self.f.as_slice());
            for i in rows {
                dfdt[i] = (fp[i] - f0[i]) / delta;
            }
        }
        self.check_and_classify()
    }

    /// f, g and every derivative in the problem's one fused evaluation
    /// ([`OdeSystem::rhs_and_jacobian`]), counted as an evaluation of each.
    fn eval_f_and_differentiate(&mut self) -> Result<(), SolverError> {
        let (t, n, nq, w) = (self.t, self.dim(), self.nq, self.width());
        self.stats.rhs_evals += 1;
        self.stats.jac_evals += 1;
        let jac = self.jac.as_mut_slice();
        jac.fill(0.0);
        let dfdt = self.dfdt.as_mut_slice();
        dfdt.fill(0.0);
        let view = DMatrixViewMut::from_slice_with_strides_generic(
            jac,
            Dyn(n + nq),
            Dyn(n),
            Const::<1>,
            Dyn(w),
        );
        let (f, g) = self.f.as_mut_slice().split_at_mut(n);
        self.problem
            .rhs_and_jacobian(
                t,
                &self.y.as_slice()[..n],
                f,
                &mut g[..nq],
                view,
                &mut dfdt[..n + nq],
            )
            .map_err(callback("right-hand side and Jacobian", t))?;
        if non_finite(self.f.as_slice(), n + nq).is_some() {
            return Err(SolverError::NonFinite { t });
        }
        self.f_fresh = true;
        self.check_and_classify()
    }

    /// f and the derivatives at the current point, as the step needs them: fused where the
    /// problem offers it.
    fn linearize(&mut self) -> Result<(), SolverError> {
        if self.f_fresh && self.jac_fresh {
            return Ok(());
        }
        if !self.f_fresh && self.problem.has_rhs_and_jacobian() {
            return self.eval_f_and_differentiate();
        }
        if !self.f_fresh {
            self.eval_f()?;
        }
        self.differentiate()
    }

    /// Reject non-finite derivatives, and sort the state columns into active and passive.
    fn check_and_classify(&mut self) -> Result<(), SolverError> {
        let (n, w) = (self.dim(), self.width());
        let bad = |v: &[f64]| non_finite(v, v.len()).is_some();
        if bad(self.jac.as_slice()) || bad(self.dfdt.as_slice()) {
            return Err(SolverError::NonFinite { t: self.t });
        }
        let (jac, active, passive) = (
            self.jac.as_slice(),
            self.active.as_mut_slice(),
            self.passive.as_mut_slice(),
        );
        let (mut r, mut q) = (0, 0);
        for col in 0..n {
            if jac[col * w..(col + 1) * w].iter().any(|v| *v != 0.0) {
                active[r] = col;
                r += 1;
            } else {
                passive[q] = col;
                q += 1;
            }
        }
        self.n_active = r;
        self.jac_fresh = true;
        Ok(())
    }

    /// W = I/(hγ) − J restricted to the active columns (and rows), factored into `lu`.
    fn factor_w(&mut self, h: f64) -> Result<(), lu::Singular> {
        let (n, w) = (self.dim(), self.width());
        self.h_gamma = h * GAMMA;
        self.stats.ls_setups += 1;
        let diag = 1.0 / self.h_gamma;
        let (jac, lu_, pivots, active) = (
            self.jac.as_slice(),
            self.lu.as_mut_slice(),
            self.pivots.as_mut_slice(),
            self.active.as_slice(),
        );
        // Every state active (the usual case): W itself, of compile-time size.
        if self.n_active == n {
            for col in 0..n {
                for row in 0..n {
                    lu_[col * n + row] = -jac[col * w + row];
                }
                lu_[col * n + col] += diag;
            }
            lu::factor(&mut lu_[..n * n], n, &mut pivots[..n])
        } else {
            Self::factor_block(jac, w, &active[..self.n_active], diag, lu_, pivots)
        }
    }

    #[inline(always)]
    fn factor_block(
        jac: &[f64],
        w: usize,
        active: &[usize],
        diag: f64,
        lu_: &mut [f64],
        pivots: &mut [usize],
    ) -> Result<(), lu::Singular> {
        let r = active.len();
        for (b, &col) in active.iter().enumerate() {
            for (a, &row) in active.iter().enumerate() {
                lu_[b * r + a] = -jac[col * w + row];
            }
            lu_[b * r + b] += diag;
        }
        lu::factor(&mut lu_[..r * r], r, &mut pivots[..r])
    }

    /// Solve W x = b in place on the states: the active block through its LU factors, then
    /// each passive state from `(1/(hγ)) x_q − Σ_active J_qj x_j = b_q`. (The quadratures'
    /// rows are explicit and summed once per step: [`Rodas::quadrature_formula`].)
    #[inline(always)]
    fn solve_w(&mut self, stage: usize) {
        let (n, w, r) = (self.dim(), self.width(), self.n_active);
        let b = self.u[stage].as_mut_slice();
        let (jac, lu_, pivots, active, passive, reduced) = (
            self.jac.as_slice(),
            self.lu.as_slice(),
            self.pivots.as_slice(),
            self.active.as_slice(),
            self.passive.as_slice(),
            self.reduced.as_mut_slice(),
        );
        if r == n {
            // Every state active: the factors are the whole W's, in place.
            lu::solve(&lu_[..n * n], n, &pivots[..n], &mut b[..n]);
        } else {
            Self::solve_block(
                jac,
                w,
                (lu_, pivots),
                &active[..r],
                &passive[..n - r],
                reduced,
                self.h_gamma,
                b,
            );
        }
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn solve_block(
        jac: &[f64],
        w: usize,
        (lu_, pivots): (&[f64], &[usize]),
        active: &[usize],
        passive: &[usize],
        reduced: &mut [f64],
        h_gamma: f64,
        b: &mut [f64],
    ) {
        let r = active.len();
        let x = &mut reduced[..r];
        for (xa, &col) in x.iter_mut().zip(active) {
            *xa = b[col];
        }
        lu::solve(&lu_[..r * r], r, &pivots[..r], x);
        for &q in passive {
            let mut acc = b[q];
            for (xa, &col) in x.iter().zip(active) {
                acc += jac[col * w + q] * xa;
            }
            b[q] = h_gamma * acc;
        }
        for (xa, &col) in x.iter().zip(active) {
            b[col] = *xa;
        }
    }

    /// The eight stages of a step of size `h` into `u`, and the new solution into `y_new`.
    /// Unrolled stage by stage, so every coefficient is a constant and every loop's length
    /// is known.
    fn stages(&mut self, h: f64) -> Result<(), StageFailure> {
        let inv_h = 1.0 / h;
        self.stage::<0>(h, inv_h)?;
        self.stage::<1>(h, inv_h)?;
        self.stage::<2>(h, inv_h)?;
        self.stage::<3>(h, inv_h)?;
        self.stage::<4>(h, inv_h)?;
        self.stage::<5>(h, inv_h)?;
        self.stage::<6>(h, inv_h)?;
        self.stage::<7>(h, inv_h)?;
        // Stiffly accurate: the last stage point plus the last increment.
        let (n, w) = (self.dim(), self.width());
        let (ys, yn, last) = (
            &self.stage_y.as_slice()[..n],
            &mut self.y_new.as_mut_slice()[..n],
            self.u[STAGES - 1].as_slice(),
        );
        for ((yni, yi), li) in yn.iter_mut().zip(ys).zip(last) {
            *yni = yi + li;
        }
        if n < w {
            // Q_1 = Q_0 + h Σ b_i z_i, and the error estimate where it is tested.
            let (u, jac, dfdt) = (&self.u, self.jac.as_slice(), self.dfdt.as_slice());
            let q = &mut self.y_new.as_mut_slice()[n..w];
            Self::quadrature_formula(u, jac, dfdt, n, w, &QUADRATURE.solution, h, q);
            for (qi, yi) in q.iter_mut().zip(&self.y.as_slice()[n..w]) {
                *qi += yi;
            }
            if self.quadratures_controlled {
                let e = &mut self.err.as_mut_slice()[n..w];
                Self::quadrature_formula(u, jac, dfdt, n, w, &QUADRATURE.error, h, e);
            }
        }
        Ok(())
    }

    /// `h Σ_i w_i z_i` into `out` (the quadrature lanes), with
    /// `z_i = g_i + h d_i ∂g/∂t + ∂g/∂y u_i^y`: `g_i` is kept in the quadrature lanes of
    /// `u_i`, `∂g/∂y` in the Jacobian's rows below the states', `∂g/∂t` in `dfdt`'s.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn quadrature_formula(
        u: &[S::Vector; STAGES],
        jac: &[f64],
        dfdt: &[f64],
        n: usize,
        w: usize,
        weights: &[f64; STAGES],
        h: f64,
        out: &mut [f64],
    ) {
        let wd: f64 = weights.iter().zip(&D).map(|(wi, di)| wi * di).sum();
        out.fill(0.0);
        for (wi, ui) in weights.iter().zip(u) {
            for (o, g) in out.iter_mut().zip(&ui.as_slice()[n..w]) {
                *o += wi * g;
            }
        }
        let hwd = h * wd;
        for (o, gt) in out.iter_mut().zip(&dfdt[n..w]) {
            *o += hwd * gt;
        }
        // ∂g/∂y Σ_i w_i u_i^y, column by column of ∂g/∂y.
        for col in 0..n {
            let sc: f64 = weights
                .iter()
                .zip(u)
                .map(|(wi, ui)| wi * ui.as_slice()[col])
                .sum();
            for (o, j) in out.iter_mut().zip(&jac[col * w + n..col * w + w]) {
                *o += j * sc;
            }
        }
        for o in out.iter_mut() {
            *o *= h;
        }
    }

    /// Stage `K`: its right-hand side (f at the step's start for the first), then
    /// `W u_K = f_K + h d_K ∂f/∂t + Σ_{j<K} (C_Kj / h) u_j`.
    #[inline(always)]
    fn stage<const K: usize>(&mut self, h: f64, inv_h: f64) -> Result<(), StageFailure> {
        let (n, nq, w) = (self.dim(), self.nq, self.width());
        if K > 0 {
            // The stage point's states (the quadratures' take no part).
            let ys = &mut self.stage_y.as_mut_slice()[..n];
            ys.copy_from_slice(&self.y.as_slice()[..n]);
            for (a, uj) in A[K].iter().zip(&self.u).take(K) {
                for (yi, ui) in ys.iter_mut().zip(uj.as_slice()) {
                    *yi += a * ui;
                }
            }
            let ts = self.t + NODES[K] * h;
            self.stats.rhs_evals += 1;
            // f_K into `stage_f`, g_K straight into the quadrature lanes of u_K, where the
            // step's quadrature formulas read it.
            let (ys, fs, gs) = (
                &self.stage_y.as_slice()[..n],
                &mut self.stage_f.as_mut_slice()[..n],
                &mut self.u[K].as_mut_slice()[n..n + nq],
            );
            let evaluated = if nq == 0 {
                self.problem.rhs(ts, ys, fs)
            } else {
                self.problem.rhs_with_quadratures(ts, ys, fs, gs)
            };
            match evaluated {
                Ok(()) => {}
                Err(e @ CallbackError::Recoverable(_)) => {
                    return Err(StageFailure::Recoverable(ts, e));
                }
                Err(source) => {
                    return Err(StageFailure::Fatal(SolverError::Callback {
                        what: "right-hand side",
                        t: ts,
                        source,
                    }));
                }
            }
            let (fs, gs) = (&self.stage_f.as_slice()[..n], &self.u[K].as_slice()[n..w]);
            if non_finite(fs, n).is_some() || non_finite(gs, nq).is_some() {
                let (i, v) = non_finite(fs, n)
                    .or_else(|| non_finite(gs, nq).map(|(i, v)| (n + i, v)))
                    .unwrap_or((0, f64::NAN));
                return Err(StageFailure::Recoverable(
                    ts,
                    CallbackError::Recoverable(format!("non-finite derivative dy[{i}]/dt = {v}")),
                ));
            }
        }
        {
            // Σ_j (C_Kj / h) u_j first, then f_K + h d_K ∂f/∂t: the earlier increments are
            // known before the stage's right-hand side, so only the last addition waits
            // for it.
            let (before, rest) = self.u.split_at_mut(K);
            let fs = if K == 0 {
                self.f.as_slice()
            } else {
                self.stage_f.as_slice()
            };
            // The quadrature lanes of u_K keep g_K for the step's quadrature formulas (the
            // later stages evaluate it there).
            let us = rest[0].as_mut_slice();
            if K == 0 {
                us[n..w].copy_from_slice(&fs[n..w]);
            }
            let us = &mut us[..n];
            let hd = h * D[K];
            if K == 0 {
                for ((ui, fi), di) in us.iter_mut().zip(fs).zip(self.dfdt.as_slice()) {
                    *ui = fi + hd * di;
                }
            } else {
                let c0 = C[K][0] * inv_h;
                for (ui, u0) in us.iter_mut().zip(before[0].as_slice()) {
                    *ui = c0 * u0;
                }
                for (j, uj) in before.iter().enumerate().skip(1) {
                    let c = C[K][j] * inv_h;
                    for (ui, uji) in us.iter_mut().zip(uj.as_slice()) {
                        *ui += c * uji;
                    }
                }
                for ((ui, fi), di) in us.iter_mut().zip(fs).zip(self.dfdt.as_slice()) {
                    *ui += fi + hd * di;
                }
            }
        }
        self.solve_w(K);
        Ok(())
    }

    /// Hairer's weighted RMS norm of the error estimate `u_8`, over the states and the
    /// controlled quadratures.
    fn error_norm(&self) -> f64 {
        let (n, w) = (self.dim(), self.width());
        let rtol = self.config.tolerances.rtol;
        let (y0, y1, atol) = (
            self.y.as_slice(),
            self.y_new.as_slice(),
            self.atol.as_slice(),
        );
        let weigh = |lanes: std::ops::Range<usize>, e: &[f64]| {
            let mut sum = 0.0;
            for i in lanes {
                let sk = atol[i] + rtol * y0[i].abs().max(y1[i].abs());
                let r = e[i] / sk;
                sum += r * r;
            }
            sum
        };
        let mut sum = weigh(0..n, self.u[STAGES - 1].as_slice());
        if self.quadratures_controlled {
            sum += weigh(n..w, self.err.as_slice());
        }
        (sum / self.n_controlled as f64).sqrt()
    }

    /// The dense output's `k_r = Σ_s H_rs u_s`: lane by lane on the states, through the
    /// quadrature formulas on the quadratures.
    fn fill_dense_output(&self, cache: &mut DenseCache<S::Vector>) {
        let (n, w) = (self.dim(), self.width());
        let (u, jac, dfdt) = (&self.u, self.step_jac.as_slice(), self.step_dfdt.as_slice());
        for (r, (k, hr)) in cache.k.iter_mut().zip(&H).enumerate() {
            let k = k.as_mut_slice();
            let ks = &mut k[..n];
            ks.fill(0.0);
            for (h, us) in hr.iter().zip(u) {
                for (ki, ui) in ks.iter_mut().zip(us.as_slice()) {
                    *ki += h * ui;
                }
            }
            if n < w {
                let kq = &mut k[n..w];
                Self::quadrature_formula(u, jac, dfdt, n, w, &QUADRATURE.dense[r], self.h_old, kq);
            }
        }
        cache.ready = true;
    }

    fn singular_failure(&self, column: usize) -> SolverError {
        SolverError::Backend(BackendFailure {
            backend: "rodas",
            function: "LU factorisation of I/(h gamma) - J",
            flag: -4,
            flag_name: "MATRIX_SINGULAR".into(),
            t: self.t,
            message: format!(
                "zero pivot in column {column}, five times in a row after halving the step"
            ),
        })
    }
}

impl<P: OdeSystem, S: Storage> Integrator for Rodas<P, S> {
    type Problem = P;

    fn name(&self) -> &'static str {
        "rodas5p"
    }

    fn problem(&self) -> &P {
        &self.problem
    }

    fn problem_mut(&mut self) -> &mut P {
        &mut self.problem
    }

    fn t(&self) -> f64 {
        self.t
    }

    fn y(&self) -> &[f64] {
        &self.y.as_slice()[..self.total()]
    }

    fn reinit(&mut self, t0: f64, y0: &[f64]) -> Result<(), SolverError> {
        if y0.len() != self.total() {
            return Err(SolverError::invalid(
                "y0",
                format!("{} values", y0.len()),
                format!("needs {} (states, then quadratures)", self.total()),
            ));
        }
        if !t0.is_finite() {
            return Err(SolverError::invalid("t0", t0, "must be finite"));
        }
        if let Some(i) = y0.iter().position(|v| !v.is_finite()) {
            return Err(SolverError::invalid(
                format!("y0[{i}]"),
                y0[i],
                "must be finite",
            ));
        }
        self.t = t0;
        self.t_old = t0;
        self.h_old = 0.0;
        self.dense.get_mut().ready = false;
        self.y.as_mut_slice()[..y0.len()].copy_from_slice(y0);
        self.f_fresh = false;
        self.jac_fresh = false;
        self.h = 0.0;
        self.h_acc = 0.0;
        self.err_acc_pow = 0.0;
        self.reject = false;
        self.tstop = None;
        self.stats = Stats {
            last_order: ORDER,
            current_order: ORDER,
            ..Stats::default()
        };
        Ok(())
    }

    fn set_stop_time(&mut self, tstop: f64) -> Result<(), SolverError> {
        if !tstop.is_finite() || tstop < self.t {
            return Err(SolverError::invalid(
                "stop time",
                tstop,
                format!("must be finite and >= t = {}", self.t),
            ));
        }
        self.tstop = Some(tstop);
        Ok(())
    }

    fn step(&mut self) -> Result<StepOutcome, SolverError> {
        if let Some(ts) = self.tstop
            && self.t >= ts
        {
            return Ok(StepOutcome::StopTime);
        }
        self.linearize()?;
        if self.h == 0.0 {
            self.h = match self.config.step.initial_step {
                Some(h) => h.min(self.h_max()),
                None => self.initial_step()?,
            };
            self.stats.initial_step = self.h;
        }
        // Attempts overwrite the increments the dense output reads.
        self.h_old = 0.0;
        self.dense.get_mut().ready = false;
        let expo = 1.0 / (EMBEDDED_ORDER as f64 + 1.0);
        let safe = self.config.safety;
        let (fac1, fac2) = (1.0 / self.config.fac_min, 1.0 / self.config.fac_max);
        let mut singular_in_a_row = 0;
        let mut last_failure: Option<(f64, CallbackError)> = None;
        loop {
            let mut h = self.h;
            if 0.1 * h.abs() <= self.t.abs() * UROUND
                || self.config.step.min_step.is_some_and(|hmin| h < hmin)
            {
                return Err(match last_failure {
                    Some((t, source)) => SolverError::Callback {
                        what: "right-hand side",
                        t,
                        source,
                    },
                    None => SolverError::StepSizeTooSmall { t: self.t, h },
                });
            }
            // rodas.f: stretch the step onto the stop time when within 0.01 % of it.
            let h_proposed = h;
            let mut last = false;
            if let Some(ts) = self.tstop
                && self.t + 1.0001 * h - ts >= 0.0
            {
                h = ts - self.t;
                last = true;
            }
            self.stats.attempted_steps += 1;
            if let Err(lu::Singular(column)) = self.factor_w(h) {
                singular_in_a_row += 1;
                if singular_in_a_row >= 5 {
                    return Err(self.singular_failure(self.active.as_slice()[column]));
                }
                self.h = 0.5 * h;
                self.reject = true;
                continue;
            }
            match self.stages(h) {
                Ok(()) => {}
                Err(StageFailure::Fatal(e)) => return Err(e),
                Err(StageFailure::Recoverable(t, e)) => {
                    // A stage left the right-hand side's domain: retry with a quarter step.
                    last_failure = Some((t, e));
                    self.h = 0.25 * h;
                    self.reject = true;
                    self.stats.error_test_failures += 1;
                    continue;
                }
            }
            let err = self.error_norm();
            // The one power of the step: Gustafsson's (err²/err_acc)^(1/5) is
            // err_pow² / err_acc^(1/5), the latter kept from the last accepted step.
            let err_pow = err.powf(expo);
            let mut fac = (err_pow / safe).clamp(fac2, fac1);
            let mut h_new = h / fac;
            if err <= 1.0 {
                self.stats.steps += 1;
                if self.config.predictive {
                    if self.stats.steps > 1 {
                        let facgus = ((self.h_acc / h) * (err_pow * err_pow / self.err_acc_pow)
                            / safe)
                            .clamp(fac2, fac1);
                        fac = fac.max(facgus);
                        h_new = h / fac;
                    }
                    self.h_acc = h;
                    // max(err, 1e-2)^(1/5), as rodas.f floors the remembered error.
                    self.err_acc_pow = err_pow.max(ERR_FLOOR_POW);
                }
                // Copies, not swaps: a swap of inline arrays moves each twice.
                self.y_old.clone_from(&self.y);
                self.y.clone_from(&self.y_new);
                if self.nq > 0 {
                    self.step_jac.clone_from(&self.jac);
                    self.step_dfdt.clone_from(&self.dfdt);
                }
                self.f_fresh = false;
                self.jac_fresh = false;
                self.t_old = self.t;
                self.h_old = h;
                // Land on the stop time exactly, not on t + (ts - t), which can round off it.
                self.t = if last {
                    self.tstop.unwrap_or(self.t + h)
                } else {
                    self.t + h
                };
                if let Some(hmax) = self.config.step.max_step {
                    h_new = h_new.min(hmax);
                }
                if self.reject {
                    h_new = h_new.min(h);
                }
                self.reject = false;
                // After landing on the stop time, offer the step the controller wanted
                // before it was cut to fit (rodas.f's HOPT).
                self.h = if last { h_proposed } else { h_new };
                self.stats.last_step = h;
                self.stats.current_step = self.h;
                if non_finite(self.y.as_slice(), self.n + self.nq).is_some() {
                    return Err(SolverError::NonFinite { t: self.t });
                }
                if last {
                    self.tstop = None;
                    return Ok(StepOutcome::StopTime);
                }
                return Ok(StepOutcome::Step);
            }
            self.reject = true;
            self.h = h_new;
            if self.stats.steps >= 1 {
                self.stats.error_test_failures += 1;
            }
        }
    }

    fn advance(&mut self, tout: f64, y_out: &mut [f64]) -> Result<(f64, StepOutcome), SolverError> {
        if tout < self.t {
            return Err(SolverError::TimeOutOfRange {
                t: tout,
                lo: self.t,
                hi: f64::INFINITY,
            });
        }
        let max_steps = self.config.step.max_steps.unwrap_or(u64::MAX);
        let mut taken = 0;
        while self.t < tout {
            if taken == max_steps {
                return Err(SolverError::TooManySteps {
                    t: self.t,
                    tout,
                    max_steps,
                });
            }
            taken += 1;
            if self.step()? == StepOutcome::StopTime {
                y_out.copy_from_slice(self.y());
                return Ok((self.t, StepOutcome::StopTime));
            }
        }
        self.dense(tout, 0, y_out)?;
        Ok((tout, StepOutcome::Step))
    }

    fn dense(&self, t: f64, k: usize, out: &mut [f64]) -> Result<(), SolverError> {
        // The states and quadratures, or the states alone.
        let total = out.len();
        if total != self.total() && total != self.dim() {
            return Err(SolverError::invalid("out", out.len(), "wrong length"));
        }
        if t == self.t && k == 0 {
            out.copy_from_slice(&self.y()[..total]);
            return Ok(());
        }
        if t == self.t && k == 1 && self.f_fresh {
            out.copy_from_slice(&self.f.as_slice()[..total]);
            return Ok(());
        }
        let (lo, hi) = (self.t_old, self.t);
        if self.h_old == 0.0 || t < lo || t > hi {
            return Err(SolverError::TimeOutOfRange { t, lo, hi });
        }
        if k > 1 {
            return Err(SolverError::invalid(
                "k",
                k,
                "Rodas5P dense output gives k = 0 or 1",
            ));
        }
        let mut cache = self.dense.borrow_mut();
        if !cache.ready {
            self.fill_dense_output(&mut cache);
        }
        let h = self.h_old;
        let th = (t - self.t_old) / h;
        let th1 = 1.0 - th;
        let (y0, y1) = (self.y_old.as_slice(), self.y.as_slice());
        let [k0, k1, k2] = &cache.k;
        let lanes = out
            .iter_mut()
            .zip(k0.as_slice())
            .zip(k1.as_slice())
            .zip(k2.as_slice())
            .zip(y0)
            .zip(y1);
        if k == 0 {
            for (((((o, k0), k1), k2), y0), y1) in lanes {
                let q = k0 + th * (k1 + th * k2);
                *o = th1 * y0 + th * (y1 + th1 * q);
            }
        } else {
            for (((((o, k0), k1), k2), y0), y1) in lanes {
                let q = k0 + th * (k1 + th * k2);
                let dq = k1 + 2.0 * th * k2;
                *o = (y1 - y0 + (1.0 - 2.0 * th) * q + th * th1 * dq) / h;
            }
        }
        Ok(())
    }

    fn derivative(&mut self) -> Result<&[f64], SolverError> {
        // f at the current point is what the next step starts with: evaluating it here
        // saves the step its own evaluation (and with a fused evaluation, its derivatives).
        // The derivatives only where a step follows: not at the stop time just reached.
        if !self.f_fresh {
            if self.tstop.is_some() && self.problem.has_rhs_and_jacobian() {
                self.linearize()?;
            } else {
                self.eval_f()?;
            }
        }
        Ok(&self.f.as_slice()[..self.n])
    }

    fn last_step_start(&self) -> f64 {
        self.t_old
    }

    fn stats(&self) -> Stats {
        self.stats.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_floor_is_a_hundredth_to_the_controllers_power() {
        let expo = 1.0 / (EMBEDDED_ORDER as f64 + 1.0);
        assert!((ERR_FLOOR_POW - 0.01f64.powf(expo)).abs() <= f64::EPSILON * ERR_FLOOR_POW);
    }
}
