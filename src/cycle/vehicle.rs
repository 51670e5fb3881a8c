//! The vehicle a cycle is driven with: the built-in `city-ev` (MODEL.md §11.2) or any scenario
//! file with the elements a cycle needs (road load, a Thevenin battery with one RC pair,
//! both current limits), plus the driver's gains.

use crate::error::{Error, Result};
use crate::model::{
    Battery, BrakeFriction, CurrentLimit, Elements, Interpolation, OcvTable, Params, RcPair,
    RoadLoad, Thevenin,
};
use crate::scenario::{Scenario, ScenarioSpec};

/// The driver's default proportional gain, 1/s (m/s² of demand per m/s of miss).
pub const DEFAULT_KP: f64 = 4.0;
/// The default integral gain, 1/s².
pub const DEFAULT_KI: f64 = 4.0;
/// The default charge acceptance, W: the most power the battery takes while regenerating.
pub const DEFAULT_ACCEPT_POWER: f64 = 60_000.0;

/// The vehicle and driver constants the cycle model uses.
#[derive(Debug, Clone)]
pub struct Vehicle {
    /// Name, for reports.
    pub name: String,
    /// The scenario it comes from (parameters and elements).
    pub scenario: Scenario,
    /// The case study's parameters.
    pub params: Params,
    /// OCV table.
    pub ocv: OcvTable,
    /// SOC at the start.
    pub soc0: f64,
    /// Capacity, C.
    pub capacity: f64,
    /// R0, R_1 (Ω), C_1 (F).
    pub r0: f64,
    /// R_1.
    pub r1: f64,
    /// C_1.
    pub c1: f64,
    /// C_rr M g, N.
    pub rolling: f64,
    /// ½ ρ C_dA, kg/m.
    pub aero: f64,
    /// g, m/s².
    pub gravity: f64,
    /// Controller gains.
    pub kp: f64,
    /// Integral gain.
    pub ki: f64,
    /// Traction and regenerative current limits, A.
    pub traction_limit: f64,
    /// Regenerative limit.
    pub regen_limit: f64,
    /// Charge acceptance, W.
    pub accept_power: f64,
}

impl Vehicle {
    /// A built-in vehicle's name, or else a scenario file.
    pub fn load(name_or_path: &str) -> Result<Vehicle> {
        let scenario = match name_or_path {
            "city-ev" => city_ev(),
            other => Scenario::load(other)?,
        };
        Vehicle::from_scenario(scenario)
    }

    /// The cycle's vehicle from a scenario: its parameters and elements (the profile and the
    /// variants are unused).
    pub fn from_scenario(s: Scenario) -> Result<Vehicle> {
        let need = |what: &str| {
            Error::invalid(
                "vehicle",
                crate::scenario::sanitize(&s.name),
                format!("a cycle needs {what}"),
            )
        };
        let road = s.elements.road_load.ok_or_else(|| need("[road_load]"))?;
        if road.grade != 0.0 {
            return Err(need(
                "road_load.grade = 0 (the cycle's grade column sets it)",
            ));
        }
        let th = s
            .elements
            .battery
            .thevenin()
            .ok_or_else(|| need("[battery] model = \"thevenin\""))?
            .clone();
        if th.rc.len() != 1 {
            return Err(need("exactly one RC pair in [battery] rc"));
        }
        let traction = s
            .elements
            .current_limit
            .traction
            .ok_or_else(|| need("current_limit"))?;
        let regen = s
            .elements
            .current_limit
            .regen
            .ok_or_else(|| need("regen_current_limit"))?;
        let p = s.params.clone();
        Ok(Vehicle {
            name: s.name.clone(),
            params: p.clone(),
            soc0: th.initial_soc,
            capacity: p.capacity_coulombs(),
            r0: th.r0.unwrap_or(p.battery_resistance),
            r1: th.rc[0].resistance,
            c1: th.rc[0].capacitance,
            ocv: th.ocv,
            rolling: road.rolling_coefficient * p.mass * road.gravity,
            aero: 0.5 * road.air_density * road.drag_area,
            gravity: road.gravity,
            kp: DEFAULT_KP,
            ki: DEFAULT_KI,
            traction_limit: traction,
            regen_limit: regen,
            accept_power: DEFAULT_ACCEPT_POWER,
            scenario: s,
        })
    }
}

/// The built-in `city-ev` (MODEL.md §11.2): a 1200 kg city car with a 96s10p pack of the
/// `nmc-13s` table's cells (240–401 V, 50 A·h, 18 kWh), a DC machine of 0.5 N·m/A and 30 mΩ,
/// a CVT from 0.15 to 1.2 (wheel/motor), ±450/300 A, stick–slip brakes of 4000 N·m.
pub fn city_ev() -> Scenario {
    let cell = OcvTable::builtin("nmc-13s", Interpolation::Pchip).expect("built-in table");
    let rows: Vec<(f64, f64)> = cell.rows().map(|(s, u)| (s, u * 96.0 / 13.0)).collect();
    let ocv = OcvTable::new(&rows, Interpolation::Pchip).expect("a scaled table is valid");
    let base = Scenario::full_stop().into_spec();
    Scenario::new(ScenarioSpec {
        name: "city-ev".into(),
        description: "a 1200 kg city EV, 96s NMC pack, DC machine and CVT, every element on".into(),
        params: Params {
            capacity_ah: 50.0,
            nominal_voltage: 355.0,
            battery_resistance: 0.077,
            armature_resistance: 0.03,
            torque_constant: 0.5,
            viscous_friction: 0.001,
            mass: 1200.0,
            tire_radius: 0.3,
            ratio_min: 0.15,
            ratio_max: 1.2,
            brake_torque: 4000.0,
            ..base.params
        },
        elements: Elements {
            road_load: Some(RoadLoad {
                rolling_coefficient: 0.009,
                drag_area: 0.65,
                ..RoadLoad::default()
            }),
            battery: Battery::Thevenin(Thevenin {
                ocv,
                r0: Some(0.077),
                rc: vec![RcPair {
                    resistance: 0.115,
                    capacitance: 261.0,
                }],
                initial_soc: 0.9,
            }),
            current_limit: CurrentLimit {
                traction: Some(450.0),
                regen: Some(300.0),
            },
            brake_friction: BrakeFriction::StickSlip,
        },
        ..base
    })
    .expect("the built-in vehicle is valid")
}
