//! The model with any element on (docs/MODEL.md §8.4–8.7): the right-hand side, the quadratures'
//! integrands, their Jacobians and time derivatives, the root functions and the outputs.
//! With every element off the case study's code in `mod.rs` runs instead, so the `seed` and
//! `full-stop` results stay bit for bit what they were; with trivial elements (a road load
//! of zero coefficients) this code reproduces them to rounding, which a test checks.
//!
//! The quantities, at one point (`XPoint`):
//!
//! ```text
//! ω_w = p11 / (M r_t),  ω_m = ω_w / m,  v = p11 / M         (p11 := 0 while stuck)
//! e   = q1 / C_b or q_batt / C_b                            capacitor (§8.1)
//!     = OCV(SOC) − Σ V_k,   SOC = SOC0 − Δ / Q              Thevenin (§8.5)
//! i_u = (e − α ω_m) / (R_s + R_a)                           the direct connection
//! i_a = i_b = i_u                                           below the limits
//! i_a = ±I,  (e − R_s i_b) i_b = (α ω_m + R_a i_a) i_a      at a limit (§8.6)
//! F   = C_rr M g s + ½ ρ C_dA v|v| + M g sin(grade)         road load (§8.4)
//! ṗ11 = ((α i_a − b ω_m)/m − b ω_w − φ) / r_t − F           (0 while stuck, §8.7)
//! V̇_k = i_b / C_k − V_k / (R_k C_k),   Δ̇ = i_b
//! ```

use nalgebra::DMatrixViewMut;

use super::battery::OcvTable;
use super::brakes::WheelMode;
use super::hybrid::RootKind;
use super::limits::{LimitMode, battery_current};
use super::road_load::RoadForce;
use super::{BatteryVoltage, Elements, EvModel, MOMENTUM, NET_CHARGE, Outputs, Params, StickSign};
use crate::model::BrakeFriction;
use crate::ode::{CallbackError, CallbackResult};

/// The Thevenin battery's constants.
#[derive(Debug, Clone)]
pub(super) struct TheveninConstants {
    table: OcvTable,
    /// Q in coulombs and its reciprocal.
    capacity: f64,
    inv_capacity: f64,
    soc0: f64,
    /// R0.
    r0: f64,
    /// Per RC pair: R_k, C_k, 1/C_k, 1/(R_k C_k).
    rc: [[f64; 4]; 2],
    pairs: usize,
}

/// The elements' constants, as the right-hand side uses them.
#[derive(Debug, Clone)]
pub(super) struct Constants {
    road: Option<RoadForce>,
    thevenin: Option<TheveninConstants>,
    /// The battery's series resistance R_s (R_b, or R0) and the armature's R_a.
    r_series: f64,
    r_armature: f64,
    /// 1 / (R_s + R_a).
    inv_r_loop: f64,
    pub(super) limit_traction: Option<f64>,
    pub(super) limit_regen: Option<f64>,
    pub(super) stick_slip: bool,
    /// C_rr M g r_t: the rolling resistance's torque at the wheel, when it is dry friction.
    rolling_torque: f64,
}

impl Constants {
    pub(super) fn new(params: &Params, elements: &Elements) -> Self {
        let road = elements
            .road_load
            .as_ref()
            .map(|r| RoadForce::new(r, params.mass));
        let thevenin = elements.battery.thevenin().map(|t| {
            let capacity = params.capacity_coulombs();
            let mut rc = [[0.0; 4]; 2];
            for (k, pair) in t.rc.iter().take(2).enumerate() {
                let (r, c) = (pair.resistance, pair.capacitance);
                rc[k] = [r, c, 1.0 / c, 1.0 / (r * c)];
            }
            TheveninConstants {
                table: t.ocv.clone(),
                capacity,
                inv_capacity: 1.0 / capacity,
                soc0: t.initial_soc,
                r0: t.r0.unwrap_or(params.battery_resistance),
                rc,
                pairs: t.rc.len().min(2),
            }
        });
        let r_series = thevenin
            .as_ref()
            .map_or(params.battery_resistance, |t| t.r0);
        let stick_slip = elements.brake_friction == BrakeFriction::StickSlip;
        Constants {
            rolling_torque: match (&road, stick_slip) {
                (Some(r), true) => r.rolling * params.tire_radius,
                _ => 0.0,
            },
            road,
            thevenin,
            r_series,
            r_armature: params.armature_resistance,
            inv_r_loop: 1.0 / (r_series + params.armature_resistance),
            limit_traction: elements.current_limit.traction,
            limit_regen: elements.current_limit.regen,
            stick_slip,
        }
    }

    pub(super) fn rc_pairs(&self) -> usize {
        self.thevenin.as_ref().map_or(0, |t| t.pairs)
    }

    /// The charge q10 at the start: the capacitor's C_b V_n, or the Thevenin battery's Q SOC0.
    pub(super) fn initial_charge(&self, params: &Params) -> f64 {
        match &self.thevenin {
            None => params.initial_charge(),
            Some(t) => t.capacity * t.soc0,
        }
    }
}

