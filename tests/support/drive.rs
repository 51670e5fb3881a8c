//! The EV drive's integration work on any backend, without outputs: segment by segment with
//! the modes frozen, a stop time at every segment end, the brake's saturation edges located
//! as events inside brake segments and the integration restarted at each (what `sim::drive`
//! does, minus samples, the grid and the top-speed search). Shared by tests and benches.

#![allow(dead_code)]

use evsim::model::{EvModel, N_STATES};
use evsim::ode::events::{EventLocator, EventOptions};
use evsim::ode::{Direction, Integrator, SolverError, Stats, StepOutcome};
use evsim::scenario::Scenario;

/// The final state, the summed counters and the number of band events.
pub struct Driven {
    pub y: [f64; N_STATES],
    pub stats: Stats,
    pub events: usize,
}

/// The model on the scenario's first segment, its segments and its initial state.
pub fn setup(scenario: &Scenario) -> (EvModel, Vec<evsim::model::Segment>, [f64; N_STATES]) {
    let profile = scenario.drive_profile().unwrap();
    let (_, t_end) = scenario.horizon().unwrap();
    let segments = profile.segments(t_end);
    let mut model = EvModel::new(scenario.params.clone(), scenario.variants, &profile).unwrap();
    model.set_segment(&segments[0]);
    let y0 = model.initial_state();
    (model, segments, y0)
}

/// Drive `integ` (created at the first segment's start) over every segment.
pub fn drive<I: Integrator<Problem = EvModel>>(
    integ: &mut I,
    segments: &[evsim::model::Segment],
) -> Result<Driven, SolverError> {
    let mut stats = Stats::default();
    let mut y = [0.0; N_STATES];
    y.copy_from_slice(integ.y());
    let mut locator = EventLocator::new(vec![Direction::Either; 2], EventOptions::default());
    let mut events = 0;
    for (k, seg) in segments.iter().enumerate() {
        integ.problem_mut().set_segment(seg);
        if k > 0 {
            stats.accumulate(&integ.stats());
            integ.reinit(seg.t0, &y)?;
            stats.restarts += 1;
        }
        integ.set_stop_time(seg.t1)?;
        let brakes = integ.problem().mode().brakes_applied;
        if brakes {
            locator.start(integ)?;
        }
        loop {
            let outcome = integ.step()?;
            if brakes && let Some(found) = locator.next_event(integ)? {
                let te = found[0].t;
                events += found.len();
                if te < seg.t1 {
                    integ.dense(te, 0, &mut y)?;
                    stats.accumulate(&integ.stats());
                    integ.reinit(te, &y)?;
                    integ.set_stop_time(seg.t1)?;
                    locator.start(integ)?;
                    stats.restarts += 1;
                    continue;
                }
            }
            if outcome == StepOutcome::StopTime {
                break;
            }
        }
        y.copy_from_slice(integ.y());
    }
    stats.accumulate(&integ.stats());
    stats.root_evals += locator.evals();
    Ok(Driven { y, stats, events })
}
