//! The electric vehicle's bond-graph model, Eqs. (13)–(14) of the case study, with the
//! choices docs/MODEL.md fixes: the CVT ratio map, the brake model, frozen discrete modes and the
//! variants, and the optional elements of docs/MODEL.md §8.4–8.7 (road load, a Thevenin battery, a
//! current limit, stick–slip brakes: [`Elements`]). The model is an [`OdeSystem`]; it does
//! not know which backend integrates it.
//!
//! - `road_load.rs`, `battery.rs`, `limits.rs`, `brakes.rs`: each element's parameters and
//!   laws; `elements.rs`, which are on;
//! - `layout.rs`: where each quantity sits in the state vector ([`Layout`]) and the inline
//!   vector a sample keeps ([`StateVec`]);
//! - `extended.rs`: the right-hand side, Jacobians and outputs with any element on (with all
//!   off the case study's own code below runs, unchanged);
//! - `hybrid.rs`: the modes, root functions and events.
//!
//! # State vector (every element off)
//!
//! | index | state | unit |
//! |---|---|---|
//! | [`NET_CHARGE`] | `q1 − q10`, the charge the C element has moved since the start | C |
//! | [`MOMENTUM`] | `p11`, the vehicle's momentum | kg·m/s |
//! | [`DISTANCE`] | `q11 = ∫ v dt` (Sec. 4.6) | m |
//! | [`DRAWN`] | `∫ max(i, 0) dt`, charge drawn by the motor | C |
//! | [`REGENERATED`] | `∫ max(−i, 0) dt`, charge regenerated | C |
//! | [`E_RESISTANCE`] | `∫ i² R_bA dt` | J |
//! | [`E_MOTOR_FRICTION`] | `∫ b ω_m² dt` | J |
//! | [`E_WHEEL_FRICTION`] | `∫ b ω_w² dt` | J |
//! | [`E_BRAKE`] | `∫ φ ω_w dt` | J |
//!
//! Why `q1 − q10` and not `q1`: `q1` starts at 648 000 C and the drive moves a few hundred
//! coulombs, so a relative tolerance on `q1` would control the charge drawn only to
//! `rtol · 648 000 C` — at rtol 1e-6, ±0.6 C of ~400 C. Integrating the offset-free quantity
//! makes the relative tolerance apply to what users read. The right-hand side and the
//! Jacobian are unchanged (the offset is a constant).
//!
//! Only the first two are states ([`OdeSystem::dim`] is 2); distance and the six books
//! feed nothing back and are quadratures ([`OdeSystem::num_quadratures`] is 7). A backend
//! with native quadratures keeps them out of its Newton system; for one without, the driver
//! presents them as states. Either way every vector the driver and the observers see is the
//! full one, laid out as in the table.
//!
//! With elements on, the RC voltages of a Thevenin battery join the dynamic states after
//! `p11`, and the elements' books follow the base quadratures ([`Layout`]); [`NET_CHARGE`]
//! and [`MOMENTUM`] are the same in every layout.

pub mod battery;
pub mod brakes;
mod elements;
mod extended;
mod hybrid;
mod layout;
pub mod limits;
mod params;
mod profile;
pub mod road_load;
mod sensitivity;

pub use battery::{Battery, BatteryTable, Interpolation, OcvTable, RcPair, Thevenin};
pub use brakes::{BrakeFriction, Sense, WheelMode};
pub use elements::{Elements, ElementsOn};
pub use hybrid::{BandEdge, ChargeBooks, EventKind, RootKind};
pub use layout::{Layout, MAX_ENTRIES, StateVec};
pub use limits::{CurrentLimit, LimitMode};
pub use params::{BatteryVoltage, Cutoff, Params, Variants};
pub use profile::{
    Boundary, MAX_ANGLE, MAX_BREAKPOINTS, MAX_CYCLES, MAX_TIME, Segment, StickProfile, StickSign,
    TIME_TOLERANCE,
};
pub use road_load::RoadLoad;
pub use sensitivity::{PARAMETER_NAMES, parameter_index};

use nalgebra::DMatrixViewMut;
use serde::Serialize;

use crate::error::Result;
use crate::ode::{CallbackResult, OdeSystem};

/// Index of `q1 − q10`, the net charge drawn from the battery.
pub const NET_CHARGE: usize = 0;
/// Index of the momentum `p11`.
pub const MOMENTUM: usize = 1;
/// Index of the distance.
pub const DISTANCE: usize = 2;
/// Index of `∫ max(i, 0) dt`.
pub const DRAWN: usize = 3;
/// Index of `∫ max(−i, 0) dt`.
pub const REGENERATED: usize = 4;
/// Index of the energy dissipated in R_bA.
pub const E_RESISTANCE: usize = 5;
/// Index of the energy dissipated by the motor axle's viscous friction.
pub const E_MOTOR_FRICTION: usize = 6;
/// Index of the energy dissipated by the driven axle's viscous friction.
pub const E_WHEEL_FRICTION: usize = 7;
/// Index of the energy dissipated by the brakes.
pub const E_BRAKE: usize = 8;
/// Length of the state vector with every element off (states and quadratures).
pub const N_STATES: usize = 9;

/// The discrete modes, frozen over a segment (docs/MODEL.md, "Discrete modes are frozen").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Mode {
    /// The sign of θ over the segment.
    pub sign: StickSign,
    /// The battery feeds the motor.
    pub battery_connected: bool,
    /// The friction brakes act.
    pub brakes_applied: bool,
}

