//! The model's parameters for forward sensitivity analysis: the twelve keys of a scenario's
//! `[parameters]` table ([`PARAMETER_NAMES`], in [`Params::named_values`]' order), and the
//! analytic `∂f/∂p` and `∂g/∂p` of the right-hand side and the books.
//!
//! [`EvModel`] is a [`ParametricSystem`]: its sensitivity right-hand side is the tangent of
//! the right-hand side's own computation (`point`, `fill_states`, `fill_quadratures`) along
//! the direction `(s, e_j)` — `∂f/∂y · s + ∂f/∂p_j` in one pass, the derived constants
//! (`C_b = 3600 Q / V_n`, `q10 = 3600 Q`, `R_bA = R_b + R_a`, `m(θ)`) differentiated through.
//! The state `q1 − q10` is the offset from the parameter-dependent `q10`, so its sensitivity
//! starts at 0 like the others.
//!
//! The model is continuous where its discrete parts switch inside a segment: the brake's
//! `sat()` is continuous at the band edges (`f` is, only `∂f/∂y` and `∂f/∂p` jump), and
//! `max(±i, 0)` at `i = 0`. So the sensitivities carry over unchanged at every event; the
//! segment boundaries fall at fixed times.

use super::{BatteryVoltage, EvModel, MOMENTUM, NET_CHARGE, Params, Q0};
use crate::model::{
    DISTANCE, DRAWN, E_BRAKE, E_MOTOR_FRICTION, E_RESISTANCE, E_WHEEL_FRICTION, REGENERATED,
};
use crate::ode::{CallbackError, CallbackResult, ParametricSystem};

/// The parameters' names, as a scenario file's `[parameters]` table spells them, in the
/// order of their indices.
pub const PARAMETER_NAMES: [&str; 12] = [
    "capacity_ah",
    "nominal_voltage",
    "battery_resistance",
    "armature_resistance",
    "torque_constant",
    "viscous_friction",
    "mass",
    "tire_radius",
    "ratio_min",
    "ratio_max",
    "brake_torque",
    "delta",
];

/// The index of parameter `name`: a key of a scenario file's `[parameters]` table, bare
/// (`mass`) or by its dotted name (`parameters.mass`, as `--set` and sweeps name it).
pub fn parameter_index(name: &str) -> Option<usize> {
    let key = name.strip_prefix("parameters.").unwrap_or(name);
    PARAMETER_NAMES.iter().position(|n| *n == key)
}

const CAPACITY: usize = 0;
const NOMINAL_VOLTAGE: usize = 1;
const BATTERY_RESISTANCE: usize = 2;
const ARMATURE_RESISTANCE: usize = 3;
const TORQUE_CONSTANT: usize = 4;
const VISCOUS_FRICTION: usize = 5;
const MASS: usize = 6;
const TIRE_RADIUS: usize = 7;
const RATIO_MIN: usize = 8;
const RATIO_MAX: usize = 9;
const BRAKE_TORQUE: usize = 10;
const DELTA: usize = 11;

impl Params {
    /// The parameters with `values` (in [`PARAMETER_NAMES`]' order), unchecked.
    fn with_values(values: &[f64]) -> Params {
        Params {
            capacity_ah: values[CAPACITY],
            nominal_voltage: values[NOMINAL_VOLTAGE],
            battery_resistance: values[BATTERY_RESISTANCE],
            armature_resistance: values[ARMATURE_RESISTANCE],
            torque_constant: values[TORQUE_CONSTANT],
            viscous_friction: values[VISCOUS_FRICTION],
            mass: values[MASS],
            tire_radius: values[TIRE_RADIUS],
            ratio_min: values[RATIO_MIN],
            ratio_max: values[RATIO_MAX],
            brake_torque: values[BRAKE_TORQUE],
            delta: values[DELTA],
        }
    }
}

/// The tangent of the right-hand side along `(s, e_j)`: `∂f/∂y · s + ∂f/∂p_j` for the states
/// and `∂g/∂y · s + ∂g/∂p_j` for the books.
struct Tangent {
    states: [f64; 2],
    books: [f64; 7],
}

