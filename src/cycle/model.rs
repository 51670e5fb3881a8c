//! The driver model (MODEL.md §11): a PI + feed-forward speed controller drives the vehicle
//! along a speed trace by commanding the stick angle θ. A [`HybridSystem`] of its own, built
//! from the vehicle's parameters and elements; it owns its modes and knows no backend.
//!
//! States: Δ (net charge, C), p11 (kg·m/s), V_1 (the Thevenin battery's RC voltage, V), z
//! (the controller's integrator, m). Quadratures: see [`Book`].
//!
//! The controller asks for a force at the road, F_d = M a_ref + F_road(v_ref) + M (K_p e + K_i z)
//! with e = v_ref − v and ż = e (0 while saturated or stopped: anti-windup). The stick angle
//! that delivers F_d follows from the powertrain's static map (§11.3): θ > 0 picks the CVT
//! ratio, θ < 0 a brake torque, blended regeneration first.

use crate::model::{Params, StickSign};
use crate::ode::events::Event;
use crate::ode::{CallbackError, CallbackResult, Direction, EventAction, HybridSystem, OdeSystem};

use super::trace::Trace;
use super::vehicle::Vehicle;

/// Number of dynamic states.
pub const STATES: usize = 4;
/// Index of Δ, the net charge drawn, C.
pub const NET_CHARGE: usize = 0;
/// Index of p11.
pub const MOMENTUM: usize = 1;
/// Index of V_1.
pub const RC_VOLTAGE: usize = 2;
/// Index of the controller's integrator z, m.
pub const INTEGRATOR: usize = 3;

/// The quadratures, after the states.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Book {
    /// Distance, m.
    Distance = 4,
    /// ∫ OCV max(i_b, 0) dt, J: energy out of the cells.
    OcvOut,
    /// ∫ OCV max(−i_b, 0) dt, J: energy regenerated into the cells.
    OcvIn,
    /// ∫ R_a i_a² dt, J.
    Armature,
    /// ∫ b (ω_m² + ω_w²) dt, J.
    Friction,
    /// ∫ φ ω_w dt, J: friction brakes.
    Brake,
    /// ∫ F_road v dt, J.
    Road,
    /// ∫ R0 i_b² dt, J.
    R0,
    /// ∫ V_1² / R_1 dt, J.
    Rc,
    /// ∫ (φ + α |i_a| / m) ω_w dt while braking, J: what the blended brakes took from the wheels.
    Braking,
    /// ∫ (v_ref − v)² dt, m²/s.
    MissSquared,
}

/// Length of the whole vector.
pub const LEN: usize = 15;

/// The regenerative current's binding cap while braking (§11.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cap {
    /// The controller's regenerative current limit I_r.
    Limit,
    /// The battery's charge acceptance P_acc.
    Acceptance,
    /// The machine's maximum generating power point α ω_m / 2 R_a.
    Emf,
}

/// The driver's mode (frozen between events, §11.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriveMode {
    /// At rest, held by the brakes and the rolling friction; battery off.
    Held,
    /// θ = 0⁺: ratio m_min, the converter regulates the armature current (`sat`: at I).
    Launch {
        /// At the traction current limit.
        sat: bool,
    },
    /// 0 < θ < 45°: the ratio the direct connection needs (`sat`: the ratio of the most force).
    Ratio {
        /// At the traction current limit.
        sat: bool,
    },
    /// θ = 45°: m_max, direct.
    Top,
    /// θ < 0: ratio m_min, regeneration first, friction for the rest.
    Brake {
        /// θ = −45°: the brake demand at its limit T_b.
        full: bool,
        /// `None`: regeneration covers the demand; else the cap that binds (friction for the rest).
        capped: Option<Cap>,
    },
}

impl DriveMode {
    /// Whether the controller's integrator is frozen (anti-windup, or stopped).
    pub fn frozen(self) -> bool {
        matches!(
            self,
            DriveMode::Held
                | DriveMode::Launch { sat: true }
                | DriveMode::Ratio { sat: true }
                | DriveMode::Top
                | DriveMode::Brake { full: true, .. }
        )
    }