/// Every intermediate quantity at one point.
#[derive(Debug, Clone, Copy)]
pub(super) struct XPoint {
    ratio: f64,
    inv_ratio: f64,
    omega_w: f64,
    omega_m: f64,
    /// Vehicle speed (0 while stuck).
    v: f64,
    /// The EMF that drives the circuit.
    e: f64,
    soc: f64,
    ocv: f64,
    ocv_slope: f64,
    /// The unconstrained current, the armature's and the battery's.
    pub(super) i_u: f64,
    pub(super) i_a: f64,
    pub(super) i_b: f64,
    /// u_a i_a while the current is limited, else 0.
    power_a: f64,
    /// Brake torque φ, the road-load force F and the aerodynamic force's slope in v.
    brake: f64,
    f_aero_slope: f64,
    f_road: f64,
    /// The torque on the wheel without dry friction (the static test's T_drive).
    pub(super) t_drive: f64,
    pdot: f64,
}

/// The slopes of [`XPoint`]'s quantities in the dynamic states (Δ, p11, V_1, V_2) and in t.
struct XSlopes {
    pt: XPoint,
    di_b: [f64; 4],
    di_a: [f64; 4],
    dpdot: [f64; 4],
    /// ∂/∂p11 of ω_w, ω_m, v, φ, F.
    dww: f64,
    dwm: f64,
    dv: f64,
    dphi: f64,
    df_road: f64,
    /// ∂/∂t of i_b, i_a, ω_m, ṗ11, u_a i_a.
    t_i_b: f64,
    t_i_a: f64,
    t_wm: f64,
    t_pdot: f64,
    t_power: f64,
}

impl EvModel {
    /// dm/dt on the current segment: non-zero only where the ratio follows a ramping θ > 0.
    fn ratio_slope(&self, t: f64) -> f64 {
        let seg = &self.segment;
        let unclamped = seg.theta0 + (t - seg.t0) * self.theta_rate;
        let ramping = unclamped >= self.theta_range.0 && unclamped <= self.theta_range.1;
        if self.mode.sign != StickSign::Positive || !ramping || self.theta_rate == 0.0 {
            0.0
        } else {
            self.inv.ratio_per_degree * self.theta_rate
        }
    }

    /// The armature current the controller holds in its mode (`None` below the limits).
    fn held_current(&self) -> Option<f64> {
        match self.limit {
            LimitMode::Linear => None,
            LimitMode::Traction => self.ext.limit_traction,
            LimitMode::Regen => self.ext.limit_regen.map(|i| -i),
        }
    }

    /// The dry friction's torque T_dry in the current segment (stick–slip): the brakes' T_b
    /// while applied plus the rolling resistance's torque.
    pub(super) fn dry_torque(&self) -> f64 {
        let brake = if self.mode.brakes_applied {
            self.params.brake_torque
        } else {
            0.0
        };
        brake + self.ext.rolling_torque
    }

    pub(super) fn x_point(&self, t: f64, y: &[f64]) -> Result<XPoint, CallbackError> {
        self.x_point_in(t, y, self.wheel)
    }

    /// The point as it would be with the wheel in mode `wheel`.
    pub(super) fn x_point_in(
        &self,
        t: f64,
        y: &[f64],
        wheel: WheelMode,
    ) -> Result<XPoint, CallbackError> {
        let p = &self.params;
        let c = &self.ext;
        let (alpha, b) = (p.torque_constant, p.viscous_friction);
        let ratio = self.gear_ratio(self.stick_angle(t));
        let inv_ratio = 1.0 / ratio;
        let stuck = wheel == WheelMode::Stuck;
        let momentum = if stuck { 0.0 } else { y[MOMENTUM] };
        let omega_w = momentum * self.inv.mass_tire_radius;
        let omega_m = omega_w * inv_ratio;
        let v = momentum * self.inv.mass;
        let (e, soc, ocv, ocv_slope) = match &c.thevenin {
            None => {
                let q1 = self.q10 + y[NET_CHARGE];
                let q_batt = 2.0 * self.q10 - q1;
                let e = match self.variants.battery_voltage {
                    BatteryVoltage::Seed => q1 * self.inv.cb,
                    BatteryVoltage::Consistent => q_batt * self.inv.cb,
                };
                (e, q_batt / p.capacity_coulombs(), q_batt * self.inv.cb, 0.0)
            }
            Some(th) => {
                let soc = th.soc0 - y[NET_CHARGE] * th.inv_capacity;
                let (ocv, slope) = th.table.eval(soc).ok_or_else(|| {
                    let (lo, hi) = th.table.range();
                    CallbackError::Fatal(format!(
                        "the state of charge {soc:.6} left the OCV table's range [{lo}, {hi}]: the battery is {}",
                        if soc < lo { "empty" } else { "full" }
                    ))
                })?;
                let mut e = ocv;
                for k in 0..th.pairs {
                    e -= y[2 + k];
                }
                (e, soc, ocv, slope)
            }
        };
        let (i_u, i_a, i_b, power_a) = if self.mode.battery_connected {
            let i_u = (e - alpha * omega_m) * c.inv_r_loop;
            match self.held_current() {
                None => (i_u, i_u, i_u, 0.0),
                Some(i_a) => {
                    let power = (alpha * omega_m + c.r_armature * i_a) * i_a;
                    let i_b = battery_current(e, c.r_series, power).ok_or_else(|| {
                        CallbackError::Fatal(format!(
                            "the battery (EMF {e:.4} V behind {} ohm) cannot deliver the {power:.1} W the current limit asks for",
                            c.r_series
                        ))
                    })?;
                    (i_u, i_a, i_b, power)
                }
            }
        } else {
            (0.0, 0.0, 0.0, 0.0)
        };
        let (f_aero, f_aero_slope, f_grade) = match &c.road {
            Some(r) => {
                let (f, slope) = r.aero(v);
                (f, slope, r.grade)
            }
            None => (0.0, 0.0, 0.0),
        };
        let t_drive = (alpha * i_a - b * omega_m) * inv_ratio
            - b * omega_w
            - p.tire_radius * (f_aero + f_grade);
        let brakes = self.mode.brakes_applied;
        let rolling = c.road.map_or(0.0, |r| r.rolling);
        let (brake, f_rolling) = match (c.stick_slip, wheel) {
            (false, _) => (
                if brakes {
                    p.brake_torque * (omega_w * self.inv.delta).clamp(-1.0, 1.0)
                } else {
                    0.0
                },
                c.road.map_or(0.0, |r| r.rolling * r.rolling_sign(v)),
            ),
            (true, WheelMode::Sliding(sense)) => (
                if brakes {
                    p.brake_torque * sense.sign()
                } else {
                    0.0
                },
                rolling * sense.sign(),
            ),
            (true, WheelMode::Stuck) => {
                // The static friction balances T_drive, shared in proportion to the limits.
                let share = t_drive / self.dry_torque();
                (
                    if brakes { p.brake_torque * share } else { 0.0 },
                    rolling * share,
                )
            }
            (true, WheelMode::Free) => (0.0, 0.0),
        };
        let f_road = f_rolling + f_aero + f_grade;
        let pdot = if stuck {
            0.0
        } else {
            ((alpha * i_a - b * omega_m) * inv_ratio - (b * omega_w + brake)) * self.inv.tire_radius
                - f_road
        };
        Ok(XPoint {
            ratio,
            inv_ratio,
            omega_w,
            omega_m,
            v,
            e,
            soc,
            ocv,
            ocv_slope,
            i_u,
            i_a,
            i_b,
            power_a,
            brake,
            f_aero_slope,
            f_road,
            t_drive,
            pdot,
        })
    }