impl EvModel {
    /// The tangent at `(t, y)` along the states' direction `s` and parameter `j` (`None`: the
    /// states' direction alone, `∂f/∂y · s`).
    fn tangent(&self, t: f64, y: &[f64], s: &[f64], j: Option<usize>) -> Tangent {
        let p = &self.params;
        let d = |k: usize| if j == Some(k) { 1.0 } else { 0.0 };
        let pt = self.point(t, y);
        let (alpha, b) = (p.torque_constant, p.viscous_friction);
        let (sx, sp) = (s[NET_CHARGE], s[MOMENTUM]);

        // m(θ) = m_min for θ ≤ 0, m_min + (m_max − m_min) θ/45 above.
        let theta = self.stick_angle(t);
        let dm = if theta <= 0.0 {
            d(RATIO_MIN)
        } else {
            let w = theta / super::MAX_ANGLE;
            d(RATIO_MIN) * (1.0 - w) + d(RATIO_MAX) * w
        };
        // ω_w = p11/(M r_t), ω_m = ω_w/m.
        let dww = sp * self.inv.mass_tire_radius
            - pt.omega_w * (d(MASS) * self.inv.mass + d(TIRE_RADIUS) * self.inv.tire_radius);
        let dwm = dww * pt.inv_ratio - pt.omega_m * dm * pt.inv_ratio;
        // q10 = 3600 Q, C_b = 3600 Q / V_n; e1 = (q10 ± (q1 − q10))/C_b.
        let dq10 = 3600.0 * d(CAPACITY);
        let dcb_over_cb = d(CAPACITY) / p.capacity_ah - d(NOMINAL_VOLTAGE) / p.nominal_voltage;
        let dx = match self.variants.battery_voltage {
            BatteryVoltage::Seed => sx,
            BatteryVoltage::Consistent => -sx,
        };
        let de1 = (dq10 + dx) * self.inv.cb - pt.e1 * dcb_over_cb;
        // i = (e1 − α ω_m)/R.
        let i = pt.current;
        let dr = d(BATTERY_RESISTANCE) + d(ARMATURE_RESISTANCE);
        let di = if self.mode.battery_connected {
            (de1 - d(TORQUE_CONSTANT) * pt.omega_m - alpha * dwm) * self.inv.r - i * dr * self.inv.r
        } else {
            0.0
        };
        // φ = T_b sat(ω_w/δ): T_b ω_w/δ inside the band, ±T_b outside.
        let dphi = if self.mode.brakes_applied {
            let u = pt.omega_w * self.inv.delta;
            if u.abs() < 1.0 {
                d(BRAKE_TORQUE) * u
                    + p.brake_torque * (dww * self.inv.delta - u * d(DELTA) * self.inv.delta)
            } else {
                d(BRAKE_TORQUE) * u.clamp(-1.0, 1.0)
            }
        } else {
            0.0
        };
        // ṗ11 = ((α i − b ω_m)/m − (b ω_w + φ))/r_t.
        let torque = alpha * i - b * pt.omega_m;
        let dtorque =
            d(TORQUE_CONSTANT) * i + alpha * di - d(VISCOUS_FRICTION) * pt.omega_m - b * dwm;
        let inner = torque * pt.inv_ratio - (b * pt.omega_w + pt.brake);
        let dinner = dtorque * pt.inv_ratio
            - torque * dm * pt.inv_ratio * pt.inv_ratio
            - (d(VISCOUS_FRICTION) * pt.omega_w + b * dww + dphi);
        let f1 = inner * self.inv.tire_radius;
        let df1 = dinner * self.inv.tire_radius - f1 * d(TIRE_RADIUS) * self.inv.tire_radius;

        let mut books = [0.0; 7];
        let v = y[MOMENTUM] * self.inv.mass;
        books[DISTANCE - Q0] = sp * self.inv.mass - v * d(MASS) * self.inv.mass;
        books[DRAWN - Q0] = if i > 0.0 { di } else { 0.0 };
        books[REGENERATED - Q0] = if i < 0.0 { -di } else { 0.0 };
        books[E_RESISTANCE - Q0] = 2.0 * i * self.r * di + i * i * dr;
        books[E_MOTOR_FRICTION - Q0] =
            d(VISCOUS_FRICTION) * pt.omega_m * pt.omega_m + 2.0 * b * pt.omega_m * dwm;
        books[E_WHEEL_FRICTION - Q0] =
            d(VISCOUS_FRICTION) * pt.omega_w * pt.omega_w + 2.0 * b * pt.omega_w * dww;
        books[E_BRAKE - Q0] = dphi * pt.omega_w + pt.brake * dww;
        Tangent {
            states: [di, df1],
            books,
        }
    }

