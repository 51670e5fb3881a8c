//! Native Dormand–Prince 5(4), after Hairer's `DOPRI5`: FSAL, PI step-size control with Lund
//! stabilisation, Hairer's initial-step heuristic, the stiffness test, and the 4th-order
//! continuous extension for dense output. Needs no C library.
//!
//! The control logic follows `dopri5.f` (Hairer & Wanner) line by line, so its step and
//! evaluation counts match the published ones (the Arenstorf test in `tests/rk45.rs`).
//! Integration runs forward in time.
//!
//! Quadratures ([`OdeSystem::num_quadratures`]) are integrated natively: every stage
//! evaluates `f` and `g` together ([`OdeSystem::rhs_with_quadratures`]) at the stage's states,
//! the quadratures advance with the same weights, and they enter the error test (and the
//! initial-step heuristic) only as [`Rk45Config::quadratures`] says. The stiffness test looks
//! at the states alone. With every quadrature under control the arithmetic is that of the
//! quadratures integrated as states, operation for operation.
//!
//! Storage is generic ([`crate::storage`]): [`Rk45::new`] keeps the stages on the heap for any
//! dimension, [`Rk45::new_fixed`] and [`Rk45::with_storage`] in arrays of const-generic sizes
//! (no heap allocation, loops of known length). The arithmetic is the same operation for
//! operation, so every storage gives bit-identical results.

mod tableau;

use crate::ode::{
    CallbackError, Integrator, OdeSystem, QuadratureControl, SolverError, Stats, StepControl,
    StepOutcome, Tolerances,
};
use crate::storage::{Buffer, Fixed, Heap, Storage, error_weights, eval_rhs, non_finite};
use tableau::{A, C, D, E};

use std::cell::RefCell;

/// Hairer's `RCONT` for the last accepted step, and whether it is up to date.
#[derive(Debug, Clone)]
struct DenseCache<V> {
    rcont: [V; 5],
    ready: bool,
}

/// Options for [`Rk45::new`]; `Default` is Hairer's.
#[derive(Debug, Clone, PartialEq)]
pub struct Rk45Config {
    /// Relative and absolute tolerances.
    pub tolerances: Tolerances,
    /// Step-size limits and the step budget per [`Integrator::advance`].
    pub step: StepControl,
    /// Safety factor of the step-size prediction (0.9).
    pub safety: f64,
    /// Lower bound of `h_new / h` (0.2).
    pub fac_min: f64,
    /// Upper bound of `h_new / h` (10).
    pub fac_max: f64,
    /// Lund stabilisation exponent β of the PI controller (0.04).
    pub beta: f64,
    /// Run the stiffness test every this many accepted steps (1000); 0 turns it off.
    pub stiffness_check_interval: u64,
    /// Error control of the problem's quadratures (off: they never shrink a step).
    pub quadratures: QuadratureControl,
}

impl Default for Rk45Config {
    fn default() -> Self {
        Rk45Config {
            tolerances: Tolerances::default(),
            step: StepControl::default(),
            safety: 0.9,
            fac_min: 0.2,
            fac_max: 10.0,
            beta: 0.04,
            stiffness_check_interval: 1000,
            quadratures: QuadratureControl::Off,
        }
    }
}