    // The entry points from `OdeSystem`: out of line, so the case study's path they branch
    // from stays small enough to inline into the backends' stages.

    #[inline(never)]
    pub(super) fn x_rhs(&self, t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        let pt = self.x_point(t, y)?;
        self.x_fill_states(&pt, y, dy);
        Ok(())
    }

    #[inline(never)]
    pub(super) fn x_quadrature_rhs(&self, t: f64, y: &[f64], dq: &mut [f64]) -> CallbackResult {
        let pt = self.x_point(t, y)?;
        self.x_fill_quadratures(&pt, y, dq);
        Ok(())
    }

    #[inline(never)]
    pub(super) fn x_rhs_with_quadratures(
        &self,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
        dq: &mut [f64],
    ) -> CallbackResult {
        let pt = self.x_point(t, y)?;
        self.x_fill_states(&pt, y, dy);
        self.x_fill_quadratures(&pt, y, dq);
        Ok(())
    }

    fn x_fill_states(&self, pt: &XPoint, y: &[f64], dy: &mut [f64]) {
        dy[NET_CHARGE] = pt.i_b;
        dy[MOMENTUM] = pt.pdot;
        if let Some(th) = &self.ext.thevenin {
            for k in 0..th.pairs {
                let [_, _, inv_c, inv_rc] = th.rc[k];
                dy[2 + k] = pt.i_b * inv_c - y[2 + k] * inv_rc;
            }
        }
    }

    /// R_s' i_b² + R_a i_a²: the circuit's resistances but R0, which has its own book.
    fn resistive_power(&self, pt: &XPoint) -> f64 {
        let r_s = if self.ext.thevenin.is_some() {
            0.0
        } else {
            self.ext.r_series
        };
        r_s * pt.i_b * pt.i_b + self.ext.r_armature * pt.i_a * pt.i_a
    }

    fn x_fill_quadratures(&self, pt: &XPoint, y: &[f64], dq: &mut [f64]) {
        let l = &self.layout;
        let q0 = l.states;
        let b = self.params.viscous_friction;
        dq[l.distance - q0] = pt.v;
        dq[l.drawn - q0] = pt.i_b.max(0.0);
        dq[l.regenerated - q0] = (-pt.i_b).max(0.0);
        dq[l.e_resistance - q0] = self.resistive_power(pt);
        dq[l.e_motor_friction - q0] = b * pt.omega_m * pt.omega_m;
        dq[l.e_wheel_friction - q0] = b * pt.omega_w * pt.omega_w;
        dq[l.e_brake - q0] = pt.brake * pt.omega_w;
        if let Some(k) = l.e_road {
            dq[k - q0] = pt.f_road * pt.v;
        }
        if let Some(th) = &self.ext.thevenin {
            if let Some(k) = l.e_r0 {
                dq[k - q0] = th.r0 * pt.i_b * pt.i_b;
            }
            if let Some(k) = l.e_rc {
                dq[k - q0] = (0..th.pairs)
                    .map(|j| y[2 + j] * y[2 + j] / th.rc[j][0])
                    .sum();
            }
            if let Some(k) = l.e_ocv {
                dq[k - q0] = pt.ocv * pt.i_b;
            }
        }
        if let Some(k) = l.e_controller {
            dq[k - q0] = pt.power_a;
        }
    }