impl Mode {
    /// The modes that follow from θ's sign under a cutoff variant.
    pub fn new(sign: StickSign, cutoff: Cutoff) -> Self {
        let battery_connected = match cutoff {
            Cutoff::Zero => sign != StickSign::Zero,
            Cutoff::NonPositive => sign == StickSign::Positive,
        };
        Mode {
            sign,
            battery_connected,
            brakes_applied: sign == StickSign::Negative,
        }
    }
}

/// Every output of docs/MODEL.md's table at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Outputs {
    /// Time, s.
    pub t: f64,
    /// Stick angle θ, degrees.
    pub stick_angle: f64,
    /// CVT ratio m(θ).
    pub gear_ratio: f64,
    /// Charge of the C element q1, C.
    pub q1: f64,
    /// Battery charge q_batt = 2 q10 − q1, C.
    pub battery_charge: f64,
    /// Battery voltage q_batt / C_b, V.
    pub battery_voltage: f64,
    /// The C element's effort e1 that drives the circuit (variant-dependent), V.
    pub driving_voltage: f64,
    /// Battery current −f1, A, positive while charging.
    pub battery_current: f64,
    /// The battery is charging (f1 < 0).
    pub charging: bool,
    /// Battery power e1 · f1, W (positive while discharging).
    pub battery_power: f64,
    /// Vehicle speed v = p11 / M, m/s.
    pub speed: f64,
    /// Distance travelled, m.
    pub distance: f64,
    /// Motor speed ω_m, rad/s.
    pub motor_speed: f64,
    /// Wheel speed ω_w, rad/s.
    pub wheel_speed: f64,
    /// Motor current i = f2 (0 when disconnected), A.
    pub motor_current: f64,
    /// Motor torque α i, N·m.
    pub motor_torque: f64,
    /// Torque on the wheels e7 = (α i − b ω_m) / m, N·m.
    pub wheel_torque: f64,
    /// Brake torque φ, N·m.
    pub brake_torque: f64,
    /// Net charge drawn from the battery q1 − q10, C.
    pub net_charge_drawn: f64,
    /// ∫ max(i, 0) dt, C.
    pub charge_drawn: f64,
    /// ∫ max(−i, 0) dt, C.
    pub charge_regenerated: f64,
    /// Kinetic energy p11² / 2M, J.
    pub kinetic_energy: f64,
    /// Energy dissipated in R_bA, J.
    pub energy_resistance: f64,
    /// Energy dissipated by both axles' viscous friction, J.
    pub energy_friction: f64,
    /// Energy dissipated by the brakes, J.
    pub energy_brake: f64,
    /// Energy delivered by the battery, J: (q_batt,0² − q_batt²) / 2 C_b for the capacitor,
    /// ∫ OCV i_b dt for the Thevenin battery.
    pub energy_battery: f64,
    /// Road-load force F on the vehicle, N (0 without road load).
    pub road_load_force: f64,
    /// Work against the road load ∫ F v dt, J.
    pub energy_road: f64,
    /// State of charge, 1: q_batt / Q for the capacitor, SOC for the Thevenin battery.
    pub state_of_charge: f64,
    /// Open-circuit voltage, V: q_batt / C_b for the capacitor, OCV(SOC) for Thevenin.
    pub open_circuit_voltage: f64,
    /// Voltage at the battery's terminals, e − R_s i_b (R_s: R_b or R0), V.
    pub terminal_voltage: f64,
    /// The RC pairs' voltages, V (0 where there is none).
    pub rc_voltage: [f64; 2],
    /// Energy dissipated in R0, J (Thevenin).
    pub energy_r0: f64,
    /// Energy dissipated in the RC pairs' resistors, J (Thevenin).
    pub energy_rc: f64,
    /// Energy stored in the RC pairs' capacitors, Σ ½ C_k V_k², J (Thevenin).
    pub energy_rc_stored: f64,
    /// The controller's mode: +1 at the traction limit, −1 at the regenerative one, 0 below.
    pub current_limit_state: i8,
    /// The converter's ratio i_b / i_a (1 while the battery drives the armature directly).
    pub converter_ratio: f64,
    /// Energy the controller passed while limiting, ∫ u_a i_a dt over the limited spans, J.
    pub energy_controller: f64,
    /// The wheel is stuck (stick–slip brakes).
    pub wheel_stuck: bool,
    /// Vehicle acceleration dv/dt = (dp11/dt) / M, m/s².
    pub acceleration: f64,
}

impl Outputs {
    /// The kinetic energy plus every dissipated and stored book: what the battery's energy
    /// must equal (docs/MODEL.md §2.5, §8).
    pub fn energy_accounted(&self) -> f64 {
        self.kinetic_energy
            + self.energy_resistance
            + self.energy_friction
            + self.energy_brake
            + self.energy_road
            + self.energy_r0
            + self.energy_rc
            + self.energy_rc_stored
    }
}

/// Intermediate quantities of the right-hand side at one point.
struct Point {
    ratio: f64,
    inv_ratio: f64,
    omega_w: f64,
    omega_m: f64,
    e1: f64,
    current: f64,
    brake: f64,
}

