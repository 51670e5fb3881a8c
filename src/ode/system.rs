//! The problem: a right-hand side and its optional capabilities, and the callback result type.

use nalgebra::DMatrixViewMut;

use super::BandMatrixMut;

/// Why a user callback (right-hand side, Jacobian, roots) could not be evaluated.
///
/// A [`CallbackError::Recoverable`] failure asks the integrator to retry with a smaller step
/// (CVODE's positive return value); a [`CallbackError::Fatal`] one stops the integration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CallbackError {
    /// The step was too large for the callback (for example it left the model's domain).
    #[error("recoverable callback failure: {0}")]
    Recoverable(String),
    /// The callback cannot go on at all.
    #[error("callback failure: {0}")]
    Fatal(String),
}

/// Result type of user callbacks.
pub type CallbackResult = Result<(), CallbackError>;

/// An ordinary differential equation `y' = f(t, y)`, with optional capabilities.
///
/// Default methods say "not provided": a problem without an analytic Jacobian gets CVODE's
/// difference quotients, a problem without roots gets no events.
pub trait OdeSystem {
    /// Number of states.
    fn dim(&self) -> usize;

    /// The right-hand side: write `f(t, y)` into `dydt`.
    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> CallbackResult;

    /// Whether [`OdeSystem::jacobian`] is implemented.
    fn has_jacobian(&self) -> bool {
        false
    }

    /// The Jacobian ∂f/∂y at `(t, y)` into `jac` (column-major, zeroed before the call).
    /// `fy` is `f(t, y)`, already computed by the integrator.
    fn jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        fy: &[f64],
        jac: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        let _ = (t, y, fy, jac);
        Err(CallbackError::Fatal(
            "this problem has no analytic Jacobian".into(),
        ))
    }

    /// Whether [`OdeSystem::band_jacobian`] is implemented.
    fn has_band_jacobian(&self) -> bool {
        false
    }

    /// The Jacobian ∂f/∂y at `(t, y)` into a band matrix (zeroed before the call), for
    /// backends with a band linear solver. The band's widths are the ones the backend was
    /// configured with; writing outside them panics. `fy` is `f(t, y)`.
    fn band_jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        fy: &[f64],
        jac: BandMatrixMut<'_>,
    ) -> CallbackResult {
        let _ = (t, y, fy, jac);
        Err(CallbackError::Fatal(
            "this problem has no analytic band Jacobian".into(),
        ))
    }

    /// Whether [`OdeSystem::time_derivative`] is implemented.
    fn has_time_derivative(&self) -> bool {
        false
    }

    /// The explicit time derivative ∂f/∂t at `(t, y)` into `dfdt` (zeroed before the call),
    /// for methods that need it (Rosenbrock) on non-autonomous problems. `fy` is `f(t, y)`.
    /// Without it such a method uses a difference quotient in `t`.
    fn time_derivative(
        &mut self,
        t: f64,
        y: &[f64],
        fy: &[f64],
        dfdt: &mut [f64],
    ) -> CallbackResult {
        let _ = (t, y, fy, dfdt);
        Err(CallbackError::Fatal(
            "this problem has no analytic time derivative".into(),
        ))
    }

    /// Number of root functions.
    fn num_roots(&self) -> usize {
        0
    }

    /// Root functions `g(t, y)` into `g` (length [`OdeSystem::num_roots`]).
    fn roots(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        let _ = (t, y, g);
        Ok(())
    }

    /// Number of quadratures: integrals `Q' = g(t, y)` of the states that feed nothing back
    /// into `f`. A backend integrates them beside the states but keeps them out of its
    /// Newton system (and out of its error test unless [`QuadratureControl`] says otherwise);
    /// [`super::Integrator::y`], [`super::Integrator::dense`] and
    /// [`super::Integrator::reinit`] take the states followed by the quadratures, one vector of
    /// length [`OdeSystem::total_dim`]. Every callback receives the states only.
    ///
    /// [`QuadratureControl`]: super::QuadratureControl
    fn num_quadratures(&self) -> usize {
        0
    }

    /// The quadratures' integrands `g(t, y)` into `dq` (length [`OdeSystem::num_quadratures`]).
    fn quadrature_rhs(&mut self, t: f64, y: &[f64], dq: &mut [f64]) -> CallbackResult {
        let _ = (t, y, dq);
        Ok(())
    }

    /// `f(t, y)` and `g(t, y)` together, for models that share work between them; by default
    /// the two calls.
    fn rhs_with_quadratures(
        &mut self,
        t: f64,
        y: &[f64],
        dydt: &mut [f64],
        dq: &mut [f64],
    ) -> CallbackResult {
        self.rhs(t, y, dydt)?;
        self.quadrature_rhs(t, y, dq)
    }

    /// Whether [`OdeSystem::quadrature_jacobian`] is implemented.
    fn has_quadrature_jacobian(&self) -> bool {
        false
    }

    /// ∂g/∂y (`num_quadratures` × `dim`, column-major, zeroed before the call), for methods
    /// whose stages use the Jacobian of the whole system (Rosenbrock).
    fn quadrature_jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        jac: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        let _ = (t, y, jac);
        Err(CallbackError::Fatal(
            "this problem has no analytic quadrature Jacobian".into(),
        ))
    }

    /// Whether [`OdeSystem::quadrature_time_derivative`] is implemented.
    fn has_quadrature_time_derivative(&self) -> bool {
        false
    }

    /// ∂g/∂t into `dgdt` (zeroed before the call), the quadratures' counterpart of
    /// [`OdeSystem::time_derivative`].
    fn quadrature_time_derivative(
        &mut self,
        t: f64,
        y: &[f64],
        dgdt: &mut [f64],
    ) -> CallbackResult {
        let _ = (t, y, dgdt);
        Err(CallbackError::Fatal(
            "this problem has no analytic quadrature time derivative".into(),
        ))
    }

    /// Whether [`OdeSystem::rhs_and_jacobian`] is implemented. A problem that says so has
    /// the Jacobian and the time derivative too, and with quadratures their counterparts.
    fn has_rhs_and_jacobian(&self) -> bool {
        false
    }

    /// At one point, what a linearly implicit method (Rosenbrock) needs at each step's
    /// start, in one evaluation for models that share the work: f and g into `dydt` and
    /// `dq`, ∂f/∂y above ∂g/∂y into `jac` ([`OdeSystem::total_dim`] × [`OdeSystem::dim`],
    /// zeroed before the call), and ∂f/∂t then ∂g/∂t into `dfdt` (length `total_dim`,
    /// zeroed). By default the separate calls.
    fn rhs_and_jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        dydt: &mut [f64],
        dq: &mut [f64],
        mut jac: DMatrixViewMut<'_, f64>,
        dfdt: &mut [f64],
    ) -> CallbackResult {
        let (n, nq) = (self.dim(), self.num_quadratures());
        self.rhs_with_quadratures(t, y, dydt, dq)?;
        self.jacobian(t, y, dydt, jac.rows_mut(0, n))?;
        let (df, dg) = dfdt.split_at_mut(n);
        self.time_derivative(t, y, dydt, df)?;
        if nq > 0 {
            self.quadrature_jacobian(t, y, jac.rows_mut(n, nq))?;
            self.quadrature_time_derivative(t, y, dg)?;
        }
        Ok(())
    }

    /// States and quadratures: the length of [`super::Integrator::y`].
    fn total_dim(&self) -> usize {
        self.dim() + self.num_quadratures()
    }
}