    fn x_slopes(&self, t: f64, y: &[f64]) -> Result<XSlopes, CallbackError> {
        let p = &self.params;
        let c = &self.ext;
        let (alpha, b) = (p.torque_constant, p.viscous_friction);
        let pt = self.x_point(t, y)?;
        let stuck = self.wheel == WheelMode::Stuck;
        let (dww, dv) = if stuck {
            (0.0, 0.0)
        } else {
            (self.inv.mass_tire_radius, self.inv.mass)
        };
        let dwm = dww * pt.inv_ratio;
        let mut de = [0.0; 4];
        match &c.thevenin {
            None => {
                de[NET_CHARGE] = match self.variants.battery_voltage {
                    BatteryVoltage::Seed => self.inv.cb,
                    BatteryVoltage::Consistent => -self.inv.cb,
                };
            }
            Some(th) => {
                de[NET_CHARGE] = -pt.ocv_slope * th.inv_capacity;
                for k in 0..th.pairs {
                    de[2 + k] = -1.0;
                }
            }
        }
        let m_t = self.ratio_slope(t);
        let t_wm = -pt.omega_m * pt.inv_ratio * m_t;
        let (mut di_a, mut di_b) = ([0.0; 4], [0.0; 4]);
        let (mut t_i_a, mut t_i_b, mut t_power) = (0.0, 0.0, 0.0);
        if self.mode.battery_connected {
            let mut di_u = de.map(|d| d * c.inv_r_loop);
            di_u[MOMENTUM] -= alpha * dwm * c.inv_r_loop;
            let t_i_u = -alpha * t_wm * c.inv_r_loop;
            if self.held_current().is_none() {
                di_a = di_u;
                di_b = di_u;
                t_i_a = t_i_u;
                t_i_b = t_i_u;
            } else {
                // (e − R_s i_b) i_b = P: di_b = (dP − i_b de) / (e − 2 R_s i_b).
                let denom = pt.e - 2.0 * c.r_series * pt.i_b;
                for k in 0..4 {
                    let dpower = if k == MOMENTUM {
                        alpha * pt.i_a * dwm
                    } else {
                        0.0
                    };
                    di_b[k] = (dpower - pt.i_b * de[k]) / denom;
                }
                t_power = alpha * pt.i_a * t_wm;
                t_i_b = t_power / denom;
            }
        }
        let dphi = if !c.stick_slip
            && self.mode.brakes_applied
            && (pt.omega_w * self.inv.delta).abs() < 1.0
        {
            p.brake_torque * self.inv.delta * dww
        } else {
            0.0
        };
        let mut df_road = pt.f_aero_slope * dv;
        if let Some(r) = &c.road
            && !c.stick_slip
            && r.in_band(pt.v)
        {
            df_road += r.rolling * r.inv_delta * dv;
        }
        let mut dpdot = [0.0; 4];
        let mut t_pdot = 0.0;
        if !stuck {
            for k in 0..4 {
                let (wm, ww, phi, f) = if k == MOMENTUM {
                    (dwm, dww, dphi, df_road)
                } else {
                    (0.0, 0.0, 0.0, 0.0)
                };
                dpdot[k] = ((alpha * di_a[k] - b * wm) * pt.inv_ratio - (b * ww + phi))
                    * self.inv.tire_radius
                    - f;
            }
            let torque = alpha * pt.i_a - b * pt.omega_m;
            t_pdot = ((alpha * t_i_a - b * t_wm) * pt.inv_ratio
                - torque * pt.inv_ratio * pt.inv_ratio * m_t)
                * self.inv.tire_radius;
        }
        Ok(XSlopes {
            pt,
            di_b,
            di_a,
            dpdot,
            dww,
            dwm,
            dv,
            dphi,
            df_road,
            t_i_b,
            t_i_a,
            t_wm,
            t_pdot,
            t_power,
        })
    }

    #[inline(never)]
    pub(super) fn x_jacobian(
        &self,
        t: f64,
        y: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        let d = self.x_slopes(t, y)?;
        let n = self.layout.states;
        for col in 0..n {
            j[(NET_CHARGE, col)] = d.di_b[col];
            j[(MOMENTUM, col)] = d.dpdot[col];
        }
        if let Some(th) = &self.ext.thevenin {
            for k in 0..th.pairs {
                let [_, _, inv_c, inv_rc] = th.rc[k];
                for col in 0..n {
                    j[(2 + k, col)] = d.di_b[col] * inv_c;
                }
                j[(2 + k, 2 + k)] -= inv_rc;
            }
        }
        Ok(())
    }

    #[inline(never)]
    pub(super) fn x_time_derivative(&self, t: f64, y: &[f64], dfdt: &mut [f64]) -> CallbackResult {
        let d = self.x_slopes(t, y)?;
        dfdt[NET_CHARGE] = d.t_i_b;
        dfdt[MOMENTUM] = d.t_pdot;
        if let Some(th) = &self.ext.thevenin {
            for k in 0..th.pairs {
                dfdt[2 + k] = d.t_i_b * th.rc[k][2];
            }
        }
        Ok(())
    }

    /// ∂/∂x of R_s' i_b² + R_a i_a², for a slope pair (di_b, di_a).
    fn resistive_slope(&self, pt: &XPoint, di_b: f64, di_a: f64) -> f64 {
        let r_s = if self.ext.thevenin.is_some() {
            0.0
        } else {
            self.ext.r_series
        };
        2.0 * (r_s * pt.i_b * di_b + self.ext.r_armature * pt.i_a * di_a)
    }

