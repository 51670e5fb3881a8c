//! Tolerances and step controls understood by every backend.

use super::SolverError;

/// Absolute tolerance: one value for every state, or one per state.
#[derive(Debug, Clone, PartialEq)]
pub enum AbsTol {
    /// The same absolute tolerance for every component.
    Scalar(f64),
    /// One absolute tolerance per component.
    Vector(Vec<f64>),
}

impl AbsTol {
    /// The tolerance of component `i`.
    pub fn get(&self, i: usize) -> f64 {
        match self {
            AbsTol::Scalar(a) => *a,
            AbsTol::Vector(v) => v[i],
        }
    }
}

/// Tolerances and step controls understood by every backend.
#[derive(Debug, Clone, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance, in [0, 1). Zero makes the error control purely absolute; every
    /// absolute tolerance must then be positive.
    pub rtol: f64,
    /// Absolute tolerance(s), ≥ 0 (strictly positive where a component can vanish).
    pub atol: AbsTol,
}

impl Tolerances {
    /// Scalar relative and absolute tolerances.
    pub fn new(rtol: f64, atol: f64) -> Self {
        Tolerances {
            rtol,
            atol: AbsTol::Scalar(atol),
        }
    }

    /// Check the tolerances against a problem of dimension `n`.
    pub fn validate(&self, n: usize) -> Result<(), SolverError> {
        if !(self.rtol.is_finite() && self.rtol >= 0.0 && self.rtol < 1.0) {
            return Err(SolverError::invalid(
                "rtol",
                self.rtol,
                "must be finite and lie in [0, 1)",
            ));
        }
        // With rtol = 0 a zero atol would make that component's error weight infinite.
        let pure_absolute = self.rtol == 0.0;
        let rule = if pure_absolute {
            "must be finite and > 0 when rtol = 0"
        } else {
            "must be finite and >= 0"
        };
        let bad = |a: f64| !(a.is_finite() && (a > 0.0 || (a == 0.0 && !pure_absolute)));
        match &self.atol {
            AbsTol::Scalar(a) if bad(*a) => Err(SolverError::invalid("atol", a, rule)),
            AbsTol::Vector(v) if v.len() != n => Err(SolverError::invalid(
                "atol",
                format!("{} components", v.len()),
                format!("needs one per state ({n})"),
            )),
            AbsTol::Vector(v) => match v.iter().position(|a| bad(*a)) {
                Some(i) => Err(SolverError::invalid(format!("atol[{i}]"), v[i], rule)),
                None => Ok(()),
            },
            AbsTol::Scalar(_) => Ok(()),
        }
    }
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances::new(1e-6, 1e-9)
    }
}

/// Step-size controls common to both backends. `None` means the backend's default.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepControl {
    /// Most internal steps per call to [`super::Integrator::advance`] (CVODE's `mxstep`).
    pub max_steps: Option<u64>,
    /// First step to try.
    pub initial_step: Option<f64>,
    /// Smallest step allowed.
    pub min_step: Option<f64>,
    /// Largest step allowed.
    pub max_step: Option<f64>,
}

impl StepControl {
    /// Check that every given value is finite and positive.
    pub fn validate(&self) -> Result<(), SolverError> {
        for (name, value) in [
            ("initial_step", self.initial_step),
            ("min_step", self.min_step),
            ("max_step", self.max_step),
        ] {
            if let Some(h) = value
                && !(h.is_finite() && h > 0.0)
            {
                return Err(SolverError::invalid(name, h, "must be finite and > 0"));
            }
        }
        if self.max_steps == Some(0) {
            return Err(SolverError::invalid("max_steps", 0, "must be at least 1"));
        }
        if let (Some(lo), Some(hi)) = (self.min_step, self.max_step)
            && lo > hi
        {
            return Err(SolverError::invalid(
                "min_step",
                lo,
                format!("exceeds max_step = {hi}"),
            ));
        }
        Ok(())
    }
}
