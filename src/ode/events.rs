//! Event location on any integrator's dense output.
//!
//! After each internal step the [`EventLocator`] evaluates the problem's root functions at
//! the step's end (and, optionally, at interior points of the step), and where one changed
//! sign in an accepted direction it brackets the crossing and refines it with the Illinois
//! variant of regula falsi on the interpolant, to a time tolerance. Because it only needs
//! [`Integrator::dense`], CVODE and RK45 locate events the same way.
//!
//! The cases that ODE libraries classically get wrong are handled as follows:
//! - a root exactly at a step end: `g = 0` counts as the crossing, located at that end;
//! - two roots inside one step: the earliest is reported first and the scan resumes from it,
//!   so the second comes on the next call ([`EventLocator::next_event`] until `None`); a
//!   function that crosses twice between two checks is seen with interior checks;
//! - a root function that is zero at a (re)start: its sign is taken from its first nonzero
//!   value, without an event, so restarting on an event does not report it again.

use super::{Direction, Integrator, OdeSystem, SolverError};

/// Options of the [`EventLocator`].
#[derive(Debug, Clone, PartialEq)]
pub struct EventOptions {
    /// Absolute time tolerance of a located event (floored at a few ulps of `t`).
    pub time_tol: f64,
    /// Sign checks inside each step besides its end (0: the end only).
    pub interior_checks: usize,
}

impl Default for EventOptions {
    fn default() -> Self {
        EventOptions {
            time_tol: 1e-13,
            interior_checks: 0,
        }
    }
}

/// A located crossing of a root function.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Event {
    /// Time of the crossing (the end of the final bracket, on the crossed side).
    pub t: f64,
    /// Which root function.
    pub index: usize,
    /// Which way it crossed.
    pub direction: Direction,
}

/// Finds root-function crossings step by step. See the module docs.
#[derive(Debug, Clone)]
pub struct EventLocator {
    directions: Vec<Direction>,
    options: EventOptions,
    t_lo: f64,
    /// Sign of each root function at `t_lo`; 0 while not yet known (zero at a restart).
    sign_lo: Vec<i8>,
    g_lo: Vec<f64>,
    g: Vec<f64>,
    y: Vec<f64>,
    evals: u64,
    // Scratch for `next_event`, kept to avoid allocating on every step.
    prev_g: Vec<f64>,
    prev_sign: Vec<i8>,
    g_s: Vec<f64>,
}

fn sign(v: f64) -> i8 {
    if v > 0.0 {
        1
    } else if v < 0.0 {
        -1
    } else {
        0
    }
}

impl EventLocator {
    /// A locator for root functions with these direction filters (one per function).
    pub fn new(directions: Vec<Direction>, options: EventOptions) -> Self {
        let m = directions.len();
        EventLocator {
            directions,
            options,
            t_lo: f64::NAN,
            sign_lo: vec![0; m],
            g_lo: vec![0.0; m],
            g: vec![0.0; m],
            y: Vec::new(),
            evals: 0,
            prev_g: vec![0.0; m],
            prev_sign: vec![0; m],
            g_s: vec![0.0; m],
        }
    }

    /// Use new direction filters (the root functions of a new mode), keeping the buffers;
    /// call [`EventLocator::start`] next.
    pub fn reset(&mut self, directions: &[Direction]) {
        let m = directions.len();
        self.directions.clear();
        self.directions.extend_from_slice(directions);
        for v in [&mut self.g_lo, &mut self.g, &mut self.prev_g, &mut self.g_s] {
            v.clear();
            v.resize(m, 0.0);
        }
        for v in [&mut self.sign_lo, &mut self.prev_sign] {
            v.clear();
            v.resize(m, 0);
        }
        self.t_lo = f64::NAN;
    }

    /// Root-function evaluations so far.
    pub fn evals(&self) -> u64 {
        self.evals
    }