    #[inline(never)]
    pub(super) fn x_quadrature_jacobian(
        &self,
        t: f64,
        y: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        let d = self.x_slopes(t, y)?;
        let pt = &d.pt;
        let l = &self.layout;
        let q0 = l.states;
        let b = self.params.viscous_friction;
        let (pos, neg) = (
            if pt.i_b > 0.0 { 1.0 } else { 0.0 },
            if pt.i_b < 0.0 { 1.0 } else { 0.0 },
        );
        for col in 0..l.states {
            let (ww, wm, v, phi, f) = if col == MOMENTUM {
                (d.dww, d.dwm, d.dv, d.dphi, d.df_road)
            } else {
                (0.0, 0.0, 0.0, 0.0, 0.0)
            };
            let di_b = d.di_b[col];
            j[(l.distance - q0, col)] = v;
            j[(l.drawn - q0, col)] = pos * di_b;
            j[(l.regenerated - q0, col)] = -neg * di_b;
            j[(l.e_resistance - q0, col)] = self.resistive_slope(pt, di_b, d.di_a[col]);
            j[(l.e_motor_friction - q0, col)] = 2.0 * b * pt.omega_m * wm;
            j[(l.e_wheel_friction - q0, col)] = 2.0 * b * pt.omega_w * ww;
            j[(l.e_brake - q0, col)] = phi * pt.omega_w + pt.brake * ww;
            if let Some(k) = l.e_road {
                j[(k - q0, col)] = f * pt.v + pt.f_road * v;
            }
            if let Some(th) = &self.ext.thevenin {
                if let Some(k) = l.e_r0 {
                    j[(k - q0, col)] = 2.0 * th.r0 * pt.i_b * di_b;
                }
                if let Some(k) = l.e_ocv {
                    let docv = if col == NET_CHARGE {
                        -pt.ocv_slope * th.inv_capacity
                    } else {
                        0.0
                    };
                    j[(k - q0, col)] = docv * pt.i_b + pt.ocv * di_b;
                }
                if let Some(k) = l.e_rc
                    && col >= 2
                    && col < 2 + th.pairs
                {
                    j[(k - q0, col)] = 2.0 * y[col] / th.rc[col - 2][0];
                }
            }
            if let Some(k) = l.e_controller
                && self.mode.battery_connected
                && self.held_current().is_some()
            {
                j[(k - q0, col)] = self.params.torque_constant * pt.i_a * wm;
            }
        }
        Ok(())
    }

    #[inline(never)]
    pub(super) fn x_quadrature_time_derivative(
        &self,
        t: f64,
        y: &[f64],
        dgdt: &mut [f64],
    ) -> CallbackResult {
        let d = self.x_slopes(t, y)?;
        let pt = &d.pt;
        let l = &self.layout;
        let q0 = l.states;
        let b = self.params.viscous_friction;
        let (pos, neg) = (
            if pt.i_b > 0.0 { 1.0 } else { 0.0 },
            if pt.i_b < 0.0 { 1.0 } else { 0.0 },
        );
        dgdt[l.drawn - q0] = pos * d.t_i_b;
        dgdt[l.regenerated - q0] = -neg * d.t_i_b;
        dgdt[l.e_resistance - q0] = self.resistive_slope(pt, d.t_i_b, d.t_i_a);
        dgdt[l.e_motor_friction - q0] = 2.0 * b * pt.omega_m * d.t_wm;
        if let Some(th) = &self.ext.thevenin {
            if let Some(k) = l.e_r0 {
                dgdt[k - q0] = 2.0 * th.r0 * pt.i_b * d.t_i_b;
            }
            if let Some(k) = l.e_ocv {
                dgdt[k - q0] = pt.ocv * d.t_i_b;
            }
        }
        if let Some(k) = l.e_controller {
            dgdt[k - q0] = d.t_power;
        }
        Ok(())
    }

    /// The active root functions' values (`hybrid.rs` says which are active).
    #[inline(never)]
    pub(super) fn x_roots(&self, t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        let needs_point = self.roots.iter().any(|r| {
            matches!(
                r.kind,
                RootKind::CurrentTraction
                    | RootKind::CurrentRegen
                    | RootKind::ReleaseForward
                    | RootKind::ReleaseBackward
                    | RootKind::BatteryCurrent
            )
        });
        let pt = if needs_point {
            Some(self.x_point(t, y)?)
        } else {
            None
        };
        let band = y[MOMENTUM] * self.inv.mass_tire_radius * self.inv.delta;
        let rolling = self
            .ext
            .road
            .map_or(0.0, |r| y[MOMENTUM] * self.inv.mass * r.inv_delta);
        for (k, root) in self.roots.iter().enumerate() {
            let at = |f: fn(&XPoint) -> f64| pt.as_ref().map_or(f64::NAN, f);
            g[k] = match root.kind {
                RootKind::BrakeUpper => band - 1.0,
                RootKind::BrakeLower => band + 1.0,
                RootKind::RollingUpper => rolling - 1.0,
                RootKind::RollingLower => rolling + 1.0,
                RootKind::CurrentTraction => {
                    at(|p| p.i_u) - self.ext.limit_traction.unwrap_or(f64::INFINITY)
                }
                RootKind::CurrentRegen => {
                    at(|p| p.i_u) + self.ext.limit_regen.unwrap_or(f64::INFINITY)
                }
                RootKind::WheelStop => y[MOMENTUM] * self.inv.mass_tire_radius,
                RootKind::ReleaseForward => at(|p| p.t_drive) - self.dry_torque(),
                RootKind::ReleaseBackward => at(|p| p.t_drive) + self.dry_torque(),
                RootKind::BatteryCurrent => at(|p| p.i_b),
            };
        }
        Ok(())
    }

