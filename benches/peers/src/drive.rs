//! The drive of `docs/MODEL.md`, written again from the document for the peer crates: the
//! nine-state right-hand side (§2.2, §2.4), its Jacobian, the brake's saturation edges (§5)
//! and the segments of constant stick sign with their frozen modes (§7). Nothing here calls
//! evsim's model; the scenario is read from the TOML that `Scenario::to_toml` writes (the
//! scenario-file format of docs/MODEL.md §6.4), so the port shares evsim's input and nothing else.

use serde::Deserialize;

/// Number of states: Δ = q1 − q10, p11, distance and the six books.
pub const N: usize = 9;
/// Index of Δ = q1 − q10.
pub const CHARGE: usize = 0;
/// Index of the momentum p11.
pub const MOMENTUM: usize = 1;
/// Index of the distance.
pub const DISTANCE: usize = 2;

/// One state vector.
pub type State = [f64; N];

/// The vehicle's constants, derived as docs/MODEL.md §3.2 says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    /// Torque constant α, N·m/A.
    pub alpha: f64,
    /// Viscous friction b of either axle, N·m·s.
    pub b: f64,
    /// Mass M, kg.
    pub mass: f64,
    /// Tire radius r_t, m.
    pub tire_radius: f64,
    /// Brake torque T_b, N·m.
    pub brake_torque: f64,
    /// Saturation band δ, rad/s.
    pub delta: f64,
    /// m_min.
    pub ratio_min: f64,
    /// m_max.
    pub ratio_max: f64,
    /// C_b = Q / V_n, F.
    pub capacitance: f64,
    /// q10 = C_b V_n, C.
    pub q10: f64,
    /// R_bA = R_b + R_A, Ω.
    pub resistance: f64,
    /// e1 = (q10 − Δ)/C_b (`consistent`) instead of (q10 + Δ)/C_b (`seed`).
    pub consistent_voltage: bool,
}

/// The modes and the stick line of one segment (docs/MODEL.md §7.2: frozen over the segment).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mode {
    /// Segment start, s.
    pub t0: f64,
    /// Segment end, s.
    pub t1: f64,
    /// θ at the start, degrees.
    pub theta0: f64,
    /// dθ/dt, degrees per second.
    pub theta_rate: f64,
    /// Smallest and largest θ on the segment (a solver may look a hair outside it).
    pub theta_lo: f64,
    /// See `theta_lo`.
    pub theta_hi: f64,
    /// The battery feeds the motor.
    pub connected: bool,
    /// The brakes act.
    pub brakes: bool,
}

impl Mode {
    /// θ(t), clamped to the segment's angles.
    pub fn theta(&self, t: f64) -> f64 {
        (self.theta0 + (t - self.t0) * self.theta_rate).clamp(self.theta_lo, self.theta_hi)
    }
}

/// A drive: the vehicle, its segments and the horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct Drive {
    /// Scenario name.
    pub name: String,
    /// The constants.
    pub vehicle: Vehicle,
    /// The segments in time order; `modes[k].t1 == modes[k + 1].t0`.
    pub modes: Vec<Mode>,
}

#[derive(Deserialize)]
struct ScenarioFile {
    name: String,
    battery_voltage: String,
    cutoff: String,
    cycles: u32,
    t_end: Option<f64>,
    parameters: Parameters,
    profile: Profile,
}

#[derive(Deserialize)]
struct Parameters {
    capacity_ah: f64,
    nominal_voltage: f64,
    battery_resistance: f64,
    armature_resistance: f64,
    torque_constant: f64,
    viscous_friction: f64,
    mass: f64,
    tire_radius: f64,
    ratio_min: f64,
    ratio_max: f64,
    brake_torque: f64,
    delta: f64,
}

#[derive(Deserialize)]
struct Profile {
    points: Vec<[f64; 2]>,
}

