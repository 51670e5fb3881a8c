//! The dense output of a run, kept for [`crate::sim::Simulation::at`]: each step's solution
//! sampled by the backend's own interpolant at the seven Chebyshev–Lobatto points of the step,
//! and the model (its modes and charge books) from each piece start, restart and crossing of
//! the battery current on.
//!
//! Every backend's interpolant is a polynomial of degree at most 6 in a step (CVODE's
//! Nordsieck history up to order 5, RK45's and Rodas5P's continuous extensions of degree 4
//! and 5), so the interpolating polynomial through those seven points is the backend's own, to
//! rounding.

use crate::model::{EvModel, StateVec};
use crate::ode::{EventView, Observer, PointView, SolverError, StepView};

/// Points per step.
const NODES: usize = 7;

/// One step of the solution.
#[derive(Debug, Clone)]
struct Step {
    t0: f64,
    t1: f64,
    /// The state at each node, in node order.
    states: Vec<StateVec>,
}

/// The stored dense output of a run.
#[derive(Debug, Clone, Default)]
pub struct DenseOutput {
    steps: Vec<Step>,
    /// The model from each time on (piece starts, restarts after events, the steps' parts
    /// after crossings that restart nothing), in time order.
    models: Vec<(f64, EvModel)>,
    /// An event was seen and no restart followed yet: the model changed its books there.
    event_at: Option<f64>,
}

/// The `j`-th of [`NODES`] Chebyshev–Lobatto points of `[t0, t1]`, both ends exact.
fn node(t0: f64, t1: f64, j: usize) -> f64 {
    match j {
        0 => t0,
        j if j == NODES - 1 => t1,
        j => {
            let c = (std::f64::consts::PI * j as f64 / (NODES - 1) as f64).cos();
            t0 + (t1 - t0) * 0.5 * (1.0 - c)
        }
    }
}

impl DenseOutput {
    /// The state at `t` from the step that contains it (the later step at a step end), and
    /// the model in force there; `None` outside the steps.
    pub(crate) fn state_at(&self, t: f64) -> Option<(StateVec, &EvModel)> {
        // The first step that ends at or after t.
        let k = self.steps.partition_point(|s| s.t1 < t);
        let step = self.steps.get(k).filter(|s| s.t0 <= t)?;
        let model = &self.models[self.models.partition_point(|(from, _)| *from <= t).max(1) - 1].1;
        let mut state = interpolate(step, t);
        model.fill_charge_books(&mut state);
        Some((state, model))
    }
}

/// Barycentric interpolation through the step's nodes (weights of the Chebyshev–Lobatto
/// points: alternating signs, halved at the ends).
fn interpolate(step: &Step, t: f64) -> StateVec {
    let n = step.states[0].len();
    let mut num = StateVec::zeros(n);
    let mut den = 0.0;
    for j in 0..NODES {
        let tj = node(step.t0, step.t1, j);
        if t == tj {
            return step.states[j];
        }
        let mut w = if j % 2 == 0 { 1.0 } else { -1.0 };
        if j == 0 || j == NODES - 1 {
            w *= 0.5;
        }
        let c = w / (t - tj);
        den += c;
        for i in 0..n {
            num[i] += c * step.states[j][i];
        }
    }
    for i in 0..n {
        num[i] /= den;
    }
    num
}

impl Observer<EvModel> for DenseOutput {
    fn piece_start(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        self.models.push((at.t, at.system.clone()));
        Ok(())
    }

    fn restart(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        self.event_at = None;
        self.models.push((at.t, at.system.clone()));
        Ok(())
    }

    fn events(&mut self, at: &EventView<'_, EvModel>) -> Result<(), SolverError> {
        self.event_at = Some(at.t);
        Ok(())
    }

    fn step(&mut self, step: &StepView<'_, EvModel>) -> Result<(), SolverError> {
        // The step goes on past an event the model only booked: its books from there.
        if let Some(te) = self.event_at.take() {
            self.models.push((te, step.system.clone()));
        }
        let (t0, t1) = (step.t_start, step.t);
        if t1.partial_cmp(&t0) != Some(std::cmp::Ordering::Greater) {
            return Ok(());
        }
        let mut states = Vec::with_capacity(NODES);
        for j in 0..NODES {
            let mut y = StateVec::zeros(step.y().len());
            if j == NODES - 1 {
                y.copy_from_slice(step.y());
            } else {
                step.dense.dense(node(t0, t1, j), 0, &mut y)?;
            }
            states.push(y);
        }
        self.steps.push(Step { t0, t1, states });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_reproduces_a_degree_six_polynomial() {
        let p = |t: f64| 1.0 - 2.0 * t + 0.5 * t.powi(3) - 0.25 * t.powi(5) + 0.125 * t.powi(6);
        let (t0, t1) = (0.3, 1.7);
        let states = (0..NODES)
            .map(|j| StateVec::from_slice(&[p(node(t0, t1, j))]))
            .collect();
        let step = Step { t0, t1, states };
        for k in 0..=20 {
            let t = t0 + (t1 - t0) * k as f64 / 20.0;
            let y = interpolate(&step, t)[0];
            assert!((y - p(t)).abs() < 1e-13, "t = {t}: {y} vs {}", p(t));
        }
    }
}