/// The EV model: parameters, variants, elements, the drive's segments and the segment it is
/// on, and the modes of the elements.
#[derive(Debug, Clone)]
pub struct EvModel {
    params: Params,
    variants: Variants,
    elements: Elements,
    layout: Layout,
    /// Every element off: the case study's own code paths run.
    plain: bool,
    /// The elements' constants, as the right-hand side uses them.
    ext: extended::Constants,
    /// The controller's and the wheel's modes.
    limit: LimitMode,
    wheel: WheelMode,
    /// The active root functions of the current modes.
    roots: Vec<hybrid::Root>,
    /// Charge drawn and regenerated, summed between crossings of i = 0.
    books: ChargeBooks,
    /// The drive's segments of constant stick sign, and their boundaries (the schedule).
    segments: Vec<Segment>,
    schedule: Vec<f64>,
    cb: f64,
    q10: f64,
    r: f64,
    /// Reciprocals the right-hand side multiplies by: it is evaluated thousands of times
    /// per drive, and a division costs several multiplications.
    inv: Reciprocals,
    segment: Segment,
    mode: Mode,
    /// dθ/dt on the current segment, deg/s, and its θ range (for clamping).
    theta_rate: f64,
    theta_range: (f64, f64),
}

#[derive(Debug, Clone, Copy)]
struct Reciprocals {
    cb: f64,
    r: f64,
    mass: f64,
    tire_radius: f64,
    mass_tire_radius: f64,
    delta: f64,
    /// (m_max − m_min) / 45°.
    ratio_per_degree: f64,
}

impl Reciprocals {
    fn new(params: &Params) -> Self {
        Reciprocals {
            cb: 1.0 / params.capacitance(),
            r: 1.0 / params.resistance(),
            mass: 1.0 / params.mass,
            tire_radius: 1.0 / params.tire_radius,
            mass_tire_radius: 1.0 / (params.mass * params.tire_radius),
            delta: 1.0 / params.delta,
            ratio_per_degree: (params.ratio_max - params.ratio_min) / MAX_ANGLE,
        }
    }
}

impl EvModel {
    /// A model with validated parameters driven by `profile` over its whole span, on its
    /// first segment.
    pub fn new(params: Params, variants: Variants, profile: &StickProfile) -> Result<Self> {
        EvModel::with_horizon(params, variants, profile, profile.end())
    }

    /// As [`EvModel::new`], with the drive ending at `t_end` (inside the profile's span).
    pub fn with_horizon(
        params: Params,
        variants: Variants,
        profile: &StickProfile,
        t_end: f64,
    ) -> Result<Self> {
        EvModel::with_elements(params, variants, Elements::default(), profile, t_end)
    }

    /// As [`EvModel::with_horizon`], with the elements of `elements` on.
    pub fn with_elements(
        params: Params,
        variants: Variants,
        elements: Elements,
        profile: &StickProfile,
        t_end: f64,
    ) -> Result<Self> {
        params.validate()?;
        elements.validate()?;
        let segments = profile.segments(t_end);
        let segment = segments[0];
        let mut schedule: Vec<f64> = segments.iter().map(|s| s.t0).collect();
        schedule.push(segments[segments.len() - 1].t1);
        let inv = Reciprocals::new(&params);
        let ext = extended::Constants::new(&params, &elements);
        let layout = Layout::new(
            ext.rc_pairs(),
            elements.road_load.is_some(),
            elements.battery.thevenin().is_some(),
            elements.current_limit.is_on(),
        );
        let mut model = EvModel {
            segments,
            schedule,
            cb: params.capacitance(),
            // The Thevenin battery's charge at the start is Q · SOC0, so q_batt = q10 − Δ
            // holds for either battery.
            q10: ext.initial_charge(&params),
            r: params.resistance(),
            inv,
            params,
            variants,
            plain: elements.all_off(),
            elements,
            layout,
            ext,
            limit: LimitMode::Linear,
            wheel: WheelMode::Free,
            roots: Vec::with_capacity(8),
            books: ChargeBooks::default(),
            segment,
            mode: Mode::new(segment.sign, variants.cutoff),
            theta_rate: 0.0,
            theta_range: (0.0, 0.0),
        };
        model.set_segment(&segment);
        let y0 = model.initial_state();
        model.decide_modes(segment.t0, &y0);
        Ok(model)
    }

    /// Take `params` (validated) and the constants derived from them, as [`EvModel::new`]
    /// derives them.
    fn set_params(&mut self, params: Params) {
        self.cb = params.capacitance();
        self.ext = extended::Constants::new(&params, &self.elements);
        self.q10 = self.ext.initial_charge(&params);
        self.r = params.resistance();
        self.inv = Reciprocals::new(&params);
        self.params = params;
    }

    /// Move to a segment: its θ(t) and its frozen modes.
    pub fn set_segment(&mut self, segment: &Segment) {
        self.segment = *segment;
        self.mode = Mode::new(segment.sign, self.variants.cutoff);
        self.theta_rate = (segment.theta1 - segment.theta0) / (segment.t1 - segment.t0);
        self.theta_range = (
            segment.theta0.min(segment.theta1),
            segment.theta0.max(segment.theta1),
        );
    }

