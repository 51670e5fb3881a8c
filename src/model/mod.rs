//! The electric vehicle's bond-graph model, Eqs. (13)–(14) of the case study, with the
//! choices MODEL.md fixes: the CVT ratio map, the brake model, frozen discrete modes and the
//! variants. The model is an [`OdeSystem`]; it does not know which backend integrates it.
//!
//! # State vector
//!
//! | index | state | unit |
//! |---|---|---|
//! | [`CHARGE_DRAWN`] | `q1 − q10`, the charge the C element has moved since the start | C |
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
//! The last six states are quadratures (they feed nothing back). Integrating them with the
//! dynamics puts them under the same error control, which is what makes the energy-balance
//! check and the charge totals accurate, at the cost of seven extra (cheap) components.

mod params;
mod profile;

pub use params::{BatteryVoltage, Cutoff, Params, Variants};
pub use profile::{
    Boundary, MAX_ANGLE, MAX_BREAKPOINTS, MAX_CYCLES, MAX_TIME, Segment, StickProfile, StickSign,
    TIME_TOLERANCE,
};

use nalgebra::DMatrixViewMut;
use serde::Serialize;

use crate::error::Result;
use crate::ode::{CallbackResult, OdeSystem};

/// Index of `q1 − q10`.
pub const CHARGE_DRAWN: usize = 0;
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
/// Number of states.
pub const N_STATES: usize = 9;

/// The discrete modes, frozen over a segment (MODEL.md, "Discrete modes are frozen").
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

/// Every output of MODEL.md's table at one instant.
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
    /// Energy delivered by the battery, (q_batt,0² − q_batt²) / 2 C_b, J.
    pub energy_battery: f64,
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

/// The EV model: parameters, variants and the segment it is on.
#[derive(Debug, Clone)]
pub struct EvModel {
    params: Params,
    variants: Variants,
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

impl EvModel {
    /// A model with validated parameters, on the first segment of `profile`.
    pub fn new(params: Params, variants: Variants, profile: &StickProfile) -> Result<Self> {
        params.validate()?;
        let segment = profile.segments(profile.end())[0];
        let inv = Reciprocals {
            cb: 1.0 / params.capacitance(),
            r: 1.0 / params.resistance(),
            mass: 1.0 / params.mass,
            tire_radius: 1.0 / params.tire_radius,
            mass_tire_radius: 1.0 / (params.mass * params.tire_radius),
            delta: 1.0 / params.delta,
            ratio_per_degree: (params.ratio_max - params.ratio_min) / MAX_ANGLE,
        };
        let mut model = EvModel {
            cb: params.capacitance(),
            q10: params.initial_charge(),
            r: params.resistance(),
            inv,
            params,
            variants,
            segment,
            mode: Mode::new(segment.sign, variants.cutoff),
            theta_rate: 0.0,
            theta_range: (0.0, 0.0),
        };
        model.set_segment(&segment);
        Ok(model)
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

    /// The modes of the current segment.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The initial state: at rest, battery full, nothing accumulated.
    pub fn initial_state(&self) -> [f64; N_STATES] {
        [0.0; N_STATES]
    }

    /// CVT ratio m(θ): m_min for θ ≤ 0, rising linearly to m_max at 45°.
    pub fn gear_ratio(&self, theta: f64) -> f64 {
        let p = &self.params;
        if theta <= 0.0 {
            p.ratio_min
        } else {
            p.ratio_min + self.inv.ratio_per_degree * theta
        }
    }

    /// sat(x/δ) ∈ [−1, 1].
    fn saturation(&self, omega_w: f64) -> f64 {
        (omega_w * self.inv.delta).clamp(-1.0, 1.0)
    }

    fn point(&self, t: f64, y: &[f64]) -> Point {
        let p = &self.params;
        let ratio = self.gear_ratio(self.stick_angle(t));
        let inv_ratio = 1.0 / ratio;
        let omega_w = y[MOMENTUM] * self.inv.mass_tire_radius;
        let omega_m = omega_w * inv_ratio;
        let q1 = self.q10 + y[CHARGE_DRAWN];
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

    /// Vehicle speed and motor current at `(t, y)`.
    pub fn speed_and_current(&self, t: f64, y: &[f64]) -> (f64, f64) {
        (self.speed(y), self.point(t, y).current)
    }

    /// Every output at `(t, y)` on the current segment.
    pub fn outputs(&self, t: f64, y: &[f64]) -> Outputs {
        let p = &self.params;
        let pt = self.point(t, y);
        let q1 = self.q10 + y[CHARGE_DRAWN];
        let q_batt = 2.0 * self.q10 - q1;
        let f1 = pt.current;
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
            net_charge_drawn: y[CHARGE_DRAWN],
            charge_drawn: y[DRAWN],
            charge_regenerated: y[REGENERATED],
            kinetic_energy: y[MOMENTUM] * y[MOMENTUM] / (2.0 * p.mass),
            energy_resistance: y[E_RESISTANCE],
            energy_friction: y[E_MOTOR_FRICTION] + y[E_WHEEL_FRICTION],
            energy_brake: y[E_BRAKE],
            energy_battery: (self.q10 * self.q10 - q_batt * q_batt) / (2.0 * self.cb),
        }
    }

    /// The saturation edges ω_w − δ and ω_w + δ (root functions 0 and 1).
    pub fn saturation_edges(&self, y: &[f64]) -> [f64; 2] {
        let omega_w = y[MOMENTUM] / (self.params.mass * self.params.tire_radius);
        [omega_w - self.params.delta, omega_w + self.params.delta]
    }
}

impl OdeSystem for EvModel {
    fn dim(&self) -> usize {
        N_STATES
    }

