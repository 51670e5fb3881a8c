//! Native Rodas5P: a Rosenbrock–Wanner method of order 5 with an embedded method of order 4,
//! L-stable, stiffly accurate, with a dense output of order 4 (Steinebach 2023; the tableau
//! and its sources are in `tableau.rs`, with the order conditions tested there).
//!
//! A one-step method with no Newton iteration: each step evaluates the Jacobian (and ∂f/∂t)
//! once, factors `W = I/(hγ) − J` once, and solves eight linear systems, one per stage. A
//! restart therefore costs nothing beyond a first step size: no history to rebuild, no order
//! to climb back up. Stiff and non-stiff parts are treated alike.
//!
//! Storage is generic ([`crate::storage`]): [`Rodas::new_fixed`] keeps every vector and the
//! n × n matrices in arrays of a const-generic size N (no heap allocation in a step, loops of
//! known length), [`Rodas::new`] keeps them on the heap for any n. The arithmetic is the same.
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

use nalgebra::DMatrixViewMut;

use crate::ode::{
    BackendFailure, CallbackError, Integrator, OdeSystem, SolverError, Stats, StepControl,
    StepOutcome, Tolerances,
};
use crate::storage::{Buffer, Fixed, Heap, IndexBuffer, Storage};
use tableau::{A, C, D, GAMMA, H, NODES, STAGES};

const UROUND: f64 = f64::EPSILON;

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
        }
    }
}