    /// A short name, for the CSV and the mode log.
    pub fn name(self) -> &'static str {
        match self {
            DriveMode::Held => "held",
            DriveMode::Launch { sat: false } => "launch",
            DriveMode::Launch { sat: true } => "launch-limit",
            DriveMode::Ratio { sat: false } => "ratio",
            DriveMode::Ratio { sat: true } => "ratio-limit",
            DriveMode::Top => "top",
            DriveMode::Brake {
                full: false,
                capped: None,
            } => "regen",
            DriveMode::Brake {
                full: false,
                capped: Some(_),
            } => "blend",
            DriveMode::Brake { full: true, .. } => "full-brake",
        }
    }
}

/// What a root function measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Root {
    /// v (falling: the car stops).
    Stop,
    /// F_d − F_static (rising: the car starts).
    Release,
    /// F_d (traction ↔ brakes).
    Demand,
    /// i_u(m_min) − i_need(m_min) or − I (launch ↔ ratio).
    LaunchEdge,
    /// I − i_need(m) (the traction limit).
    TractionLimit,
    /// m_max − m, or i_u(m_max) − i_need(m_max) at the top.
    TopEdge,
    /// T_b − T_req (θ = −45°).
    FullBrake,
    /// cap − i_dem for the cap in question (regeneration covers the demand or not).
    Cover(Cap),
    /// I_gen − I_r (which cap binds: rising while the limit binds → …).
    CapSwitch,
    /// The acceptance's discriminant (acceptance ↔ maximum power point).
    AcceptEdge,
}

/// Every quantity at one point.
#[derive(Debug, Clone, Copy, Default)]
pub struct Point {
    /// Reference speed, m/s.
    pub v_ref: f64,
    /// Speed, m/s.
    pub v: f64,
    /// Force the controller asks for, N.
    pub f_demand: f64,
    /// Stick angle, degrees.
    pub theta: f64,
    /// CVT ratio.
    pub ratio: f64,
    /// ω_w, ω_m, rad/s.
    pub omega_w: f64,
    /// Motor speed, rad/s.
    pub omega_m: f64,
    /// State of charge.
    pub soc: f64,
    /// OCV, V.
    pub ocv: f64,
    /// EMF behind R0: OCV − V_1, V.
    pub emf: f64,
    /// Armature and battery currents, A (positive discharging).
    pub i_a: f64,
    /// Battery current, A.
    pub i_b: f64,
    /// Friction brake torque, N·m.
    pub brake: f64,
    /// Road-load force, N.
    pub f_road: f64,
    /// dp11/dt, N.
    pub pdot: f64,
    /// Brake demand at the wheel, N·m (0 in traction).
    pub t_req: f64,
    /// Regenerative current caps, A: the generator's (acceptance or max power) and the limit.
    pub i_gen: f64,
    /// The acceptance's discriminant, W·V... (sign only matters).
    pub accept_disc: f64,
    /// Armature current the demand needs at m_min (brakes) or at the ratio (traction), A.
    pub i_need: f64,
    /// Direct-connection current at m_min and at m_max, A.
    pub i_u_min: f64,
    /// Direct-connection current at m_max, A.
    pub i_u_max: f64,
    /// Unclamped ratio the traction modes pick.
    pub ratio_free: f64,
}

/// The driver model.
#[derive(Debug, Clone)]
pub struct CycleModel {
    v: Vehicle,
    trace: Trace,
    schedule: Vec<f64>,
    /// The piece: its reference slope and grade force.
    k: usize,
    a_ref: f64,
    grade_force: f64,
    rolling_ff: bool,
    mode: DriveMode,
    roots: Vec<(Root, Direction)>,
}