    /// θ(t) on the current segment, clamped to the segment's angles (a solver may evaluate
    /// a hair outside it).
    #[inline(always)]
    pub fn stick_angle(&self, t: f64) -> f64 {
        (self.segment.theta0 + (t - self.segment.t0) * self.theta_rate)
            .clamp(self.theta_range.0, self.theta_range.1)
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The variants.
    pub fn variants(&self) -> Variants {
        self.variants
    }

    /// The drive's segments, in time order (the pieces of the schedule).
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The segment the model is on.
    pub fn segment(&self) -> &Segment {
        &self.segment
    }

    /// The modes of the current segment.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The initial state: at rest, the battery at its initial charge with relaxed RC pairs,
    /// nothing accumulated (zeros, in the layout's length).
    pub fn initial_state(&self) -> StateVec {
        StateVec::zeros(self.layout.len)
    }

    /// Where each quantity sits in this model's state vector.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The elements that are on.
    pub fn elements(&self) -> &Elements {
        &self.elements
    }

    /// The controller's mode (always [`LimitMode::Linear`] without a current limit).
    pub fn limit_mode(&self) -> LimitMode {
        self.limit
    }

    /// The wheel's dry-friction mode (always [`WheelMode::Free`] without stick–slip).
    pub fn wheel_mode(&self) -> WheelMode {
        self.wheel
    }

    /// Whether the armature current can differ from the battery's (a current limit is on).
    pub fn limits_current(&self) -> bool {
        self.elements.current_limit.is_on()
    }

    /// CVT ratio m(θ): m_min for θ ≤ 0, rising linearly to m_max at 45°.
    #[inline(always)]
    pub fn gear_ratio(&self, theta: f64) -> f64 {
        let p = &self.params;
        if theta <= 0.0 {
            p.ratio_min
        } else {
            p.ratio_min + self.inv.ratio_per_degree * theta
        }
    }

    /// sat(x/δ) ∈ [−1, 1].
    #[inline(always)]
    fn saturation(&self, omega_w: f64) -> f64 {
        (omega_w * self.inv.delta).clamp(-1.0, 1.0)
    }

    #[inline(always)]
    fn point(&self, t: f64, y: &[f64]) -> Point {
        let p = &self.params;
        let ratio = self.gear_ratio(self.stick_angle(t));
        let inv_ratio = 1.0 / ratio;
        let omega_w = y[MOMENTUM] * self.inv.mass_tire_radius;
        let omega_m = omega_w * inv_ratio;
        let q1 = self.q10 + y[NET_CHARGE];
        let e1 = match self.variants.battery_voltage {
            BatteryVoltage::Seed => q1 * self.inv.cb,
            BatteryVoltage::Consistent => (2.0 * self.q10 - q1) * self.inv.cb,
        };
        let current = if self.mode.battery_connected {
            (e1 - p.torque_constant * omega_m) * self.inv.r
        } else {
            0.0
        };
        let brake = if self.mode.brakes_applied {
            p.brake_torque * self.saturation(omega_w)
        } else {
            0.0
        };
        Point {
            ratio,
            inv_ratio,
            omega_w,
            omega_m,
            e1,
            current,
            brake,
        }
    }

    /// Vehicle speed p11 / M, m/s.
    pub fn speed(&self, y: &[f64]) -> f64 {
        y[MOMENTUM] * self.inv.mass
    }

    /// Vehicle speed and motor (armature) current at `(t, y)`.
    pub fn speed_and_current(&self, t: f64, y: &[f64]) -> (f64, f64) {
        if self.plain {
            (self.speed(y), self.point(t, y).current)
        } else {
            (
                self.speed(y),
                self.x_point(t, y).map_or(f64::NAN, |pt| pt.i_a),
            )
        }
    }

    /// Every output at `(t, y)` (the full vector: states and quadratures) in the current
    /// modes.
    pub fn outputs(&self, t: f64, y: &[f64]) -> Outputs {
        if !self.plain {
            return self.x_outputs(t, y);
        }
        let p = &self.params;
        let pt = self.point(t, y);
        let q1 = self.q10 + y[NET_CHARGE];
        let q_batt = 2.0 * self.q10 - q1;
        let f1 = pt.current;
        let (drawn, regenerated) = self.charge_books(y);
        Outputs {
            t,
            stick_angle: self.stick_angle(t),
            gear_ratio: pt.ratio,
            q1,
            battery_charge: q_batt,
            battery_voltage: q_batt / self.cb,
            driving_voltage: pt.e1,
            battery_current: 0.0 - f1, // 0 − f1, not −f1: no "-0" at rest
            charging: f1 < 0.0,
            battery_power: pt.e1 * f1,
            speed: y[MOMENTUM] / p.mass,
            distance: y[DISTANCE],
            motor_speed: pt.omega_m,
            wheel_speed: pt.omega_w,
            motor_current: pt.current,
            motor_torque: p.torque_constant * pt.current,
            wheel_torque: (p.torque_constant * pt.current - p.viscous_friction * pt.omega_m)
                / pt.ratio,
            brake_torque: pt.brake,
            net_charge_drawn: y[NET_CHARGE],
            charge_drawn: drawn,
            charge_regenerated: regenerated,
            kinetic_energy: y[MOMENTUM] * y[MOMENTUM] / (2.0 * p.mass),
            energy_resistance: y[E_RESISTANCE],
            energy_friction: y[E_MOTOR_FRICTION] + y[E_WHEEL_FRICTION],
            energy_brake: y[E_BRAKE],
            energy_battery: (self.q10 * self.q10 - q_batt * q_batt) / (2.0 * self.cb),
            state_of_charge: q_batt / p.capacity_coulombs(),
            open_circuit_voltage: q_batt / self.cb,
            terminal_voltage: pt.e1 - p.battery_resistance * f1,
            converter_ratio: 1.0,
            acceleration: {
                let mut dy = [0.0; 2];
                self.fill_states(&pt, &mut dy);
                dy[MOMENTUM] * self.inv.mass
            },
            ..Outputs::default()
        }
    }

    /// The saturation edges as root functions: ω_w/δ − 1 and ω_w/δ + 1, computed exactly as
    /// the right-hand side computes the argument of sat(), so that a located edge is where
    /// the right-hand side's derivative jumps.
    pub fn saturation_edges(&self, y: &[f64]) -> [f64; 2] {
        let x = y[MOMENTUM] * self.inv.mass_tire_radius * self.inv.delta;
        [x - 1.0, x + 1.0]
    }
}

/// The pieces of the Jacobian shared by ∂f/∂y and ∂g/∂y.
struct Slopes {
    pt: Point,
    /// ∂i/∂q and ∂i/∂p11.
    di_dq: f64,
    di_dp: f64,
    /// ∂ω_w/∂p11 and ∂ω_m/∂p11.
    dww: f64,
    dwm: f64,
    /// ∂φ/∂p11.
    dphi_dp: f64,
}

impl EvModel {
    #[inline]
    fn slopes(&self, t: f64, y: &[f64]) -> Slopes {
        self.slopes_at(self.point(t, y))
    }

