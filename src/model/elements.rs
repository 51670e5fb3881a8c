//! The optional elements that make the case study's model a vehicle (docs/MODEL.md §8.4–8.7): road
//! load, a Thevenin battery, a current limit and stick–slip brakes. Each is off by default;
//! with all off the model is the case study's, bit for bit.

use serde::Serialize;

use super::battery::Battery;
use super::brakes::BrakeFriction;
use super::limits::CurrentLimit;
use super::road_load::RoadLoad;
use crate::error::Result;

/// The elements a scenario switches on.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Elements {
    /// Rolling, aerodynamic and grade resistance (`[road_load]`); `None`: none.
    pub road_load: Option<RoadLoad>,
    /// The battery model (`[battery]`).
    pub battery: Battery,
    /// The controller's current limits (`current_limit`, `regen_current_limit`).
    pub current_limit: CurrentLimit,
    /// The brakes' friction law (`brake_friction`).
    pub brake_friction: BrakeFriction,
}

impl Elements {
    /// Whether every element is off (the case study's model).
    pub fn all_off(&self) -> bool {
        *self == Elements::default()
    }

    /// Check every element's values.
    pub fn validate(&self) -> Result<()> {
        if let Some(road) = &self.road_load {
            road.validate()?;
        }
        self.battery.validate()?;
        self.current_limit.validate()
    }

    /// A one-line description of what is on, for reports: `road load, thevenin battery, …`,
    /// or `none`.
    pub fn describe(&self) -> String {
        let mut on = Vec::new();
        if self.road_load.is_some() {
            on.push("road load".to_string());
        }
        if let Some(t) = self.battery.thevenin() {
            on.push(format!("thevenin battery ({} RC)", t.rc.len()));
        }
        if self.current_limit.is_on() {
            let side = |v: Option<f64>| v.map_or("none".to_string(), |a| format!("{a} A"));
            on.push(format!(
                "current limit {}/{}",
                side(self.current_limit.traction),
                side(self.current_limit.regen)
            ));
        }
        if self.brake_friction == BrakeFriction::StickSlip {
            on.push("stick-slip brakes".into());
        }
        if on.is_empty() {
            "none".into()
        } else {
            on.join(", ")
        }
    }
}

/// What a report needs to know: which elements were on (the OCV table itself is left out).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct ElementsOn {
    /// Road load.
    pub road_load: bool,
    /// Thevenin battery, with this many RC pairs.
    pub thevenin: Option<usize>,
    /// A current limit.
    pub current_limit: bool,
    /// Stick–slip brakes.
    pub stick_slip: bool,
}

impl From<&Elements> for ElementsOn {
    fn from(e: &Elements) -> Self {
        ElementsOn {
            road_load: e.road_load.is_some(),
            thevenin: e.battery.thevenin().map(|t| t.rc.len()),
            current_limit: e.current_limit.is_on(),
            stick_slip: e.brake_friction == BrakeFriction::StickSlip,
        }
    }
}