impl CycleModel {
    /// The model of `vehicle` driving `trace`.
    pub fn new(vehicle: Vehicle, trace: Trace) -> Self {
        let schedule = trace.t.clone();
        let mut m = CycleModel {
            v: vehicle,
            trace,
            schedule,
            k: 0,
            a_ref: 0.0,
            grade_force: 0.0,
            rolling_ff: false,
            mode: DriveMode::Held,
            roots: Vec::new(),
        };
        let y0 = m.initial_state();
        m.enter_piece(0, &y0);
        m
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &Vehicle {
        &self.v
    }

    /// The trace.
    pub fn trace(&self) -> &Trace {
        &self.trace
    }

    /// The current mode.
    pub fn mode(&self) -> DriveMode {
        self.mode
    }

    /// At rest, relaxed battery, controller at 0.
    pub fn initial_state(&self) -> [f64; LEN] {
        [0.0; LEN]
    }

    fn params(&self) -> &Params {
        &self.v.params
    }

    fn v_ref(&self, t: f64) -> f64 {
        let (t0, v0) = (self.trace.t[self.k], self.trace.v[self.k]);
        (v0 + self.a_ref * (t - t0)).max(0.0)
    }

    /// θ for a ratio m (the inverse of MODEL.md §4's map).
    fn theta_of_ratio(&self, m: f64) -> f64 {
        let p = self.params();
        (45.0 * (m - p.ratio_min) / (p.ratio_max - p.ratio_min)).clamp(0.0, 45.0)
    }

    /// Every quantity at `(t, y)` in mode `mode`.
    pub fn point_in(&self, t: f64, y: &[f64], mode: DriveMode) -> Result<Point, CallbackError> {
        let p = self.params();
        let d = &self.v;
        let (alpha, b, rt, mass) = (p.torque_constant, p.viscous_friction, p.tire_radius, p.mass);
        let held = mode == DriveMode::Held;
        let momentum = if held { 0.0 } else { y[MOMENTUM] };
        let v = momentum / mass;
        let omega_w = v / rt;
        let soc = d.soc0 - y[NET_CHARGE] / d.capacity;
        let (ocv, _) = d.ocv.eval(soc).ok_or_else(|| {
            CallbackError::Fatal(format!(
                "the state of charge {soc:.6} left the OCV table: the battery is {}",
                if soc < d.ocv.range().0 {
                    "empty"
                } else {
                    "full"
                }
            ))
        })?;
        let emf = ocv - y[RC_VOLTAGE];
        let v_ref = self.v_ref(t);
        let miss = v_ref - v;
        let f_ff = mass * self.a_ref
            + if self.rolling_ff { d.rolling } else { 0.0 }
            + d.aero * v_ref * v_ref
            + self.grade_force;
        let f_demand = f_ff + mass * (d.kp * miss + d.ki * y[INTEGRATOR]);
        let r_loop = d.r0 + p.armature_resistance;
        let (m_min, m_max) = (p.ratio_min, p.ratio_max);
        // The direct connection's current at ratio m, and the current the demand needs there.
        let i_u = |m: f64| (emf - alpha * omega_w / m) / r_loop;
        let i_need = |m: f64| f_demand * m * rt / alpha;
        let mut pt = Point {
            v_ref,
            v,
            f_demand,
            omega_w,
            soc,
            ocv,
            emf,
            i_u_min: i_u(m_min),
            i_u_max: i_u(m_max),
            ..Point::default()
        };
        let limit = d.traction_limit;
        // The efficient root of i_u(m) = i_need(m), the one of least current:
        // m = 2 α ω_w / (e + √D), D = e² − 4 ω_w F R r_t (the other root is the stall side).
        let ratio_direct = || {
            let disc = emf * emf - 4.0 * omega_w * f_demand * r_loop * rt;
            if disc < 0.0 {
                return f64::INFINITY;
            }
            2.0 * alpha * omega_w / (emf + disc.sqrt())
        };
        let ratio_limit = alpha * omega_w / (emf - r_loop * limit);
        let (ratio, i_a, direct) = match mode {
            DriveMode::Held => (m_min, 0.0, false),
            DriveMode::Launch { sat } => {
                let need = i_need(m_min);
                pt.i_need = need;
                pt.ratio_free = m_min;
                (m_min, if sat { limit } else { need }, false)
            }
            DriveMode::Ratio { sat } => {
                let m = if sat { ratio_limit } else { ratio_direct() };
                pt.ratio_free = m;
                pt.i_need = i_need(m);
                let m = m.clamp(m_min, m_max);
                (m, i_u(m), true)
            }
            DriveMode::Top => {
                pt.i_need = i_need(m_max);
                pt.ratio_free = m_max;
                (m_max, i_u(m_max), true)
            }
            DriveMode::Brake { full, capped } => {
                let t_req = if full {
                    p.brake_torque
                } else {
                    (-f_demand * rt).max(0.0)
                };
                pt.t_req = t_req;
                let omega_m = omega_w / m_min;
                let e_m = alpha * omega_m;
                let disc = e_m * e_m - 4.0 * p.armature_resistance * d.accept_power;
                pt.accept_disc = disc;
                pt.i_gen = if disc >= 0.0 {
                    2.0 * d.accept_power / (e_m + disc.sqrt())
                } else {
                    e_m / (2.0 * p.armature_resistance)
                };
                let need = t_req * m_min / alpha;
                pt.i_need = need;
                let regen = match capped {
                    None => need,
                    Some(Cap::Limit) => d.regen_limit,
                    Some(Cap::Acceptance) | Some(Cap::Emf) => pt.i_gen,
                };
                pt.brake = t_req - alpha * regen / m_min;
                (m_min, -regen, false)
            }
        };
        let omega_m = omega_w / ratio;
        pt.ratio = ratio;
        pt.omega_m = omega_m;
        pt.theta = match mode {
            DriveMode::Brake { .. } => -45.0 * (pt.t_req / p.brake_torque).min(1.0),
            DriveMode::Held => 0.0,
            _ => self.theta_of_ratio(ratio),
        };
        pt.i_a = i_a;
        pt.i_b = if direct || i_a == 0.0 {
            i_a
        } else {
            let power = (alpha * omega_m + p.armature_resistance * i_a) * i_a;
            crate::model::limits::battery_current(emf, d.r0, power).ok_or_else(|| {
                CallbackError::Fatal(format!(
                    "the battery (EMF {emf:.2} V behind {} ohm) cannot deliver {power:.0} W",
                    d.r0
                ))
            })?
        };
        pt.f_road = if held {
            0.0
        } else {
            d.rolling + d.aero * v * v.abs() + self.grade_force
        };
        pt.pdot = if held {
            0.0
        } else {
            ((alpha * i_a - b * omega_m) / ratio - b * omega_w - pt.brake) / rt - pt.f_road
        };
        Ok(pt)
    }

    /// Every quantity at `(t, y)` in the current mode.
    pub fn point(&self, t: f64, y: &[f64]) -> Result<Point, CallbackError> {
        self.point_in(t, y, self.mode)
    }

    /// The static force that holds a stopped car: rolling resistance plus the grade's pull.
    fn static_force(&self) -> f64 {
        self.v.rolling + self.grade_force
    }

    fn root_value(&self, root: Root, pt: &Point) -> f64 {
        let d = &self.v;
        let p = self.params();
        match root {
            Root::Stop => pt.v,
            Root::Release => pt.f_demand - self.static_force(),
            Root::Demand => pt.f_demand,
            Root::LaunchEdge => match self.mode {
                DriveMode::Launch { sat: true } | DriveMode::Ratio { sat: true } => {
                    pt.i_u_min - d.traction_limit
                }
                _ => pt.i_u_min - pt.f_demand * p.ratio_min * p.tire_radius / p.torque_constant,
            },
            Root::TractionLimit => d.traction_limit - pt.i_need,
            Root::TopEdge => match self.mode {
                DriveMode::Top => pt.i_u_max - pt.i_need,
                _ => p.ratio_max - pt.ratio_free,
            },
            Root::FullBrake => p.brake_torque + pt.f_demand * p.tire_radius,
            Root::Cover(cap) => self.cap_value(cap, pt) - pt.i_need,
            Root::CapSwitch => pt.i_gen - d.regen_limit,
            Root::AcceptEdge => pt.accept_disc,
        }
    }

    fn cap_value(&self, cap: Cap, pt: &Point) -> f64 {
        match cap {
            Cap::Limit => self.v.regen_limit,
            _ => pt.i_gen,
        }
    }

    /// The mode the state implies at `(t, y)`, coming from `was`.
    fn decide(&self, t: f64, y: &[f64], held: bool) -> DriveMode {
        let probe = |mode| self.point_in(t, y, mode).ok();
        let stopped = held || y[MOMENTUM] <= 0.0;
        let probe_mode = if stopped {
            DriveMode::Held
        } else {
            DriveMode::Launch { sat: false }
        };
        let Some(pt) = probe(probe_mode) else {
            return DriveMode::Held;
        };
        if stopped && pt.f_demand - self.static_force() <= 0.0 {
            return DriveMode::Held;
        }
        let f = pt.f_demand;
        let p = self.params();
        let d = &self.v;
        if f > 0.0 {
            let Some(pt) = probe(DriveMode::Launch { sat: false }) else {
                return DriveMode::Launch { sat: true };
            };
            let launch = pt.i_u_min - pt.i_need.min(d.traction_limit) > 0.0;
            if launch {
                return DriveMode::Launch {
                    sat: pt.i_need >= d.traction_limit,
                };
            }
            let Some(pt) = probe(DriveMode::Ratio { sat: false }) else {
                return DriveMode::Ratio { sat: true };
            };
            if pt.i_need >= d.traction_limit || pt.i_need.is_nan() {
                return DriveMode::Ratio { sat: true };
            }
            if pt.ratio_free >= p.ratio_max {
                return DriveMode::Top;
            }
            DriveMode::Ratio { sat: false }
        } else {
            let full = p.brake_torque + f * p.tire_radius <= 0.0;
            let Some(pt) = probe(DriveMode::Brake { full, capped: None }) else {
                return DriveMode::Brake { full, capped: None };
            };
            let gen_cap = if pt.accept_disc >= 0.0 {
                Cap::Acceptance
            } else {
                Cap::Emf
            };
            let cap = if d.regen_limit <= pt.i_gen {
                Cap::Limit
            } else {
                gen_cap
            };
            let capped = (self.cap_value(cap, &pt) < pt.i_need).then_some(cap);
            DriveMode::Brake { full, capped }
        }
    }

    fn rebuild_roots(&mut self) {
        use Direction::{Decreasing, Either, Increasing};
        let r = &mut self.roots;
        r.clear();
        match self.mode {
            DriveMode::Held => r.push((Root::Release, Increasing)),
            DriveMode::Launch { sat } | DriveMode::Ratio { sat } => {
                r.push((Root::Stop, Decreasing));
                r.push((Root::Demand, Decreasing));
                r.push((Root::LaunchEdge, Either));
                r.push((
                    Root::TractionLimit,
                    if sat { Increasing } else { Decreasing },
                ));
                if matches!(self.mode, DriveMode::Ratio { sat: false }) {
                    r.push((Root::TopEdge, Decreasing));
                }
            }
            DriveMode::Top => {
                r.push((Root::Stop, Decreasing));
                r.push((Root::Demand, Decreasing));
                r.push((Root::TopEdge, Increasing));
            }
            DriveMode::Brake { full, capped } => {
                r.push((Root::Stop, Decreasing));
                if !full {
                    r.push((Root::Demand, Increasing));
                }
                r.push((Root::FullBrake, if full { Increasing } else { Decreasing }));
                match capped {
                    None => {
                        r.push((Root::Cover(Cap::Limit), Decreasing));
                        r.push((Root::Cover(Cap::Emf), Decreasing));
                    }
                    Some(cap) => {
                        r.push((Root::Cover(cap), Increasing));
                        r.push((
                            Root::CapSwitch,
                            if cap == Cap::Limit {
                                Decreasing
                            } else {
                                Increasing
                            },
                        ));
                        if cap != Cap::Limit {
                            r.push((Root::AcceptEdge, Either));
                        }
                    }
                }
            }
        }
    }

    /// The names of the active root functions (for tests and logs).
    pub fn active_roots(&self) -> usize {
        self.roots.len()
    }
}

impl OdeSystem for CycleModel {
    fn dim(&self) -> usize {
        STATES
    }

    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        let pt = self.point(t, y)?;
        let d = &self.v;
        dy[NET_CHARGE] = pt.i_b;
        dy[MOMENTUM] = pt.pdot;
        dy[RC_VOLTAGE] = pt.i_b / d.c1 - y[RC_VOLTAGE] / (d.r1 * d.c1);
        dy[INTEGRATOR] = if self.mode.frozen() {
            0.0
        } else {
            pt.v_ref - pt.v
        };
        Ok(())
    }