impl RodasConfig {
    fn validate(&self, n: usize) -> Result<(), SolverError> {
        self.tolerances.validate(n)?;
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
/// ([`Heap`] by default; [`Fixed<N>`] through [`Rodas::new_fixed`]).
pub struct Rodas<P: OdeSystem, S: Storage = Heap> {
    problem: P,
    config: RodasConfig,
    n: usize,
    t: f64,
    y: S::Vector,
    /// f(t, y) at the current point, valid while `f_fresh`.
    f: S::Vector,
    f_fresh: bool,
    /// ∂f/∂t and ∂f/∂y at the start of the step being attempted.
    dfdt: S::Vector,
    jac: S::Matrix,
    /// The factors of W's block on the active columns (r × r, leading dimension r).
    lu: S::Matrix,
    pivots: S::Pivots,
    /// Columns of J that are not identically zero at this step (`active[..n_active]`), and
    /// the rest (`passive[..n - n_active]`): a state no right-hand side depends on (a
    /// quadrature) has `W[:, q] = e_q / (hγ)`, so its increment follows from the active ones
    /// without entering the factorisation.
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
    /// Stage point, stage right-hand side.
    stage_y: S::Vector,
    stage_f: S::Vector,
    y_new: S::Vector,
    /// y at the start of the last accepted step.
    y_old: S::Vector,
    atol: S::Vector,
    t_old: f64,
    /// Size of the last accepted step; 0 while there is none to interpolate on.
    h_old: f64,
    /// Step size to try next; 0 before the first step (then `HINIT` picks it).
    h: f64,
    /// Gustafsson's memory: the last accepted step and its error.
    h_acc: f64,
    err_acc: f64,
    reject: bool,
    tstop: Option<f64>,
    stats: Stats,
}

impl<P: OdeSystem> Rodas<P, Heap> {
    /// Create an integrator for `problem` from `(t0, y0)`, any dimension, on the heap.
    pub fn new(problem: P, t0: f64, y0: &[f64], config: &RodasConfig) -> Result<Self, SolverError> {
        Self::build(problem, t0, y0, config)
    }
}

impl<P: OdeSystem, const N: usize> Rodas<P, Fixed<N>> {
    /// Create an integrator for a problem of exactly `N` states from `(t0, y0)`, with every
    /// vector and matrix in arrays of length N (no heap allocation while stepping).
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

impl<P: OdeSystem, S: Storage> Rodas<P, S> {
    fn build(problem: P, t0: f64, y0: &[f64], config: &RodasConfig) -> Result<Self, SolverError> {
        let n = problem.dim();
        if n == 0 {
            return Err(SolverError::invalid(
                "dimension",
                0,
                "the problem has no states",
            ));
        }
        if let Some(fixed) = S::FIXED
            && fixed != n
        {
            return Err(SolverError::invalid(
                "dimension",
                n,
                format!("this integrator holds exactly {fixed} states"),
            ));
        }
        config.validate(n)?;
        let v = || S::Vector::zeroed(n);
        let mut atol = v();
        for (i, a) in atol.as_mut_slice().iter_mut().enumerate() {
            *a = config.tolerances.atol.get(i);
        }
        let mut me = Rodas {
            problem,
            config: config.clone(),
            n,
            t: t0,
            y: v(),
            f: v(),
            f_fresh: false,
            dfdt: v(),
            jac: S::Matrix::zeroed(n * n),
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
            y_old: v(),
            atol,
            t_old: t0,
            h_old: 0.0,
            h: 0.0,
            h_acc: 0.0,
            err_acc: 0.0,
            reject: false,
            tstop: None,
            stats: Stats::default(),
        };
        me.reinit(t0, y0)?;
        Ok(me)
    }

    /// The dimension, a compile-time constant for [`Fixed<N>`].
    #[inline(always)]
    fn dim(&self) -> usize {
        S::dim(self.n)
    }

    /// f(t, y) into `self.f`, counted.
    fn eval_f(&mut self) -> Result<(), SolverError> {
        let t = self.t;
        self.stats.rhs_evals += 1;
        self.problem
            .rhs(t, self.y.as_slice(), self.f.as_mut_slice())
            .map_err(|source| SolverError::Callback {
                what: "right-hand side",
                t,
                source,
            })?;
        if self.f.as_slice().iter().any(|v| !v.is_finite()) {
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
    /// and `h^5 · max(‖f‖, ‖y''‖) = 0.01`. Uses `stage_y` and `stage_f` as scratch.
    fn initial_step(&mut self) -> Result<f64, SolverError> {
        let n = self.dim();
        let rtol = self.config.tolerances.rtol;
        let h_max = self.h_max();
        let (mut dnf, mut dny) = (0.0, 0.0);
        {
            let (y, f, atol) = (self.y.as_slice(), self.f.as_slice(), self.atol.as_slice());
            for i in 0..n {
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
        self.problem
            .rhs(t1, self.stage_y.as_slice(), self.stage_f.as_mut_slice())
            .map_err(|source| SolverError::Callback {
                what: "right-hand side",
                t: t1,
                source,
            })?;
        let mut der2: f64 = 0.0;
        {
            let (y, f, f1, atol) = (
                self.y.as_slice(),
                self.f.as_slice(),
                self.stage_f.as_slice(),
                self.atol.as_slice(),
            );
            for i in 0..n {
                let sk = atol[i] + rtol * y[i].abs();
                der2 += ((f1[i] - f[i]) / sk).powi(2);
            }
        }
        let der2 = der2.sqrt() / h;
        let der12 = der2.abs().max(dnf.sqrt());
        let h1 = if der12 <= 1e-15 {
            (h.abs() * 1e-3).max(1e-6)
        } else {
            (0.01 / der12).powf(1.0 / 5.0)
        };
        let h = (100.0 * h.abs()).min(h1).min(h_max);
        if !(h.is_finite() && h > 0.0) {
            return Err(SolverError::StepSizeTooSmall { t: self.t, h });
        }
        Ok(h)
    }

    /// ∂f/∂y and ∂f/∂t at the current point (f is fresh).
    fn differentiate(&mut self) -> Result<(), SolverError> {
        let n = self.dim();
        let t = self.t;
        self.stats.jac_evals += 1;
        let jac = self.jac.as_mut_slice();
        jac.fill(0.0);
        if self.problem.has_jacobian() {
            let view = DMatrixViewMut::from_slice(jac, n, n);
            self.problem
                .jacobian(t, self.y.as_slice(), self.f.as_slice(), view)
                .map_err(|source| SolverError::Callback {
                    what: "Jacobian",
                    t,
                    source,
                })?;
        } else {
            // rodas.f's forward differences, column by column.
            let y = self.y.as_mut_slice();
            for col in 0..n {
                let saved = y[col];
                let delta = (UROUND * saved.abs().max(1e-5)).sqrt();
                y[col] = saved + delta;
                self.stats.ls_rhs_evals += 1;
                let r = self.problem.rhs(t, y, self.stage_f.as_mut_slice());
                y[col] = saved;
                r.map_err(|source| SolverError::Callback {
                    what: "right-hand side",
                    t,
                    source,
                })?;
                let (fp, f0) = (self.stage_f.as_slice(), self.f.as_slice());
                for row in 0..n {
                    jac[col * n + row] = (fp[row] - f0[row]) / delta;
                }
            }
        }
        let dfdt = self.dfdt.as_mut_slice();
        dfdt.fill(0.0);
        if self.problem.has_time_derivative() {
            self.problem
                .time_derivative(t, self.y.as_slice(), self.f.as_slice(), dfdt)
                .map_err(|source| SolverError::Callback {
                    what: "time derivative",
                    t,
                    source,
                })?;
        } else {
            let delta = (UROUND * t.abs().max(1e-5)).sqrt();
            self.stats.ls_rhs_evals += 1;
            self.problem
                .rhs(t + delta, self.y.as_slice(), self.stage_f.as_mut_slice())
                .map_err(|source| SolverError::Callback {
                    what: "right-hand side",
                    t: t + delta,
                    source,
                })?;
            let (fp, f0) = (self.stage_f.as_slice(), self.f.as_slice());
            for i in 0..n {
                dfdt[i] = (fp[i] - f0[i]) / delta;
            }
        }
        let bad = |v: &[f64]| v.iter().any(|x| !x.is_finite());
        if bad(self.jac.as_slice()) || bad(self.dfdt.as_slice()) {
            return Err(SolverError::NonFinite { t });
        }
        let (jac, active, passive) = (
            self.jac.as_slice(),
            self.active.as_mut_slice(),
            self.passive.as_mut_slice(),
        );
        let (mut r, mut q) = (0, 0);
        for col in 0..n {
            if jac[col * n..(col + 1) * n].iter().any(|v| *v != 0.0) {
                active[r] = col;
                r += 1;
            } else {
                passive[q] = col;
                q += 1;
            }
        }
        self.n_active = r;
        Ok(())
    }

    /// W = I/(hγ) − J restricted to the active columns (and rows), factored into `lu`.
    fn factor_w(&mut self, h: f64) -> Result<(), lu::Singular> {
        let n = self.dim();
        let r = self.n_active;
        self.h_gamma = h * GAMMA;
        let diag = 1.0 / self.h_gamma;
        let (jac, w, active) = (
            self.jac.as_slice(),
            self.lu.as_mut_slice(),
            &self.active.as_slice()[..r],
        );
        for (b, &col) in active.iter().enumerate() {
            for (a, &row) in active.iter().enumerate() {
                w[b * r + a] = -jac[col * n + row];
            }
            w[b * r + b] += diag;
        }
        self.stats.ls_setups += 1;
        lu::factor(&mut w[..r * r], r, &mut self.pivots.as_mut_slice()[..r])
    }

    /// Solve W x = b in place: the active block through its LU factors, then each passive
    /// component from `(1/(hγ)) x_q − Σ_active J_qj x_j = b_q`.
    #[inline(always)]
    fn solve_w(
        n: usize,
        r: usize,
        h_gamma: f64,
        (lu_, pivots, active, passive): (&[f64], &[usize], &[usize], &[usize]),
        jac: &[f64],
        reduced: &mut [f64],
        b: &mut [f64],
    ) {
        let (active, passive) = (&active[..r], &passive[..n - r]);
        let x = &mut reduced[..r];
        for (xa, &col) in x.iter_mut().zip(active) {
            *xa = b[col];
        }
        lu::solve(&lu_[..r * r], r, &pivots[..r], x);
        for &q in passive {
            let mut acc = b[q];
            for (xa, &col) in x.iter().zip(active) {
                acc += jac[col * n + q] * xa;
            }
            b[q] = h_gamma * acc;
        }
        for (xa, &col) in x.iter().zip(active) {
            b[col] = *xa;
        }
    }

    /// The eight stages of a step of size `h` into `u`, and the new solution into `y_new`.
    fn stages(&mut self, h: f64) -> Result<(), StageFailure> {
        let n = self.dim();
        let t = self.t;
        let inv_h = 1.0 / h;
        for s in 0..STAGES {
            // The right-hand side of stage s, built in `stage_f`.
            if s > 0 {
                let ys = self.stage_y.as_mut_slice();
                ys.copy_from_slice(self.y.as_slice());
                for (a, uj) in A[s].iter().zip(&self.u).take(s) {
                    let (a, uj) = (*a, uj.as_slice());
                    for i in 0..n {
                        ys[i] += a * uj[i];
                    }
                }
                let ts = t + NODES[s] * h;
                self.stats.rhs_evals += 1;
                match self
                    .problem
                    .rhs(ts, self.stage_y.as_slice(), self.stage_f.as_mut_slice())
                {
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
                if let Some(i) = self.stage_f.as_slice().iter().position(|v| !v.is_finite()) {
                    let v = self.stage_f.as_slice()[i];
                    return Err(StageFailure::Recoverable(
                        ts,
                        CallbackError::Recoverable(format!(
                            "non-finite derivative dy[{i}]/dt = {v}"
                        )),
                    ));
                }
            } else {
                self.stage_f
                    .as_mut_slice()
                    .copy_from_slice(self.f.as_slice());
            }
            let (before, rest) = self.u.split_at_mut(s);
            let us = rest[0].as_mut_slice();
            let fs = self.stage_f.as_slice();
            let hd = h * D[s];
            let dfdt = self.dfdt.as_slice();
            for i in 0..n {
                us[i] = fs[i] + hd * dfdt[i];
            }
            for (j, uj) in before.iter().enumerate() {
                let c = C[s][j] * inv_h;
                let uj = uj.as_slice();
                for i in 0..n {
                    us[i] += c * uj[i];
                }
            }
            Self::solve_w(
                n,
                self.n_active,
                self.h_gamma,
                (
                    self.lu.as_slice(),
                    self.pivots.as_slice(),
                    self.active.as_slice(),
                    self.passive.as_slice(),
                ),
                self.jac.as_slice(),
                self.reduced.as_mut_slice(),
                us,
            );
        }
        // Stiffly accurate: the last stage point plus the last increment.
        let (ys, yn, last) = (
            self.stage_y.as_slice(),
            self.y_new.as_mut_slice(),
            self.u[STAGES - 1].as_slice(),
        );
        for i in 0..n {
            yn[i] = ys[i] + last[i];
        }
        Ok(())
    }

    /// Hairer's weighted RMS norm of the error estimate `u_8`.
    fn error_norm(&self) -> f64 {
        let n = self.dim();
        let rtol = self.config.tolerances.rtol;
        let (y0, y1, e, atol) = (
            self.y.as_slice(),
            self.y_new.as_slice(),
            self.u[STAGES - 1].as_slice(),
            self.atol.as_slice(),
        );
        let mut sum = 0.0;
        for i in 0..n {
            let sk = atol[i] + rtol * y0[i].abs().max(y1[i].abs());
            let r = e[i] / sk;
            sum += r * r;
        }
        (sum / n as f64).sqrt()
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
        self.y.as_slice()
    }

    fn reinit(&mut self, t0: f64, y0: &[f64]) -> Result<(), SolverError> {
        if y0.len() != self.n {
            return Err(SolverError::invalid(
                "y0",
                format!("{} values", y0.len()),
                format!("needs {}", self.n),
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
        self.y.as_mut_slice().copy_from_slice(y0);
        self.f_fresh = false;
        self.h = 0.0;
        self.h_acc = 0.0;
        self.err_acc = 0.0;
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
        if !self.f_fresh {
            self.eval_f()?;
        }
        if self.h == 0.0 {
            self.h = match self.config.step.initial_step {
                Some(h) => h.min(self.h_max()),
                None => self.initial_step()?,
            };
            self.stats.initial_step = self.h;
        }
        // Attempts overwrite the increments the dense output reads.
        self.h_old = 0.0;
        self.differentiate()?;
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
            let mut fac = (err.powf(expo) / safe).clamp(fac2, fac1);
            let mut h_new = h / fac;
            if err <= 1.0 {
                self.stats.steps += 1;
                if self.config.predictive {
                    if self.stats.steps > 1 {
                        let facgus = ((self.h_acc / h) * (err * err / self.err_acc).powf(expo)
                            / safe)
                            .clamp(fac2, fac1);
                        fac = fac.max(facgus);
                        h_new = h / fac;
                    }
                    self.h_acc = h;
                    self.err_acc = err.max(1e-2);
                }
                std::mem::swap(&mut self.y_old, &mut self.y);
                std::mem::swap(&mut self.y, &mut self.y_new);
                self.f_fresh = false;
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
                if self.y.as_slice().iter().any(|v| !v.is_finite()) {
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
                y_out.copy_from_slice(self.y.as_slice());
                return Ok((self.t, StepOutcome::StopTime));
            }
        }
        self.dense(tout, 0, y_out)?;
        Ok((tout, StepOutcome::Step))
    }

    fn dense(&self, t: f64, k: usize, out: &mut [f64]) -> Result<(), SolverError> {
        let n = self.dim();
        if out.len() != self.n {
            return Err(SolverError::invalid("out", out.len(), "wrong length"));
        }
        if t == self.t && k == 0 {
            out.copy_from_slice(self.y.as_slice());
            return Ok(());
        }
        if t == self.t && k == 1 && self.f_fresh {
            out.copy_from_slice(self.f.as_slice());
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
        let h = self.h_old;
        let th = (t - self.t_old) / h;
        let th1 = 1.0 - th;
        let (y0, y1) = (self.y_old.as_slice(), self.y.as_slice());
        for i in 0..n {
            // k_r = Σ_s H_rs u_s, component i.
            let mut kr = [0.0; 3];
            for (s, us) in self.u.iter().enumerate() {
                let v = us.as_slice()[i];
                kr[0] += H[0][s] * v;
                kr[1] += H[1][s] * v;
                kr[2] += H[2][s] * v;
            }
            let q = kr[0] + th * (kr[1] + th * kr[2]);
            out[i] = if k == 0 {
                th1 * y0[i] + th * (y1[i] + th1 * q)
            } else {
                let dq = kr[1] + 2.0 * th * kr[2];
                (y1[i] - y0[i] + (1.0 - 2.0 * th) * q + th * th1 * dq) / h
            };
        }
        Ok(())
    }

    fn derivative(&mut self) -> Result<&[f64], SolverError> {
        // f at the current point is what the next step starts with: evaluating it here
        // saves the step its own evaluation.
        if !self.f_fresh {
            self.eval_f()?;
        }
        Ok(self.f.as_slice())
    }

    fn last_step_start(&self) -> f64 {
        self.t_old
    }

    fn stats(&self) -> Stats {
        self.stats.clone()
    }
}
