//! [`Counted`]: the system as the driver hands it to a backend. It is the one place where
//! model evaluations are counted: every evaluation — the backend's, the event locator's, the
//! step-end derivative an observer asks for — goes through it, so [`Evaluations`] is the
//! truth. For a backend without native quadratures it also presents the system's
//! quadratures as ordinary states ([`Counted::with_quadratures_as_states`]).

use nalgebra::DMatrixViewMut;
use serde::Serialize;

use super::events::Event;
use super::hybrid::{EventAction, HybridSystem};
use super::{CallbackResult, Direction, OdeSystem, ParametricSystem};

/// How many times each function of a system was evaluated.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Evaluations {
    /// Right-hand sides, whoever asked (the backend, a difference-quotient Jacobian, the
    /// driver's step-end derivative).
    pub rhs: u64,
    /// Analytic Jacobians.
    pub jacobian: u64,
    /// Analytic time derivatives ∂f/∂t.
    pub time_derivative: u64,
    /// Root-function vectors.
    pub roots: u64,
    /// Quadrature integrands (alone; with the right-hand side they count as one `rhs`).
    pub quadratures: u64,
    /// Quadrature Jacobians ∂g/∂y.
    pub quadrature_jacobian: u64,
    /// Analytic sensitivity right-hand sides, one per parameter and point (difference
    /// quotients count as right-hand sides).
    pub sensitivity_rhs: u64,
    /// Analytic quadrature sensitivity integrands, one per parameter and point (with the
    /// states' sensitivities, when the quadratures are presented as states, they count as one
    /// `sensitivity_rhs`).
    pub quadrature_sensitivity_rhs: u64,
}

/// A system whose evaluations are counted.
#[derive(Debug, Clone)]
pub struct Counted<S> {
    inner: S,
    counts: Evaluations,
    /// Present the quadratures as states (for backends without native quadratures).
    quadratures_as_states: bool,
}

impl<S> Counted<S> {
    /// Count the evaluations of `inner`.
    pub fn new(inner: S) -> Self {
        Counted {
            inner,
            counts: Evaluations::default(),
            quadratures_as_states: false,
        }
    }

    /// Count the evaluations of `inner`, and present its quadratures as ordinary states:
    /// `dim()` is the inner system's [`OdeSystem::total_dim`], the right-hand side fills
    /// both, and the Jacobian is `[[∂f/∂y, 0], [∂g/∂y, 0]]`. The vector the backend sees is
    /// the same (states, then quadratures), so nothing else changes.
    pub fn with_quadratures_as_states(inner: S) -> Self {
        Counted {
            quadratures_as_states: true,
            ..Counted::new(inner)
        }
    }

    /// The counts so far.
    pub fn counts(&self) -> Evaluations {
        self.counts
    }

    /// The wrapped system.
    pub fn inner(&self) -> &S {
        &self.inner
    }

    /// The wrapped system, mutably (its evaluations through this reference are not counted).
    pub fn inner_mut(&mut self) -> &mut S {
        &mut self.inner
    }

    /// The wrapped system, giving up the counts.
    pub fn into_inner(self) -> S {
        self.inner
    }
}

impl<S: OdeSystem> Counted<S> {
    /// The inner system's states, when the quadratures are presented as states.
    fn split(&self) -> Option<usize> {
        (self.quadratures_as_states && self.inner.num_quadratures() > 0).then(|| self.inner.dim())
    }
}

