//! The EV drive's integration work on any backend, without outputs: evsim's own driver
//! (`evsim::ode::driver::run`) over the model with its quadratures as states, and one
//! observer that counts the band events. Shared by tests and benches that construct a
//! backend themselves (fixed-size or heap storage, a specific configuration).

#![allow(dead_code)]

use evsim::model::{EvModel, N_STATES};
use evsim::ode::driver;
use evsim::ode::{Counted, DriverOptions, EventView, Integrator, Observer, SolverError, Stats};
use evsim::scenario::Scenario;

/// The final state, the summed counters and the number of band events.
pub struct Driven {
    pub y: [f64; N_STATES],
    pub stats: Stats,
    pub events: usize,
}

/// The system a backend integrates (the model, quadratures as states), the drive's segments
/// and the initial state.
pub fn setup(
    scenario: &Scenario,
) -> (
    Counted<EvModel>,
    Vec<evsim::model::Segment>,
    [f64; N_STATES],
) {
    let profile = scenario.drive_profile();
    let (_, t_end) = scenario.horizon();
    let model =
        EvModel::with_horizon(scenario.params.clone(), scenario.variants, profile, t_end).unwrap();
    let segments = model.segments().to_vec();
    let y0 = model.initial_state().try_into().expect("the base layout");
    (Counted::with_quadratures_as_states(model), segments, y0)
}

#[derive(Default)]
struct EventCount(usize);

impl Observer<EvModel> for EventCount {
    fn events(&mut self, at: &EventView<'_, EvModel>) -> Result<(), SolverError> {
        self.0 += at.events.len();
        Ok(())
    }
}

/// Drive `integ` (created at the drive's start) over every segment.
pub fn drive<I: Integrator<Problem = Counted<EvModel>>>(
    integ: &mut I,
    _segments: &[evsim::model::Segment],
) -> Result<Driven, SolverError> {
    let mut stats = Stats::default();
    let mut count = EventCount::default();
    driver::run(
        integ,
        &DriverOptions::default(),
        &mut [&mut count],
        &mut stats,
    )?;
    let mut y = [0.0; N_STATES];
    y.copy_from_slice(integ.y());
    Ok(Driven {
        y,
        stats,
        events: count.0,
    })
}