/// The Dormand–Prince integrator over a problem `P`, with vectors in storage `S`
/// ([`Heap`] by default; [`Fixed<N>`] through [`Rk45::new_fixed`]).
pub struct Rk45<P: OdeSystem, S: Storage = Heap> {
    problem: P,
    config: Rk45Config,
    /// States and quadratures.
    n: usize,
    nq: usize,
    t: f64,
    /// States then quadratures (then zero padding, in fixed storage).
    y: S::Vector,
    /// Stage derivatives f and g; `k[0]` is at the current point (FSAL).
    k: [S::Vector; 7],
    /// A stage's states (its quadrature lanes are not used: nothing depends on them).
    y_stage: S::Vector,
    y_new: S::Vector,
    y_err: S::Vector,
    /// Dense-output coefficients of the last accepted step (Hairer's `RCONT`), computed on
    /// the first request through `&self` (most steps are never interpolated).
    dense: RefCell<DenseCache<S::Vector>>,
    last_stage_failure: Option<(f64, CallbackError)>,
    /// Absolute tolerance per lane; infinite for a quadrature out of the error test.
    atol: S::Vector,
    /// Components in the error test: the states and the controlled quadratures.
    n_controlled: usize,
    /// Whether any quadrature is in the error test.
    quadratures_controlled: bool,
    t_old: f64,
    h_old: f64,
    /// Step size to try next; 0 before the first step (then Hairer's heuristic picks it).
    h: f64,
    fac_old: f64,
    /// `fac_old^β`, the Lund factor, computed once per accepted step (not per attempt).
    fac_old_pow: f64,
    reject: bool,
    tstop: Option<f64>,
    k1_fresh: bool,
    stats: Stats,
    stiff_count: u32,
    nonstiff_count: u32,
}

const UROUND: f64 = f64::EPSILON;

impl<P: OdeSystem> Rk45<P, Heap> {
    /// Create an integrator for `problem` from `(t0, y0)`, any dimension, on the heap.
    pub fn new(problem: P, t0: f64, y0: &[f64], config: &Rk45Config) -> Result<Self, SolverError> {
        Self::build(problem, t0, y0, config)
    }
}

impl<P: OdeSystem, const N: usize> Rk45<P, Fixed<N>> {
    /// Create an integrator for a problem of exactly `N` states and no quadratures from
    /// `(t0, y0)`, with every stage in arrays of length N (no heap allocation while stepping).
    pub fn new_fixed(
        problem: P,
        t0: f64,
        y0: &[f64; N],
        config: &Rk45Config,
    ) -> Result<Self, SolverError> {
        Self::build(problem, t0, y0, config)
    }
}

impl<P: OdeSystem, S: Storage> Rk45<P, S> {
    /// Create an integrator in storage `S` (for [`Fixed<S, W>`]: exactly S states, and
    /// states plus quadratures at most W) from `(t0, y0)`, `y0` the states then the
    /// quadratures.
    pub fn with_storage(
        problem: P,
        t0: f64,
        y0: &[f64],
        config: &Rk45Config,
    ) -> Result<Self, SolverError> {
        Self::build(problem, t0, y0, config)
    }

