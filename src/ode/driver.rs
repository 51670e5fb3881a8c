//! The driver: the one loop that integrates a [`HybridSystem`] over its schedule on any
//! [`Integrator`]. It is the only code that starts, restarts and reinitialises a backend and
//! adds up counters; the system owns its modes, observers produce the outputs.
//!
//! Per piece of the schedule: the system enters the piece (freezing its modes), the backend
//! restarts there and steps to the piece's end exactly; after each step the event locator
//! looks for crossings of the system's active root functions on the step's interpolant; at
//! a crossing the observers see the step up to it, the system handles it, and the backend
//! restarts there if the system asks; if it does not (a crossing the system only books),
//! the rest of the step is scanned on, and the observers see the step piece by piece.

use super::budget::Budget;
use super::counting::Counted;
use super::events::{EventLocator, EventOptions};
use super::hybrid::{EventAction, HybridSystem};
use super::observer::{EventView, Observer, PointView, StepView};
use super::{Integrator, OdeSystem, SolverError, Stats, StepOutcome};

/// Limits and tolerances of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct DriverOptions {
    /// Absolute time tolerance of located events, s.
    pub event_time_tol: f64,
    /// Most internal steps over the whole run (`None`: no limit).
    pub max_steps: Option<u64>,
    /// Most events (each a restart) over the whole run (`None`: no limit). Chattering
    /// (see [`super::budget`]) ends a run whatever this is.
    pub max_events: Option<u64>,
}

impl Default for DriverOptions {
    fn default() -> Self {
        DriverOptions {
            event_time_tol: 1e-12,
            max_steps: None,
            max_events: None,
        }
    }
}

/// The observers of one run.
pub type Observers<'a, S> = [&'a mut dyn Observer<S>];

/// Integrate `integ`'s system over its whole schedule, from the integrator's current state
/// (which must be at the schedule's start).
///
/// `stats` receives the counters of the whole run, also when it fails: the backend's own
/// (steps, error-test failures, Newton iterations, …) summed over every restart, and the
/// model evaluations from the [`Counted`] wrapper — which sees every evaluation, the
/// locator's and the observers' derivatives included.
pub fn run<I, S>(
    integ: &mut I,
    options: &DriverOptions,
    observers: &mut Observers<'_, S>,
    stats: &mut Stats,
) -> Result<(), SolverError>
where
    I: Integrator<Problem = Counted<S>>,
    S: HybridSystem,
{
    let mut driver = Driver {
        locator: EventLocator::new(
            Vec::new(),
            EventOptions {
                time_tol: options.event_time_tol,
                interior_checks: 0,
            },
        ),
        wants_f: observers.iter().any(|o| o.wants_derivative()),
        f: vec![0.0; integ.problem().dim()],
        y: integ.y().to_vec(),
        budget: Budget::new(options.max_steps, options.max_events),
        restarts: 0,
        piece: 0,
    };
    *stats = Stats::default();
    let result = driver.run(integ, observers, stats);
    if let Err(error) = &result {
        let at = PointView {
            piece: driver.piece,
            t: integ.t(),
            y: integ.y(),
            f: None,
            system: integ.problem().inner(),
            sensitivities: integ.sensitivity_output(),
        };
        for o in observers.iter_mut() {
            o.failed(&at, error);
        }
    }
    stats.accumulate(&integ.stats());
    stats.restarts = driver.restarts;
    let counts = integ.problem().counts();
    stats.rhs_evals = counts.rhs;
    stats.quadrature_evals = counts.quadratures;
    stats.jac_evals = counts.jacobian;
    stats.root_evals = counts.roots;
    result
}

struct Driver {
    locator: EventLocator,
    wants_f: bool,
    /// f at the latest step end or start, when an observer wants it.
    f: Vec<f64>,
    /// State at the latest piece boundary, event or step end.
    y: Vec<f64>,
    budget: Budget,
    restarts: u64,
    /// The piece being integrated.
    piece: usize,
}

impl Driver {
    fn run<I, S>(
        &mut self,
        integ: &mut I,
        observers: &mut Observers<'_, S>,
        stats: &mut Stats,
    ) -> Result<(), SolverError>
    where
        I: Integrator<Problem = Counted<S>>,
        S: HybridSystem,
    {
        let schedule = integ.problem().schedule().to_vec();
        if schedule.len() < 2 {
            return Err(SolverError::invalid(
                "schedule",
                schedule.len(),
                "needs a start and an end",
            ));
        }
        for k in 0..schedule.len() - 1 {
            let (t0, t1) = (schedule[k], schedule[k + 1]);
            self.piece = k;
            self.budget.new_segment();
            integ.problem_mut().enter_piece(k, &self.y);
            if k > 0 {
                self.restart(integ, t0, stats)?;
            }
            integ.set_stop_time(t1)?;
            self.start_locator(integ)?;
            self.fill_derivative(integ)?;
            let f = self.f();
            let at = PointView {
                piece: k,
                t: t0,
                y: &self.y,
                f,
                system: integ.problem().inner(),
                sensitivities: integ.sensitivity_output(),
            };
            for o in observers.iter_mut() {
                o.piece_start(&at)?;
            }
            if let Some(t_stop) = self.piece(integ, k, t1, observers, stats)? {
                let at = PointView {
                    piece: k,
                    t: t_stop,
                    y: &self.y,
                    f: None,
                    system: integ.problem().inner(),
                    sensitivities: integ.sensitivity_output(),
                };
                for o in observers.iter_mut() {
                    o.finish(&at)?;
                }
                return Ok(());
            }
            self.y.copy_from_slice(integ.y());
            let at = PointView {
                piece: k,
                t: t1,
                y: &self.y,
                f: None,
                system: integ.problem().inner(),
                sensitivities: integ.sensitivity_output(),
            };
            for o in observers.iter_mut() {
                o.piece_end(&at)?;
            }
        }
        let last = schedule.len() - 2;
        let at = PointView {
            piece: last,
            t: schedule[last + 1],
            y: &self.y,
            f: None,
            system: integ.problem().inner(),
            sensitivities: integ.sensitivity_output(),
        };
        for o in observers.iter_mut() {
            o.finish(&at)?;
        }
        Ok(())
    }

