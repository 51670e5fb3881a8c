//! What a [`super::Cvode`] is built with: method, tolerances, linear and nonlinear solvers,
//! constraints and limits. Every option maps to one CVODE call, named in its docs.

use crate::ode::{Direction, SolverError, StepControl, Tolerances};

/// Linear multistep method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Backward differentiation formulas, orders 1–5: for stiff problems.
    #[default]
    Bdf,
    /// Adams–Moulton, orders 1–12: for non-stiff problems.
    Adams,
}

/// Where the Newton iteration's Jacobian comes from (dense and band linear solvers): the
/// problem's own ([`crate::ode::OdeSystem::jacobian`] for the dense solver,
/// [`crate::ode::OdeSystem::band_jacobian`] for the band solver; difference quotients when
/// the problem has no such method), or CVODE's internal difference quotients. One type for
/// every backend with a Jacobian.
pub use crate::ode::JacobianSource;

/// The linear solver inside the Newton iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinearSolverKind {
    /// Dense LU (`SUNDenseMatrix` + `SUNLinSol_Dense`).
    #[default]
    Dense,
    /// Band LU (`SUNBandMatrix` + `SUNLinSol_Band`) for Jacobians with `upper` super- and
    /// `lower` sub-diagonals.
    Band {
        /// Upper half-bandwidth (`mu`).
        upper: usize,
        /// Lower half-bandwidth (`ml`).
        lower: usize,
    },
    /// CVODE's diagonal approximation of the Jacobian by one difference quotient (`CVDiag`).
    Diagonal,
}

/// CVODE's nonlinear solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NonlinearSolverKind {
    /// Newton's method with the configured linear solver (CVODE's default solver).
    #[default]
    Newton,
    /// Fixed-point (functional) iteration (`SUNNonlinSol_FixedPoint`), no linear solver: for
    /// non-stiff problems. `acceleration_vectors` is the depth of Anderson acceleration (0 for
    /// plain fixed point iteration).
    FixedPoint {
        /// Anderson acceleration depth `m`.
        acceleration_vectors: usize,
    },
}

/// A sign constraint on one component of the solution (`CVodeSetConstraints`): CVODE
/// rejects and retries a step whose solution would break it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Constraint {
    /// No constraint.
    #[default]
    None,
    /// `y ≥ 0`.
    NonNegative,
    /// `y > 0`.
    Positive,
    /// `y ≤ 0`.
    NonPositive,
    /// `y < 0`.
    Negative,
}

impl Constraint {
    /// CVODE's code for it: 0, 1, 2, −1, −2.
    pub(crate) fn code(self) -> f64 {
        match self {
            Constraint::None => 0.0,
            Constraint::NonNegative => 1.0,
            Constraint::Positive => 2.0,
            Constraint::NonPositive => -1.0,
            Constraint::Negative => -2.0,
        }
    }
}

/// Limits and coefficients of CVODE's step iterations; `None` keeps CVODE's default.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IterationLimits {
    /// Most nonlinear iterations per step attempt (`CVodeSetMaxNonlinIters`; default 3).
    pub max_nonlinear_iters: Option<u32>,
    /// Most nonlinear convergence failures in one step (`CVodeSetMaxConvFails`; default 10).
    pub max_convergence_failures: Option<u32>,
    /// Most error-test failures in one step (`CVodeSetMaxErrTestFails`; default 7).
    pub max_error_test_failures: Option<u32>,
    /// Safety factor in the nonlinear convergence test (`CVodeSetNonlinConvCoef`; default 0.1).
    pub nonlinear_convergence_coefficient: Option<f64>,
    /// How often CVODE warns that `t + h = t` (`CVodeSetMaxHnilWarns`; default 10; 0: never).
    pub max_hnil_warnings: Option<u32>,
}

impl IterationLimits {
    fn validate(&self) -> Result<(), SolverError> {
        for (name, value) in [
            ("max_nonlinear_iters", self.max_nonlinear_iters),
            ("max_convergence_failures", self.max_convergence_failures),
            ("max_error_test_failures", self.max_error_test_failures),
        ] {
            if let Some(v) = value
                && !(1..=i32::MAX as u32).contains(&v)
            {
                return Err(SolverError::invalid(name, v, "must lie in 1..=2^31-1"));
            }
        }
        if let Some(v) = self.max_hnil_warnings
            && v > i32::MAX as u32
        {
            return Err(SolverError::invalid(
                "max_hnil_warnings",
                v,
                "must be < 2^31",
            ));
        }
        if let Some(c) = self.nonlinear_convergence_coefficient
            && !(c.is_finite() && c > 0.0)
        {
            return Err(SolverError::invalid(
                "nonlinear_convergence_coefficient",
                c,
                "must be finite and > 0",
            ));
        }
        Ok(())
    }
}

