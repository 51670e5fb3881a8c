//! The model's discrete side: the drive's segments are the pieces of the schedule, each
//! freezing the stick's modes (docs/MODEL.md, "Discrete modes are frozen per segment"); inside a
//! segment the elements add modes of their own — the controller at or below its current
//! limits, the wheel sliding or stuck — and the active root functions are a list the model
//! rebuilds whenever a mode changes (on entering a piece and at every event), each with its
//! direction and its meaning for the event log. Every crossing restarts the integration but
//! the battery current's: where `i_b` changes sign only the charge books switch branch
//! ([`ChargeBooks`]), and the integration goes on.
//!
//! | root function | active | crossing | logged as |
//! |---|---|---|---|
//! | ω_w/δ ∓ 1 | brakes applied, saturated law | either way | `band-entry` / `band-exit` |
//! | v/δ_v ∓ 1 | road load, saturated rolling | either way | `rolling-band-entry` / `-exit` |
//! | i_u − I | connected, below the traction limit / at it | rising / falling | `current-limit-entry` / `-exit` |
//! | i_u + I_r | connected, below the regenerative limit / at it | falling / rising | `current-limit-entry` / `-exit` |
//! | ω_w | stick–slip, sliding forward / backward | falling / rising | `wheel-stuck` or `wheel-reversed` |
//! | T_drive ∓ T_dry | stick–slip, stuck | rising / falling | `wheel-released` |
//! | i_b | battery connected | falling / rising | `regeneration-start` / `-end` (no restart) |

use serde::Serialize;

use super::brakes::{BrakeFriction, Sense, WheelMode};
use super::limits::LimitMode;
use super::{Boundary, EvModel, MOMENTUM, NET_CHARGE};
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
    /// v enters the rolling sign's band |v| < δ_v.
    RollingBandEntry,
    /// v leaves the rolling band.
    RollingBandExit,
    /// The armature current reaches a limit (edge +1: traction, −1: regeneration).
    CurrentLimitEntry,
    /// The unconstrained current falls back inside the limits.
    CurrentLimitExit,
    /// ω_w reaches 0 and the static test holds: the wheel sticks.
    WheelStuck,
    /// ω_w reaches 0 and the static test fails: the wheel slides on the other way.
    WheelReversed,
    /// The static test fails while stuck: the wheel slides (edge +1 forward, −1 backward).
    WheelReleased,
    /// The battery current falls through 0: the battery starts charging.
    RegenerationStart,
    /// The battery current rises through 0: the battery stops charging.
    RegenerationEnd,
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EventKind::Breakpoint => "breakpoint",
            EventKind::ZeroCrossing => "zero-crossing",
            EventKind::BandEntry => "band-entry",
            EventKind::BandExit => "band-exit",
            EventKind::RollingBandEntry => "rolling-band-entry",
            EventKind::RollingBandExit => "rolling-band-exit",
            EventKind::CurrentLimitEntry => "current-limit-entry",
            EventKind::CurrentLimitExit => "current-limit-exit",
            EventKind::WheelStuck => "wheel-stuck",
            EventKind::WheelReversed => "wheel-reversed",
            EventKind::WheelReleased => "wheel-released",
            EventKind::RegenerationStart => "regeneration-start",
            EventKind::RegenerationEnd => "regeneration-end",
        })
    }
}

/// An edge of a band, a side of the current limit or a sense of sliding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BandEdge {
    /// ω_w = +δ (v = +δ_v; the traction limit; forward).
    Upper,
    /// ω_w = −δ (v = −δ_v; the regenerative limit; backward).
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

    fn of(sense: Sense) -> Self {
        match sense {
            Sense::Forward => BandEdge::Upper,
            Sense::Backward => BandEdge::Lower,
        }
    }
}

/// What a root function measures (docs/MODEL.md §7.4, §8.4–8.7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RootKind {
    /// ω_w/δ − 1.
    BrakeUpper,
    /// ω_w/δ + 1.
    BrakeLower,
    /// v/δ_v − 1.
    RollingUpper,
    /// v/δ_v + 1.
    RollingLower,
    /// i_u − current_limit.
    CurrentTraction,
    /// i_u + regen_current_limit.
    CurrentRegen,
    /// ω_w.
    WheelStop,
    /// T_drive − T_dry.
    ReleaseForward,
    /// T_drive + T_dry.
    ReleaseBackward,
    /// The battery current i_b (the armature current i without elements).
    BatteryCurrent,
}