    /// Step through piece `k` to its end `t1`; `Some(t)` if the system stopped the run at `t`.
    fn piece<I, S>(
        &mut self,
        integ: &mut I,
        k: usize,
        t1: f64,
        observers: &mut Observers<'_, S>,
        stats: &mut Stats,
    ) -> Result<Option<f64>, SolverError>
    where
        I: Integrator<Problem = Counted<S>>,
        S: HybridSystem,
    {
        let t_end = *integ.problem().schedule().last().unwrap_or(&t1);
        'steps: loop {
            self.budget.step(integ.t(), t_end)?;
            let outcome = integ.step()?;
            self.budget.check_progress(integ.t(), t1)?;
            if self.budget.stiffness_check_due() {
                self.budget.check_stiffness(&integ.stats(), integ.t(), t1)?;
            }
            // Every crossing in the step, earliest first: after one the system lets the
            // step stand (`Continue`), the rest of the step is scanned on. The observers'
            // views partition the step: a view after a `Continue` starts at its event.
            let mut view_start = integ.last_step_start();
            while let Some(events) = self.locator.next_event(integ)? {
                let te = events[0].t;
                let restarts = integ.problem().inner().restarts_at(&events);
                if restarts {
                    for e in &events {
                        self.budget.event(e.t)?;
                    }
                }
                if te == integ.t() {
                    self.y.copy_from_slice(integ.y());
                } else {
                    integ.dense(te, 0, &mut self.y)?;
                }
                let n = integ.states().len();
                let step = StepView {
                    piece: k,
                    t_start: view_start,
                    t: te,
                    states: &self.y[..n],
                    at_event: Some(&self.y),
                    f: None,
                    system: integ.problem().inner(),
                    sensitivities: integ.sensitivity_output(),
                    dense: &*integ,
                    cut_by_event: true,
                };
                for o in observers.iter_mut() {
                    o.step(&step)?;
                }
                let at = EventView {
                    piece: k,
                    t: te,
                    y: &self.y,
                    events: &events,
                    system: integ.problem().inner(),
                    sensitivities: integ.sensitivity_output(),
                };
                for o in observers.iter_mut() {
                    o.events(&at)?;
                }
                let action = integ
                    .problem_mut()
                    .inner_mut()
                    .on_events(te, &mut self.y, &events);
                // `on_events` sees the states and the quadratures; it may change the states.
                match action {
                    EventAction::Stop => return Ok(Some(te)),
                    EventAction::Restart if te < t1 => {
                        self.restart(integ, te, stats)?;
                        integ.set_stop_time(t1)?;
                        self.start_locator(integ)?;
                        self.fill_derivative(integ)?;
                        let f = self.f();
                        let at = PointView {
                            piece: k,
                            t: te,
                            y: &self.y,
                            f,
                            system: integ.problem().inner(),
                            sensitivities: integ.sensitivity_output(),
                        };
                        for o in observers.iter_mut() {
                            o.restart(&at)?;
                        }
                        continue 'steps;
                    }
                    // At the piece's end the boundary restarts anyway; `Continue` goes on
                    // with the rest of the step.
                    EventAction::Restart | EventAction::Continue => view_start = te,
                }
            }
            self.fill_derivative(integ)?;
            let f = self.f();
            let step = StepView {
                piece: k,
                t_start: view_start,
                t: integ.t(),
                states: integ.states(),
                at_event: None,
                f,
                system: integ.problem().inner(),
                sensitivities: integ.sensitivity_output(),
                dense: &*integ,
                cut_by_event: false,
            };
            for o in observers.iter_mut() {
                o.step(&step)?;
            }
            if outcome == StepOutcome::StopTime {
                return Ok(None);
            }
        }
    }

    /// Restart the backend at `(t, self.y)`, keeping its counters so far.
    fn restart<I: Integrator>(
        &mut self,
        integ: &mut I,
        t: f64,
        stats: &mut Stats,
    ) -> Result<(), SolverError> {
        stats.accumulate(&integ.stats());
        integ.reinit(t, &self.y)?;
        self.restarts += 1;
        Ok(())
    }

    fn start_locator<I, S>(&mut self, integ: &mut I) -> Result<(), SolverError>
    where
        I: Integrator<Problem = Counted<S>>,
        S: HybridSystem,
    {
        let directions = integ.problem().root_directions();
        self.locator.reset(&directions);
        self.locator.start(integ)
    }

    /// f at the integrator's current point into `self.f`, if an observer wants it.
    fn fill_derivative<I: Integrator>(&mut self, integ: &mut I) -> Result<(), SolverError> {
        if self.wants_f {
            self.f.copy_from_slice(integ.derivative()?);
        }
        Ok(())
    }

    fn f(&self) -> Option<&[f64]> {
        self.wants_f.then_some(self.f.as_slice())
    }
}
