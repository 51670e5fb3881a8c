//! Forward sensitivity analysis: problems with parameters ([`ParametricSystem`]) and what a
//! backend that integrates their sensitivities offers the driver's observers
//! ([`SensitivityOutput`]).
//!
//! The sensitivity of the solution to parameter `p_j` is `s_j = ∂y/∂p_j`; it solves
//! `s_j' = ∂f/∂y · s_j + ∂f/∂p_j` beside the states (and `∂g/∂y · s_j + ∂g/∂p_j` beside the
//! quadratures). Only a backend with sensitivities (CVODES, [`crate::cvode`]) answers
//! [`super::Integrator::sensitivity_output`]; for every other the driver and the observers
//! run exactly as without.

use super::{CallbackResult, OdeSystem, SolverError};

/// An [`OdeSystem`] whose right-hand side (and quadrature integrands) depend on parameters,
/// numbered `0..num_parameters()`.
///
/// A backend either calls [`ParametricSystem::sensitivity_rhs`] (when
/// [`ParametricSystem::has_sensitivity_rhs`]) or takes difference quotients: it then moves one
/// parameter at a time through [`ParametricSystem::set_parameters`] and evaluates `f` (and
/// `g`), restoring the values afterwards.
pub trait ParametricSystem: OdeSystem {
    /// Number of parameters.
    fn num_parameters(&self) -> usize;

    /// The current parameter values into `p` (length [`ParametricSystem::num_parameters`]).
    fn parameters(&self, p: &mut [f64]);

    /// Evaluate `f` and `g` with these parameter values from now on.
    fn set_parameters(&mut self, p: &[f64]) -> CallbackResult;

    /// Whether [`ParametricSystem::sensitivity_rhs`] is implemented.
    fn has_sensitivity_rhs(&self) -> bool {
        false
    }

    /// `∂f/∂y · s + ∂f/∂p_j` at `(t, y)` into `ds`, for parameter `j` and the states'
    /// sensitivity `s` (both of length [`OdeSystem::dim`]). `fy` is `f(t, y)`.
    fn sensitivity_rhs(
        &mut self,
        t: f64,
        y: &[f64],
        fy: &[f64],
        j: usize,
        s: &[f64],
        ds: &mut [f64],
    ) -> CallbackResult {
        let _ = (t, y, fy, j, s, ds);
        Err(super::CallbackError::Fatal(
            "this problem has no analytic sensitivity right-hand side".into(),
        ))
    }

    /// Whether [`ParametricSystem::quadrature_sensitivity_rhs`] is implemented.
    fn has_quadrature_sensitivity_rhs(&self) -> bool {
        false
    }

    /// `∂g/∂y · s + ∂g/∂p_j` at `(t, y)` into `dsq` (length [`OdeSystem::num_quadratures`]),
    /// for parameter `j` and the states' sensitivity `s`. `gy` is `g(t, y)`.
    fn quadrature_sensitivity_rhs(
        &mut self,
        t: f64,
        y: &[f64],
        gy: &[f64],
        j: usize,
        s: &[f64],
        dsq: &mut [f64],
    ) -> CallbackResult {
        let _ = (t, y, gy, j, s, dsq);
        Err(super::CallbackError::Fatal(
            "this problem has no analytic quadrature sensitivity right-hand side".into(),
        ))
    }
}

impl<P: ParametricSystem + ?Sized> ParametricSystem for &mut P {
    fn num_parameters(&self) -> usize {
        (**self).num_parameters()
    }
    fn parameters(&self, p: &mut [f64]) {
        (**self).parameters(p)
    }
    fn set_parameters(&mut self, p: &[f64]) -> CallbackResult {
        (**self).set_parameters(p)
    }
    fn has_sensitivity_rhs(&self) -> bool {
        (**self).has_sensitivity_rhs()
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
        (**self).sensitivity_rhs(t, y, fy, j, s, ds)
    }
    fn has_quadrature_sensitivity_rhs(&self) -> bool {
        (**self).has_quadrature_sensitivity_rhs()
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
        (**self).quadrature_sensitivity_rhs(t, y, gy, j, s, dsq)
    }
}

/// The sensitivities a backend integrates, as the driver hands them to observers
/// ([`super::StepView::sensitivities`] and the other views).
///
/// The matrix is `num_sensitivities()` rows of [`SensitivityOutput::width`] values: row `k`
/// is `∂(states, quadratures)/∂p_j` for the `k`-th parameter chosen
/// ([`SensitivityOutput::sensitivity_parameters`]), laid out like [`super::Integrator::y`].
pub trait SensitivityOutput {
    /// The parameters whose sensitivities are integrated (indices of the
    /// [`ParametricSystem`]), one per row.
    fn sensitivity_parameters(&self) -> &[usize];

    /// Number of rows: one per parameter chosen.
    fn num_sensitivities(&self) -> usize {
        self.sensitivity_parameters().len()
    }

    /// Values per row: the states, then the quadratures.
    fn width(&self) -> usize;

    /// The sensitivities at `t` into `out` (`num_sensitivities() × width()`, row after row):
    /// the integrated values at the integrator's current time, the interpolant's inside the
    /// last step.
    fn sensitivities(&self, t: f64, out: &mut [f64]) -> Result<(), SolverError>;

    /// The `k`-th time derivative of the sensitivities' interpolant at `t` inside the last step
    /// (`k` = 0 is the interpolated value).
    fn sensitivity_dense(&self, t: f64, k: usize, out: &mut [f64]) -> Result<(), SolverError>;
}