    #[inline]
    fn slopes_at(&self, pt: Point) -> Slopes {
        let p = &self.params;
        // The same reciprocals and band test as the right-hand side, so the Jacobian switches
        // exactly where sat() does.
        let dww = self.inv.mass_tire_radius;
        let dwm = dww / pt.ratio;
        let (di_dq, di_dp) = if self.mode.battery_connected {
            let de1 = match self.variants.battery_voltage {
                BatteryVoltage::Seed => 1.0 / self.cb,
                BatteryVoltage::Consistent => -1.0 / self.cb,
            };
            (de1 / self.r, -p.torque_constant * dwm / self.r)
        } else {
            (0.0, 0.0)
        };
        let dphi_dp = if self.mode.brakes_applied && (pt.omega_w * self.inv.delta).abs() < 1.0 {
            p.brake_torque * self.inv.delta * dww
        } else {
            0.0
        };
        Slopes {
            pt,
            di_dq,
            di_dp,
            dww,
            dwm,
            dphi_dp,
        }
    }
}

/// Offset of the first quadrature in the full vector.
const Q0: usize = DISTANCE;

impl OdeSystem for EvModel {
    /// The dynamic states: `q1 − q10`, `p11` and the RC voltages.
    #[inline]
    fn dim(&self) -> usize {
        self.layout.states
    }

    /// Eqs. (13)–(14) in the form `q̇1 = i`, `ṗ11 = (α i − b ω_m)/(m r_t) − (b ω_w + φ)/r_t`,
    /// which expands to the printed equations.
    #[inline]
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        if !self.plain {
            return self.x_rhs(t, y, dy);
        }
        let pt = self.point(t, y);
        self.fill_states(&pt, dy);
        Ok(())
    }

    #[inline]
    fn has_jacobian(&self) -> bool {
        true
    }

    #[inline]
    fn jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        _fy: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        if !self.plain {
            return self.x_jacobian(t, y, j);
        }
        self.fill_jacobian(&self.slopes(t, y), &mut j);
        Ok(())
    }

    /// The active root functions of the current modes (`hybrid.rs`): with every element off,
    /// the saturation edges while the brakes are applied, then the current while the battery
    /// is connected.
    #[inline]
    fn num_roots(&self) -> usize {
        self.roots.len()
    }

    #[inline]
    fn roots(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        if self.plain {
            let mut k = 0;
            if self.mode.brakes_applied {
                g[..2].copy_from_slice(&self.saturation_edges(y));
                k = 2;
            }
            if self.mode.battery_connected {
                g[k] = self.point(t, y).current;
            }
            return Ok(());
        }
        self.x_roots(t, y, g)
    }

    /// Distance, the six charge and energy books, and the elements' books.
    #[inline]
    fn num_quadratures(&self) -> usize {
        self.layout.quadratures()
    }

    #[inline]
    fn quadrature_rhs(&mut self, t: f64, y: &[f64], dq: &mut [f64]) -> CallbackResult {
        if !self.plain {
            return self.x_quadrature_rhs(t, y, dq);
        }
        let pt = self.point(t, y);
        self.fill_quadratures(&pt, y, dq);
        Ok(())
    }

    #[inline]
    fn rhs_with_quadratures(
        &mut self,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
        dq: &mut [f64],
    ) -> CallbackResult {
        if !self.plain {
            return self.x_rhs_with_quadratures(t, y, dy, dq);
        }
        let pt = self.point(t, y);
        self.fill_states(&pt, dy);
        self.fill_quadratures(&pt, y, dq);
        Ok(())
    }

    #[inline]
    fn has_time_derivative(&self) -> bool {
        true
    }

    /// θ ramps at θ̇ on the segment, so ∂f/∂t = ∂f/∂m · dm/dθ · θ̇: non-zero only where the
    /// ratio follows θ (θ > 0) and θ is not clamped at the segment's ends.
    #[inline]
    fn time_derivative(
        &mut self,
        t: f64,
        y: &[f64],
        _fy: &[f64],
        dfdt: &mut [f64],
    ) -> CallbackResult {
        if !self.plain {
            return self.x_time_derivative(t, y, dfdt);
        }
        if let Some(r) = self.ratio_rate(t, y) {
            Self::fill_time_derivative(&r, dfdt);
        }
        Ok(())
    }

    #[inline]
    fn has_quadrature_time_derivative(&self) -> bool {
        true
    }

    #[inline]
    fn quadrature_time_derivative(
        &mut self,
        t: f64,
        y: &[f64],
        dgdt: &mut [f64],
    ) -> CallbackResult {
        if !self.plain {
            return self.x_quadrature_time_derivative(t, y, dgdt);
        }
        if let Some(r) = self.ratio_rate(t, y) {
            self.fill_quadrature_time_derivative(&r, dgdt);
        }
        Ok(())
    }

    #[inline]
    fn has_quadrature_jacobian(&self) -> bool {
        true
    }

    #[inline]
    fn quadrature_jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        if !self.plain {
            return self.x_quadrature_jacobian(t, y, j);
        }
        self.fill_quadrature_jacobian(&self.slopes(t, y), &mut j);
        Ok(())
    }

    fn has_rhs_and_jacobian(&self) -> bool {
        true
    }

    /// The right-hand side, the quadratures and every derivative from one evaluation of the
    /// point: the same expressions as the separate calls, so the same values.
    fn rhs_and_jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
        dq: &mut [f64],
        mut jac: DMatrixViewMut<'_, f64>,
        dfdt: &mut [f64],
    ) -> CallbackResult {
        if !self.plain {
            // The elements' model: the separate calls, as the trait's default.
            let (n, nq) = (self.dim(), self.num_quadratures());
            self.x_rhs_with_quadratures(t, y, dy, dq)?;
            self.x_jacobian(t, y, jac.rows_mut(0, n))?;
            let (df, dg) = dfdt.split_at_mut(n);
            self.x_time_derivative(t, y, df)?;
            self.x_quadrature_jacobian(t, y, jac.rows_mut(n, nq))?;
            return self.x_quadrature_time_derivative(t, y, dg);
        }
        let d = self.slopes(t, y);
        self.fill_states(&d.pt, dy);
        self.fill_quadratures(&d.pt, y, dq);
        self.fill_jacobian(&d, &mut jac.rows_mut(0, Q0));
        self.fill_quadrature_jacobian(&d, &mut jac.rows_mut(Q0, N_STATES - Q0));
        if self.ratio_ramps(t) {
            let r = self.ratio_rate_at(&d.pt);
            let (df, dg) = dfdt.split_at_mut(Q0);
            Self::fill_time_derivative(&r, df);
            self.fill_quadrature_time_derivative(&r, dg);
        }
        Ok(())
    }
}