impl Drive {
    /// The drive of an evsim scenario, read from its TOML form.
    pub fn from_scenario(scenario: &evsim::scenario::Scenario) -> Result<Drive, String> {
        let file: ScenarioFile =
            toml::from_str(&scenario.to_toml()).map_err(|e| format!("scenario TOML: {e}"))?;
        let p = &file.parameters;
        let capacitance = 3600.0 * p.capacity_ah / p.nominal_voltage;
        let vehicle = Vehicle {
            alpha: p.torque_constant,
            b: p.viscous_friction,
            mass: p.mass,
            tire_radius: p.tire_radius,
            brake_torque: p.brake_torque,
            delta: p.delta,
            ratio_min: p.ratio_min,
            ratio_max: p.ratio_max,
            capacitance,
            q10: capacitance * p.nominal_voltage,
            resistance: p.battery_resistance + p.armature_resistance,
            consistent_voltage: match file.battery_voltage.as_str() {
                "seed" => false,
                "consistent" => true,
                other => return Err(format!("battery_voltage '{other}'")),
            },
        };
        let cut_when_not_positive = match file.cutoff.as_str() {
            "zero" => false,
            "non-positive" => true,
            other => return Err(format!("cutoff '{other}'")),
        };
        // The profile played `cycles` times; each repetition shares its first point with the
        // previous one's last (docs/MODEL.md §6.3).
        let one = &file.profile.points;
        if one.len() < 2 {
            return Err("profile has fewer than two points".into());
        }
        let period = one[one.len() - 1][0] - one[0][0];
        let mut points: Vec<[f64; 2]> = one.clone();
        for c in 1..file.cycles {
            let shift = period * f64::from(c);
            points.extend(one.iter().skip(1).map(|&[t, a]| [t + shift, a]));
        }
        let t_end = file.t_end.unwrap_or(points[points.len() - 1][0]);
        let modes = segments(&points, t_end)
            .into_iter()
            .map(|(t0, t1, a0, a1)| {
                let sign = if a0 != 0.0 { a0.signum() } else { a1.signum() };
                let sign = if a0 == 0.0 && a1 == 0.0 { 0.0 } else { sign };
                Mode {
                    t0,
                    t1,
                    theta0: a0,
                    theta_rate: (a1 - a0) / (t1 - t0),
                    theta_lo: a0.min(a1),
                    theta_hi: a0.max(a1),
                    connected: if cut_when_not_positive {
                        sign > 0.0
                    } else {
                        sign != 0.0
                    },
                    brakes: sign < 0.0,
                }
            })
            .collect();
        Ok(Drive {
            name: file.name,
            vehicle,
            modes,
        })
    }

    /// Start of the horizon.
    pub fn t0(&self) -> f64 {
        self.modes[0].t0
    }

    /// The segment boundaries, both ends of the horizon included.
    #[cfg(test)]
    pub fn boundaries(&self) -> Vec<f64> {
        let mut b: Vec<f64> = self.modes.iter().map(|m| m.t0).collect();
        b.push(self.modes[self.modes.len() - 1].t1);
        b
    }
}

/// The profile's intervals up to `t_end`, each split where θ crosses zero inside it:
/// `(t0, t1, θ0, θ1)`, with θ exactly 0 at an inserted crossing.
fn segments(points: &[[f64; 2]], t_end: f64) -> Vec<(f64, f64, f64, f64)> {
    let mut out = Vec::new();
    for w in points.windows(2) {
        let ([t0, a0], [tb, ab]) = (w[0], w[1]);
        if t0 >= t_end {
            break;
        }
        let (t1, a1) = if tb > t_end {
            (t_end, a0 + (ab - a0) * (t_end - t0) / (tb - t0))
        } else {
            (tb, ab)
        };
        if a0 * a1 < 0.0 {
            let tz = t0 + (t1 - t0) * a0 / (a0 - a1);
            out.push((t0, tz, a0, 0.0));
            out.push((tz, t1, 0.0, a1));
        } else {
            out.push((t0, t1, a0, a1));
        }
    }
    out
}

/// What the right-hand side computes on the way (docs/MODEL.md §1.2).
struct Point {
    ratio: f64,
    omega_w: f64,
    omega_m: f64,
    current: f64,
    brake: f64,
}

impl Vehicle {
    fn point(&self, mode: &Mode, t: f64, y: &[f64]) -> Point {
        let theta = mode.theta(t);
        let ratio = if theta <= 0.0 {
            self.ratio_min
        } else {
            self.ratio_min + (self.ratio_max - self.ratio_min) * theta / 45.0
        };
        let omega_w = y[MOMENTUM] / (self.mass * self.tire_radius);
        let omega_m = omega_w / ratio;
        let e1 = if self.consistent_voltage {
            (self.q10 - y[CHARGE]) / self.capacitance
        } else {
            (self.q10 + y[CHARGE]) / self.capacitance
        };
        let current = if mode.connected {
            (e1 - self.alpha * omega_m) / self.resistance
        } else {
            0.0
        };
        let brake = if mode.brakes {
            self.brake_torque * (omega_w / self.delta).clamp(-1.0, 1.0)
        } else {
            0.0
        };
        Point {
            ratio,
            omega_w,
            omega_m,
            current,
            brake,
        }
    }

