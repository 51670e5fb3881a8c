//! The friction law of the brakes (docs/MODEL.md §5, §8.7): the case study's saturated law
//! φ = T_b sat(ω_w / δ), or stick–slip dry friction.
//!
//! Under stick–slip the driven axle's dry friction — the brakes while applied, and the
//! rolling resistance when the road load is on — is T_dry = T_b + C_rr M g r_t. While the
//! wheel slides it opposes the sliding direction with its full value; at ω_w = 0 (an event)
//! the static test |T_drive| ≤ T_dry, with T_drive the torque on the wheel without the dry
//! friction, decides between sticking and sliding on (reversed); while stuck p11 is held at
//! exactly 0 and the friction is whatever balances T_drive, until T_drive ∓ T_dry crosses
//! zero (the release events).

use serde::{Deserialize, Serialize};

/// `brake_friction = "saturated" | "stick-slip"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BrakeFriction {
    /// φ = T_b sat(ω_w / δ), band edges as events (the case study's law).
    #[default]
    Saturated,
    /// Dry friction with a stuck mode.
    StickSlip,
}

impl std::fmt::Display for BrakeFriction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            BrakeFriction::Saturated => "saturated",
            BrakeFriction::StickSlip => "stick-slip",
        })
    }
}

/// Which way the wheel slides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sense {
    /// ω_w > 0.
    Forward,
    /// ω_w < 0.
    Backward,
}

impl Sense {
    /// +1 or −1.
    pub fn sign(self) -> f64 {
        match self {
            Sense::Forward => 1.0,
            Sense::Backward => -1.0,
        }
    }

    /// The sense of a nonzero value's sign.
    pub fn of(x: f64) -> Self {
        if x < 0.0 {
            Sense::Backward
        } else {
            Sense::Forward
        }
    }
}

/// The driven axle's dry-friction mode under stick–slip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum WheelMode {
    /// No dry friction acts (stick–slip off, or neither brakes nor rolling resistance).
    #[default]
    Free,
    /// The wheel slides; the dry friction is T_dry against the sense.
    Sliding(Sense),
    /// The wheel is stuck: p11 = 0 exactly.
    Stuck,
}
