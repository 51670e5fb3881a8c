//! The forward sensitivities of a run's results: at the end of the run, at the top speed, and
//! on the output grid for the speed and the battery charge. It reads the sensitivities the
//! backend hands every view ([`crate::ode::SensitivityOutput`]) and finds the top speed with
//! the same [`Peaks`] the simulation uses.
//!
//! The charge books' sensitivities follow the books ([`crate::model::ChargeBooks`]): a run
//! between two crossings of `i = 0` adds `Q(t₂) − Q(t₁)` to one book, and since `i = 0` at a
//! crossing, `d/dp Q(t*(p)) = s_Q(t*)`: the run adds `s_Q(t₂) − s_Q(t₁)` to that book's
//! sensitivity. At the other events and the boundaries, where the books are closed too, both
//! neighbouring runs have the same sign and the terms of the moving event time cancel.

use crate::model::{DRAWN, EvModel, N_STATES, NET_CHARGE, REGENERATED};
use crate::ode::{EventView, Observer, PointView, SensitivityOutput, SolverError, StepView};

use super::{Peak, Peaks};

/// The speed and the battery charge, and their sensitivities, at one time of the grid.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SensitivityHistory {
    /// Time, s.
    pub t: f64,
    /// Speed, m/s.
    pub speed: f64,
    /// Battery charge q_batt, C.
    pub battery_charge: f64,
    /// ∂speed/∂p_j, one per parameter chosen.
    pub speed_sensitivities: Vec<f64>,
    /// ∂q_batt/∂p_j, one per parameter chosen.
    pub battery_charge_sensitivities: Vec<f64>,
}

/// The charge books' sensitivities to one parameter, closed at the latest mark.
#[derive(Debug, Clone, Copy, Default)]
struct BookSensitivities {
    drawn: f64,
    regenerated: f64,
    /// The net charge and its sensitivity at the mark.
    mark: (f64, f64),
}

impl BookSensitivities {
    /// The books' sensitivities where the net charge is `q` with sensitivity `s`: the run's
    /// change of `s_Q` goes to the book the run's change of `Q` goes to.
    fn at(&self, q: f64, s: f64) -> (f64, f64) {
        let (run, ds) = (q - self.mark.0, s - self.mark.1);
        if run > 0.0 {
            (self.drawn + ds, self.regenerated)
        } else if run < 0.0 {
            (self.drawn, self.regenerated - ds)
        } else {
            (self.drawn, self.regenerated)
        }
    }

    fn close(&mut self, q: f64, s: f64) {
        (self.drawn, self.regenerated) = self.at(q, s);
        self.mark = (q, s);
    }
}

/// Records a run's sensitivities.
#[derive(Debug, Clone)]
pub struct SensitivityRecorder {
    peaks: Peaks,
    /// The model's parameter index of each row.
    parameters: Vec<usize>,
    /// One row of sensitivities per parameter, `width` values each.
    width: usize,
    rows: Vec<f64>,
    y: Vec<f64>,
    /// ∂(top speed)/∂p_j: the speed's sensitivity where the top speed was found.
    top_speed: Vec<f64>,
    /// Where the run ended: time, state and quadratures, sensitivities.
    end: Option<(f64, Vec<f64>, Vec<f64>)>,
    /// The output grid `t0 + k·dt`.
    grid: (f64, f64, u64),
    history: Vec<SensitivityHistory>,
    /// The charge books' sensitivities, one per parameter.
    books: Vec<BookSensitivities>,
}

impl SensitivityRecorder {
    /// A recorder for the parameters `parameters` (model indices) of a model with `width`
    /// states and quadratures, sampling the grid `t0 + k·dt`.
    pub fn new(parameters: Vec<usize>, width: usize, t0: f64, dt: f64) -> Self {
        let ns = parameters.len();
        SensitivityRecorder {
            peaks: Peaks::default(),
            parameters,
            width,
            rows: vec![0.0; ns * width],
            y: vec![0.0; width],
            top_speed: vec![0.0; ns],
            end: None,
            grid: (t0, dt, 0),
            history: Vec::new(),
            books: vec![BookSensitivities::default(); ns],
        }
    }

    /// Close the books' sensitivities at `(t, y)`; with `start`, open them there instead
    /// (from the integrated values).
    fn close_books(
        &mut self,
        t: f64,
        y: &[f64],
        sens: Option<&dyn SensitivityOutput>,
        start: bool,
    ) -> Result<(), SolverError> {
        Self::sensitivities(sens)?.sensitivities(t, &mut self.rows)?;
        for (k, b) in self.books.iter_mut().enumerate() {
            let row = &self.rows[k * self.width..(k + 1) * self.width];
            if start {
                *b = BookSensitivities {
                    drawn: row[DRAWN],
                    regenerated: row[REGENERATED],
                    mark: (y[NET_CHARGE], row[NET_CHARGE]),
                };
            } else {
                b.close(y[NET_CHARGE], row[NET_CHARGE]);
            }
        }
        Ok(())
    }

    /// The top speed and when it was reached.
    pub fn top_speed(&self) -> Peak {
        self.peaks.top_speed
    }

    /// ∂(top speed)/∂p_j, one per parameter.
    pub fn top_speed_sensitivities(&self) -> &[f64] {
        &self.top_speed
    }

