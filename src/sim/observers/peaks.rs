//! Peaks: the top speed, located inside steps, and the highest drawing and charging motor
//! currents, seen at step ends, boundaries and events.

use serde::Serialize;

use crate::model::{EvModel, MOMENTUM, NET_CHARGE, StateVec};
use crate::ode::{EventView, Observer, PointView, SolverError, StepView};

/// The largest value of a quantity over a run, and when it occurred.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Peak {
    /// When, s.
    pub t: f64,
    /// The value.
    pub value: f64,
}

impl Peak {
    /// No value seen yet.
    pub const NONE: Peak = Peak {
        t: 0.0,
        value: f64::NEG_INFINITY,
    };

    fn offer(&mut self, t: f64, value: f64) {
        if value > self.value {
            *self = Peak { t, value };
        }
    }
}

/// Tracks the peaks of a run.
#[derive(Debug, Clone)]
pub struct Peaks {
    /// Highest speed, m/s.
    pub top_speed: Peak,
    /// Highest motor current drawn, A.
    pub motor_current: Peak,
    /// Highest charging current −i, A.
    pub charging_current: Peak,
    /// Speed and dp11/dt at the previous step end (or start).
    prev: Option<(f64, f64)>,
}

impl Default for Peaks {
    fn default() -> Self {
        Peaks {
            top_speed: Peak::NONE,
            motor_current: Peak::NONE,
            charging_current: Peak::NONE,
            prev: None,
        }
    }
}

impl Peaks {
    fn offer(&mut self, t: f64, speed: f64, current: f64) {
        self.top_speed.offer(t, speed);
        self.motor_current.offer(t, current);
        self.charging_current.offer(t, -current);
    }

    fn offer_point(&mut self, model: &EvModel, t: f64, y: &[f64]) {
        let (v, i) = model.speed_and_current(t, y);
        self.offer(t, v, i);
    }

    /// Restart the speed-maximum search at a point where f is known.
    fn restart(&mut self, at: &PointView<'_, EvModel>) {
        self.prev = at.f.map(|f| (at.system.speed(at.y), f[MOMENTUM]));
    }

    /// dp11/dt changed sign from + to − in the step: bisect on the interpolant's derivative
    /// for the maximum, and offer the speed there.
    fn locate_top_speed(&mut self, step: &StepView<'_, EvModel>) -> Result<(), SolverError> {
        let mut d = StateVec::zeros(step.states.len());
        let (mut a, mut b) = (step.t_start, step.t);
        step.dense.dense(a, 1, &mut d)?;
        if d[MOMENTUM] <= 0.0 {
            return Ok(()); // the interpolant puts the maximum at the step's start, already seen
        }
        while b - a > 4.0 * f64::EPSILON * b.abs().max(1.0) {
            let mid = 0.5 * (a + b);
            if mid <= a || mid >= b {
                break;
            }
            step.dense.dense(mid, 1, &mut d)?;
            if d[MOMENTUM] > 0.0 { a = mid } else { b = mid }
        }
        let t = 0.5 * (a + b);
        step.dense.dense(t, 0, &mut d)?;
        self.offer_point(step.system, t, &d);
        Ok(())
    }
}

impl Observer<EvModel> for Peaks {
    fn wants_derivative(&self) -> bool {
        true
    }

    fn piece_start(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        self.offer_point(at.system, at.t, at.y);
        self.restart(at);
        Ok(())
    }

    fn step(&mut self, step: &StepView<'_, EvModel>) -> Result<(), SolverError> {
        let Some(f) = step.f else {
            return Ok(()); // cut short by an event: the event's point is offered there
        };
        // dΔ/dt is the battery's current; with a current limit the armature's differs.
        let i = if step.system.limits_current() {
            step.system.speed_and_current(step.t, step.states).1
        } else {
            f[NET_CHARGE]
        };
        let (v, accel) = (step.system.speed(step.states), f[MOMENTUM]);
        self.offer(step.t, v, i);
        // A speed maximum inside the step: step ends alone would miss the top by O(h²). The
        // sign of dp/dt at the step ends comes from the model itself; only when it turns
        // negative is the interpolant searched, and only where the step's maximum could beat
        // the top speed so far: it is at most max(v_a, v_b) + h |dv/dt(a)| (creeping speeds
        // turn up and down without mattering).
        if let Some((v_prev, accel_prev)) = self.prev
            && accel_prev > 0.0
            && accel <= 0.0
        {
            let h = step.t - step.t_start;
            let bound = v.max(v_prev) + h * accel_prev.abs() / step.system.params().mass;
            if bound > self.top_speed.value {
                self.locate_top_speed(step)?;
            }
        }
        self.prev = Some((v, accel));
        Ok(())
    }

    fn events(&mut self, at: &EventView<'_, EvModel>) -> Result<(), SolverError> {
        self.offer_point(at.system, at.t, at.y);
        Ok(())
    }

    fn restart(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        self.restart(at);
        Ok(())
    }

    fn piece_end(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        self.offer_point(at.system, at.t, at.y);
        Ok(())
    }
}
