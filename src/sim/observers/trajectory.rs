//! The trajectory: samples on a regular output grid (interpolated inside steps), at both
//! sides of every segment boundary, at every located event and where a failed run stopped.

use crate::model::{EvModel, StateVec};
use crate::ode::{EventView, Observer, OdeSystem, PointView, SolverError, StepView};
use crate::sim::{Sample, SampleKind};

/// The regular output grid `t0 + k·dt`, computed by multiplication so every run of a
/// scenario has identical grid times.
#[derive(Debug, Clone)]
struct Grid {
    t0: f64,
    dt: f64,
    next: u64,
}

impl Grid {
    fn time(&self) -> f64 {
        self.t0 + self.dt * self.next as f64
    }

    /// Near a boundary or event, which gets its own sample.
    fn near(&self, a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * self.dt
    }
}

/// Records the samples of a run.
#[derive(Debug, Clone)]
pub struct Trajectory {
    grid: Grid,
    /// The current piece's span.
    piece: (f64, f64),
    /// The latest event time in the piece (its start when there was none).
    last_event: f64,
    samples: Vec<Sample>,
}

impl Trajectory {
    /// A trajectory sampled every `dt` from `t0`, with room reserved for `rows` samples.
    pub fn new(t0: f64, dt: f64, rows: usize) -> Self {
        Trajectory {
            grid: Grid { t0, dt, next: 0 },
            piece: (t0, t0),
            last_event: t0,
            // Reserve what the run will need, but never more than a bounded amount up front.
            samples: Vec::with_capacity(rows.min(1 << 16)),
        }
    }

    /// The samples, in time order.
    pub fn into_samples(self) -> Vec<Sample> {
        self.samples
    }

    /// The samples recorded since the last call, in time order (for streaming).
    pub fn take_samples(&mut self) -> std::vec::Drain<'_, Sample> {
        self.samples.drain(..)
    }

    fn push(&mut self, model: &EvModel, kind: SampleKind, t: f64, y: &[f64]) {
        // Built in the push: a sample is a few hundred bytes, copied once.
        let mut state = StateVec::from_slice(y);
        model.fill_charge_books(&mut state);
        self.samples.push(Sample {
            kind,
            state,
            out: model.outputs(t, y),
        });
    }

    /// Grid samples in `(last, t_hi]`, skipping those within a hair of `avoid`.
    fn grid_until(
        &mut self,
        step: &StepView<'_, EvModel>,
        avoid: [f64; 3],
    ) -> Result<(), SolverError> {
        let mut buf = StateVec::zeros(step.system.total_dim());
        loop {
            let g = self.grid.time();
            if g > step.t {
                return Ok(());
            }
            self.grid.next += 1;
            if avoid.iter().any(|&a| self.grid.near(g, a)) {
                continue;
            }
            if g == step.t {
                buf.copy_from_slice(step.y());
            } else {
                step.dense.dense(g, 0, &mut buf)?;
            }
            self.push(step.system, SampleKind::Grid, g, &buf);
        }
    }
}

impl Observer<EvModel> for Trajectory {
    fn piece_start(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        let seg = at.system.segment();
        self.piece = (seg.t0, seg.t1);
        self.last_event = seg.t0;
        self.push(at.system, SampleKind::Boundary, at.t, at.y);
        // Grid points up to the boundary were sampled in the previous piece, but for one
        // within a hair of the boundary, which the boundary's own sample stands for.
        while self.grid.time() <= at.t {
            self.grid.next += 1;
        }
        Ok(())
    }

    fn step(&mut self, step: &StepView<'_, EvModel>) -> Result<(), SolverError> {
        let third = if step.cut_by_event {
            step.t
        } else {
            self.last_event
        };
        self.grid_until(step, [self.piece.0, self.piece.1, third])
    }

    fn events(&mut self, at: &EventView<'_, EvModel>) -> Result<(), SolverError> {
        self.push(at.system, SampleKind::Event, at.t, at.y);
        self.last_event = at.t;
        Ok(())
    }

    fn piece_end(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        self.push(at.system, SampleKind::Boundary, at.t, at.y);
        Ok(())
    }

    fn failed(&mut self, at: &PointView<'_, EvModel>, _error: &SolverError) {
        self.push(at.system, SampleKind::Failure, at.t, at.y);
    }
}