    /// dy/dt (docs/MODEL.md §2.2 and the integrands of §2.4).
    pub fn rhs(&self, mode: &Mode, t: f64, y: &[f64], dy: &mut [f64]) {
        let pt = self.point(mode, t, y);
        let i = pt.current;
        dy[0] = i;
        dy[1] = ((self.alpha * i - self.b * pt.omega_m) / pt.ratio
            - (self.b * pt.omega_w + pt.brake))
            / self.tire_radius;
        dy[2] = y[MOMENTUM] / self.mass;
        dy[3] = i.max(0.0);
        dy[4] = (-i).max(0.0);
        dy[5] = self.resistance * i * i;
        dy[6] = self.b * pt.omega_m * pt.omega_m;
        dy[7] = self.b * pt.omega_w * pt.omega_w;
        dy[8] = pt.brake * pt.omega_w;
    }

    /// The two columns of ∂f/∂y that are not zero: ∂f/∂Δ and ∂f/∂p11 (nothing depends on the
    /// distance or the books). dφ/dp11 is T_b/(δ M r_t) strictly inside the band, 0 outside;
    /// max(±i, 0) is differentiated as 1 where its argument is positive.
    pub fn jacobian_columns(&self, mode: &Mode, t: f64, y: &[f64]) -> (State, State) {
        let pt = self.point(mode, t, y);
        let m = pt.ratio;
        let dww = 1.0 / (self.mass * self.tire_radius);
        let dwm = dww / m;
        let (di_dq, di_dp) = if mode.connected {
            let de1 = if self.consistent_voltage { -1.0 } else { 1.0 } / self.capacitance;
            (de1 / self.resistance, -self.alpha * dwm / self.resistance)
        } else {
            (0.0, 0.0)
        };
        let dphi_dp = if mode.brakes && (pt.omega_w / self.delta).abs() < 1.0 {
            self.brake_torque / self.delta * dww
        } else {
            0.0
        };
        let i = pt.current;
        let drawn = if i > 0.0 { 1.0 } else { 0.0 };
        let regenerated = if i < 0.0 { -1.0 } else { 0.0 };
        let rt = self.tire_radius;
        let dq = [
            di_dq,
            self.alpha * di_dq / (m * rt),
            0.0,
            drawn * di_dq,
            regenerated * di_dq,
            2.0 * self.resistance * i * di_dq,
            0.0,
            0.0,
            0.0,
        ];
        let dp = [
            di_dp,
            (self.alpha * di_dp - self.b * dwm) / (m * rt) - (self.b * dww + dphi_dp) / rt,
            1.0 / self.mass,
            drawn * di_dp,
            regenerated * di_dp,
            2.0 * self.resistance * i * di_dp,
            2.0 * self.b * pt.omega_m * dwm,
            2.0 * self.b * pt.omega_w * dww,
            dphi_dp * pt.omega_w + pt.brake * dww,
        ];
        (dq, dp)
    }

    /// J v.
    pub fn jacobian_times(&self, mode: &Mode, t: f64, y: &[f64], v: &[f64], jv: &mut [f64]) {
        let (dq, dp) = self.jacobian_columns(mode, t, y);
        for k in 0..N {
            jv[k] = dq[k] * v[CHARGE] + dp[k] * v[MOMENTUM];
        }
    }

    /// The saturation edges ω_w/δ − 1 and ω_w/δ + 1 (roots only while the brakes act).
    pub fn band_edges(&self, y: &[f64]) -> [f64; 2] {
        let x = y[MOMENTUM] / (self.mass * self.tire_radius) / self.delta;
        [x - 1.0, x + 1.0]
    }