    /// `∂v/∂p_j` of the speed `v = p11/M`, from the states' sensitivity `s` there.
    pub fn speed_sensitivity(&self, v: f64, s: &[f64], j: usize) -> f64 {
        s[MOMENTUM] * self.inv.mass - if j == MASS { v * self.inv.mass } else { 0.0 }
    }

    /// `∂q_batt/∂p_j` of the battery charge `q_batt = q10 − (q1 − q10)`, from the states'
    /// sensitivity `s` (`q10 = 3600 Q` moves with the capacity).
    pub fn battery_charge_sensitivity(&self, s: &[f64], j: usize) -> f64 {
        let dq10 = if j == CAPACITY { 3600.0 } else { 0.0 };
        dq10 - s[NET_CHARGE]
    }
}

impl ParametricSystem for EvModel {
    /// The twelve parameters of [`PARAMETER_NAMES`].
    fn num_parameters(&self) -> usize {
        PARAMETER_NAMES.len()
    }

    fn parameters(&self, p: &mut [f64]) {
        for (v, (_, value)) in p.iter_mut().zip(self.params.named_values()) {
            *v = value;
        }
    }

    /// New parameter values (checked as a scenario's are), with the constants derived from
    /// them.
    fn set_parameters(&mut self, p: &[f64]) -> CallbackResult {
        let params = Params::with_values(p);
        params
            .validate()
            .map_err(|e| CallbackError::Fatal(e.to_string()))?;
        self.set_params(params);
        Ok(())
    }

    fn has_sensitivity_rhs(&self) -> bool {
        true
    }

    fn sensitivity_rhs(
        &mut self,
        t: f64,
        y: &[f64],
        _fy: &[f64],
        j: usize,
        s: &[f64],
        ds: &mut [f64],
    ) -> CallbackResult {
        ds.copy_from_slice(&self.tangent(t, y, s, Some(j)).states);
        Ok(())
    }

    fn has_quadrature_sensitivity_rhs(&self) -> bool {
        true
    }

    fn quadrature_sensitivity_rhs(
        &mut self,
        t: f64,
        y: &[f64],
        _gy: &[f64],
        j: usize,
        s: &[f64],
        dsq: &mut [f64],
    ) -> CallbackResult {
        dsq.copy_from_slice(&self.tangent(t, y, s, Some(j)).books);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Cutoff, N_STATES, StickProfile, Variants};
    use crate::ode::OdeSystem;

    #[test]
    fn names_follow_the_scenario_keys() {
        let p = Params::default();
        let names: Vec<&str> = p.named_values().iter().map(|(n, _)| *n).collect();
        assert_eq!(names, PARAMETER_NAMES);
        let values: Vec<f64> = p.named_values().iter().map(|(_, v)| *v).collect();
        assert_eq!(Params::with_values(&values), p);
        assert_eq!(parameter_index("mass"), Some(MASS));
        assert_eq!(parameter_index("Mass"), None);
    }

    fn model_on(angles: (f64, f64), variants: Variants, params: Params) -> EvModel {
        let profile = StickProfile::new(&[(0.0, angles.0), (1.0, angles.1)]).unwrap();
        let mut m = EvModel::new(params, variants, &profile).unwrap();
        m.set_segment(&profile.segments(1.0)[0]);
        m
    }