    /// Start (or restart) at the integrator's current point.
    pub fn start<I: Integrator + ?Sized>(&mut self, integ: &mut I) -> Result<(), SolverError> {
        self.check_dimensions(integ)?;
        let t = integ.t();
        if self.directions.is_empty() {
            self.t_lo = t;
            return Ok(());
        }
        self.y.clear();
        self.y.extend_from_slice(integ.y());
        self.eval_at(integ, t, false)?;
        self.t_lo = t;
        self.g_lo.copy_from_slice(&self.g);
        for (s, g) in self.sign_lo.iter_mut().zip(&self.g) {
            *s = sign(*g);
        }
        Ok(())
    }

    fn check_dimensions<I: Integrator + ?Sized>(&mut self, integ: &I) -> Result<(), SolverError> {
        let m = integ.problem().num_roots();
        if m != self.directions.len() {
            return Err(SolverError::invalid(
                "event directions",
                self.directions.len(),
                format!("the problem has {m} root functions"),
            ));
        }
        self.y.resize(integ.problem().total_dim(), 0.0);
        Ok(())
    }

    /// g at `t` into `self.g`; with `interpolate`, y(t) from the dense output, else from
    /// `self.y` as it stands.
    fn eval_at<I: Integrator + ?Sized>(
        &mut self,
        integ: &mut I,
        t: f64,
        interpolate: bool,
    ) -> Result<(), SolverError> {
        let n = integ.problem().dim();
        if interpolate {
            // The root functions read the states only.
            integ.dense(t, 0, &mut self.y[..n])?;
        }
        self.evals += 1;
        integ
            .problem_mut()
            .roots(t, &self.y[..n], &mut self.g)
            .map_err(|source| SolverError::Callback {
                what: "root functions",
                t,
                source,
            })
    }

    /// The earliest crossing(s) in the part of the last step not yet scanned, or `None` when
    /// there is none up to the integrator's current time. Several events come back together
    /// when they lie within the time tolerance of each other.
    pub fn next_event<I: Integrator + ?Sized>(
        &mut self,
        integ: &mut I,
    ) -> Result<Option<Vec<Event>>, SolverError> {
        let t_hi = integ.t();
        // Nothing to scan without root functions, or when the integrator has not moved past
        // the last scanned time (t_lo is NaN before `start`: nothing to scan either).
        let moved = t_hi.partial_cmp(&self.t_lo) == Some(std::cmp::Ordering::Greater);
        if self.directions.is_empty() || !moved {
            self.t_lo = t_hi;
            return Ok(None);
        }
        let checks = self.options.interior_checks;
        let (t0, span) = (self.t_lo, t_hi - self.t_lo);
        let mut prev_t = t0;
        let mut prev_g = std::mem::take(&mut self.prev_g);
        let mut prev_sign = std::mem::take(&mut self.prev_sign);
        let mut g_s = std::mem::take(&mut self.g_s);
        prev_g.clone_from(&self.g_lo);
        prev_sign.clone_from(&self.sign_lo);
        let result = self.scan(
            integ,
            t0,
            span,
            checks,
            t_hi,
            &mut prev_t,
            &mut prev_g,
            &mut prev_sign,
            &mut g_s,
        );
        (self.prev_g, self.prev_sign, self.g_s) = (prev_g, prev_sign, g_s);
        result
    }

