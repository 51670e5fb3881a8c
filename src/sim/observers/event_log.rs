//! The event log: segment boundaries (breakpoints and zero crossings of the stick), the
//! brake band's entries and exits, the elements' events (rolling band, current limit, wheel
//! stuck and released) and the end of the drive.

use crate::model::{EvModel, EventKind, StateVec};
use crate::ode::{EventView, Observer, PointView, SolverError};
use crate::sim::EventRecord;

/// Records every event of a run.
#[derive(Debug, Clone, Default)]
pub struct EventLog {
    events: Vec<EventRecord>,
}

impl EventLog {
    /// The events, in time order.
    pub fn into_events(self) -> Vec<EventRecord> {
        self.events
    }

    fn record(
        &mut self,
        model: &EvModel,
        kind: EventKind,
        edge: Option<crate::model::BandEdge>,
        t: f64,
        y: &[f64],
    ) {
        let mut state = StateVec::from_slice(y);
        model.fill_charge_books(&mut state);
        let out = model.outputs(t, &state);
        self.events.push(EventRecord {
            kind,
            t,
            edge,
            state,
            speed: out.speed,
            stick_angle: out.stick_angle,
        });
    }
}

impl Observer<EvModel> for EventLog {
    fn piece_start(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        let kind = at.system.segment_start_kind(at.piece);
        self.record(at.system, kind, None, at.t, at.y);
        Ok(())
    }

    fn events(&mut self, at: &EventView<'_, EvModel>) -> Result<(), SolverError> {
        for e in at.events {
            let (kind, edge) = at.system.classify(e.t, at.y, e);
            self.record(at.system, kind, edge, e.t, at.y);
        }
        Ok(())
    }

    fn finish(&mut self, at: &PointView<'_, EvModel>) -> Result<(), SolverError> {
        self.record(at.system, EventKind::Breakpoint, None, at.t, at.y);
        Ok(())
    }
}