    /// Every output with elements on. Where the point cannot be evaluated (the SOC outside
    /// the OCV table: only where a run has failed) the quantities that need it are NaN.
    #[inline(never)]
    pub(super) fn x_outputs(&self, t: f64, y: &[f64]) -> Outputs {
        let p = &self.params;
        let l = &self.layout;
        let pt = self.x_point(t, y).unwrap_or(XPoint {
            ratio: self.gear_ratio(self.stick_angle(t)),
            ..nan_point()
        });
        let q1 = self.q10 + y[NET_CHARGE];
        let q_batt = 2.0 * self.q10 - q1;
        let book = |k: Option<usize>| k.map_or(0.0, |k| y[k]);
        let mut rc_voltage = [0.0; 2];
        let mut rc_stored = 0.0;
        if let Some(th) = &self.ext.thevenin {
            for k in 0..th.pairs {
                rc_voltage[k] = y[2 + k];
                rc_stored += 0.5 * th.rc[k][1] * y[2 + k] * y[2 + k];
            }
        }
        let energy_battery = match &self.ext.thevenin {
            None => (self.q10 * self.q10 - q_batt * q_batt) / (2.0 * self.cb),
            Some(_) => book(l.e_ocv),
        };
        Outputs {
            t,
            stick_angle: self.stick_angle(t),
            gear_ratio: pt.ratio,
            q1,
            battery_charge: q_batt,
            battery_voltage: pt.ocv,
            driving_voltage: pt.e,
            battery_current: 0.0 - pt.i_b,
            charging: pt.i_b < 0.0,
            battery_power: pt.e * pt.i_b,
            speed: y[MOMENTUM] / p.mass,
            distance: y[l.distance],
            motor_speed: pt.omega_m,
            wheel_speed: pt.omega_w,
            motor_current: pt.i_a,
            motor_torque: p.torque_constant * pt.i_a,
            wheel_torque: (p.torque_constant * pt.i_a - p.viscous_friction * pt.omega_m) / pt.ratio,
            brake_torque: pt.brake,
            net_charge_drawn: y[NET_CHARGE],
            charge_drawn: self.charge_books(y).0,
            charge_regenerated: self.charge_books(y).1,
            kinetic_energy: y[MOMENTUM] * y[MOMENTUM] / (2.0 * p.mass),
            energy_resistance: y[l.e_resistance],
            energy_friction: y[l.e_motor_friction] + y[l.e_wheel_friction],
            energy_brake: y[l.e_brake],
            energy_battery,
            road_load_force: pt.f_road,
            energy_road: book(l.e_road),
            state_of_charge: pt.soc,
            open_circuit_voltage: pt.ocv,
            terminal_voltage: pt.e - self.ext.r_series * pt.i_b,
            rc_voltage,
            energy_r0: book(l.e_r0),
            energy_rc: book(l.e_rc),
            energy_rc_stored: rc_stored,
            current_limit_state: if self.mode.battery_connected {
                self.limit.sign()
            } else {
                0
            },
            converter_ratio: if self.mode.battery_connected && self.held_current().is_some() {
                pt.i_b / pt.i_a
            } else {
                1.0
            },
            energy_controller: book(l.e_controller),
            wheel_stuck: self.wheel == WheelMode::Stuck,
            acceleration: pt.pdot * self.inv.mass,
        }
    }
}

