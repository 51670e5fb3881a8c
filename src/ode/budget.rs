//! Limits that end every run the driver makes, whatever the backend: a total step budget, a
//! total budget of events (each one a restart), chattering at an event's edge, and two
//! projections that fail a hopeless run early instead of at the end of its budget: for an
//! explicit method held back by stiffness, the steps it would still need at its stable step
//! size; for any backend, a step size that has collapsed (a tolerance the problem cannot
//! meet), when the recent mean step would need far more steps than are left.
//!
//! **Why 64 events in one piece mean chattering.** For the EV model (docs/MODEL.md), a brake
//! segment is autonomous and, inside and outside the saturation band, linear in (q1, p11)
//! with real eigenvalues (the discriminant is (A + k)² − 4Ac with c ≤ k): a sum of two real
//! exponentials meets a level at most twice, so a true trajectory crosses a band edge a
//! handful of times per segment. Dozens of crossings are the solver's own oscillation about
//! the edge (an explicit method whose step exceeds its stability bound inside the stiff
//! band): the run is failed, never reported as a success. The limit is per piece of the
//! schedule, so a long drive of many pieces is not penalised.

use crate::ode::{SolverError, Stats};

/// The default budget of events (restarts) per run.
pub const DEFAULT_MAX_EVENTS: u64 = 10_000;

/// Events within one piece of the schedule that count as chattering (see the module docs).
pub const CHATTER_EVENTS: u32 = 64;

/// Steps between two looks at the backend's stiffness test.
const STIFFNESS_CHECK_EVERY: u64 = 128;

/// Steps over which the mean step size is measured for the collapse test.
const COLLAPSE_WINDOW: u64 = 1000;

/// Consecutive windows whose projection must exceed the budget: steps shrink for a while at
/// a discontinuity or a transient (tens of steps) and grow again; over thousands they do not.
const COLLAPSE_STRIKES: u32 = 2;

/// A run that hit a limit other than the step budget (that one is
/// [`SolverError::TooManySteps`], as from the backends).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BudgetExceeded {
    /// More events than the budget allows.
    #[error("more than {max_events} events (each a restart) at t = {t}; raise --max-events")]
    Events {
        /// Time of the event over the budget.
        t: f64,
        /// The budget.
        max_events: u64,
    },
    /// The solution chatters across an event's edge.
    #[error(
        "chattering at t = {t}: {events} events since t = {since} in one segment; try --solver rodas or cvode, a tighter --rtol or a larger --delta"
    )]
    Chattering {
        /// Time of the last event.
        t: f64,
        /// Time of the first event of the piece.
        since: f64,
        /// Events in the piece.
        events: u32,
    },
    /// Stiffness holds an explicit method to steps too small to finish within the budget.
    #[error(
        "stiff at t = {t}: the explicit method's steps of {h:e} s need ~{needed:.1e} more to t = {until}, beyond the step budget ({max_steps}); use --solver rodas or cvode, or a larger --delta"
    )]
    Stiff {
        /// Time reached.
        t: f64,
        /// The step size the stiffness allows.
        h: f64,
        /// Steps still needed at that size.
        needed: f64,
        /// End of the segment.
        until: f64,
        /// The step budget.
        max_steps: u64,
    },
    /// The step size collapsed: the recent steps would need more than the budget.
    #[error(
        "step size collapsed at t = {t}: {window} steps averaged {h:e} s, ~{needed:.1e} more needed to t = {until}, beyond the step budget ({max_steps}); loosen --rtol, raise --atol or --delta"
    )]
    Collapsed {
        /// Time reached.
        t: f64,
        /// Mean step over the window.
        h: f64,
        /// Steps in the window.
        window: u64,
        /// Steps still needed at that size.
        needed: f64,
        /// End of the segment.
        until: f64,
        /// The step budget.
        max_steps: u64,
    },
}

impl BudgetExceeded {
    /// The time reached.
    pub fn time(&self) -> f64 {
        match self {
            BudgetExceeded::Events { t, .. }
            | BudgetExceeded::Chattering { t, .. }
            | BudgetExceeded::Stiff { t, .. }
            | BudgetExceeded::Collapsed { t, .. } => *t,
        }
    }
}

impl From<BudgetExceeded> for SolverError {
    fn from(b: BudgetExceeded) -> Self {
        SolverError::Budget(b)
    }
}

