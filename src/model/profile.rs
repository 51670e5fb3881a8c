//! The operator's stick profile θ(t) (Fig. 4 of the case study, reconstructed in docs/MODEL.md)
//! and its split into segments of constant sign, on which the discrete modes are frozen.

use crate::error::{Error, Result};
use crate::report::Short;

/// The stick's range of motion, in degrees.
pub const MAX_ANGLE: f64 = 45.0;

/// The largest |t| of a breakpoint, s (about 32 years): beyond it the horizon is capped.
pub const MAX_TIME: f64 = 1e9;

/// The most breakpoints of a drive (the profile repeated over its cycles): each is a restart
/// and two trajectory rows, and the cap keeps memory bounded before any work is done.
pub const MAX_BREAKPOINTS: usize = 1_000_000;

/// The most times a profile can be repeated.
pub const MAX_CYCLES: u64 = 1_000_000;

/// Breakpoints must lie at least this fraction of the profile's span apart (and at least
/// this many seconds, and this fraction of |t|, so every segment leaves room for steps the
/// floating-point time can resolve). See [`StickProfile::time_tolerance`].
pub const TIME_TOLERANCE: f64 = 1e-12;

/// A piecewise-linear stick angle θ(t), in degrees, through validated breakpoints.
#[derive(Debug, Clone, PartialEq)]
pub struct StickProfile {
    times: Vec<f64>,
    angles: Vec<f64>,
}

/// The sign θ keeps over a segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StickSign {
    /// θ > 0 inside the segment: battery connected, brakes released, ratio above m_min.
    Positive,
    /// θ ≡ 0: battery cut off, brakes released.
    Zero,
    /// θ < 0 inside the segment: brakes applied, ratio at m_min.
    Negative,
}

/// Why a segment starts where it does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Boundary {
    /// A breakpoint of the profile.
    Breakpoint,
    /// A zero crossing of θ inside a profile interval.
    ZeroCrossing,
}

/// A time interval on which θ is linear and keeps one sign.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Start time.
    pub t0: f64,
    /// End time.
    pub t1: f64,
    /// θ at the start, in degrees.
    pub theta0: f64,
    /// θ at the end, in degrees.
    pub theta1: f64,
    /// The sign θ keeps inside.
    pub sign: StickSign,
    /// What the start is.
    pub starts_at: Boundary,
}

impl Segment {
    /// θ(t) on this segment, clamped to the segment's range of angles (a solver may evaluate
    /// a hair outside the segment).
    pub fn angle(&self, t: f64) -> f64 {
        let s = ((t - self.t0) / (self.t1 - self.t0)).clamp(0.0, 1.0);
        self.theta0 + s * (self.theta1 - self.theta0)
    }
}

impl StickProfile {
    /// A profile through `(t, θ)` points: at least two and at most [`MAX_BREAKPOINTS`], finite
    /// times within ±[`MAX_TIME`] that increase by at least [`StickProfile::time_tolerance`],
    /// finite angles within ±45°.
    ///
    /// Breakpoints closer than the tolerance are rejected, not merged: which angle the user
    /// meant there is not for evsim to guess.
    pub fn new(points: &[(f64, f64)]) -> Result<Self> {
        if points.len() < 2 {
            return Err(Error::InvalidProfile(format!(
                "needs at least two points, got {}",
                points.len()
            )));
        }
        if points.len() > MAX_BREAKPOINTS {
            return Err(Error::InvalidProfile(format!(
                "has {} points, more than the {MAX_BREAKPOINTS} a drive can have",
                points.len()
            )));
        }
        for (k, &(t, theta)) in points.iter().enumerate() {
            if !t.is_finite() {
                return Err(Error::InvalidProfile(format!(
                    "point {k}: time {} is not a finite number",
                    Short(t)
                )));
            }
            if t.abs() > MAX_TIME {
                return Err(Error::InvalidProfile(format!(
                    "point {k}: time {} s is beyond the longest drive, |t| <= {MAX_TIME:e} s",
                    Short(t)
                )));
            }
            if !theta.is_finite() {
                return Err(Error::InvalidProfile(format!(
                    "point {k}: angle {} is not a finite number",
                    Short(theta)
                )));
            }
            if theta.abs() > MAX_ANGLE {
                return Err(Error::InvalidProfile(format!(
                    "point {k}: angle {} deg is outside the stick's range [-45, 45]",
                    Short(theta)
                )));
            }
            if k > 0 && t <= points[k - 1].0 {
                return Err(Error::InvalidProfile(format!(
                    "point {k}: time {} does not increase (previous {})",
                    Short(t),
                    Short(points[k - 1].0)
                )));
            }
        }
        let tol = time_tolerance(points[0].0, points[points.len() - 1].0);
        for (k, w) in points.windows(2).enumerate() {
            let gap = w[1].0 - w[0].0;
            if gap < tol {
                return Err(Error::InvalidProfile(format!(
                    "points {k} and {} (t = {} and {}) are {} s apart, closer than the time tolerance {} s; merge them or move them apart",
                    k + 1,
                    Short(w[0].0),
                    Short(w[1].0),
                    Short(gap),
                    Short(tol)
                )));
            }
        }
        Ok(StickProfile {
            times: points.iter().map(|p| p.0).collect(),
            angles: points.iter().map(|p| p.1).collect(),
        })
    }