    /// f and g at `(t, y)` with parameter `j` at `value`.
    fn f_and_g(m: &EvModel, t: f64, y: &[f64], j: usize, value: f64) -> [f64; N_STATES] {
        let mut m = m.clone();
        let mut p = [0.0; 12];
        m.parameters(&mut p);
        p[j] = value;
        m.set_parameters(&p).unwrap();
        let mut out = [0.0; N_STATES];
        let (dy, dq) = out.split_at_mut(2);
        m.rhs_with_quadratures(t, y, dy, dq).unwrap();
        out
    }

    /// ∂f/∂p and ∂g/∂p (the tangent with s = 0) against central differences of the model
    /// functions in every parameter, in every mode and variant, inside and outside the brake's
    /// band, on a ramp and a constant stick, at a nominal and a perturbed parameter set;
    /// and the tangent's ∂f/∂y · s against the analytic Jacobian.
    #[test]
    fn parameter_derivatives_match_finite_differences() {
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
        let perturbed = Params {
            capacity_ah: 90.0,
            nominal_voltage: 60.0,
            battery_resistance: 0.05,
            mass: 350.0,
            ratio_min: 0.3,
            delta: 0.02,
            ..Params::default()
        };
        let mut checked = 0;
        for params in [Params::default(), perturbed] {
            for v in variants {
                for angles in [(10.0, 30.0), (0.0, 0.0), (-10.0, -30.0), (20.0, 20.0)] {
                    for p11 in [350.0, -80.0, 0.01, -0.005] {
                        let m = model_on(angles, v, params.clone());
                        let y = [37.0, p11, 12.0, 40.0, 3.0, 100.0, 10.0, 5.0, 2.0];
                        let t = 0.4;
                        let mut p = [0.0; 12];
                        m.parameters(&mut p);
                        for j in 0..12 {
                            let tan = m.tangent(t, &y, &[0.0, 0.0], Some(j));
                            let an: Vec<f64> =
                                tan.states.iter().chain(&tan.books).copied().collect();
                            // Central differences at h and h/2, Richardson-extrapolated: O(h⁴).
                            // The step is small enough that the band's state (for δ and the
                            // small momenta) does not change.
                            let h = 1e-5 * p[j];
                            let central = |h: f64| {
                                let (fp, fm) = (
                                    f_and_g(&m, t, &y, j, p[j] + h),
                                    f_and_g(&m, t, &y, j, p[j] - h),
                                );
                                std::array::from_fn::<f64, N_STATES, _>(|k| {
                                    (fp[k] - fm[k]) / (2.0 * h)
                                })
                            };
                            let (d1, d2) = (central(h), central(h / 2.0));
                            let f0 = f_and_g(&m, t, &y, j, p[j]);
                            for k in 0..N_STATES {
                                let fd = (4.0 * d2[k] - d1[k]) / 3.0;
                                let rounding = 1e3 * f64::EPSILON * f0[k].abs().max(1.0) / h;
                                let scale = an[k].abs().max(fd.abs());
                                assert!(
                                    (fd - an[k]).abs() <= 1e-7 * scale + rounding,
                                    "{v:?} θ {angles:?} p11 {p11}: ∂(f,g)[{k}]/∂{} analytic {} vs fd {fd}",
                                    PARAMETER_NAMES[j],
                                    an[k]
                                );
                                checked += 1;
                            }
                        }
                        // The states' direction: ∂f/∂y · s and ∂g/∂y · s from the Jacobians.
                        let mut mm = crate::ode::Counted::with_quadratures_as_states(m.clone());
                        let mut jac = nalgebra::DMatrix::<f64>::zeros(N_STATES, N_STATES);
                        let mut f0 = [0.0; N_STATES];
                        mm.rhs(t, &y, &mut f0).unwrap();
                        mm.jacobian(t, &y, &f0, jac.as_view_mut()).unwrap();
                        let s = [0.3, -2.0];
                        let tan = m.tangent(t, &y, &s, None);
                        let an: Vec<f64> = tan.states.iter().chain(&tan.books).copied().collect();
                        for k in 0..N_STATES {
                            let want = jac[(k, 0)] * s[0] + jac[(k, 1)] * s[1];
                            assert!(
                                (an[k] - want).abs() <= 1e-12 * want.abs().max(1e-9),
                                "{v:?} θ {angles:?} p11 {p11}: J·s[{k}] {} vs {want}",
                                an[k]
                            );
                        }
                    }
                }
            }
        }
        assert_eq!(checked, 2 * 2 * 4 * 4 * 12 * N_STATES);
    }