/// What a run has spent of its budgets.
#[derive(Debug, Clone)]
pub struct Budget {
    max_steps: u64,
    steps: u64,
    max_events: u64,
    events: u64,
    /// Events in the current piece, and the time of its first one.
    segment_events: u32,
    segment_first_event: f64,
    /// Time at the start of the current collapse window.
    window_start: f64,
    /// Consecutive windows that projected beyond the budget.
    strikes: u32,
}

impl Budget {
    /// Budgets for a whole run (`None`: no limit).
    pub fn new(max_steps: Option<u64>, max_events: Option<u64>) -> Self {
        Budget {
            max_steps: max_steps.unwrap_or(u64::MAX),
            steps: 0,
            max_events: max_events.unwrap_or(u64::MAX),
            events: 0,
            segment_events: 0,
            segment_first_event: f64::NAN,
            window_start: f64::NAN,
            strikes: 0,
        }
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// A new piece of the schedule starts (chattering is counted per piece).
    pub fn new_segment(&mut self) {
        self.segment_events = 0;
        self.segment_first_event = f64::NAN;
    }

    /// Spend one step, to be taken from `t`; `t_end` is where the run ends.
    pub fn step(&mut self, t: f64, t_end: f64) -> Result<(), SolverError> {
        if self.steps >= self.max_steps {
            return Err(SolverError::TooManySteps {
                t,
                tout: t_end,
                max_steps: self.max_steps,
            });
        }
        self.steps += 1;
        Ok(())
    }

    /// After a step that reached `t`, every [`COLLAPSE_WINDOW`] steps: fail if, for
    /// [`COLLAPSE_STRIKES`] windows in a row, the window's mean step would need more steps
    /// than are left to reach `until`, the end of the piece. (The built-in drives need at
    /// most ~37 000 steps at any tolerance, far below the default budget, so a legitimate run
    /// projects far inside it.)
    pub fn check_progress(&mut self, t: f64, until: f64) -> Result<(), BudgetExceeded> {
        if self.steps % COLLAPSE_WINDOW == 1 || self.window_start.is_nan() {
            self.window_start = t;
            return Ok(());
        }
        if self.steps % COLLAPSE_WINDOW != 0 {
            return Ok(());
        }
        let window = COLLAPSE_WINDOW - 1;
        let h = (t - self.window_start) / window as f64;
        self.window_start = f64::NAN;
        let needed = (until - t) / h;
        let left = self.max_steps.saturating_sub(self.steps) as f64;
        if until > t && (needed.is_nan() || needed > left) {
            self.strikes += 1;
        } else {
            self.strikes = 0;
        }
        if self.strikes >= COLLAPSE_STRIKES {
            return Err(BudgetExceeded::Collapsed {
                t,
                h,
                window,
                needed,
                until,
                max_steps: self.max_steps,
            });
        }
        Ok(())
    }

    /// Whether to look at the backend's statistics after this step.
    pub fn stiffness_check_due(&self) -> bool {
        self.steps % STIFFNESS_CHECK_EVERY == 0
    }

    /// After the backend's stiffness test fired in this integration piece (`stats` are the
    /// piece's: a restart clears them), fail if the steps still needed to `until` at the
    /// current step size exceed what is left of the step budget. A stiff explicit method
    /// keeps its step near the stability bound, so the projection holds until the segment
    /// ends.
    pub fn check_stiffness(&self, stats: &Stats, t: f64, until: f64) -> Result<(), BudgetExceeded> {
        if stats.stiffness_detected_at.is_empty() {
            return Ok(());
        }
        let h = stats.current_step.max(stats.last_step);
        if h.is_nan() || h <= 0.0 {
            return Ok(());
        }
        let needed = (until - t) / h;
        let left = self.max_steps.saturating_sub(self.steps) as f64;
        if needed > left {
            return Err(BudgetExceeded::Stiff {
                t,
                h,
                needed,
                until,
                max_steps: self.max_steps,
            });
        }
        Ok(())
    }

    /// Count an event at `t`.
    pub fn event(&mut self, t: f64) -> Result<(), BudgetExceeded> {
        if self.events >= self.max_events {
            return Err(BudgetExceeded::Events {
                t,
                max_events: self.max_events,
            });
        }
        self.events += 1;
        if self.segment_events == 0 {
            self.segment_first_event = t;
        }
        self.segment_events += 1;
        if self.segment_events >= CHATTER_EVENTS {
            return Err(BudgetExceeded::Chattering {
                t,
                since: self.segment_first_event,
                events: self.segment_events,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_step_budget_is_for_the_whole_run() {
        let mut b = Budget::new(Some(3), None);
        for _ in 0..3 {
            b.step(1.0, 10.0).unwrap();
            b.new_segment();
        }
        assert_eq!(
            b.step(2.5, 10.0),
            Err(SolverError::TooManySteps {
                t: 2.5,
                tout: 10.0,
                max_steps: 3
            })
        );
    }

    #[test]
    fn the_event_budget_spans_segments() {
        let mut b = Budget::new(None, Some(5));
        for k in 0..5 {
            b.event(f64::from(k)).unwrap();
            b.new_segment();
        }
        assert!(matches!(
            b.event(6.0),
            Err(BudgetExceeded::Events { max_events: 5, .. })
        ));
    }

    #[test]
    fn many_band_events_in_one_segment_are_chattering() {
        let mut b = Budget::new(None, None);
        for k in 0..CHATTER_EVENTS - 1 {
            b.event(52.0 + 1e-6 * f64::from(k)).unwrap();
        }
        let err = b.event(52.1).unwrap_err();
        assert_eq!(
            err,
            BudgetExceeded::Chattering {
                t: 52.1,
                since: 52.0,
                events: CHATTER_EVENTS
            }
        );
        assert!(err.to_string().contains("chattering at t = 52.1:"), "{err}");
        // A new segment starts the count again.
        b.new_segment();
        b.event(60.0).unwrap();
    }

    #[test]
    fn a_collapsed_step_fails_early_and_a_slow_stretch_does_not() {
        let mut b = Budget::new(Some(1_000_000), None);
        // 999 steps of 1e-3 s: 10 s left need 1e4 steps, well within the budget.
        let mut t = 0.0;
        for _ in 0..COLLAPSE_WINDOW {
            b.step(t, 20.0).unwrap();
            t += 1e-3;
            b.check_progress(t, 11.0).unwrap();
        }
        // Then steps of 1e-12 s: 10 s would need 1e13 steps, beyond the budget, in two
        // windows running.
        let mut failure = None;
        for _ in 0..2 * COLLAPSE_WINDOW {
            b.step(t, 20.0).unwrap();
            t += 1e-12;
            if let Err(e) = b.check_progress(t, 11.0) {
                failure = Some(e);
                break;
            }
        }
        match failure {
            Some(BudgetExceeded::Collapsed { h, needed, .. }) => {
                assert!(
                    (h / 1e-12 - 1.0).abs() < 1e-3 && needed > 1e12,
                    "{h} {needed}"
                );
            }
            other => panic!("expected a collapse, got {other:?}"),
        }
        assert_eq!(b.steps(), 3 * COLLAPSE_WINDOW);
    }

    #[test]
    fn one_window_of_small_steps_is_a_transient() {
        let mut b = Budget::new(Some(1_000_000), None);
        let mut t = 0.0;
        for (h, windows) in [(1e-9, 1), (1e-2, 1), (1e-9, 1), (1e-2, 1)] {
            for _ in 0..windows * COLLAPSE_WINDOW {
                b.step(t, 20.0).unwrap();
                t += h;
                b.check_progress(t, 20.0).unwrap();
            }
        }
    }

    #[test]
    fn a_stiff_piece_fails_only_when_its_projection_exceeds_the_budget() {
        let stiff = Stats {
            current_step: 1e-6,
            last_step: 1e-6,
            stiffness_detected_at: vec![53.0],
            ..Stats::default()
        };
        let mut b = Budget::new(Some(1_000_000), None);
        for _ in 0..1000 {
            b.step(53.0, 62.0).unwrap();
        }
        // 0.5 s at 1e-6 s: 5e5 steps, within the 999 000 left.
        b.check_stiffness(&stiff, 53.0, 53.5).unwrap();
        // 1 s: 1e6 steps, beyond.
        let err = b.check_stiffness(&stiff, 53.0, 54.0).unwrap_err();
        assert!(matches!(err, BudgetExceeded::Stiff { needed, .. } if needed == 1e6));
        // Without a detection nothing is projected.
        b.check_stiffness(&Stats::default(), 53.0, 1e9).unwrap();
    }
}
