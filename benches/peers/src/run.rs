//! What one drive on any solver reports, and the top-speed search every port shares.

use crate::drive::State;

/// The outcome of one drive.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The state at each segment boundary, both ends of the horizon included.
    pub boundaries: Vec<(f64, State)>,
    /// Located band-edge crossings: time and edge (+1 for +δ, −1 for −δ).
    pub events: Vec<(f64, i8)>,
    /// Top speed, m/s, and when.
    pub top_speed: (f64, f64),
    /// Accepted steps, every restart included.
    pub steps: u64,
    /// Right-hand-side evaluations, every one.
    pub rhs_evals: u64,
    /// Jacobian evaluations (`None`: the method takes none).
    pub jac_evals: Option<u64>,
}

/// The top speed as docs/MODEL.md §7.6 defines it: the largest speed at step ends, plus the
/// maximum inside a step where dv/dt turns from positive to non-positive and that maximum
/// could beat the top so far (bounded by the larger end speed plus h·|dv/dt at the start|).
#[derive(Debug, Clone, Copy)]
pub struct TopSpeed {
    /// When, s.
    pub t: f64,
    /// The speed, m/s.
    pub v: f64,
    /// (t, v, dv/dt) at the previous step end or restart.
    prev: Option<(f64, f64, f64)>,
}

impl Default for TopSpeed {
    fn default() -> Self {
        TopSpeed {
            t: 0.0,
            v: f64::NEG_INFINITY,
            prev: None,
        }
    }
}

impl TopSpeed {
    fn offer(&mut self, t: f64, v: f64) {
        if v > self.v {
            self.t = t;
            self.v = v;
        }
    }

    /// A (re)start at `t`: no step behind it to search.
    pub fn restart(&mut self, t: f64, v: f64, accel: f64) {
        self.offer(t, v);
        self.prev = Some((t, v, accel));
    }

    /// A step ending at `t`; `locate(ta, tb)` returns the speed maximum inside `[ta, tb]`
    /// as `(t, v)`, from the solver's own interpolant.
    pub fn step_end(
        &mut self,
        t: f64,
        v: f64,
        accel: f64,
        locate: impl FnOnce(f64, f64) -> Option<(f64, f64)>,
    ) {
        self.offer(t, v);
        if let Some((ta, va, aa)) = self.prev
            && aa > 0.0
            && accel <= 0.0
            && va.max(v) + (t - ta) * aa > self.v
            && let Some((tm, vm)) = locate(ta, t)
        {
            self.offer(tm, vm);
        }
        self.prev = Some((t, v, accel));
    }
}

/// The maximum of the cubic Hermite interpolant of v through `(ta, va, aa)` and
/// `(tb, vb, ab)` (values and slopes): for solvers whose dense output is not reachable.
pub fn hermite_maximum(ta: f64, va: f64, aa: f64, tb: f64, vb: f64, ab: f64) -> (f64, f64) {
    let h = tb - ta;
    // v(s) on s ∈ [0, 1]: Hermite basis with slopes scaled by h.
    let value = |s: f64| {
        let (s2, s3) = (s * s, s * s * s);
        (2.0 * s3 - 3.0 * s2 + 1.0) * va
            + (s3 - 2.0 * s2 + s) * h * aa
            + (-2.0 * s3 + 3.0 * s2) * vb
            + (s3 - s2) * h * ab
    };
    // v'(s) = A s² + B s + C; its root in [0, 1] where it falls from + to −.
    let a = 6.0 * va + 3.0 * h * aa - 6.0 * vb + 3.0 * h * ab;
    let b = -6.0 * va - 4.0 * h * aa + 6.0 * vb - 2.0 * h * ab;
    let c = h * aa;
    let mut best = if va >= vb { (ta, va) } else { (tb, vb) };
    let roots = if a.abs() < 1e-300 {
        vec![-c / b]
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            vec![]
        } else {
            let q = -0.5 * (b + b.signum() * disc.sqrt());
            vec![q / a, c / q]
        }
    };
    for s in roots {
        if (0.0..=1.0).contains(&s) {
            let v = value(s);
            if v > best.1 {
                best = (ta + s * h, v);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cubic is its own Hermite interpolant: the maximum of v(t) = 1 + t − t³ on [0, 1] is
    /// at t = 1/√3.
    #[test]
    fn hermite_maximum_of_a_cubic() {
        let v = |t: f64| 1.0 + t - t * t * t;
        let dv = |t: f64| 1.0 - 3.0 * t * t;
        let (t, m) = hermite_maximum(0.0, v(0.0), dv(0.0), 1.0, v(1.0), dv(1.0));
        let t_exact = 1.0 / 3f64.sqrt();
        assert!((t - t_exact).abs() < 1e-14, "{t}");
        assert!((m - v(t_exact)).abs() < 1e-14);
    }

    #[test]
    fn the_search_runs_only_when_the_maximum_can_matter() {
        let mut top = TopSpeed::default();
        top.restart(0.0, 1.0, 1.0);
        let mut searched = false;
        top.step_end(1.0, 1.5, -1.0, |_, _| {
            searched = true;
            Some((0.6, 1.7))
        });
        assert!(searched);
        assert_eq!((top.t, top.v), (0.6, 1.7));
        // Still accelerating: no search.
        top.restart(2.0, 1.0, 1.0);
        top.step_end(3.0, 1.2, 0.5, |_, _| panic!("no sign change"));
        assert_eq!(top.v, 1.7);
    }
}
