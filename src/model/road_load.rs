//! Road load (docs/MODEL.md §8.4): a resistive element on the vehicle's 1-junction,
//!
//! ```text
//! F = C_rr M g s(v) + ½ ρ C_dA v |v| + M g sin(grade)
//! ```
//!
//! with the rolling sign s(v) = sat(v / δ_v), whose band edges are events, or — with
//! stick–slip friction — a dry friction force that joins the brakes' static test.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The road-load element's coefficients, in the units of a scenario's `[road_load]` table.
/// Keys left out take these defaults: a small car's tyres on asphalt and its drag area, level
/// road, sea-level air at 20 °C.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoadLoad {
    /// Rolling-resistance coefficient C_rr, 1.
    pub rolling_coefficient: f64,
    /// Drag area C_d·A, m².
    pub drag_area: f64,
    /// Air density ρ, kg/m³.
    pub air_density: f64,
    /// Road grade as an angle, rad (positive uphill; a 5 % grade is atan 0.05 = 0.04996 rad).
    pub grade: f64,
    /// Half-width δ_v of the rolling sign's saturation band, m/s.
    pub rolling_delta: f64,
    /// Gravitational acceleration g, m/s².
    pub gravity: f64,
}

impl Default for RoadLoad {
    fn default() -> Self {
        RoadLoad {
            rolling_coefficient: 0.015,
            drag_area: 0.6,
            air_density: 1.2,
            grade: 0.0,
            rolling_delta: 1e-3,
            gravity: 9.81,
        }
    }
}

impl RoadLoad {
    /// The coefficients with their scenario-file keys, in the file's order.
    pub fn named_values(&self) -> [(&'static str, f64); 6] {
        [
            ("rolling_coefficient", self.rolling_coefficient),
            ("drag_area", self.drag_area),
            ("air_density", self.air_density),
            ("grade", self.grade),
            ("rolling_delta", self.rolling_delta),
            ("gravity", self.gravity),
        ]
    }

    /// Every coefficient finite; C_rr, C_dA and ρ ≥ 0; |grade| < π/2; δ_v and g > 0.
    pub fn validate(&self) -> Result<()> {
        let fields = [
            ("road_load.rolling_coefficient", self.rolling_coefficient),
            ("road_load.drag_area", self.drag_area),
            ("road_load.air_density", self.air_density),
            ("road_load.grade", self.grade),
            ("road_load.rolling_delta", self.rolling_delta),
            ("road_load.gravity", self.gravity),
        ];
        for (name, value) in fields {
            if !value.is_finite() {
                return Err(Error::invalid(name, value, "must be a finite number"));
            }
        }
        for (name, value) in &fields[..3] {
            if *value < 0.0 {
                return Err(Error::invalid(*name, value, "must be >= 0"));
            }
        }
        if self.grade.abs() >= std::f64::consts::FRAC_PI_2 {
            return Err(Error::invalid(
                "road_load.grade",
                self.grade,
                "must be an angle in radians with |grade| < pi/2",
            ));
        }
        for (name, value) in &fields[4..] {
            if *value <= 0.0 {
                return Err(Error::invalid(*name, value, "must be > 0"));
            }
        }
        Ok(())
    }
}

/// The road-load coefficients as the right-hand side uses them, for a vehicle of mass M.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RoadForce {
    /// C_rr M g, N.
    pub rolling: f64,
    /// ½ ρ C_dA, kg/m.
    pub aero: f64,
    /// M g sin(grade), N.
    pub grade: f64,
    /// 1 / δ_v, s/m.
    pub inv_delta: f64,
}

impl RoadForce {
    pub fn new(road: &RoadLoad, mass: f64) -> Self {
        RoadForce {
            rolling: road.rolling_coefficient * mass * road.gravity,
            aero: 0.5 * road.air_density * road.drag_area,
            grade: mass * road.gravity * road.grade.sin(),
            inv_delta: 1.0 / road.rolling_delta,
        }
    }

    /// sat(v / δ_v).
    pub fn rolling_sign(&self, v: f64) -> f64 {
        (v * self.inv_delta).clamp(-1.0, 1.0)
    }

    /// Whether v is strictly inside the rolling band (where sat's slope is 1/δ_v).
    pub fn in_band(&self, v: f64) -> bool {
        (v * self.inv_delta).abs() < 1.0
    }

    /// ½ ρ C_dA v |v| and its derivative in v.
    pub fn aero(&self, v: f64) -> (f64, f64) {
        (self.aero * v * v.abs(), 2.0 * self.aero * v.abs())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        RoadLoad::default().validate().unwrap();
        for (road, key) in [
            (
                RoadLoad {
                    drag_area: -0.1,
                    ..RoadLoad::default()
                },
                "road_load.drag_area",
            ),
            (
                RoadLoad {
                    grade: 2.0,
                    ..RoadLoad::default()
                },
                "road_load.grade",
            ),
            (
                RoadLoad {
                    rolling_delta: 0.0,
                    ..RoadLoad::default()
                },
                "road_load.rolling_delta",
            ),
            (
                RoadLoad {
                    gravity: f64::NAN,
                    ..RoadLoad::default()
                },
                "road_load.gravity",
            ),
        ] {
            let err = road.validate().unwrap_err().to_string();
            assert!(err.contains(key), "{err}");
        }
    }

    #[test]
    fn the_force_at_the_analysis_cruise() {
        // ANALYSIS.md §2.4's figure: C_rr 0.015, C_dA 0.6 m², ρ 1.2 at 10.45 m/s, 200 kg.
        let f = RoadForce::new(&RoadLoad::default(), 200.0);
        let v: f64 = 10.45;
        let total = f.rolling * f.rolling_sign(v) + f.aero(v).0 + f.grade;
        let by_hand = 0.015 * 200.0 * 9.81 + 0.5 * 1.2 * 0.6 * v * v;
        assert!((total - by_hand).abs() < 1e-12 * by_hand);
        assert_eq!(f.rolling_sign(-1.0), -1.0);
        assert_eq!(f.rolling_sign(5e-4), 0.5);
        assert_eq!(f.aero(-2.0).0, -f.aero(2.0).0);
    }
}