impl<S: OdeSystem> OdeSystem for Counted<S> {
    fn dim(&self) -> usize {
        match self.split() {
            Some(_) => self.inner.total_dim(),
            None => self.inner.dim(),
        }
    }
    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> CallbackResult {
        self.counts.rhs += 1;
        match self.split() {
            Some(n) => {
                let (dy, dq) = dydt.split_at_mut(n);
                self.inner.rhs_with_quadratures(t, &y[..n], dy, dq)
            }
            None => self.inner.rhs(t, y, dydt),
        }
    }
    fn has_jacobian(&self) -> bool {
        self.inner.has_jacobian()
            && (self.split().is_none() || self.inner.has_quadrature_jacobian())
    }
    fn jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        fy: &[f64],
        mut jac: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        self.counts.jacobian += 1;
        match self.split() {
            Some(n) => {
                let nq = self.inner.num_quadratures();
                self.inner
                    .jacobian(t, &y[..n], &fy[..n], jac.view_mut((0, 0), (n, n)))?;
                self.counts.quadrature_jacobian += 1;
                self.inner
                    .quadrature_jacobian(t, &y[..n], jac.view_mut((n, 0), (nq, n)))
            }
            None => self.inner.jacobian(t, y, fy, jac),
        }
    }
    fn has_time_derivative(&self) -> bool {
        self.inner.has_time_derivative()
            && (self.split().is_none() || self.inner.has_quadrature_time_derivative())
    }
    fn time_derivative(
        &mut self,
        t: f64,
        y: &[f64],
        fy: &[f64],
        dfdt: &mut [f64],
    ) -> CallbackResult {
        self.counts.time_derivative += 1;
        match self.split() {
            Some(n) => {
                let (df, dg) = dfdt.split_at_mut(n);
                self.inner.time_derivative(t, &y[..n], &fy[..n], df)?;
                self.inner.quadrature_time_derivative(t, &y[..n], dg)
            }
            None => self.inner.time_derivative(t, y, fy, dfdt),
        }
    }
    fn num_roots(&self) -> usize {
        self.inner.num_roots()
    }
    fn roots(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        self.counts.roots += 1;
        let n = self.inner.dim();
        self.inner.roots(t, &y[..n], g)
    }
    fn num_quadratures(&self) -> usize {
        match self.split() {
            Some(_) => 0,
            None => self.inner.num_quadratures(),
        }
    }
    fn quadrature_rhs(&mut self, t: f64, y: &[f64], dq: &mut [f64]) -> CallbackResult {
        self.counts.quadratures += 1;
        self.inner.quadrature_rhs(t, y, dq)
    }
    fn rhs_with_quadratures(
        &mut self,
        t: f64,
        y: &[f64],
        dydt: &mut [f64],
        dq: &mut [f64],
    ) -> CallbackResult {
        self.counts.rhs += 1;
        self.inner.rhs_with_quadratures(t, y, dydt, dq)
    }
    fn has_quadrature_jacobian(&self) -> bool {
        self.inner.has_quadrature_jacobian()
    }
    fn has_quadrature_time_derivative(&self) -> bool {
        self.inner.has_quadrature_time_derivative()
    }
    fn quadrature_time_derivative(
        &mut self,
        t: f64,
        y: &[f64],
        dgdt: &mut [f64],
    ) -> CallbackResult {
        self.counts.time_derivative += 1;
        self.inner.quadrature_time_derivative(t, y, dgdt)
    }
    fn quadrature_jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        jac: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        self.counts.quadrature_jacobian += 1;
        self.inner.quadrature_jacobian(t, y, jac)
    }
    /// Presenting quadratures as states is not a fused evaluation's layout: there the
    /// separate calls serve.
    fn has_rhs_and_jacobian(&self) -> bool {
        self.split().is_none() && self.inner.has_rhs_and_jacobian()
    }
    /// Counted as the separate evaluations it stands for.
    fn rhs_and_jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        dydt: &mut [f64],
        dq: &mut [f64],
        jac: DMatrixViewMut<'_, f64>,
        dfdt: &mut [f64],
    ) -> CallbackResult {
        self.counts.rhs += 1;
        self.counts.jacobian += 1;
        self.counts.time_derivative += 1;
        if self.inner.num_quadratures() > 0 {
            self.counts.quadrature_jacobian += 1;
            self.counts.time_derivative += 1;
        }
        self.inner.rhs_and_jacobian(t, y, dydt, dq, jac, dfdt)
    }
}

impl<S: ParametricSystem> ParametricSystem for Counted<S> {
    fn num_parameters(&self) -> usize {
        self.inner.num_parameters()
    }
    fn parameters(&self, p: &mut [f64]) {
        self.inner.parameters(p)
    }
    fn set_parameters(&mut self, p: &[f64]) -> CallbackResult {
        self.inner.set_parameters(p)
    }
    fn has_sensitivity_rhs(&self) -> bool {
        self.inner.has_sensitivity_rhs()
            && (self.split().is_none() || self.inner.has_quadrature_sensitivity_rhs())
    }
    fn sensitivity_rhs(
        &mut self,
        t: f64,
        y: &[f64],
        fy: &[f64],
        j: usize,
        s: &[f64],
        ds: &mut [f64],
    ) -> CallbackResult {
        self.counts.sensitivity_rhs += 1;
        match self.split() {
            Some(n) => {
                let (dsy, dsq) = ds.split_at_mut(n);
                self.inner
                    .sensitivity_rhs(t, &y[..n], &fy[..n], j, &s[..n], dsy)?;
                self.inner
                    .quadrature_sensitivity_rhs(t, &y[..n], &fy[n..], j, &s[..n], dsq)
            }
            None => self.inner.sensitivity_rhs(t, y, fy, j, s, ds),
        }
    }
    fn has_quadrature_sensitivity_rhs(&self) -> bool {
        self.inner.has_quadrature_sensitivity_rhs()
    }
    fn quadrature_sensitivity_rhs(
        &mut self,
        t: f64,
        y: &[f64],
        gy: &[f64],
        j: usize,
        s: &[f64],
        dsq: &mut [f64],
    ) -> CallbackResult {
        self.counts.quadrature_sensitivity_rhs += 1;
        self.inner.quadrature_sensitivity_rhs(t, y, gy, j, s, dsq)
    }
}

impl<S: HybridSystem> HybridSystem for Counted<S> {
    fn schedule(&self) -> &[f64] {
        self.inner.schedule()
    }
    fn enter_piece(&mut self, k: usize, y: &[f64]) {
        self.inner.enter_piece(k, y)
    }
    fn root_directions(&self) -> Vec<Direction> {
        self.inner.root_directions()
    }
    fn on_events(&mut self, t: f64, y: &mut [f64], events: &[Event]) -> EventAction {
        self.inner.on_events(t, y, events)
    }
}