    /// Where the run ended: time, state and quadratures, and the sensitivities there (one
    /// row per parameter), the charge books and their sensitivities summed run by run;
    /// `None` before the end.
    pub fn end(&self) -> Option<(f64, &[f64], &[f64])> {
        self.end
            .as_ref()
            .map(|(t, y, s)| (*t, y.as_slice(), s.as_slice()))
    }

    /// The speed and battery charge and their sensitivities on the output grid.
    pub fn into_history(self) -> Vec<SensitivityHistory> {
        self.history
    }

    fn sensitivities(
        sens: Option<&dyn SensitivityOutput>,
    ) -> Result<&dyn SensitivityOutput, SolverError> {
        sens.ok_or_else(|| {
            SolverError::invalid(
                "sensitivities",
                "none",
                "the backend integrates no sensitivities",
            )
        })
    }

    /// After the peak tracker saw a point or step: if the top speed moved, its sensitivity
    /// where it is now (inside the step just seen, or at the point).
    fn follow_top_speed(
        &mut self,
        before: Peak,
        sens: Option<&dyn SensitivityOutput>,
        model: &EvModel,
    ) -> Result<(), SolverError> {
        let top = self.peaks.top_speed;
        if top == before {
            return Ok(());
        }
        Self::sensitivities(sens)?.sensitivities(top.t, &mut self.rows)?;
        for (k, &j) in self.parameters.iter().enumerate() {
            let row = &self.rows[k * self.width..(k + 1) * self.width];
            self.top_speed[k] = model.speed_sensitivity(top.value, row, j);
        }
        Ok(())
    }

    /// A grid sample at `t` with the state `y` there.
    fn sample(
        &mut self,
        t: f64,
        model: &EvModel,
        sens: &dyn SensitivityOutput,
    ) -> Result<(), SolverError> {
        sens.sensitivities(t, &mut self.rows)?;
        let mut state = [0.0; N_STATES];
        state.copy_from_slice(&self.y[..N_STATES]);
        let out = model.outputs(t, &state);
        let (mut dv, mut dq) = (Vec::new(), Vec::new());
        for (k, &j) in self.parameters.iter().enumerate() {
            let row = &self.rows[k * self.width..(k + 1) * self.width];
            dv.push(model.speed_sensitivity(out.speed, row, j));
            dq.push(model.battery_charge_sensitivity(row, j));
        }
        self.history.push(SensitivityHistory {
            t,
            speed: out.speed,
            battery_charge: out.battery_charge,
            speed_sensitivities: dv,
            battery_charge_sensitivities: dq,
        });
        Ok(())
    }

    fn grid_time(&self) -> f64 {
        let (t0, dt, k) = self.grid;
        t0 + dt * k as f64
    }
}

impl Observer<EvModel> for SensitivityRecorder {
    fn wants_derivative(&self) -> bool {
        self.peaks.wants_derivative()
    }

    fn piece_start(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        if at.piece == 0 {
            self.close_books(at.t, at.y, at.sensitivities, true)?;
        }
        let before = self.peaks.top_speed;
        self.peaks.piece_start(at)?;
        self.follow_top_speed(before, at.sensitivities, at.system)?;
        if self.grid.2 == 0 && self.grid_time() == at.t {
            self.grid.2 = 1;
            self.y.copy_from_slice(at.y);
            self.sample(at.t, at.system, Self::sensitivities(at.sensitivities)?)?;
        }
        Ok(())
    }

    fn step(&mut self, step: &StepView<'_, EvModel>) -> Result<(), SolverError> {
        let before = self.peaks.top_speed;
        self.peaks.step(step)?;
        self.follow_top_speed(before, step.sensitivities, step.system)?;
        let sens = Self::sensitivities(step.sensitivities)?;
        loop {
            let g = self.grid_time();
            if g > step.t {
                return Ok(());
            }
            self.grid.2 += 1;
            if g < step.t_start {
                continue; // before the run's start
            }
            if g == step.t {
                self.y.copy_from_slice(step.y());
            } else {
                step.dense.dense(g, 0, &mut self.y)?;
            }
            self.sample(g, step.system, sens)?;
        }
    }

    fn events(&mut self, at: &EventView<'_, EvModel>) -> Result<(), SolverError> {
        self.close_books(at.t, at.y, at.sensitivities, false)?;
        let before = self.peaks.top_speed;
        self.peaks.events(at)?;
        self.follow_top_speed(before, at.sensitivities, at.system)
    }

    fn restart(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        Observer::restart(&mut self.peaks, at)
    }

    fn piece_end(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        self.close_books(at.t, at.y, at.sensitivities, false)?;
        let before = self.peaks.top_speed;
        self.peaks.piece_end(at)?;
        self.follow_top_speed(before, at.sensitivities, at.system)
    }

    fn finish(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        Self::sensitivities(at.sensitivities)?.sensitivities(at.t, &mut self.rows)?;
        let mut y = at.y.to_vec();
        at.system.fill_charge_books(&mut y);
        for (k, b) in self.books.iter().enumerate() {
            let row = &mut self.rows[k * self.width..(k + 1) * self.width];
            (row[DRAWN], row[REGENERATED]) = b.at(y[NET_CHARGE], row[NET_CHARGE]);
        }
        self.end = Some((at.t, y, self.rows.clone()));
        Ok(())
    }
}