/// Rates of change caused by the ratio's ramp (the model's only explicit time dependence).
struct RatioRate {
    /// The current and ω_m at the point.
    i: f64,
    omega_m: f64,
    /// di/dt, dp11/dt's explicit part, dω_m/dt.
    di: f64,
    dp: f64,
    dwm: f64,
}

impl EvModel {
    /// ∂/∂t of the current, of ṗ11 and of ω_m through m(θ(t)); `None` where the ratio does not
    /// move (θ ≤ 0, a constant stick, or θ clamped at the segment's end).
    fn ratio_rate(&self, t: f64, y: &[f64]) -> Option<RatioRate> {
        self.ratio_ramps(t)
            .then(|| self.ratio_rate_at(&self.point(t, y)))
    }

    /// Whether the ratio moves with t at `t` (θ > 0 on a ramp, not clamped at its ends).
    #[inline]
    fn ratio_ramps(&self, t: f64) -> bool {
        let unclamped = self.segment.theta0 + (t - self.segment.t0) * self.theta_rate;
        let ramping = unclamped >= self.theta_range.0 && unclamped <= self.theta_range.1;
        self.mode.sign == StickSign::Positive && ramping && self.theta_rate != 0.0
    }

    /// [`EvModel::ratio_rate`] at a point where the ratio ramps.
    #[inline]
    fn ratio_rate_at(&self, pt: &Point) -> RatioRate {
        let p = &self.params;
        let (alpha, b, m) = (p.torque_constant, p.viscous_friction, pt.ratio);
        let dm_dt = self.inv.ratio_per_degree * self.theta_rate;
        // ∂/∂m of ω_m = ω_w/m and of i = (e1 − α ω_m)/R.
        let dwm = -pt.omega_m * pt.inv_ratio;
        let di = if self.mode.battery_connected {
            -alpha * dwm * self.inv.r
        } else {
            0.0
        };
        let torque = alpha * pt.current - b * pt.omega_m;
        RatioRate {
            i: pt.current,
            omega_m: pt.omega_m,
            di: di * dm_dt,
            dp: ((alpha * di - b * dwm) / m - torque / (m * m)) * self.inv.tire_radius * dm_dt,
            dwm: dwm * dm_dt,
        }
    }

    #[inline]
    fn fill_jacobian(&self, d: &Slopes, j: &mut DMatrixViewMut<'_, f64>) {
        let p = &self.params;
        let (alpha, b, rt) = (p.torque_constant, p.viscous_friction, p.tire_radius);
        let m = d.pt.ratio;
        j[(NET_CHARGE, NET_CHARGE)] = d.di_dq;
        j[(NET_CHARGE, MOMENTUM)] = d.di_dp;
        j[(MOMENTUM, NET_CHARGE)] = alpha * d.di_dq / (m * rt);
        j[(MOMENTUM, MOMENTUM)] =
            (alpha * d.di_dp - b * d.dwm) / (m * rt) - (b * d.dww + d.dphi_dp) / rt;
    }

