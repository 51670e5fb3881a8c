//! The motor controller's current limit (docs/MODEL.md §8.6): the armature current saturates at
//! +`current_limit` while driving and −`regen_current_limit` while regenerating.
//!
//! Below the limits the battery is connected straight to the armature, as in the case
//! study. At a limit the controller — an ideal, lossless DC–DC converter, a modulated
//! transformer between the battery's terminals and the armature — holds the armature current
//! at the limit: the armature voltage is u_a = α ω_m + R_a i_a, and power balance across the
//! converter, u_t i_b = u_a i_a with the terminal voltage u_t = e − R_s i_b, gives the battery
//! current i_b. Each side of the limit is a mode; the unconstrained current crossing the
//! limit is the root function that switches it.

use serde::Serialize;

use crate::error::{Error, Result};

/// The limits, A; `None` is no limit on that side.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CurrentLimit {
    /// Largest armature current while driving (`current_limit`), A.
    pub traction: Option<f64>,
    /// Largest magnitude of the armature current while regenerating (`regen_current_limit`), A.
    pub regen: Option<f64>,
}

impl CurrentLimit {
    /// Whether either side is limited.
    pub fn is_on(&self) -> bool {
        self.traction.is_some() || self.regen.is_some()
    }

    /// Each given limit finite and > 0.
    pub fn validate(&self) -> Result<()> {
        for (name, limit) in [
            ("current_limit", self.traction),
            ("regen_current_limit", self.regen),
        ] {
            if let Some(v) = limit
                && !(v.is_finite() && v > 0.0)
            {
                return Err(Error::invalid(
                    name,
                    v,
                    "must be finite and > 0 (leave it out for no limit)",
                ));
            }
        }
        Ok(())
    }
}

/// The controller's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LimitMode {
    /// The battery drives the armature directly: i_a = i_b = (e − α ω_m) / (R_s + R_a).
    #[default]
    Linear,
    /// The armature current is held at +`current_limit`.
    Traction,
    /// The armature current is held at −`regen_current_limit`.
    Regen,
}

impl LimitMode {
    /// +1 at the traction limit, −1 at the regenerative one, 0 in between.
    pub fn sign(self) -> i8 {
        match self {
            LimitMode::Linear => 0,
            LimitMode::Traction => 1,
            LimitMode::Regen => -1,
        }
    }
}

/// The battery current i_b that delivers `power` to the converter from an EMF `e` behind the
/// series resistance `r_s`: the root of (e − r_s i_b) i_b = power nearest zero, in the form
/// 2 P / (e + √(e² − 4 r_s P)) that stays accurate for small r_s. `None` where the battery
/// cannot deliver that much power (P > e² / 4 r_s) or has no voltage.
pub(crate) fn battery_current(e: f64, r_s: f64, power: f64) -> Option<f64> {
    let disc = e * e - 4.0 * r_s * power;
    if disc.is_nan() || disc < 0.0 || e <= 0.0 {
        return None;
    }
    Some(2.0 * power / (e + disc.sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn power_balance_holds_both_ways() {
        for (e, r, p) in [
            (48.0, 1e-4, 600.0),
            (53.2, 0.0029, -400.0),
            (48.0, 0.0, 100.0),
        ] {
            let i = battery_current(e, r, p).unwrap();
            assert!(
                ((e - r * i) * i - p).abs() < 1e-12 * p.abs(),
                "{e} {r} {p}: {i}"
            );
            assert_eq!(i.signum(), p.signum());
        }
        assert!(battery_current(48.0, 1.0, 600.0).is_none()); // beyond e²/4R = 576 W
        assert!(battery_current(0.0, 1.0, 1.0).is_none());
    }

    #[test]
    fn limits_must_be_positive() {
        CurrentLimit::default().validate().unwrap();
        let err = CurrentLimit {
            traction: Some(0.0),
            regen: None,
        }
        .validate()
        .unwrap_err();
        assert!(err.to_string().contains("current_limit"));
        let err = CurrentLimit {
            traction: None,
            regen: Some(f64::INFINITY),
        }
        .validate()
        .unwrap_err();
        assert!(err.to_string().contains("regen_current_limit"));
    }
}
