//! The operator's stick profile θ(t) (Fig. 4 of the case study, reconstructed in MODEL.md)
//! and its split into segments of constant sign, on which the discrete modes are frozen.

use crate::error::{Error, Result};

/// The stick's range of motion, in degrees.
pub const MAX_ANGLE: f64 = 45.0;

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
    /// A profile through `(t, θ)` points: at least two, strictly increasing finite times,
    /// finite angles within ±45°.
    pub fn new(points: &[(f64, f64)]) -> Result<Self> {
        if points.len() < 2 {
            return Err(Error::InvalidProfile(format!(
                "needs at least two points, got {}",
                points.len()
            )));
        }
        for (k, &(t, theta)) in points.iter().enumerate() {
            if !t.is_finite() {
                return Err(Error::InvalidProfile(format!(
                    "point {k}: time {t} is not a finite number"
                )));
            }
            if !theta.is_finite() {
                return Err(Error::InvalidProfile(format!(
                    "point {k}: angle {theta} is not a finite number"
                )));
            }
            if theta.abs() > MAX_ANGLE {
                return Err(Error::InvalidProfile(format!(
                    "point {k}: angle {theta} deg is outside the stick's range [-45, 45]"
                )));
            }
            if k > 0 && t <= points[k - 1].0 {
                return Err(Error::InvalidProfile(format!(
                    "point {k}: time {t} does not increase (previous {})",
                    points[k - 1].0
                )));
            }
        }
        Ok(StickProfile {
            times: points.iter().map(|p| p.0).collect(),
            angles: points.iter().map(|p| p.1).collect(),
        })
    }

    /// The default drive of MODEL.md: rest, upshift, cruise, downshift, coast, brake, hold,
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
    /// with, or the repetition would make θ jump.
    pub fn repeated(&self, cycles: u32) -> Result<Self> {
        if cycles == 0 {
            return Err(Error::invalid("cycles", 0, "must be at least 1"));
        }
        if cycles == 1 {
            return Ok(self.clone());
        }
        let (first, last) = (self.angles[0], self.angles[self.angles.len() - 1]);
        if first != last {
            return Err(Error::InvalidProfile(format!(
                "cannot repeat a profile that starts at {first} deg and ends at {last} deg"
            )));
        }
        let period = self.end() - self.start();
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
    pub fn segments(&self, t_end: f64) -> Vec<Segment> {
        let mut out = Vec::new();
        for k in 0..self.times.len() - 1 {
            let (t0, t1) = (self.times[k], self.times[k + 1].min(t_end));
            if t0 >= t_end {
                break;
            }
            let (a0, a1full) = (self.angles[k], self.angles[k + 1]);
            let a1 = if t1 < self.times[k + 1] {
                self.angle(t1)
            } else {
                a1full
            };
            let kind = Boundary::Breakpoint;
            if a0 * a1 < 0.0 {
                let tz = t0 + (t1 - t0) * a0 / (a0 - a1);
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
                let sign = sign_of(if a0 != 0.0 { a0 } else { a1 });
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
    fn invalid_profiles_are_rejected_with_the_point() {
        for (pts, needle) in [
            (vec![(0.0, 0.0)], "at least two"),
            (vec![(0.0, 0.0), (0.0, 1.0)], "does not increase"),
            (vec![(0.0, 0.0), (1.0, 46.0)], "outside"),
            (vec![(0.0, f64::NAN), (1.0, 0.0)], "finite"),
            (vec![(0.0, 0.0), (f64::INFINITY, 0.0)], "finite"),
        ] {
            let err = StickProfile::new(&pts).unwrap_err().to_string();
            assert!(err.contains(needle), "{err}");
        }
    }
}