/// Options of CVODE's projection onto a constraint manifold (see
/// [`super::Cvode::set_projection`]); `Default` is CVODE's defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectionOptions {
    /// Project the local error estimate too (`CVodeSetProjErrEst`; default on).
    pub project_error: bool,
    /// Project after every `frequency`-th step (`CVodeSetProjFrequency`; default 1; 0
    /// disables projection).
    pub frequency: u64,
    /// Most projection failures in one step attempt (`CVodeSetMaxNumProjFails`; default 10).
    pub max_failures: Option<u32>,
    /// Tolerance of the projection's nonlinear solve (`CVodeSetEpsProj`; default 1e-5).
    pub eps: Option<f64>,
    /// Step-size ratio after a failed projection (`CVodeSetProjFailEta`; default 0.25).
    pub fail_eta: Option<f64>,
}

impl Default for ProjectionOptions {
    fn default() -> Self {
        ProjectionOptions {
            project_error: true,
            frequency: 1,
            max_failures: None,
            eps: None,
            fail_eta: None,
        }
    }
}

impl ProjectionOptions {
    pub(crate) fn validate(&self) -> Result<(), SolverError> {
        if let Some(m) = self.max_failures
            && !(1..=i32::MAX as u32).contains(&m)
        {
            return Err(SolverError::invalid(
                "projection max_failures",
                m,
                "must lie in 1..=2^31-1",
            ));
        }
        if i64::try_from(self.frequency).is_err() {
            return Err(SolverError::invalid(
                "projection frequency",
                self.frequency,
                "too large",
            ));
        }
        if let Some(eps) = self.eps
            && !(eps.is_finite() && eps > 0.0)
        {
            return Err(SolverError::invalid(
                "projection eps",
                eps,
                "must be finite and > 0",
            ));
        }
        if let Some(eta) = self.fail_eta
            && !(eta.is_finite() && eta > 0.0 && eta <= 1.0)
        {
            return Err(SolverError::invalid(
                "projection fail_eta",
                eta,
                "must lie in (0, 1]",
            ));
        }
        Ok(())
    }
}

/// Options for [`super::Cvode::new`]. `Default` is BDF with Newton and a dense linear solver,
/// the analytic Jacobian when the problem has one, rtol 1e-6 / atol 1e-9, CVODE's step and
/// iteration defaults, no stop time, no constraints, no root finding.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CvodeConfig {
    /// BDF or Adams.
    pub method: Method,
    /// Relative and absolute tolerances (rtol = 0 with positive atol is a pure absolute test).
    pub tolerances: Tolerances,
    /// Newton (with [`CvodeConfig::linear_solver`]) or fixed-point iteration.
    pub nonlinear_solver: NonlinearSolverKind,
    /// Newton's linear solver: dense, band or diagonal.
    pub linear_solver: LinearSolverKind,
    /// Analytic Jacobian (if the problem has one) or difference quotients.
    pub jacobian: JacobianSource,
    /// Step-size limits and the step budget per call.
    pub step: StepControl,
    /// Highest method order (BDF ≤ 5, Adams ≤ 12).
    pub max_order: Option<u32>,
    /// BDF stability limit detection (`CVodeSetStabLimDet`), which lowers the order when the
    /// step is limited by stability, not accuracy.
    pub stability_limit_detection: bool,
    /// Iteration limits and the nonlinear convergence coefficient.
    pub limits: IterationLimits,
    /// Sign constraints, one per state (`CVodeSetConstraints`).
    pub constraints: Option<Vec<Constraint>>,
    /// Never step past this time.
    pub stop_time: Option<f64>,
    /// CVODE's own root finding over the problem's root functions.
    pub native_roots: bool,
    /// Direction filter per root function (with `native_roots`); `None` takes both.
    pub root_directions: Option<Vec<Direction>>,
}

impl CvodeConfig {
    /// Check every option against a problem of dimension `n` with `nroots` root functions.
    pub(crate) fn validate(&self, n: usize, nroots: usize) -> Result<(), SolverError> {
        self.tolerances.validate(n)?;
        self.step.validate()?;
        self.limits.validate()?;
        let order_limit = match self.method {
            Method::Bdf => 5,
            Method::Adams => 12,
        };
        if let Some(q) = self.max_order
            && !(1..=order_limit).contains(&q)
        {
            return Err(SolverError::invalid(
                "max_order",
                q,
                format!("must lie in 1..={order_limit}"),
            ));
        }
        if self.stability_limit_detection && self.method != Method::Bdf {
            return Err(SolverError::invalid(
                "stability_limit_detection",
                true,
                "applies to BDF only",
            ));
        }
        if let LinearSolverKind::Band { upper, lower } = self.linear_solver
            && (upper >= n || lower >= n)
        {
            return Err(SolverError::invalid(
                "band widths",
                format!("upper {upper}, lower {lower}"),
                format!("must each be < the dimension {n}"),
            ));
        }
        if let Some(c) = &self.constraints
            && c.len() != n
        {
            return Err(SolverError::invalid(
                "constraints",
                format!("{} entries", c.len()),
                format!("needs one per state ({n})"),
            ));
        }
        if let Some(dirs) = &self.root_directions
            && self.native_roots
            && dirs.len() != nroots
        {
            return Err(SolverError::invalid(
                "root_directions",
                format!("{} entries", dirs.len()),
                format!("needs one per root function ({nroots})"),
            ));
        }
        if let Some(ts) = self.stop_time
            && !ts.is_finite()
        {
            return Err(SolverError::invalid("stop time", ts, "must be finite"));
        }
        Ok(())
    }
}