    /// The shortest time between two breakpoints, or between a breakpoint and the horizon's
    /// end: [`TIME_TOLERANCE`] × max(span, |start|, |end|, 1 s). A zero crossing of θ closer
    /// than this to a breakpoint is not a segment of its own (see [`StickProfile::segments`]).
    pub fn time_tolerance(&self) -> f64 {
        time_tolerance(self.start(), self.end())
    }

    /// The default drive of docs/MODEL.md: rest, upshift, cruise, downshift, coast, brake, hold,
    /// release, over 62 s.
    pub fn seed() -> Self {
        const POINTS: [(f64, f64); 9] = [
            (0.0, 0.0),
            (2.0, 0.0),
            (12.0, 45.0),
            (40.0, 45.0),
            (50.0, 0.0),
            (52.0, 0.0),
            (54.0, -45.0),
            (60.0, -45.0),
            (62.0, 0.0),
        ];
        StickProfile::new(&POINTS).expect("the built-in profile is valid")
    }

    /// The breakpoints `(t, θ)`.
    pub fn points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.times.iter().copied().zip(self.angles.iter().copied())
    }

    /// First breakpoint time.
    pub fn start(&self) -> f64 {
        self.times[0]
    }

    /// Last breakpoint time.
    pub fn end(&self) -> f64 {
        self.times[self.times.len() - 1]
    }

    /// θ(t), linear between breakpoints, held constant outside them.
    pub fn angle(&self, t: f64) -> f64 {
        let n = self.times.len();
        if t <= self.times[0] {
            return self.angles[0];
        }
        if t >= self.times[n - 1] {
            return self.angles[n - 1];
        }
        let k = self.times.partition_point(|&tk| tk <= t) - 1;
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let (a0, a1) = (self.angles[k], self.angles[k + 1]);
        a0 + (a1 - a0) * (t - t0) / (t1 - t0)
    }

    /// The profile played `cycles` times back to back. It must end at the angle it starts
    /// with, or the repetition would make θ jump; the whole drive must stay within
    /// [`MAX_CYCLES`], [`MAX_BREAKPOINTS`] and [`MAX_TIME`] (checked before it is built).
    pub fn repeated(&self, cycles: u32) -> Result<Self> {
        if cycles == 0 {
            return Err(Error::invalid("cycles", 0, "must be at least 1"));
        }
        if u64::from(cycles) > MAX_CYCLES {
            return Err(Error::invalid(
                "cycles",
                cycles,
                format!("must be at most {MAX_CYCLES}"),
            ));
        }
        if cycles == 1 {
            return Ok(self.clone());
        }
        let (first, last) = (self.angles[0], self.angles[self.angles.len() - 1]);
        if first != last {
            return Err(Error::InvalidProfile(format!(
                "cannot repeat a profile that starts at {} deg and ends at {} deg",
                Short(first),
                Short(last)
            )));
        }
        let breakpoints = (self.times.len() as u64 - 1) * u64::from(cycles) + 1;
        if breakpoints > MAX_BREAKPOINTS as u64 {
            return Err(Error::invalid(
                "cycles",
                cycles,
                format!(
                    "the repeated profile would have {breakpoints} breakpoints, more than {MAX_BREAKPOINTS}"
                ),
            ));
        }
        let period = self.end() - self.start();
        let end = self.start() + period * f64::from(cycles);
        if end > MAX_TIME {
            return Err(Error::invalid(
                "cycles",
                cycles,
                format!(
                    "the drive would end at t = {} s, beyond the longest drive (t <= {MAX_TIME:e} s)",
                    Short(end)
                ),
            ));
        }
        let mut points: Vec<(f64, f64)> = self.points().collect();
        for c in 1..cycles {
            let shift = period * c as f64;
            points.extend(self.points().skip(1).map(|(t, a)| (t + shift, a)));
        }
        StickProfile::new(&points)
    }

    /// The segments up to `t_end`, in order: the profile's intervals, each split at an
    /// interior zero crossing of θ (computed from the two breakpoints, so θ is exactly zero
    /// at the new boundary).
    ///
    /// A zero crossing within [`StickProfile::time_tolerance`] of either end of its interval
    /// does not split it: the sliver of the other sign (a noisy angle like −1e−14° at a
    /// breakpoint) is not a segment the solvers could step through. The interval keeps the
    /// sign of its longer side. Likewise a last interval shorter than the tolerance, cut off
    /// by `t_end`, is absorbed by the segment before it.
    pub fn segments(&self, t_end: f64) -> Vec<Segment> {
        let tol = self.time_tolerance();
        let mut out: Vec<Segment> = Vec::new();
        for k in 0..self.times.len() - 1 {
            let (t0, t1) = (self.times[k], self.times[k + 1].min(t_end));
            if t0 >= t_end {
                break;
            }
            if t1 - t0 < tol
                && let Some(last) = out.last_mut()
            {
                last.t1 = t1;
                break;
            }
            let (a0, a1full) = (self.angles[k], self.angles[k + 1]);
            let a1 = if t1 < self.times[k + 1] {
                self.angle(t1)
            } else {
                a1full
            };
            let kind = Boundary::Breakpoint;
            let tz = t0 + (t1 - t0) * a0 / (a0 - a1);
            if a0 * a1 < 0.0 && tz - t0 >= tol && t1 - tz >= tol {
                out.push(Segment {
                    t0,
                    t1: tz,
                    theta0: a0,
                    theta1: 0.0,
                    sign: sign_of(a0),
                    starts_at: kind,
                });
                out.push(Segment {
                    t0: tz,
                    t1,
                    theta0: 0.0,
                    theta1: a1,
                    sign: sign_of(a1),
                    starts_at: Boundary::ZeroCrossing,
                });
            } else {
                let sign = if a0 * a1 < 0.0 {
                    // A crossing at one end: the side that lasts decides.
                    sign_of(if tz - t0 < tol { a1 } else { a0 })
                } else {
                    sign_of(if a0 != 0.0 { a0 } else { a1 })
                };
                out.push(Segment {
                    t0,
                    t1,
                    theta0: a0,
                    theta1: a1,
                    sign,
                    starts_at: kind,
                });
            }
        }
        out
    }
}