    /// Speed p11/M, m/s.
    pub fn speed(&self, y: &[f64]) -> f64 {
        y[MOMENTUM] / self.mass
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use evsim::scenario::Scenario;

    fn full_stop() -> Drive {
        Drive::from_scenario(&Scenario::builtin("full-stop").unwrap()).unwrap()
    }

    #[test]
    fn segments_and_modes_of_the_default_drive() {
        let d = full_stop();
        assert_eq!(
            d.boundaries(),
            [0.0, 2.0, 12.0, 40.0, 50.0, 52.0, 54.0, 60.0, 62.0]
        );
        let modes: Vec<(bool, bool)> = d.modes.iter().map(|m| (m.connected, m.brakes)).collect();
        // full-stop cuts the battery off wherever θ ≤ 0.
        assert_eq!(
            modes,
            [
                (false, false),
                (true, false),
                (true, false),
                (true, false),
                (false, false),
                (false, true),
                (false, true),
                (false, true)
            ]
        );
        assert_eq!(d.modes[1].theta(7.0), 22.5);
        let seed = Drive::from_scenario(&Scenario::builtin("seed").unwrap()).unwrap();
        assert!(seed.modes[5].connected && seed.modes[5].brakes);
    }

    #[test]
    fn a_zero_crossing_splits_its_interval() {
        let s = segments(&[[0.0, 30.0], [3.0, -15.0], [4.0, -15.0]], 4.0);
        assert_eq!(
            s,
            [
                (0.0, 2.0, 30.0, 0.0),
                (2.0, 3.0, 0.0, -15.0),
                (3.0, 4.0, -15.0, -15.0)
            ]
        );
    }

    /// The hand-computed creep of docs/MODEL.md §10.2: at m_min, brakes on and battery connected,
    /// ω_w = (α e1/R − T_b m_min)/(α²/(R m_min) + b/m_min + b m_min) makes dp11/dt vanish.
    #[test]
    fn the_creep_speed_is_an_equilibrium() {
        let d = Drive::from_scenario(&Scenario::builtin("seed").unwrap()).unwrap();
        let (v, mode) = (d.vehicle, d.modes[6]);
        let dq = 411.05;
        let e1 = (v.q10 + dq) / v.capacitance;
        let m = v.ratio_min;
        let omega = (v.alpha * e1 / v.resistance - v.brake_torque * m)
            / (v.alpha * v.alpha / (v.resistance * m) + v.b / m + v.b * m);
        let mut y = [0.0; N];
        y[CHARGE] = dq;
        y[MOMENTUM] = omega * v.mass * v.tire_radius;
        let mut dy = [0.0; N];
        v.rhs(&mode, 57.0, &y, &mut dy);
        assert!(dy[MOMENTUM].abs() < 1e-10, "{}", dy[MOMENTUM]);
        assert!((v.speed(&y) - 0.13489).abs() < 1e-5);
    }

    /// J v against central differences of the right-hand side, in every mode, inside and
    /// outside the band.
    #[test]
    fn jacobian_matches_differences() {
        for scenario in ["seed", "full-stop"] {
            let d = Drive::from_scenario(&Scenario::builtin(scenario).unwrap()).unwrap();
            for mode in &d.modes {
                for p11 in [400.0, -60.0, 0.01, -0.004] {
                    let t = 0.5 * (mode.t0 + mode.t1);
                    let y = [37.0, p11, 12.0, 40.0, 3.0, 100.0, 10.0, 5.0, 2.0];
                    for col in [CHARGE, MOMENTUM] {
                        let mut e = [0.0; N];
                        e[col] = 1.0;
                        let mut jv = [0.0; N];
                        d.vehicle.jacobian_times(mode, t, &y, &e, &mut jv);
                        let h =
                            1e-4 * y[col].abs().max(1.0) * if col == MOMENTUM { 1e-2 } else { 1.0 };
                        let (mut yp, mut ym) = (y, y);
                        yp[col] += h;
                        ym[col] -= h;
                        let (mut fp, mut fm) = ([0.0; N], [0.0; N]);
                        d.vehicle.rhs(mode, t, &yp, &mut fp);
                        d.vehicle.rhs(mode, t, &ym, &mut fm);
                        for row in 0..N {
                            let fd = (fp[row] - fm[row]) / (2.0 * h);
                            let scale = fd.abs().max(jv[row].abs()).max(1e-8);
                            assert!(
                                (fd - jv[row]).abs() <= 1e-5 * scale,
                                "{scenario} {mode:?} p {p11}: J[{row},{col}] {} vs {fd}",
                                jv[row]
                            );
                        }
                    }
                }
            }
        }
    }
}