    fn num_roots(&self) -> usize {
        self.roots.len()
    }

    fn roots(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        let pt = self.point(t, y)?;
        for (k, (root, _)) in self.roots.iter().enumerate() {
            g[k] = self.root_value(*root, &pt);
        }
        Ok(())
    }

    fn num_quadratures(&self) -> usize {
        LEN - STATES
    }

    fn quadrature_rhs(&mut self, t: f64, y: &[f64], dq: &mut [f64]) -> CallbackResult {
        let pt = self.point(t, y)?;
        let p = self.params();
        let d = &self.v;
        let q = |b: Book| b as usize - STATES;
        dq[q(Book::Distance)] = pt.v;
        dq[q(Book::OcvOut)] = pt.ocv * pt.i_b.max(0.0);
        dq[q(Book::OcvIn)] = pt.ocv * (-pt.i_b).max(0.0);
        dq[q(Book::Armature)] = p.armature_resistance * pt.i_a * pt.i_a;
        dq[q(Book::Friction)] =
            p.viscous_friction * (pt.omega_m * pt.omega_m + pt.omega_w * pt.omega_w);
        dq[q(Book::Brake)] = pt.brake * pt.omega_w;
        dq[q(Book::Road)] = pt.f_road * pt.v;
        dq[q(Book::R0)] = d.r0 * pt.i_b * pt.i_b;
        dq[q(Book::Rc)] = y[RC_VOLTAGE] * y[RC_VOLTAGE] / d.r1;
        dq[q(Book::Braking)] = if matches!(self.mode, DriveMode::Brake { .. }) {
            (pt.brake - p.torque_constant * pt.i_a / pt.ratio) * pt.omega_w
        } else {
            0.0
        };
        let miss = pt.v_ref - pt.v;
        dq[q(Book::MissSquared)] = miss * miss;
        Ok(())
    }
}