/// [`TIME_TOLERANCE`] × max(t1 − t0, |t0|, |t1|, 1 s).
fn time_tolerance(t0: f64, t1: f64) -> f64 {
    // Divided by 1e12 (exact) rather than multiplied by 1e-12 (not), so a span of 62 s
    // gives 6.2e-11 and messages read as they should.
    (t1 - t0).max(t0.abs()).max(t1.abs()).max(1.0) / TIME_TOLERANCE.recip()
}

fn sign_of(theta: f64) -> StickSign {
    if theta > 0.0 {
        StickSign::Positive
    } else if theta < 0.0 {
        StickSign::Negative
    } else {
        StickSign::Zero
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_segments_and_signs() {
        let segs = StickProfile::seed().segments(62.0);
        let signs: Vec<StickSign> = segs.iter().map(|s| s.sign).collect();
        use StickSign::*;
        assert_eq!(
            signs,
            [
                Zero, Positive, Positive, Positive, Zero, Negative, Negative, Negative
            ]
        );
        assert_eq!(segs.first().unwrap().t0, 0.0);
        assert_eq!(segs.last().unwrap().t1, 62.0);
        for w in segs.windows(2) {
            assert_eq!(w[0].t1, w[1].t0);
        }
    }

    #[test]
    fn zero_crossings_are_inserted_exactly() {
        let p = StickProfile::new(&[(0.0, 30.0), (3.0, -15.0), (4.0, -15.0)]).unwrap();
        let segs = p.segments(4.0);
        assert_eq!(segs.len(), 3);
        assert_eq!(segs[0].t1, 2.0);
        assert_eq!(segs[1].starts_at, Boundary::ZeroCrossing);
        assert_eq!(
            (segs[0].sign, segs[1].sign),
            (StickSign::Positive, StickSign::Negative)
        );
        assert_eq!(segs[1].theta0, 0.0);
        assert_eq!(segs[0].angle(1.0), 15.0);
    }

    #[test]
    fn repetition_shifts_by_the_period() {
        let p = StickProfile::seed().repeated(3).unwrap();
        assert_eq!(p.end(), 186.0);
        assert_eq!(p.angle(62.0 + 12.0), 45.0);
        assert_eq!(p.segments(186.0).len(), 24);
        let open = StickProfile::new(&[(0.0, 0.0), (1.0, 10.0)]).unwrap();
        assert!(open.repeated(2).is_err());
    }

    #[test]
    fn a_zero_crossing_at_a_breakpoint_is_not_a_segment() {
        use StickSign::*;
        // A noisy measured angle: the crossing lies 1e-15 s before the breakpoint.
        let p = StickProfile::new(&[(0.0, 0.0), (1.0, 10.0), (2.0, -1e-14), (3.0, 0.0)]).unwrap();
        let segs = p.segments(3.0);
        let signs: Vec<StickSign> = segs.iter().map(|s| s.sign).collect();
        assert_eq!(signs, [Positive, Positive, Negative]);
        assert_eq!((segs[1].t1, segs[2].t0), (2.0, 2.0));
        // The crossing rounds onto the breakpoint itself; and one just after the start.
        let p = StickProfile::new(&[(0.0, 10.0), (1.0, -1e-300), (2.0, 0.0)]).unwrap();
        let signs: Vec<StickSign> = p.segments(2.0).iter().map(|s| s.sign).collect();
        assert_eq!(signs, [Positive, Negative]);
        let p = StickProfile::new(&[(0.0, -1e-300), (1.0, 10.0)]).unwrap();
        let segs = p.segments(1.0);
        assert_eq!((segs.len(), segs[0].sign), (1, Positive));
        // A crossing clear of the tolerance still splits.
        let p = StickProfile::new(&[(0.0, 10.0), (1.0, -1e-9)]).unwrap();
        assert_eq!(p.segments(1.0).len(), 2);
        for w in p.segments(1.0).windows(2) {
            assert!(w[1].t0 - w[0].t0 >= p.time_tolerance());
        }
    }

    #[test]
    fn breakpoints_closer_than_the_tolerance_are_rejected() {
        let err = StickProfile::new(&[(0.0, 0.0), (1.0, 0.0), (1.0 + 2e-16, 10.0), (5.0, 10.0)])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("points 1 and 2") && err.contains("5e-12"),
            "{err}"
        );
        // 1e-12 of the span, but at least 1e-12 s, and a fraction of |t|.
        assert!((StickProfile::seed().time_tolerance() - 62e-12).abs() < 1e-24);
        let short = StickProfile::new(&[(0.0, 0.0), (1e-3, 1.0)]).unwrap();
        assert_eq!(short.time_tolerance(), 1e-12);
        let late = StickProfile::new(&[(1e8, 0.0), (1e8 + 10.0, 1.0)]).unwrap();
        assert!((late.time_tolerance() / 1e-4 - 1.0).abs() < 1e-6);
        assert!(StickProfile::new(&[(1e8, 0.0), (1e8 + 1e-5, 1.0)]).is_err());
    }

    #[test]
    fn the_repeated_drive_is_capped_before_it_is_built() {
        let p = StickProfile::seed();
        for (cycles, needle) in [(u32::MAX, "at most 1000000"), (1_000_000, "breakpoints")] {
            let err = p.repeated(cycles).unwrap_err().to_string();
            assert!(err.contains(needle), "{cycles}: {err}");
        }
        let long = StickProfile::new(&[(0.0, 0.0), (1e4, 10.0), (2e4, 0.0)]).unwrap();
        let err = long.repeated(100_000).unwrap_err().to_string();
        assert!(err.contains("1e9"), "{err}");
        assert!(long.repeated(50_000).is_ok());
    }

    #[test]
    fn invalid_profiles_are_rejected_with_the_point() {
        for (pts, needle) in [
            (vec![(0.0, 0.0)], "at least two"),
            (vec![(0.0, 0.0), (0.0, 1.0)], "does not increase"),
            (vec![(0.0, 0.0), (1.0, 46.0)], "outside"),
            (vec![(0.0, f64::NAN), (1.0, 0.0)], "finite"),
            (vec![(0.0, 0.0), (f64::INFINITY, 0.0)], "finite"),
            (vec![(0.0, 0.0), (2e9, 0.0)], "longest drive"),
            (vec![(0.0, 0.0), (1e300, 0.0)], "1e300 s"),
        ] {
            let err = StickProfile::new(&pts).unwrap_err().to_string();
            assert!(err.contains(needle), "{err}");
        }
    }
}