impl<P: OdeSystem + ?Sized> OdeSystem for &mut P {
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> CallbackResult {
        (**self).rhs(t, y, dydt)
    }
    fn has_jacobian(&self) -> bool {
        (**self).has_jacobian()
    }
    fn jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        fy: &[f64],
        jac: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        (**self).jacobian(t, y, fy, jac)
    }
    fn has_band_jacobian(&self) -> bool {
        (**self).has_band_jacobian()
    }
    fn band_jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        fy: &[f64],
        jac: BandMatrixMut<'_>,
    ) -> CallbackResult {
        (**self).band_jacobian(t, y, fy, jac)
    }
    fn has_time_derivative(&self) -> bool {
        (**self).has_time_derivative()
    }
    fn time_derivative(
        &mut self,
        t: f64,
        y: &[f64],
        fy: &[f64],
        dfdt: &mut [f64],
    ) -> CallbackResult {
        (**self).time_derivative(t, y, fy, dfdt)
    }
    fn num_roots(&self) -> usize {
        (**self).num_roots()
    }
    fn roots(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        (**self).roots(t, y, g)
    }
    fn num_quadratures(&self) -> usize {
        (**self).num_quadratures()
    }
    fn quadrature_rhs(&mut self, t: f64, y: &[f64], dq: &mut [f64]) -> CallbackResult {
        (**self).quadrature_rhs(t, y, dq)
    }
    fn rhs_with_quadratures(
        &mut self,
        t: f64,
        y: &[f64],
        dydt: &mut [f64],
        dq: &mut [f64],
    ) -> CallbackResult {
        (**self).rhs_with_quadratures(t, y, dydt, dq)
    }
    fn has_quadrature_jacobian(&self) -> bool {
        (**self).has_quadrature_jacobian()
    }
    fn has_quadrature_time_derivative(&self) -> bool {
        (**self).has_quadrature_time_derivative()
    }
    fn quadrature_time_derivative(
        &mut self,
        t: f64,
        y: &[f64],
        dgdt: &mut [f64],
    ) -> CallbackResult {
        (**self).quadrature_time_derivative(t, y, dgdt)
    }
    fn quadrature_jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        jac: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        (**self).quadrature_jacobian(t, y, jac)
    }
    fn has_rhs_and_jacobian(&self) -> bool {
        (**self).has_rhs_and_jacobian()
    }
    fn rhs_and_jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        dydt: &mut [f64],
        dq: &mut [f64],
        jac: DMatrixViewMut<'_, f64>,
        dfdt: &mut [f64],
    ) -> CallbackResult {
        (**self).rhs_and_jacobian(t, y, dydt, dq, jac, dfdt)
    }
}

/// Which crossings of a root function count, or which way one went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// Both directions (as a filter).
    #[default]
    Either,
    /// From negative to positive.
    Increasing,
    /// From positive to negative.
    Decreasing,
}

impl Direction {
    /// Whether a crossing going `way` passes this filter.
    pub fn accepts(self, way: Direction) -> bool {
        self == Direction::Either || self == way
    }
}

/// Where an implicit method gets its Jacobian ∂f/∂y.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JacobianSource {
    /// The problem's [`OdeSystem::jacobian`] (difference quotients if it has none).
    #[default]
    Analytic,
    /// The backend's difference quotients.
    DifferenceQuotient,
}
