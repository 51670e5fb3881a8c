//! Hybrid systems: continuous dynamics with discrete modes that the system owns.
//!
//! The horizon is split at fixed times (the [`HybridSystem::schedule`]: breakpoints of an
//! input, say); on each piece the system freezes its modes ([`HybridSystem::enter_piece`])
//! and says which root functions are active (its [`OdeSystem::num_roots`] and
//! [`HybridSystem::root_directions`] may change with the mode). When a root function
//! crosses zero the driver hands the located crossings to [`HybridSystem::on_events`]; the
//! system may switch modes and change the state, and answers what the driver does next.
//! The driver (`super::driver`) never reaches into the system's modes.

use super::OdeSystem;
use super::events::Event;
use super::system::Direction;

/// What the driver does after a system handled located events.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EventAction {
    /// The right-hand side (or its derivative) is discontinuous there: restart the
    /// integration at the event, from the state the system left.
    Restart,
    /// Nothing changes for the integration: go on with the current step.
    Continue,
    /// End the run here (a terminal event).
    Stop,
}

/// An [`OdeSystem`] with discrete modes, integrated piece by piece by the driver.
pub trait HybridSystem: OdeSystem {
    /// The fixed piece boundaries, increasing: the horizon's start first, its end last. The
    /// driver stops exactly at each and restarts there.
    fn schedule(&self) -> &[f64];

    /// Enter piece `k` (from `schedule()[k]` to `schedule()[k + 1]`) with `y` (states, then
    /// quadratures): freeze the modes the piece implies.
    fn enter_piece(&mut self, k: usize, y: &[f64]);

    /// The direction filter of each active root function (length [`OdeSystem::num_roots`]);
    /// by default both directions count.
    fn root_directions(&self) -> Vec<Direction> {
        vec![Direction::Either; self.num_roots()]
    }

    /// Root functions crossed zero at `t` (all `events` are at `t` within the locator's
    /// tolerance), with `y` there: the states followed by the quadratures. Switch modes, change `y` if the physics jumps, and
    /// say what the driver does next. By default every crossing is a kink of the right-hand
    /// side: restart there.
    fn on_events(&mut self, t: f64, y: &mut [f64], events: &[Event]) -> EventAction {
        let _ = (t, y, events);
        EventAction::Restart
    }

    /// Whether handling these crossings (in the current mode, before
    /// [`HybridSystem::on_events`]) can restart the integration or end the run: such events
    /// count against the driver's event and chattering budgets ([`super::budget`]). Crossings
    /// the system only books (`on_events` answers [`EventAction::Continue`]) restart nothing
    /// and count against neither. By default every crossing counts.
    fn restarts_at(&self, events: &[Event]) -> bool {
        let _ = events;
        true
    }
}