/// Charge drawn `∫ max(i_b, 0) dt` and regenerated `∫ max(−i_b, 0) dt`, summed exactly run by
/// run: between two crossings of `i_b = 0` the current has one sign, so each run adds the
/// change of the net charge `Q = q1 − q10` (a state, `∫ i_b dt`) to one book. The books are
/// closed at every crossing (located as an event, with `Q` from the integrator's dense
/// output), at every other event and at every piece boundary; in between, the open run is
/// `Q(t) − Q(mark)`. So the books converge like the net charge does, and
/// `drawn − regenerated = Q` to rounding, with no quadrature of the kinked `max(±i_b, 0)`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ChargeBooks {
    /// Charge drawn up to the mark, C.
    pub drawn: f64,
    /// Charge regenerated up to the mark, C.
    pub regenerated: f64,
    /// The net charge at the mark (the latest close), C.
    pub mark: f64,
}

impl ChargeBooks {
    /// Books that start at these values, with the net charge `net`.
    pub fn starting(net: f64, drawn: f64, regenerated: f64) -> Self {
        ChargeBooks {
            drawn,
            regenerated,
            mark: net,
        }
    }

    /// Charge drawn and regenerated where the net charge is `net`, inside the open run.
    pub fn at(&self, net: f64) -> (f64, f64) {
        let run = net - self.mark;
        (
            self.drawn + run.max(0.0),
            self.regenerated + (-run).max(0.0),
        )
    }

    /// Close the open run where the net charge is `net` (a crossing, an event, a boundary).
    pub fn close(&mut self, net: f64) {
        let (drawn, regenerated) = self.at(net);
        *self = ChargeBooks::starting(net, drawn, regenerated);
    }
}

/// An active root function and the crossings that count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Root {
    pub kind: RootKind,
    pub direction: Direction,
}