impl HybridSystem for CycleModel {
    fn schedule(&self) -> &[f64] {
        &self.schedule
    }

    fn enter_piece(&mut self, k: usize, y: &[f64]) {
        let k = k.min(self.trace.t.len() - 2);
        self.k = k;
        let tr = &self.trace;
        self.a_ref = (tr.v[k + 1] - tr.v[k]) / (tr.t[k + 1] - tr.t[k]);
        self.rolling_ff = tr.v[k].max(tr.v[k + 1]) > 0.0;
        let g = tr.grade[k];
        self.grade_force = self.v.params.mass * self.v.gravity * (g / (1.0 + g * g).sqrt());
        let held = self.mode == DriveMode::Held;
        self.mode = self.decide(tr.t[k], y, held);
        self.rebuild_roots();
    }

    fn root_directions(&self) -> Vec<Direction> {
        self.roots.iter().map(|r| r.1).collect()
    }

    fn on_events(&mut self, t: f64, y: &mut [f64], events: &[Event]) -> EventAction {
        let stop = events
            .iter()
            .any(|e| self.roots.get(e.index).is_some_and(|r| r.0 == Root::Stop));
        if stop {
            y[MOMENTUM] = 0.0;
            self.mode = DriveMode::Held;
            if self.decide(t, y, true) != DriveMode::Held {
                self.mode = self.decide(t, y, true);
            }
        } else {
            self.mode = self.decide(t, y, self.mode == DriveMode::Held);
        }
        self.rebuild_roots();
        EventAction::Restart
    }
}

/// The sign of θ a mode implies (for reports).
pub fn stick_sign(mode: DriveMode) -> StickSign {
    match mode {
        DriveMode::Held => StickSign::Zero,
        DriveMode::Brake { .. } => StickSign::Negative,
        _ => StickSign::Positive,
    }
}