    /// Eqs. (13)–(14) in the form `q̇1 = i`, `ṗ11 = (α i − b ω_m)/(m r_t) − (b ω_w + φ)/r_t`,
    /// which expands to the printed equations, plus the quadratures.
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        let p = &self.params;
        let pt = self.point(t, y);
        let (alpha, b, inv_rt) = (p.torque_constant, p.viscous_friction, self.inv.tire_radius);
        let i = pt.current;
        dy[CHARGE_DRAWN] = i;
        dy[MOMENTUM] =
            ((alpha * i - b * pt.omega_m) * pt.inv_ratio - (b * pt.omega_w + pt.brake)) * inv_rt;
        dy[DISTANCE] = y[MOMENTUM] * self.inv.mass;
        dy[DRAWN] = i.max(0.0);
        dy[REGENERATED] = (-i).max(0.0);
        dy[E_RESISTANCE] = i * i * self.r;
        dy[E_MOTOR_FRICTION] = b * pt.omega_m * pt.omega_m;
        dy[E_WHEEL_FRICTION] = b * pt.omega_w * pt.omega_w;
        dy[E_BRAKE] = pt.brake * pt.omega_w;
        Ok(())
    }

    fn has_jacobian(&self) -> bool {
        true
    }

    fn jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        _fy: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        let p = &self.params;
        let pt = self.point(t, y);
        let (alpha, b, rt, mass) = (p.torque_constant, p.viscous_friction, p.tire_radius, p.mass);
        let m = pt.ratio;
        // ∂ω_w/∂p and ∂ω_m/∂p.
        let dww = 1.0 / (mass * rt);
        let dwm = dww / m;
        let (di_dq, di_dp) = if self.mode.battery_connected {
            let de1 = match self.variants.battery_voltage {
                BatteryVoltage::Seed => 1.0 / self.cb,
                BatteryVoltage::Consistent => -1.0 / self.cb,
            };
            (de1 / self.r, -alpha * dwm / self.r)
        } else {
            (0.0, 0.0)
        };
        let dphi_dp = if self.mode.brakes_applied && pt.omega_w.abs() < p.delta {
            p.brake_torque / p.delta * dww
        } else {
            0.0
        };
        let i = pt.current;
        j[(CHARGE_DRAWN, CHARGE_DRAWN)] = di_dq;
        j[(CHARGE_DRAWN, MOMENTUM)] = di_dp;
        j[(MOMENTUM, CHARGE_DRAWN)] = alpha * di_dq / (m * rt);
        j[(MOMENTUM, MOMENTUM)] = (alpha * di_dp - b * dwm) / (m * rt) - (b * dww + dphi_dp) / rt;
        j[(DISTANCE, MOMENTUM)] = 1.0 / mass;
        let (pos, neg) = (
            if i > 0.0 { 1.0 } else { 0.0 },
            if i < 0.0 { 1.0 } else { 0.0 },
        );
        j[(DRAWN, CHARGE_DRAWN)] = pos * di_dq;
        j[(DRAWN, MOMENTUM)] = pos * di_dp;
        j[(REGENERATED, CHARGE_DRAWN)] = -neg * di_dq;
        j[(REGENERATED, MOMENTUM)] = -neg * di_dp;
        j[(E_RESISTANCE, CHARGE_DRAWN)] = 2.0 * i * self.r * di_dq;
        j[(E_RESISTANCE, MOMENTUM)] = 2.0 * i * self.r * di_dp;
        j[(E_MOTOR_FRICTION, MOMENTUM)] = 2.0 * b * pt.omega_m * dwm;
        j[(E_WHEEL_FRICTION, MOMENTUM)] = 2.0 * b * pt.omega_w * dww;
        j[(E_BRAKE, MOMENTUM)] = dphi_dp * pt.omega_w + pt.brake * dww;
        Ok(())
    }

    fn num_roots(&self) -> usize {
        2
    }

    /// The saturation edges; meaningful only while the brakes are applied (the simulation
    /// locates them only then).
    fn roots(&mut self, _t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        g.copy_from_slice(&self.saturation_edges(y));
        Ok(())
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
                    let mut m = model_on(angles, v);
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
        y[CHARGE_DRAWN] = dq;
        y[MOMENTUM] = p11;
        m.rhs(0.5, &y, &mut dy).unwrap();
        assert!(
            (dy[CHARGE_DRAWN] - q1dot).abs() < 1e-12 * q1dot.abs().max(1.0),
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
