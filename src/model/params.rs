//! Physical parameters (docs/MODEL.md, "States, parameters, derived constants") and the model
//! variants that fix the case study's shortcomings.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::report::Short;

/// The vehicle's parameters, in the units a scenario file uses. `Default` is the case
/// study's table (Sec. 6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Battery capacity Q, in A·h.
    pub capacity_ah: f64,
    /// Nominal battery voltage V_n, in V.
    pub nominal_voltage: f64,
    /// Battery internal resistance, in Ω.
    pub battery_resistance: f64,
    /// Armature resistance, in Ω.
    pub armature_resistance: f64,
    /// Torque constant α (= back-EMF constant), in N·m/A.
    pub torque_constant: f64,
    /// Viscous friction b of each axle (motor and driven), in N·m·s.
    pub viscous_friction: f64,
    /// Vehicle mass M, in kg.
    pub mass: f64,
    /// Tire radius r_t, in m.
    pub tire_radius: f64,
    /// Smallest CVT ratio m_min (wheel speed over motor speed).
    pub ratio_min: f64,
    /// Largest CVT ratio m_max.
    pub ratio_max: f64,
    /// Braking torque T_b, in N·m.
    pub brake_torque: f64,
    /// Width δ of the brake model's saturation band, in rad/s.
    pub delta: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            capacity_ah: 180.0,
            nominal_voltage: 48.0,
            battery_resistance: 0.0001,
            armature_resistance: 1.5,
            torque_constant: 10.0,
            viscous_friction: 0.1,
            mass: 200.0,
            tire_radius: 0.3,
            ratio_min: 0.1,
            ratio_max: 10.0,
            brake_torque: 200.0,
            delta: 1e-3,
        }
    }
}

impl Params {
    /// Every physical parameter finite and > 0, m_min < m_max, and every constant the model
    /// derives from them (capacitance, initial charge, reciprocals, rates) finite and > 0, so
    /// that a value like `capacity_ah = 1e308` is an input error, not a NaN at run time.
    pub fn validate(&self) -> Result<()> {
        for (name, value) in self.named_values() {
            if !value.is_finite() {
                return Err(Error::invalid(
                    name,
                    Short(value),
                    "must be a finite number",
                ));
            }
            if value <= 0.0 {
                return Err(Error::invalid(name, Short(value), "must be > 0"));
            }
        }
        if self.ratio_min >= self.ratio_max {
            return Err(Error::invalid(
                "ratio_min",
                Short(self.ratio_min),
                format!("must be less than ratio_max = {}", Short(self.ratio_max)),
            ));
        }
        for (k, (name, value)) in self.derived().into_iter().enumerate() {
            // The first four divide; the rest only multiply, where an underflow to 0 is
            // harmless (a brake band a googol wide brakes with a torque of ~0).
            let ok = value.is_finite() && (value > 0.0 || k >= 4 && value == 0.0);
            if !ok {
                return Err(Error::invalid(
                    name,
                    Short(value),
                    "must be finite and > 0; the parameters in it are too large or too small",
                ));
            }
        }
        Ok(())
    }

    /// The constants the model computes from the parameters, named with their formulas.
    fn derived(&self) -> [(&'static str, f64); 15] {
        let (m, rt) = (self.mass, self.tire_radius);
        let r = self.resistance();
        [
            ("capacity 3600*capacity_ah [C]", self.capacity_coulombs()),
            (
                "capacitance C_b = 3600*capacity_ah/nominal_voltage",
                self.capacitance(),
            ),
            (
                "initial charge q10 = C_b*nominal_voltage",
                self.initial_charge(),
            ),
            ("R_bA = battery_resistance + armature_resistance", r),
            (
                "1/C_b (C_b = 3600*capacity_ah/nominal_voltage)",
                1.0 / self.capacitance(),
            ),
            (
                "initial battery energy q10^2/(2*C_b)",
                self.initial_charge() * self.initial_charge() / (2.0 * self.capacitance()),
            ),
            ("1/R_bA", 1.0 / r),
            ("1/mass", 1.0 / m),
            ("1/tire_radius", 1.0 / rt),
            ("1/(mass*tire_radius)", 1.0 / (m * rt)),
            ("1/ratio_min", 1.0 / self.ratio_min),
            ("1/delta", 1.0 / self.delta),
            (
                "(ratio_max - ratio_min)/45",
                (self.ratio_max - self.ratio_min) / 45.0,
            ),
            // The fastest rates of the Jacobian: the drive train at m_min, and the brake
            // inside its saturation band.
            // Divided one factor at a time, so no product overflows on the way.
            (
                "drive-train rate (torque_constant^2/R_bA + viscous_friction)/(ratio_min^2*mass*tire_radius^2)",
                (self.torque_constant * self.torque_constant / r + self.viscous_friction)
                    / self.ratio_min
                    / self.ratio_min
                    / m
                    / rt
                    / rt,
            ),
            (
                "brake rate brake_torque/(delta*mass*tire_radius^2)",
                self.brake_torque / self.delta / m / rt / rt,
            ),
        ]
    }

    /// The parameters with their names in a scenario file, in the file's order.
    pub fn named_values(&self) -> [(&'static str, f64); 12] {
        [
            ("capacity_ah", self.capacity_ah),
            ("nominal_voltage", self.nominal_voltage),
            ("battery_resistance", self.battery_resistance),
            ("armature_resistance", self.armature_resistance),
            ("torque_constant", self.torque_constant),
            ("viscous_friction", self.viscous_friction),
            ("mass", self.mass),
            ("tire_radius", self.tire_radius),
            ("ratio_min", self.ratio_min),
            ("ratio_max", self.ratio_max),
            ("brake_torque", self.brake_torque),
            ("delta", self.delta),
        ]
    }

    /// Battery capacity Q in coulombs.
    pub fn capacity_coulombs(&self) -> f64 {
        3600.0 * self.capacity_ah
    }

    /// Battery capacitance C_b = Q / V_n, in F.
    pub fn capacitance(&self) -> f64 {
        self.capacity_coulombs() / self.nominal_voltage
    }

    /// Initial charge of the C element, q10 = C_b · V_n, in C.
    pub fn initial_charge(&self) -> f64 {
        self.capacitance() * self.nominal_voltage
    }

    /// R_bA: battery and armature resistances in series, one element in the bond graph.
    pub fn resistance(&self) -> f64 {
        self.battery_resistance + self.armature_resistance
    }
}

/// Which voltage drives the circuit (docs/MODEL.md, "Variants").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BatteryVoltage {
    /// e1 = q1 / C_b, as Eqs. (13)–(14) print it: the voltage rises as the battery discharges.
    #[default]
    Seed,
    /// e1 = q_batt / C_b with q_batt = 2 q10 − q1 (Sec. 4.1–4.2).
    Consistent,
}

/// Where the battery is disconnected (docs/MODEL.md, "Variants").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cutoff {
    /// Only where θ = 0, as the case study says.
    #[default]
    Zero,
    /// Wherever θ ≤ 0, so the motor does not push against the brakes.
    NonPositive,
}

/// The model variants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Variants {
    /// Battery-voltage variant.
    pub battery_voltage: BatteryVoltage,
    /// Cutoff variant.
    pub cutoff: Cutoff,
}

impl std::fmt::Display for BatteryVoltage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            BatteryVoltage::Seed => "seed",
            BatteryVoltage::Consistent => "consistent",
        })
    }
}

impl std::fmt::Display for Cutoff {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Cutoff::Zero => "zero",
            Cutoff::NonPositive => "non-positive",
        })
    }
}