    #[inline]
    fn fill_quadrature_jacobian(&self, d: &Slopes, j: &mut DMatrixViewMut<'_, f64>) {
        let p = &self.params;
        let b = p.viscous_friction;
        let (pt, i) = (&d.pt, d.pt.current);
        let (pos, neg) = (
            if i > 0.0 { 1.0 } else { 0.0 },
            if i < 0.0 { 1.0 } else { 0.0 },
        );
        j[(DISTANCE - Q0, MOMENTUM)] = 1.0 / p.mass;
        j[(DRAWN - Q0, NET_CHARGE)] = pos * d.di_dq;
        j[(DRAWN - Q0, MOMENTUM)] = pos * d.di_dp;
        j[(REGENERATED - Q0, NET_CHARGE)] = -neg * d.di_dq;
        j[(REGENERATED - Q0, MOMENTUM)] = -neg * d.di_dp;
        j[(E_RESISTANCE - Q0, NET_CHARGE)] = 2.0 * i * self.r * d.di_dq;
        j[(E_RESISTANCE - Q0, MOMENTUM)] = 2.0 * i * self.r * d.di_dp;
        j[(E_MOTOR_FRICTION - Q0, MOMENTUM)] = 2.0 * b * pt.omega_m * d.dwm;
        j[(E_WHEEL_FRICTION - Q0, MOMENTUM)] = 2.0 * b * pt.omega_w * d.dww;
        j[(E_BRAKE - Q0, MOMENTUM)] = d.dphi_dp * pt.omega_w + pt.brake * d.dww;
    }

    #[inline]
    fn fill_time_derivative(r: &RatioRate, dfdt: &mut [f64]) {
        dfdt[NET_CHARGE] = r.di;
        dfdt[MOMENTUM] = r.dp;
    }

    #[inline]
    fn fill_quadrature_time_derivative(&self, r: &RatioRate, dgdt: &mut [f64]) {
        let (i, b) = (r.i, self.params.viscous_friction);
        let (pos, neg) = (
            if i > 0.0 { 1.0 } else { 0.0 },
            if i < 0.0 { 1.0 } else { 0.0 },
        );
        dgdt[DRAWN - Q0] = pos * r.di;
        dgdt[REGENERATED - Q0] = -neg * r.di;
        dgdt[E_RESISTANCE - Q0] = 2.0 * i * self.r * r.di;
        dgdt[E_MOTOR_FRICTION - Q0] = 2.0 * b * r.omega_m * r.dwm;
    }

    #[inline(always)]
    fn fill_states(&self, pt: &Point, dy: &mut [f64]) {
        let p = &self.params;
        let (alpha, b, inv_rt) = (p.torque_constant, p.viscous_friction, self.inv.tire_radius);
        let i = pt.current;
        dy[NET_CHARGE] = i;
        dy[MOMENTUM] =
            ((alpha * i - b * pt.omega_m) * pt.inv_ratio - (b * pt.omega_w + pt.brake)) * inv_rt;
    }