    #[allow(clippy::too_many_arguments)]
    fn scan<I: Integrator + ?Sized>(
        &mut self,
        integ: &mut I,
        t0: f64,
        span: f64,
        checks: usize,
        t_hi: f64,
        prev_t: &mut f64,
        prev_g: &mut Vec<f64>,
        prev_sign: &mut Vec<i8>,
        g_s: &mut Vec<f64>,
    ) -> Result<Option<Vec<Event>>, SolverError> {
        for j in 1..=checks + 1 {
            let at_end = j == checks + 1;
            let s = if at_end {
                t_hi
            } else {
                t0 + span * j as f64 / (checks + 1) as f64
            };
            if at_end {
                let n = integ.states().len();
                self.y[..n].copy_from_slice(integ.states());
            }
            self.eval_at(integ, s, !at_end)?;
            g_s.clone_from(&self.g);
            let mut crossed = Vec::new();
            for i in 0..g_s.len() {
                let (before, now) = (prev_sign[i], sign(g_s[i]));
                if before == 0 {
                    prev_sign[i] = now;
                } else if now != before {
                    let way = if before < 0 {
                        Direction::Increasing
                    } else {
                        Direction::Decreasing
                    };
                    if self.directions[i].accepts(way) {
                        crossed.push((i, way));
                    } else {
                        prev_sign[i] = now;
                    }
                }
            }
            if !crossed.is_empty() {
                let mut located = Vec::with_capacity(crossed.len());
                for &(i, way) in &crossed {
                    let t_root = self.illinois(integ, i, (*prev_t, prev_g[i]), (s, g_s[i]))?;
                    located.push(Event {
                        t: t_root,
                        index: i,
                        direction: way,
                    });
                }
                let t_first = located.iter().map(|e| e.t).fold(f64::INFINITY, f64::min);
                let tol = self.tolerance(t_first);
                located.retain(|e| e.t <= t_first + tol);
                located.sort_by_key(|e| e.index);
                // Resume the scan from the event, with the signs found there.
                if t_first == t_hi {
                    let n = integ.states().len();
                    self.y[..n].copy_from_slice(integ.states());
                    self.eval_at(integ, t_first, false)?;
                } else {
                    self.eval_at(integ, t_first, true)?;
                }
                self.t_lo = t_first;
                self.g_lo.copy_from_slice(&self.g);
                for i in 0..self.g.len() {
                    self.sign_lo[i] = sign(self.g[i]);
                }
                for e in &located {
                    // On the crossed side, or undecided if exactly zero there.
                    let after = if e.direction == Direction::Increasing {
                        1
                    } else {
                        -1
                    };
                    if self.sign_lo[e.index] != after {
                        self.sign_lo[e.index] = 0;
                    }
                }
                return Ok(Some(located));
            }
            *prev_t = s;
            prev_g.clone_from(g_s);
        }
        self.t_lo = t_hi;
        self.g_lo.copy_from_slice(prev_g);
        self.sign_lo.clone_from(prev_sign);
        Ok(None)
    }

    fn tolerance(&self, t: f64) -> f64 {
        self.options.time_tol.max(8.0 * f64::EPSILON * t.abs())
    }

    /// Illinois regula falsi for root function `i` on `(a, b]`, where `g(a)` is nonzero and
    /// `g(b)` has the other sign or is zero. Returns the bracket's right end.
    fn illinois<I: Integrator + ?Sized>(
        &mut self,
        integ: &mut I,
        i: usize,
        (mut a, mut ga): (f64, f64),
        (mut b, mut gb): (f64, f64),
    ) -> Result<f64, SolverError> {
        let mut side = 0i8;
        for _ in 0..200 {
            if gb == 0.0 || b - a <= self.tolerance(b) {
                return Ok(b);
            }
            let mut c = b - gb * (b - a) / (gb - ga);
            let margin = 0.25 * self.tolerance(b);
            if !(c > a + margin && c < b - margin) {
                c = 0.5 * (a + b);
            }
            self.eval_at(integ, c, true)?;
            let gc = self.g[i];
            if gc == 0.0 {
                return Ok(c);
            }
            if sign(gc) == sign(gb) {
                b = c;
                gb = gc;
                if side == 1 {
                    ga *= 0.5;
                }
                side = 1;
            } else {
                a = c;
                ga = gc;
                if side == -1 {
                    gb *= 0.5;
                }
                side = -1;
            }
        }
        Ok(b)
    }
}

/// The directions of a problem's root functions when all crossings count.
pub fn either_way<P: OdeSystem + ?Sized>(problem: &P) -> Vec<Direction> {
    vec![Direction::Either; problem.num_roots()]
}