impl EvModel {
    /// The active root functions, in order.
    pub fn active_roots(&self) -> impl Iterator<Item = (RootKind, Direction)> + '_ {
        self.roots.iter().map(|r| (r.kind, r.direction))
    }

    /// What a crossing of the current mode's root functions means, with `y` at the crossing
    /// (the static test at a wheel stop needs the state). Band events give the edge; limit
    /// events the side; wheel reversals and releases the new sense of sliding.
    pub fn classify(&self, t: f64, y: &[f64], event: &Event) -> (EventKind, Option<BandEdge>) {
        let Some(root) = self.roots.get(event.index) else {
            return (EventKind::BandEntry, None);
        };
        let rising = event.direction == Direction::Increasing;
        match root.kind {
            RootKind::BrakeUpper => (band(!rising, false), Some(BandEdge::Upper)),
            RootKind::BrakeLower => (band(rising, false), Some(BandEdge::Lower)),
            RootKind::RollingUpper => (band(!rising, true), Some(BandEdge::Upper)),
            RootKind::RollingLower => (band(rising, true), Some(BandEdge::Lower)),
            RootKind::CurrentTraction | RootKind::CurrentRegen => {
                let edge = if root.kind == RootKind::CurrentTraction {
                    BandEdge::Upper
                } else {
                    BandEdge::Lower
                };
                let kind = if self.limit == LimitMode::Linear {
                    EventKind::CurrentLimitEntry
                } else {
                    EventKind::CurrentLimitExit
                };
                (kind, Some(edge))
            }
            RootKind::WheelStop => match self.after_wheel_stop(t, y) {
                WheelMode::Sliding(sense) => (EventKind::WheelReversed, Some(BandEdge::of(sense))),
                _ => (EventKind::WheelStuck, None),
            },
            RootKind::ReleaseForward => (EventKind::WheelReleased, Some(BandEdge::Upper)),
            RootKind::ReleaseBackward => (EventKind::WheelReleased, Some(BandEdge::Lower)),
            RootKind::BatteryCurrent if rising => (EventKind::RegenerationEnd, None),
            RootKind::BatteryCurrent => (EventKind::RegenerationStart, None),
        }
    }

    /// Charge drawn and regenerated at a point of the current piece with the state `y`
    /// (states, then quadratures): the books closed so far and the open run
    /// ([`ChargeBooks`]).
    pub fn charge_books(&self, y: &[f64]) -> (f64, f64) {
        self.books.at(y[NET_CHARGE])
    }

    /// Write the charge books at `y` into its drawn and regenerated entries. The integrator's
    /// own values there are plain quadratures of `max(±i_b, 0)`, which converge no faster
    /// than the kinks allow; every sample and every output of a simulation is filled this way.
    pub fn fill_charge_books(&self, y: &mut [f64]) {
        let (drawn, regenerated) = self.charge_books(y);
        let l = &self.layout;
        if y.len() > l.regenerated {
            y[l.drawn] = drawn;
            y[l.regenerated] = regenerated;
        }
    }

    /// Whether every crossing of `events` is of the battery current (which restarts nothing).
    fn only_current_crossings(&self, events: &[Event]) -> bool {
        events.iter().all(|e| {
            self.roots
                .get(e.index)
                .is_some_and(|r| r.kind == RootKind::BatteryCurrent)
        })
    }

    /// What starts segment `k`: a breakpoint of the profile or a zero crossing of θ.
    pub fn segment_start_kind(&self, k: usize) -> EventKind {
        match self.segments[k].starts_at {
            Boundary::ZeroCrossing => EventKind::ZeroCrossing,
            Boundary::Breakpoint => EventKind::Breakpoint,
        }
    }

    /// The wheel's mode after ω_w reaches 0 at `(t, y)`: stuck if |T_drive| ≤ T_dry, else
    /// sliding the way T_drive pushes.
    fn after_wheel_stop(&self, t: f64, y: &[f64]) -> WheelMode {
        match self.x_point_in(t, y, WheelMode::Stuck) {
            Ok(pt) if pt.t_drive.abs() > self.dry_torque() => {
                WheelMode::Sliding(Sense::of(pt.t_drive))
            }
            _ => WheelMode::Stuck,
        }
    }

    /// Decide the elements' modes from the state at the start of a piece: the controller's
    /// from the unconstrained current, the wheel's from the sign of p11 — or, at rest, from
    /// the static test — and rebuild the root list.
    pub(super) fn decide_modes(&mut self, t: f64, y: &[f64]) {
        self.limit = LimitMode::Linear;
        self.wheel = WheelMode::Free;
        if self.ext.stick_slip && self.dry_torque() > 0.0 {
            self.wheel = match y[MOMENTUM] {
                p if p > 0.0 => WheelMode::Sliding(Sense::Forward),
                p if p < 0.0 => WheelMode::Sliding(Sense::Backward),
                _ => WheelMode::Stuck,
            };
        }
        if self.mode.battery_connected
            && self.limits_current()
            && let Ok(pt) = self.x_point(t, y)
        {
            if self.ext.limit_traction.is_some_and(|i| pt.i_u >= i) {
                self.limit = LimitMode::Traction;
            } else if self.ext.limit_regen.is_some_and(|i| pt.i_u <= -i) {
                self.limit = LimitMode::Regen;
            }
        }
        if self.wheel == WheelMode::Stuck {
            self.wheel = self.after_wheel_stop(t, y);
        }
        self.rebuild_roots();
    }

    /// The root functions the current modes make active.
    pub(super) fn rebuild_roots(&mut self) {
        use Direction::{Decreasing, Either, Increasing};
        let push = |roots: &mut Vec<Root>, kind, direction| roots.push(Root { kind, direction });
        let roots = &mut self.roots;
        roots.clear();
        let saturated = self.elements.brake_friction == BrakeFriction::Saturated;
        if self.mode.brakes_applied && saturated {
            push(roots, RootKind::BrakeUpper, Either);
            push(roots, RootKind::BrakeLower, Either);
        }
        if self.elements.road_load.is_some() && saturated {
            push(roots, RootKind::RollingUpper, Either);
            push(roots, RootKind::RollingLower, Either);
        }
        if self.mode.battery_connected {
            match self.limit {
                LimitMode::Linear => {
                    if self.ext.limit_traction.is_some() {
                        push(roots, RootKind::CurrentTraction, Increasing);
                    }
                    if self.ext.limit_regen.is_some() {
                        push(roots, RootKind::CurrentRegen, Decreasing);
                    }
                }
                LimitMode::Traction => push(roots, RootKind::CurrentTraction, Decreasing),
                LimitMode::Regen => push(roots, RootKind::CurrentRegen, Increasing),
            }
        }
        match self.wheel {
            WheelMode::Free => {}
            WheelMode::Sliding(Sense::Forward) => push(roots, RootKind::WheelStop, Decreasing),
            WheelMode::Sliding(Sense::Backward) => push(roots, RootKind::WheelStop, Increasing),
            WheelMode::Stuck => {
                push(roots, RootKind::ReleaseForward, Increasing);
                push(roots, RootKind::ReleaseBackward, Decreasing);
            }
        }
        // Last, so the other functions keep their indices.
        if self.mode.battery_connected {
            push(roots, RootKind::BatteryCurrent, Either);
        }
    }
}