    fn build(problem: P, t0: f64, y0: &[f64], config: &Rk45Config) -> Result<Self, SolverError> {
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
        config.tolerances.validate(n)?;
        config.quadratures.validate(nq)?;
        config.step.validate()?;
        // (name, value, lower bound, upper bound, whether the lower bound itself is allowed):
        // β = 0 turns the Lund stabilisation off and is a legitimate choice.
        for (name, v, lo, hi, lo_ok) in [
            ("safety", config.safety, 0.0, 1.0, false),
            ("fac_min", config.fac_min, 0.0, 1.0, false),
            ("beta", config.beta, 0.0, 0.2, true),
        ] {
            let above = v > lo || (lo_ok && v == lo);
            if !(v.is_finite() && above && v < hi) {
                return Err(SolverError::invalid(
                    name,
                    v,
                    format!("must lie in ({lo}, {hi})"),
                ));
            }
        }
        if !(config.fac_max.is_finite() && config.fac_max > 1.0) {
            return Err(SolverError::invalid(
                "fac_max",
                config.fac_max,
                "must be finite and > 1",
            ));
        }
        let zeros = || S::Vector::zeroed(n + nq);
        let (atol, n_controlled) = error_weights(
            &config.tolerances.atol,
            &config.quadratures,
            n,
            nq,
            S::width(n, nq),
        );
        let mut me = Self {
            problem,
            config: config.clone(),
            n,
            nq,
            t: t0,
            y: zeros(),
            k: std::array::from_fn(|_| zeros()),
            y_stage: zeros(),
            y_new: zeros(),
            y_err: zeros(),
            dense: RefCell::new(DenseCache {
                rcont: std::array::from_fn(|_| zeros()),
                ready: false,
            }),
            last_stage_failure: None,
            atol,
            n_controlled,
            quadratures_controlled: n_controlled > n,
            t_old: t0,
            h_old: 0.0,
            h: 0.0,
            fac_old: 1e-4,
            fac_old_pow: 1.0,
            reject: false,
            tstop: None,
            k1_fresh: false,
            stats: Stats::default(),
            stiff_count: 0,
            nonstiff_count: 0,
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

    /// Evaluate f and g into `k[stage]` at `(t, y_or_stage)`.
    fn eval(&mut self, stage: usize, t: f64, use_stage: bool) -> Result<(), CallbackError> {
        self.stats.rhs_evals += 1;
        let (n, nq) = (self.dim(), self.nq);
        let y = if use_stage {
            self.y_stage.as_slice()
        } else {
            self.y_new.as_slice()
        };
        let k = self.k[stage].as_mut_slice();
        eval_rhs(&mut self.problem, t, y, k, n, nq)?;
        if let Some((i, v)) = non_finite(k, n + nq) {
            return Err(CallbackError::Recoverable(format!(
                "non-finite derivative dy[{i}]/dt = {v}"
            )));
        }
        Ok(())
    }

    /// Largest first step: the step bound, else the distance to the stop time (Hairer's
    /// default `HMAX = XEND - X`, used only by `HINIT`).
    fn h_max(&self) -> f64 {
        match (self.config.step.max_step, self.tstop) {
            (Some(h), _) => h,
            (None, Some(ts)) => (ts - self.t).abs().max(f64::MIN_POSITIVE),
            (None, None) => f64::INFINITY,
        }
    }

    /// f(t, y) into k[0], and the first step size (Hairer's `HINIT` unless one was given).
    fn start(&mut self) -> Result<(), SolverError> {
        let t = self.t;
        let (n, nq) = (self.dim(), self.nq);
        self.stats.rhs_evals += 1;
        let rhs = eval_rhs(
            &mut self.problem,
            t,
            self.y.as_slice(),
            self.k[0].as_mut_slice(),
            n,
            nq,
        );
        rhs.map_err(|source| SolverError::Callback {
            what: "right-hand side",
            t,
            source,
        })?;
        if non_finite(self.k[0].as_slice(), n + nq).is_some() {
            return Err(SolverError::NonFinite { t });
        }
        self.k1_fresh = true;
        if self.h == 0.0 {
            self.h = match self.config.step.initial_step {
                Some(h) => h.min(self.h_max()),
                None => self.initial_step()?,
            };
            self.stats.initial_step = self.h;
        }
        Ok(())
    }

    /// Hairer's `HINIT`: an explicit Euler step estimates the second derivative, and the step
    /// is chosen so that `h^5 · max(‖f‖, ‖y''‖) = 0.01`, in the norm of the error test (the
    /// quadratures out of it weigh nothing).
    fn initial_step(&mut self) -> Result<f64, SolverError> {
        let (n, nq) = (self.dim(), self.nq);
        let ew = self.error_width();
        let h_max = self.h_max();
        let rtol = self.config.tolerances.rtol;
        let (mut dnf, mut dny) = (0.0, 0.0);
        {
            let (y, k0, atol) = (
                self.y.as_slice(),
                self.k[0].as_slice(),
                self.atol.as_slice(),
            );
            for i in 0..ew {
                let sk = atol[i] + rtol * y[i].abs();
                dnf += (k0[i] / sk).powi(2);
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
            let (y, k0) = (self.y.as_slice(), self.k[0].as_slice());
            let ys = self.y_stage.as_mut_slice();
            for i in 0..n {
                ys[i] = y[i] + h * k0[i];
            }
        }
        let t1 = self.t + h;
        self.stats.rhs_evals += 1;
        // k[1] is free before the first step: use it for f(t + h, y + h f).
        let rhs = eval_rhs(
            &mut self.problem,
            t1,
            self.y_stage.as_slice(),
            self.k[1].as_mut_slice(),
            n,
            nq,
        );
        rhs.map_err(|source| SolverError::Callback {
            what: "right-hand side",
            t: t1,
            source,
        })?;
        let mut der2: f64 = 0.0;
        {
            let (y, k0, k1, atol) = (
                self.y.as_slice(),
                self.k[0].as_slice(),
                self.k[1].as_slice(),
                self.atol.as_slice(),
            );
            for i in 0..ew {
                let sk = atol[i] + rtol * y[i].abs();
                der2 += ((k1[i] - k0[i]) / sk).powi(2);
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

    /// One attempt of size `h` from `(t, y)`: fills `y_new`, `k[1..7]` and returns the error
    /// norm (`None` when a stage evaluation failed recoverably).
    fn attempt(&mut self, h: f64) -> Result<Option<f64>, SolverError> {
        // Unrolled stage by stage: every coefficient a constant, the zero ones gone.
        if !(self.stage::<1>(h)?
            && self.stage::<2>(h)?
            && self.stage::<3>(h)?
            && self.stage::<4>(h)?
            && self.stage::<5>(h)?
            && self.stage::<6>(h)?)
        {
            return Ok(None);
        }
        // Error estimate h Σ e_s k_s, weighted by atol + rtol max(|y|, |y_new|), into its own
        // buffer: the stiffness test still needs the stage-6 vector.
        let ew = self.error_width();
        let y_err = &mut self.y_err.as_mut_slice()[..ew];
        y_err.fill(0.0);
        for (s, ec) in E.iter().enumerate() {
            if *ec != 0.0 {
                for (e, ks) in y_err.iter_mut().zip(self.k[s].as_slice()) {
                    *e += ec * ks;
                }
            }
        }
        let rtol = self.config.tolerances.rtol;
        let mut err = 0.0;
        let (y, y_new, atol) = (
            self.y.as_slice(),
            self.y_new.as_slice(),
            self.atol.as_slice(),
        );
        for (((e, y0), y1), a) in y_err.iter().zip(y).zip(y_new).zip(atol) {
            let sk = a + rtol * y0.abs().max(y1.abs());
            let r = h * e / sk;
            err += r * r;
        }
        Ok(Some((err / self.n_controlled as f64).sqrt()))
    }

    /// Stage `K` into `k[K]`: `y_K = y + h Σ_j a_Kj k_j`, as axpys over whole slices (the
    /// states of the stage points, every lane of the new solution), then f and g there.
    /// `false` when the evaluation failed recoverably (the failure is kept).
    #[inline(always)]
    fn stage<const K: usize>(&mut self, h: f64) -> Result<bool, SolverError> {
        let (n, w) = (self.dim(), self.width());
        let target_is_stage = K < 6;
        let (dst, lanes) = if target_is_stage {
            (self.y_stage.as_mut_slice(), n)
        } else {
            (self.y_new.as_mut_slice(), w)
        };
        let dst = &mut dst[..lanes];
        dst.copy_from_slice(&self.y.as_slice()[..lanes]);
        for (a, kj) in A[K].iter().zip(&self.k).take(K) {
            let a = *a;
            if a != 0.0 {
                let c = h * a;
                for (d, kj) in dst.iter_mut().zip(kj.as_slice()) {
                    *d += c * kj;
                }
            }
        }
        let ts = if K < 5 { self.t + C[K] * h } else { self.t + h };
        match self.eval(K, ts, target_is_stage) {
            Ok(()) => Ok(true),
            Err(e @ CallbackError::Recoverable(_)) => {
                self.last_stage_failure = Some((ts, e));
                Ok(false)
            }
            Err(source) => Err(SolverError::Callback {
                what: "right-hand side",
                t: ts,
                source,
            }),
        }
    }

    /// DOPRI5's stiffness test on the states (quadratures have no dynamics of their own).
    fn stiffness_test(&mut self, h: f64) {
        let interval = self.config.stiffness_check_interval;
        if interval == 0 || !(self.stats.steps % interval == 0 || self.stiff_count > 0) {
            return;
        }
        let (mut num, mut den): (f64, f64) = (0.0, 0.0);
        let (k6, k5) = (self.k[6].as_slice(), self.k[5].as_slice());
        let (y_new, y_stage) = (self.y_new.as_slice(), self.y_stage.as_slice());
        for i in 0..self.dim() {
            num += (k6[i] - k5[i]).powi(2);
            den += (y_new[i] - y_stage[i]).powi(2);
        }
        let h_lambda = if den > 0.0 {
            h.abs() * (num / den).sqrt()
        } else {
            0.0
        };
        if h_lambda > 3.25 {
            self.nonstiff_count = 0;
            self.stiff_count += 1;
            if self.stiff_count == 15 && self.stats.stiffness_detected_at.len() < 64 {
                self.stats.stiffness_detected_at.push(self.t);
            }
        } else {
            self.nonstiff_count += 1;
            if self.nonstiff_count == 6 {
                self.stiff_count = 0;
            }
        }
    }

    /// Hairer's dense-output coefficients of the last accepted step, computed on the first
    /// request: most steps are never interpolated. After the accepted step's FSAL swap the
    /// step's data is still in place until the next step: `y_new` holds the old y, `k[6]` the
    /// old f(t, y), `k[0]` the new one, `k[2..6]` the stages.
    fn fill_dense_output(&self, cache: &mut DenseCache<S::Vector>) {
        let h = self.h_old;
        let (y_old, y1) = (self.y_new.as_slice(), self.y.as_slice());
        let (k1_old, k7) = (self.k[6].as_slice(), self.k[0].as_slice());
        let [r0, r1, r2, r3, r4] = &mut cache.rcont;
        let (r0, r1, r2, r3, r4) = (
            r0.as_mut_slice(),
            r1.as_mut_slice(),
            r2.as_mut_slice(),
            r3.as_mut_slice(),
            r4.as_mut_slice(),
        );
        r0.copy_from_slice(y_old);
        for i in 0..self.width() {
            let ydiff = y1[i] - y_old[i];
            let bspl = h * k1_old[i] - ydiff;
            r1[i] = ydiff;
            r2[i] = bspl;
            r3[i] = ydiff - h * k7[i] - bspl;
        }
        r4.fill(0.0);
        for (s, dc) in D.iter().enumerate() {
            let ks = match s {
                0 => k1_old,
                6 => k7,
                _ => self.k[s].as_slice(),
            };
            if *dc != 0.0 {
                let c = h * dc;
                for (r, k) in r4.iter_mut().zip(ks) {
                    *r += c * k;
                }
            }
        }
        cache.ready = true;
    }

    fn invalidate_dense_output(&mut self) {
        self.dense.get_mut().ready = false;
    }
}

impl<P: OdeSystem, S: Storage> Integrator for Rk45<P, S> {
    type Problem = P;

    fn name(&self) -> &'static str {
        "rk45"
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
        self.y.as_mut_slice()[..y0.len()].copy_from_slice(y0);
        self.h = 0.0;
        self.fac_old = 1e-4;
        self.fac_old_pow = self.fac_old.powf(self.config.beta);
        self.reject = false;
        self.tstop = None;
        self.k1_fresh = false;
        self.stats = Stats {
            last_order: 5,
            current_order: 5,
            ..Stats::default()
        };
        self.stiff_count = 0;
        self.nonstiff_count = 0;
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
        if !self.k1_fresh {
            self.start()?;
        }
        let expo1 = 0.2 - self.config.beta * 0.75;
        let (facc1, facc2) = (1.0 / self.config.fac_min, 1.0 / self.config.fac_max);
        let safe = self.config.safety;
        // Attempts overwrite the stages the lazy dense output needs: until a step is accepted
        // there is no interval to interpolate on.
        self.h_old = 0.0;
        self.invalidate_dense_output();
        let mut last_failure: Option<(f64, CallbackError)> = None;
        loop {
            let mut h = self.h;
            if 0.1 * h.abs() <= self.t.abs() * UROUND
                || self.config.step.min_step.is_some_and(|hmin| h < hmin)
            {
                // If the step collapsed because the right-hand side kept failing, say so.
                return Err(match last_failure {
                    Some((t, source)) => SolverError::Callback {
                        what: "right-hand side",
                        t,
                        source,
                    },
                    None => SolverError::StepSizeTooSmall { t: self.t, h },
                });
            }
            let mut last = false;
            if let Some(ts) = self.tstop
                && self.t + 1.01 * h - ts > 0.0
            {
                h = ts - self.t;
                last = true;
            }
            self.stats.attempted_steps += 1;
            let Some(err) = self.attempt(h)? else {
                // A stage left the right-hand side's domain: retry with a quarter of the step.
                last_failure = self.last_stage_failure.take();
                self.h = 0.25 * h;
                self.reject = true;
                self.stats.error_test_failures += 1;
                continue;
            };
            let fac11 = err.powf(expo1);
            // Lund stabilisation, then 1/fac_max <= h/h_new <= 1/fac_min.
            let fac = (fac11 / self.fac_old_pow / safe).clamp(facc2, facc1);
            let mut h_new = h / fac;
            if err <= 1.0 {
                self.fac_old = err.max(1e-4);
                self.fac_old_pow = self.fac_old.powf(self.config.beta);
                self.stats.steps += 1;
                self.stiffness_test(h);
                self.invalidate_dense_output();
                self.k.swap(0, 6);
                std::mem::swap(&mut self.y, &mut self.y_new);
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
                self.h = h_new;
                self.stats.last_step = h;
                self.stats.current_step = h_new;
                if non_finite(self.y.as_slice(), self.total()).is_some() {
                    return Err(SolverError::NonFinite { t: self.t });
                }
                if last {
                    self.tstop = None;
                    return Ok(StepOutcome::StopTime);
                }
                return Ok(StepOutcome::Step);
            }
            self.h = h / facc1.min(fac11 / safe);
            self.reject = true;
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
        if t == self.t && k == 1 && self.k1_fresh {
            // The derivative at the step's end is f(t, y) itself, held for FSAL.
            out.copy_from_slice(&self.k[0].as_slice()[..total]);
            return Ok(());
        }
        let (lo, hi) = (self.t_old, self.t);
        if self.h_old == 0.0 || t < lo || t > hi {
            return Err(SolverError::TimeOutOfRange { t, lo, hi });
        }
        let mut cache = self.dense.borrow_mut();
        if !cache.ready {
            self.fill_dense_output(&mut cache);
        }
        let h = self.h_old;
        let s = (t - self.t_old) / h;
        let s1 = 1.0 - s;
        let r: [&[f64]; 5] = std::array::from_fn(|j| cache.rcont[j].as_slice());
        match k {
            0 => {
                for i in 0..total {
                    out[i] =
                        r[0][i] + s * (r[1][i] + s1 * (r[2][i] + s * (r[3][i] + s1 * r[4][i])));
                }
            }
            1 => {
                // d/dt of the nested form above, from the inside out.
                for i in 0..total {
                    let a = r[3][i] + s1 * r[4][i];
                    let da = -r[4][i];
                    let b = r[2][i] + s * a;
                    let db = a + s * da;
                    let c = r[1][i] + s1 * b;
                    let dc = -b + s1 * db;
                    out[i] = (c + s * dc) / h;
                }
            }
            _ => {
                return Err(SolverError::invalid(
                    "k",
                    k,
                    "RK45 dense output gives k = 0 or 1",
                ));
            }
        }
        Ok(())
    }

    fn derivative(&mut self) -> Result<&[f64], SolverError> {
        // After an accepted step k[0] is f at the step's end (FSAL); before the first step of
        // a start it is evaluated here, as the step would.
        if !self.k1_fresh {
            self.start()?;
        }
        Ok(&self.k[0].as_slice()[..self.n])
    }

    fn last_step_start(&self) -> f64 {
        self.t_old
    }

    fn stats(&self) -> Stats {
        self.stats.clone()
    }
}
