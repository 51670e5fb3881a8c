//! How a backend treats quadratures ([`super::OdeSystem::num_quadratures`]) in its error test.

use super::{AbsTol, SolverError};

/// Error control of the quadrature components.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum QuadratureControl {
    /// Out of the error test: integrated with the states' steps, never shrinking them.
    #[default]
    Off,
    /// In the error test, with the states' relative tolerance and these absolute tolerances;
    /// a component whose absolute tolerance is `f64::INFINITY` stays out of it.
    On(AbsTol),
}

impl QuadratureControl {
    /// Check against `nq` quadratures.
    pub fn validate(&self, nq: usize) -> Result<(), SolverError> {
        match self {
            QuadratureControl::Off => Ok(()),
            QuadratureControl::On(AbsTol::Scalar(a)) if (*a < 0.0 || a.is_nan()) => {
                Err(SolverError::invalid(
                    "quadrature atol",
                    a,
                    "must be >= 0 (infinity: uncontrolled)",
                ))
            }
            QuadratureControl::On(AbsTol::Scalar(_)) => Ok(()),
            QuadratureControl::On(AbsTol::Vector(v)) if v.len() != nq => Err(SolverError::invalid(
                "quadrature atol",
                format!("{} components", v.len()),
                format!("needs one per quadrature ({nq})"),
            )),
            QuadratureControl::On(AbsTol::Vector(v)) => {
                match v.iter().position(|a| *a < 0.0 || a.is_nan()) {
                    Some(i) => Err(SolverError::invalid(
                        format!("quadrature atol[{i}]"),
                        v[i],
                        "must be >= 0 (infinity: uncontrolled)",
                    )),
                    None => Ok(()),
                }
            }
        }
    }

    /// Whether component `i` takes part in the error test.
    pub fn controls(&self, i: usize) -> bool {
        match self {
            QuadratureControl::Off => false,
            QuadratureControl::On(atol) => atol.get(i).is_finite(),
        }
    }
}