fn band(entering: bool, rolling: bool) -> EventKind {
    match (entering, rolling) {
        (true, false) => EventKind::BandEntry,
        (false, false) => EventKind::BandExit,
        (true, true) => EventKind::RollingBandEntry,
        (false, true) => EventKind::RollingBandExit,
    }
}

impl HybridSystem for EvModel {
    fn schedule(&self) -> &[f64] {
        &self.schedule
    }

    fn enter_piece(&mut self, k: usize, y: &[f64]) {
        if k == 0 {
            let l = &self.layout;
            self.books = ChargeBooks::starting(y[NET_CHARGE], y[l.drawn], y[l.regenerated]);
        } else {
            self.books.close(y[NET_CHARGE]);
        }
        let segment = self.segments[k];
        self.set_segment(&segment);
        self.decide_modes(segment.t0, y);
    }

    fn root_directions(&self) -> Vec<Direction> {
        self.roots.iter().map(|r| r.direction).collect()
    }

    /// Every event closes the charge books' run. A crossing of the battery current does
    /// nothing else: the integration goes on. Band edges change nothing but the smoothness of
    /// the right-hand side. A limit crossing switches the controller's mode; a wheel stop
    /// sets p11 to exactly 0 and sticks or reverses by the static test; a release starts
    /// sliding. Each of those is a restart.
    fn on_events(&mut self, t: f64, y: &mut [f64], events: &[Event]) -> EventAction {
        self.books.close(y[NET_CHARGE]);
        if self.only_current_crossings(events) {
            return EventAction::Continue;
        }
        let kinds: Vec<RootKind> = events
            .iter()
            .filter_map(|e| self.roots.get(e.index).map(|r| r.kind))
            .collect();
        // The controller first: the static test reads the armature current.
        for kind in &kinds {
            match (kind, self.limit) {
                (RootKind::CurrentTraction, LimitMode::Linear) => self.limit = LimitMode::Traction,
                (RootKind::CurrentRegen, LimitMode::Linear) => self.limit = LimitMode::Regen,
                (RootKind::CurrentTraction | RootKind::CurrentRegen, _) => {
                    self.limit = LimitMode::Linear
                }
                _ => {}
            }
        }
        for kind in &kinds {
            match kind {
                RootKind::WheelStop => {
                    y[MOMENTUM] = 0.0;
                    self.wheel = self.after_wheel_stop(t, y);
                }
                RootKind::ReleaseForward => self.wheel = WheelMode::Sliding(Sense::Forward),
                RootKind::ReleaseBackward => self.wheel = WheelMode::Sliding(Sense::Backward),
                _ => {}
            }
        }
        self.rebuild_roots();
        EventAction::Restart
    }

    fn restarts_at(&self, events: &[Event]) -> bool {
        !self.only_current_crossings(events)
    }
}