    /// The claim the sensitivities' carry-over at the band's edges rests on: f and g are
    /// continuous there (sat() is), while ∂f/∂p jumps. On either side of each edge, a hair
    /// apart, f and g differ by O(the hair); ∂f/∂δ and ∂f/∂T_b by O(1).
    #[test]
    fn f_is_continuous_at_the_band_edges() {
        let m = model_on((-10.0, -30.0), Variants::default(), Params::default());
        let edge_p11 = m.params.delta * m.params.mass * m.params.tire_radius; // ω_w = δ
        for sign in [1.0, -1.0] {
            let eps = 1e-9;
            let side = |k: f64| {
                [
                    37.0,
                    sign * edge_p11 * (1.0 + k * eps),
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ]
            };
            let (inside, outside) = (side(-1.0), side(1.0));
            let f = |y: &[f64; N_STATES]| {
                let mut out = [0.0; N_STATES];
                let (dy, dq) = out.split_at_mut(2);
                m.clone().rhs_with_quadratures(0.4, y, dy, dq).unwrap();
                out
            };
            let (fi, fo) = (f(&inside), f(&outside));
            for k in 0..N_STATES {
                assert!(
                    (fi[k] - fo[k]).abs() <= 1e-6 * fi[k].abs().max(1.0),
                    "f[{k}] jumps at the edge: {} vs {}",
                    fi[k],
                    fo[k]
                );
            }
            let tan =
                |y: &[f64; N_STATES], j| m.tangent(0.4, y, &[0.0, 0.0], Some(j)).states[MOMENTUM];
            let jump_delta = (tan(&inside, DELTA) - tan(&outside, DELTA)).abs();
            let jump_tb = (tan(&inside, BRAKE_TORQUE) - tan(&outside, BRAKE_TORQUE)).abs();
            // Inside the band ∂φ/∂δ = −T_b ω_w/δ² = ∓T_b/δ there, outside 0.
            assert!(
                (jump_delta - m.params.brake_torque / m.params.delta / m.params.tire_radius).abs()
                    < 1e-3 * jump_delta
            );
            assert!(jump_tb < 1e-6, "∂φ/∂T_b = sat is continuous: {jump_tb}");
        }
    }

    /// The sensitivity right-hand side is the tangent along (s, e_j), and the trait's
    /// parameters round-trip.
    #[test]
    fn sensitivity_rhs_is_the_tangent() {
        let mut m = model_on((10.0, 40.0), Variants::default(), Params::default());
        let y = [37.0, 350.0];
        let s = [0.5, -1.5];
        let mut ds = [0.0; 2];
        let mut dsq = [0.0; 7];
        for j in 0..12 {
            m.sensitivity_rhs(0.3, &y, &[0.0; 2], j, &s, &mut ds)
                .unwrap();
            m.quadrature_sensitivity_rhs(0.3, &y, &[0.0; 7], j, &s, &mut dsq)
                .unwrap();
            let with = m.tangent(0.3, &y, &s, Some(j));
            assert_eq!(ds, with.states);
            assert_eq!(dsq, with.books);
            // Linear in the direction: the parameter's part plus the states' part.
            let (pj, sy) = (
                m.tangent(0.3, &y, &[0.0; 2], Some(j)),
                m.tangent(0.3, &y, &s, None),
            );
            for k in 0..2 {
                assert!(
                    (with.states[k] - pj.states[k] - sy.states[k]).abs()
                        <= 1e-12 * with.states[k].abs().max(1.0)
                );
            }
        }
        let mut p = [0.0; 12];
        m.parameters(&mut p);
        p[MASS] = 250.0;
        m.set_parameters(&p).unwrap();
        assert_eq!(m.params().mass, 250.0);
        p[MASS] = -1.0;
        assert!(m.set_parameters(&p).is_err());
    }
}