    #[inline(always)]
    fn fill_quadratures(&self, pt: &Point, y: &[f64], dq: &mut [f64]) {
        let b = self.params.viscous_friction;
        let i = pt.current;
        dq[DISTANCE - Q0] = y[MOMENTUM] * self.inv.mass;
        dq[DRAWN - Q0] = i.max(0.0);
        dq[REGENERATED - Q0] = (-i).max(0.0);
        dq[E_RESISTANCE - Q0] = i * i * self.r;
        dq[E_MOTOR_FRICTION - Q0] = b * pt.omega_m * pt.omega_m;
        dq[E_WHEEL_FRICTION - Q0] = b * pt.omega_w * pt.omega_w;
        dq[E_BRAKE - Q0] = pt.brake * pt.omega_w;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model_on(sign_theta: (f64, f64), variants: Variants) -> EvModel {
        let profile = StickProfile::new(&[(0.0, sign_theta.0), (1.0, sign_theta.1)]).unwrap();
        let mut m = EvModel::new(Params::default(), variants, &profile).unwrap();
        m.set_segment(&profile.segments(1.0)[0]);
        m
    }

    /// The analytic Jacobian against central differences, in every mode and variant,
    /// inside and outside the brake's saturation band.
    #[test]
    fn jacobian_matches_finite_differences() {
        let variants = [
            Variants {
                battery_voltage: BatteryVoltage::Seed,
                cutoff: Cutoff::Zero,
            },
            Variants {
                battery_voltage: BatteryVoltage::Consistent,
                cutoff: Cutoff::NonPositive,
            },
        ];
        for v in variants {
            for angles in [(10.0, 30.0), (0.0, 0.0), (-10.0, -30.0)] {
                for p11 in [350.0, -80.0, 0.01, -0.005] {
                    // States and quadratures as one system: ∂f/∂y and ∂g/∂y together.
                    let mut m =
                        crate::ode::Counted::with_quadratures_as_states(model_on(angles, v));
                    assert_eq!(m.dim(), N_STATES);
                    let y = [37.0, p11, 12.0, 40.0, 3.0, 100.0, 10.0, 5.0, 2.0];
                    let t = 0.4;
                    let mut jac = nalgebra::DMatrix::<f64>::zeros(N_STATES, N_STATES);
                    let mut f0 = [0.0; N_STATES];
                    m.rhs(t, &y, &mut f0).unwrap();
                    m.jacobian(t, &y, &f0, jac.as_view_mut()).unwrap();
                    for col in 0..N_STATES {
                        // Large enough that q10 + Δ (≈ 6.5e5) resolves the step, small enough to stay inside the
                        // saturation band for the small momenta.
                        let h = 1e-4 * y[col].abs().max(1.0);
                        let (mut yp, mut ym) = (y, y);
                        yp[col] += h;
                        ym[col] -= h;
                        let (mut fp, mut fm) = ([0.0; N_STATES], [0.0; N_STATES]);
                        m.rhs(t, &yp, &mut fp).unwrap();
                        m.rhs(t, &ym, &mut fm).unwrap();
                        for row in 0..N_STATES {
                            let fd = (fp[row] - fm[row]) / (2.0 * h);
                            let an = jac[(row, col)];
                            let scale = an.abs().max(fd.abs()).max(1e-8);
                            assert!(
                                (fd - an).abs() <= 1e-5 * scale,
                                "{v:?} θ {angles:?} p {p11}: J[{row},{col}] analytic {an} vs fd {fd}"
                            );
                        }
                    }
                }
            }
        }
    }

    /// ∂f/∂t against central differences in t, on ramps up and down, a constant stick,
    /// coasting and braking.
    #[test]
    fn time_derivative_matches_finite_differences() {
        for cutoff in [Cutoff::Zero, Cutoff::NonPositive] {
            let v = Variants {
                battery_voltage: BatteryVoltage::Seed,
                cutoff,
            };
            for angles in [
                (10.0, 40.0),
                (45.0, 0.0),
                (30.0, 30.0),
                (0.0, 0.0),
                (-5.0, -45.0),
            ] {
                for p11 in [350.0, -80.0, 0.01] {
                    let mut m = model_on(angles, v);
                    let y = [37.0, p11, 12.0, 40.0, 3.0, 100.0, 10.0, 5.0, 2.0];
                    let mut f0 = [0.0; N_STATES];
                    for t in [0.1, 0.5, 0.9] {
                        m.rhs(t, &y, &mut f0).unwrap();
                        let mut an = [0.0; N_STATES];
                        m.time_derivative(t, &y, &f0, &mut an).unwrap();
                        // Central differences at h and h/2, Richardson-extrapolated: O(h⁴).
                        let h = 1e-3;
                        let central = |m: &mut EvModel, h: f64| {
                            let (mut fp, mut fm) = ([0.0; N_STATES], [0.0; N_STATES]);
                            m.rhs(t + h, &y, &mut fp).unwrap();
                            m.rhs(t - h, &y, &mut fm).unwrap();
                            std::array::from_fn::<f64, N_STATES, _>(|k| (fp[k] - fm[k]) / (2.0 * h))
                        };
                        let (d1, d2) = (central(&mut m, h), central(&mut m, h / 2.0));
                        for k in 0..N_STATES {
                            let fd = (4.0 * d2[k] - d1[k]) / 3.0;
                            // The rounding of f itself over the differences.
                            let rounding = 8.0 * f64::EPSILON * f0[k].abs() / h;
                            let scale = an[k].abs().max(fd.abs());
                            assert!(
                                (fd - an[k]).abs() <= 1e-7 * scale + rounding + 1e-12,
                                "{v:?} θ {angles:?} p {p11} t {t}: df[{k}]/dt analytic {} vs fd {fd}",
                                an[k]
                            );
                        }
                    }
                }
            }
        }
    }

    /// Eqs. (13)–(14) as printed, against the form the model uses.
    #[test]
    fn rhs_is_equations_13_and_14() {
        let mut m = model_on((20.0, 20.0), Variants::default());
        let p = Params::default();
        let (cb, r, a, b, mm, rt) = (
            p.capacitance(),
            p.resistance(),
            p.torque_constant,
            p.viscous_friction,
            p.mass,
            p.tire_radius,
        );
        let ratio = m.gear_ratio(20.0);
        let (dq, p11) = (25.0, 400.0);
        let q1 = p.initial_charge() + dq;
        let q1dot = q1 / (cb * r) - a * p11 / (r * ratio * rt * mm);
        let p11dot = (a / (r * cb * ratio * rt)) * q1
            - (a * a / (mm * r * ratio * ratio * rt * rt)
                + b / (mm * ratio * ratio * rt * rt)
                + b / (mm * rt * rt))
                * p11;
        let mut dy = [0.0; N_STATES];
        let mut y = [0.0; N_STATES];
        y[NET_CHARGE] = dq;
        y[MOMENTUM] = p11;
        m.rhs(0.5, &y, &mut dy).unwrap();
        assert!(
            (dy[NET_CHARGE] - q1dot).abs() < 1e-12 * q1dot.abs().max(1.0),
            "{} vs {q1dot}",
            dy[0]
        );
        assert!(
            (dy[MOMENTUM] - p11dot).abs() < 1e-9 * p11dot.abs().max(1.0),
            "{} vs {p11dot}",
            dy[1]
        );
    }

    #[test]
    fn modes_follow_the_sign_and_the_cutoff() {
        use StickSign::*;
        let z = |s| Mode::new(s, Cutoff::Zero);
        let n = |s| Mode::new(s, Cutoff::NonPositive);
        assert!(z(Positive).battery_connected && !z(Positive).brakes_applied);
        assert!(!z(Zero).battery_connected && !z(Zero).brakes_applied);
        assert!(z(Negative).battery_connected && z(Negative).brakes_applied);
        assert!(!n(Negative).battery_connected && n(Negative).brakes_applied);
    }
}
