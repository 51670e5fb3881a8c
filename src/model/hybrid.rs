//! The model's discrete side: the drive's segments are the pieces of the schedule, each
//! freezing the modes (MODEL.md, "Discrete modes are frozen per segment"); the brake's
//! saturation edges are the root functions of the braking mode, and each crossing restarts
//! the integration, since the right-hand side's derivative jumps there.

use serde::Serialize;

use super::{Boundary, EvModel};
use crate::ode::events::Event;
use crate::ode::{Direction, EventAction, HybridSystem};

/// What an entry of the event log is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EventKind {
    /// A breakpoint of the stick profile (the horizon's ends included).
    Breakpoint,
    /// θ crosses zero inside a profile interval.
    ZeroCrossing,
    /// ω_w enters the brake's saturation band |ω_w| < δ.
    BandEntry,
    /// ω_w leaves the saturation band.
    BandExit,
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EventKind::Breakpoint => "breakpoint",
            EventKind::ZeroCrossing => "zero-crossing",
            EventKind::BandEntry => "band-entry",
            EventKind::BandExit => "band-exit",
        })
    }
}

/// An edge of the brake's saturation band.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BandEdge {
    /// ω_w = +δ.
    Upper,
    /// ω_w = −δ.
    Lower,
}

impl BandEdge {
    /// `+1` for the upper edge, `−1` for the lower (the sign of δ at the edge).
    pub fn sign(self) -> i8 {
        match self {
            BandEdge::Upper => 1,
            BandEdge::Lower => -1,
        }
    }
}

impl EvModel {
    /// What a crossing of the current mode's root functions means: root 0 is the upper edge
    /// ω_w/δ − 1, root 1 the lower edge ω_w/δ + 1.
    pub fn classify(&self, event: &Event) -> (EventKind, BandEdge) {
        let (edge, entering) = match (event.index, event.direction) {
            (0, Direction::Decreasing) => (BandEdge::Upper, true),
            (0, _) => (BandEdge::Upper, false),
            (_, Direction::Increasing) => (BandEdge::Lower, true),
            (_, _) => (BandEdge::Lower, false),
        };
        let kind = if entering {
            EventKind::BandEntry
        } else {
            EventKind::BandExit
        };
        (kind, edge)
    }

    /// What starts segment `k`: a breakpoint of the profile or a zero crossing of θ.
    pub fn segment_start_kind(&self, k: usize) -> EventKind {
        match self.segments[k].starts_at {
            Boundary::ZeroCrossing => EventKind::ZeroCrossing,
            Boundary::Breakpoint => EventKind::Breakpoint,
        }
    }
}

impl HybridSystem for EvModel {
    fn schedule(&self) -> &[f64] {
        &self.schedule
    }

    fn enter_piece(&mut self, k: usize, _y: &[f64]) {
        let segment = self.segments[k];
        self.set_segment(&segment);
    }

    /// Both band edges count both ways (entries and exits).
    fn on_events(&mut self, _t: f64, _y: &mut [f64], _events: &[Event]) -> EventAction {
        EventAction::Restart
    }
}