fn nan_point() -> XPoint {
    let n = f64::NAN;
    XPoint {
        ratio: n,
        inv_ratio: n,
        omega_w: n,
        omega_m: n,
        v: n,
        e: n,
        soc: n,
        ocv: n,
        ocv_slope: n,
        i_u: n,
        i_a: n,
        i_b: n,
        power_a: n,
        brake: n,
        f_aero_slope: n,
        f_road: n,
        t_drive: n,
        pdot: n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::battery::{Interpolation, OcvTable, RcPair, Thevenin};
    use crate::model::brakes::Sense;
    use crate::model::{Battery, CurrentLimit, Cutoff, RoadLoad, StickProfile, Variants};
    use crate::ode::{Counted, OdeSystem};

    fn thevenin(pairs: usize, interpolation: Interpolation) -> Battery {
        Battery::Thevenin(Thevenin {
            ocv: OcvTable::builtin("nmc-13s", interpolation).unwrap(),
            r0: Some(0.01),
            rc: [
                RcPair {
                    resistance: 0.004,
                    capacitance: 7000.0,
                },
                RcPair {
                    resistance: 0.002,
                    capacitance: 300.0,
                },
            ][..pairs]
                .to_vec(),
            initial_soc: 0.46,
        })
    }

    fn model(angles: (f64, f64), variants: Variants, elements: Elements) -> EvModel {
        let profile = StickProfile::new(&[(0.0, angles.0), (1.0, angles.1)]).unwrap();
        let mut m =
            EvModel::with_elements(Params::default(), variants, elements, &profile, 1.0).unwrap();
        m.set_segment(&profile.segments(1.0)[0]);
        m
    }

    /// Every combination the tests below sweep: the elements, the stick, the modes.
    fn cases() -> Vec<(String, EvModel)> {
        let consistent = Variants {
            battery_voltage: BatteryVoltage::Consistent,
            cutoff: Cutoff::Zero,
        };
        let seed = Variants::default();
        let limit = CurrentLimit {
            traction: Some(5.0),
            regen: Some(4.0),
        };
        let all = |friction, battery| Elements {
            road_load: Some(RoadLoad {
                grade: 0.03,
                ..RoadLoad::default()
            }),
            battery,
            current_limit: limit,
            brake_friction: friction,
        };
        let mut out = Vec::new();
        let configs = [
            (
                "capacitor seed, road, limit",
                seed,
                all(BrakeFriction::Saturated, Battery::Capacitor),
            ),
            (
                "capacitor consistent, limit",
                consistent,
                Elements {
                    current_limit: limit,
                    ..Elements::default()
                },
            ),
            (
                "thevenin 2 RC pchip, all",
                consistent,
                all(BrakeFriction::Saturated, thevenin(2, Interpolation::Pchip)),
            ),
            (
                "thevenin 1 RC linear, all",
                consistent,
                all(BrakeFriction::Saturated, thevenin(1, Interpolation::Linear)),
            ),
            (
                "thevenin 0 RC, stick-slip",
                consistent,
                all(BrakeFriction::StickSlip, thevenin(0, Interpolation::Pchip)),
            ),
            (
                "thevenin 2 RC, stick-slip",
                consistent,
                all(BrakeFriction::StickSlip, thevenin(2, Interpolation::Pchip)),
            ),
        ];
        for (name, v, e) in configs {
            for angles in [
                (10.0, 40.0),
                (45.0, 20.0),
                (30.0, 30.0),
                (0.0, 0.0),
                (-5.0, -45.0),
            ] {
                for limit_mode in [LimitMode::Linear, LimitMode::Traction, LimitMode::Regen] {
                    let wheels: &[WheelMode] = if e.brake_friction == BrakeFriction::StickSlip {
                        &[
                            WheelMode::Sliding(Sense::Forward),
                            WheelMode::Sliding(Sense::Backward),
                            WheelMode::Stuck,
                        ]
                    } else {
                        &[WheelMode::Free]
                    };
                    for &wheel in wheels {
                        let mut m = model(angles, v, e.clone());
                        m.limit = limit_mode;
                        m.wheel = if wheel == WheelMode::Stuck && m.dry_torque() == 0.0 {
                            WheelMode::Free
                        } else {
                            wheel
                        };
                        m.rebuild_roots();
                        out.push((
                            format!("{name}, θ {angles:?}, {limit_mode:?}, {:?}", m.wheel),
                            m,
                        ));
                    }
                }
            }
        }
        out
    }

    fn state(m: &EvModel, p11: f64) -> Vec<f64> {
        let l = *m.layout();
        let mut y = vec![0.0; l.len];
        y[NET_CHARGE] = 37.0;
        y[MOMENTUM] = p11;
        for (k, v) in [0.05, -0.02].iter().enumerate().take(l.states - 2) {
            y[2 + k] = *v;
        }
        for (k, v) in y.iter_mut().enumerate().skip(l.states) {
            *v = 3.0 + k as f64;
        }
        y
    }

    /// ∂f/∂y and ∂g/∂y together against central differences, in every mode of every element,
    /// inside and outside the bands (momenta 0.01 and −0.005 are inside the brake band, 0.1
    /// inside the rolling band).
    #[test]
    fn jacobians_match_finite_differences() {
        for (name, m) in cases() {
            for p11 in [350.0, -80.0, 0.1, 0.01, -0.005] {
                let mut m = Counted::with_quadratures_as_states(m.clone());
                let n = m.dim();
                let y = state(m.inner(), p11);
                let t = 0.4;
                let mut f0 = vec![0.0; n];
                if m.rhs(t, &y, &mut f0).is_err() {
                    continue; // the converter cannot deliver the power asked in this corner
                }
                let mut jac = nalgebra::DMatrix::<f64>::zeros(n, n);
                m.jacobian(t, &y, &f0, jac.as_view_mut()).unwrap();
                for col in 0..n {
                    let h = 1e-5 * y[col].abs().max(1e-3);
                    let (mut yp, mut ym) = (y.clone(), y.clone());
                    yp[col] += h;
                    ym[col] -= h;
                    let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
                    m.rhs(t, &yp, &mut fp).unwrap();
                    m.rhs(t, &ym, &mut fm).unwrap();
                    for row in 0..n {
                        let fd = (fp[row] - fm[row]) / (2.0 * h);
                        let an = jac[(row, col)];
                        let rounding = 4.0 * f64::EPSILON * f0[row].abs().max(1.0) / h;
                        let scale = an.abs().max(fd.abs());
                        assert!(
                            (fd - an).abs() <= 1e-6 * scale + rounding,
                            "{name}, p {p11}: J[{row},{col}] analytic {an} vs fd {fd}"
                        );
                    }
                }
            }
        }
    }

    /// ∂f/∂t and ∂g/∂t against Richardson-extrapolated central differences in t.
    #[test]
    fn time_derivatives_match_finite_differences() {
        for (name, m) in cases() {
            for p11 in [350.0, -80.0, 0.1] {
                let mut m = Counted::with_quadratures_as_states(m.clone());
                let n = m.dim();
                let y = state(m.inner(), p11);
                for t in [0.1, 0.5, 0.9] {
                    let mut f0 = vec![0.0; n];
                    if m.rhs(t, &y, &mut f0).is_err() {
                        continue;
                    }
                    let mut an = vec![0.0; n];
                    m.time_derivative(t, &y, &f0, &mut an).unwrap();
                    let h = 1e-3;
                    let mut central = |h: f64| {
                        let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
                        m.rhs(t + h, &y, &mut fp).unwrap();
                        m.rhs(t - h, &y, &mut fm).unwrap();
                        (0..n)
                            .map(|k| (fp[k] - fm[k]) / (2.0 * h))
                            .collect::<Vec<_>>()
                    };
                    let (d1, d2) = (central(h), central(h / 2.0));
                    for k in 0..n {
                        let fd = (4.0 * d2[k] - d1[k]) / 3.0;
                        let rounding = 8.0 * f64::EPSILON * f0[k].abs() / h;
                        let scale = an[k].abs().max(fd.abs());
                        assert!(
                            (fd - an[k]).abs() <= 1e-6 * scale + rounding + 1e-12,
                            "{name}, p {p11}, t {t}: df[{k}]/dt analytic {} vs fd {fd}",
                            an[k]
                        );
                    }
                }
            }
        }
    }

    /// With the elements on but doing nothing (a road load of zero coefficients), this code
    /// computes what the case study's code computes, to rounding.
    #[test]
    fn trivial_elements_reproduce_the_case_study() {
        let zero_road = RoadLoad {
            rolling_coefficient: 0.0,
            drag_area: 0.0,
            air_density: 0.0,
            ..RoadLoad::default()
        };
        for v in [
            Variants::default(),
            Variants {
                battery_voltage: BatteryVoltage::Consistent,
                cutoff: Cutoff::NonPositive,
            },
        ] {
            for angles in [(10.0, 40.0), (0.0, 0.0), (-10.0, -30.0)] {
                let plain = model(angles, v, Elements::default());
                let trivial = model(
                    angles,
                    v,
                    Elements {
                        road_load: Some(zero_road),
                        ..Elements::default()
                    },
                );
                let mut a = Counted::with_quadratures_as_states(plain);
                let mut b = Counted::with_quadratures_as_states(trivial);
                let y = [37.0, 350.0, 12.0, 40.0, 3.0, 100.0, 10.0, 5.0, 2.0];
                let (mut fa, mut fb) = ([0.0; 9], [0.0; 10]);
                a.rhs(0.3, &y, &mut fa).unwrap();
                let mut yb = y.to_vec();
                yb.push(0.0);
                b.rhs(0.3, &yb, &mut fb).unwrap();
                for k in 0..9 {
                    assert!(
                        (fa[k] - fb[k]).abs() <= 1e-14 * fa[k].abs().max(1.0),
                        "{k}: {} vs {}",
                        fa[k],
                        fb[k]
                    );
                }
                assert_eq!(fb[9], 0.0);
                let (oa, ob) = (a.inner().outputs(0.3, &y), b.inner().outputs(0.3, &yb));
                for (x, z) in [
                    (oa.motor_current, ob.motor_current),
                    (oa.battery_voltage, ob.battery_voltage),
                    (oa.driving_voltage, ob.driving_voltage),
                    (oa.brake_torque, ob.brake_torque),
                    (oa.energy_battery, ob.energy_battery),
                    (oa.terminal_voltage, ob.terminal_voltage),
                    (oa.state_of_charge, ob.state_of_charge),
                ] {
                    assert!((x - z).abs() <= 1e-12 * x.abs().max(1.0), "{x} vs {z}");
                }
            }
        }
    }

    /// The converter's power balance at a limit: u_t i_b = u_a i_a, with the armature held at
    /// the limit and the battery current below the unconstrained one.
    #[test]
    fn the_converter_balances_power() {
        let e = Elements {
            current_limit: CurrentLimit {
                traction: Some(5.0),
                regen: Some(4.0),
            },
            battery: thevenin(1, Interpolation::Pchip),
            ..Elements::default()
        };
        let mut m = model((10.0, 40.0), Variants::default(), e);
        for (mode, p11) in [(LimitMode::Traction, 20.0), (LimitMode::Regen, 4000.0)] {
            m.limit = mode;
            let y = state(&m, p11);
            let pt = m.x_point(0.5, &y).unwrap();
            let o = m.outputs(0.5, &y);
            let u_a = m.params.torque_constant * pt.omega_m + m.params.armature_resistance * pt.i_a;
            assert!(
                (o.terminal_voltage * pt.i_b - u_a * pt.i_a).abs() < 1e-12 * (u_a * pt.i_a).abs()
            );
            assert_eq!(
                pt.i_a,
                if mode == LimitMode::Traction {
                    5.0
                } else {
                    -4.0
                }
            );
            assert_eq!(o.current_limit_state, mode.sign());
            assert!(pt.i_u.abs() > pt.i_a.abs(), "{mode:?}: the limit binds");
        }
    }
}
