//! The drive on ode_solvers' Dopri5 and Dop853, written as its API allows.
//!
//! ode_solvers has no stepping interface and no root finding: `integrate()` runs from `x` to
//! `x_end`, calling the system's `solout(x, y, dy)` after every accepted step, and stops early
//! if `solout` returns true. So:
//!
//! - Each segment is one integration from its start to its end, a fresh solver each time (a
//!   restart; `h = 0` lets the crate choose the first step).
//! - Band edges, in brake segments: `solout` compares the signs of ω_w/δ ∓ 1 at the previous
//!   and the new step end and stops the integration at the first change. The crossing is
//!   then located by regula falsi (Illinois) to 1e-12 s on the method's own solution inside
//!   that step: for Dopri5 its continuous output model (`integrate_with_continuous_output_model`,
//!   the order-4 dense output) from redoing the detected step once with the same `h`; Dop853
//!   exposes its dense output only on a fixed grid, so each trial time `t` is a one-step
//!   integration from the step's start to `t`. The integration restarts at the crossing.
//! - `OutputType::Sparse`: in the other modes `solout` is handed the last *grid* point, not the
//!   state at the step end. The crate then keeps every step end in its result vector.
//! - The stiffness test is off (`n_stiff = u32::MAX`): ode_solvers aborts the integration
//!   with `StiffnessDetected` after 15 positive tests, which the brake band triggers.
//! - No Jacobian (explicit methods). Top speed: cubic Hermite on (v, dv/dt) at step ends, as
//!   the dense output is not reachable from `solout`.
//! - Controller settings are the crate's defaults for each method.

use std::cell::Cell;

use ode_solvers::continuous_output_model::ContinuousOutputModel;
use ode_solvers::dop_shared::{IntegrationError, Stats};
use ode_solvers::{Dop853, Dopri5, OutputType, SVector, System};

use crate::drive::{Drive, MOMENTUM, Mode, N, Vehicle};
use crate::run::{Run, TopSpeed, hermite_maximum};

type Y = SVector<f64, N>;

/// ode_solvers' methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Dormand–Prince 5(4).
    Dopri5,
    /// Dormand–Prince 8(5,3).
    Dop853,
}

impl Method {
    /// Every method.
    pub const ALL: [Method; 2] = [Method::Dopri5, Method::Dop853];

    /// The name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Method::Dopri5 => "ode_solvers-dopri5",
            Method::Dop853 => "ode_solvers-dop853",
        }
    }
}

/// The right-hand side under one segment's modes, counting its evaluations.
#[derive(Clone, Copy)]
struct Segment<'c> {
    vehicle: Vehicle,
    mode: Mode,
    evals: &'c Cell<u64>,
}

impl System<f64, Y> for Segment<'_> {
    fn system(&self, t: f64, y: &Y, dy: &mut Y) {
        self.evals.set(self.evals.get() + 1);
        self.vehicle
            .rhs(&self.mode, t, y.as_slice(), dy.as_mut_slice());
    }
}

/// A crossing found at a step end: the step's start and end.
#[derive(Clone, Copy)]
struct Crossing {
    ta: f64,
    ya: Y,
    tb: f64,
    root: usize,
}

/// The segment's system plus what `solout` watches.
struct Watched<'c, 'w> {
    segment: Segment<'c>,
    watch: &'w mut Watch,
}

struct Watch {
    /// (t, y, f) at the latest step end or start.
    prev: (f64, Y, Y),
    crossing: Option<Crossing>,
    top: TopSpeed,
}

impl System<f64, Y> for Watched<'_, '_> {
    fn system(&self, t: f64, y: &Y, dy: &mut Y) {
        self.segment.system(t, y, dy);
    }

    fn solout(&mut self, t: f64, y: &Y, dy: &Y) -> bool {
        let v = &self.segment.vehicle;
        let (ta, ya, fa) = self.watch.prev;
        if self.segment.mode.brakes {
            let (ga, gb) = (v.band_edges(ya.as_slice()), v.band_edges(y.as_slice()));
            if let Some(root) = (0..2).find(|&j| (ga[j] > 0.0) != (gb[j] > 0.0)) {
                self.watch.crossing = Some(Crossing {
                    ta,
                    ya,
                    tb: t,
                    root,
                });
                return true;
            }
        }
        let m = v.mass;
        let (va, aa) = (v.speed(ya.as_slice()), fa[MOMENTUM] / m);
        let (vb, ab) = (v.speed(y.as_slice()), dy[MOMENTUM] / m);
        self.watch.top.step_end(t, vb, ab, |_, _| {
            Some(hermite_maximum(ta, va, aa, t, vb, ab))
        });
        self.watch.prev = (t, *y, *dy);
        false
    }
}

/// One integration from `(t0, y0)` to `t1` on `method`, with the crate's default controller;
/// `h = 0` lets the crate pick the first step. Returns the counters and the last state.
fn integrate<F: System<f64, Y>>(
    method: Method,
    f: F,
    (t0, y0): (f64, Y),
    t1: f64,
    tol: f64,
    h: f64,
) -> Result<(Stats, Y), IntegrationError> {
    const N_MAX: u32 = 2_000_000;
    match method {
        Method::Dopri5 => {
            let mut s = Dopri5::from_param(
                f,
                t0,
                t1,
                t1 - t0,
                y0,
                tol,
                tol,
                0.9,
                0.04,
                0.2,
                10.0,
                t1 - t0,
                h,
                N_MAX,
                u32::MAX,
                OutputType::Sparse,
            );
            let stats = s.integrate()?;
            Ok((stats, *s.y_out().last().unwrap_or(&y0)))
        }
        Method::Dop853 => {
            let mut s = Dop853::from_param(
                f,
                t0,
                t1,
                t1 - t0,
                y0,
                tol,
                tol,
                0.9,
                0.0,
                0.333,
                6.0,
                t1 - t0,
                h,
                N_MAX,
                u32::MAX,
                OutputType::Sparse,
            );
            let stats = s.integrate()?;
            Ok((stats, *s.y_out().last().unwrap_or(&y0)))
        }
    }
}

/// Run `drive` on `method` with rtol = atol = `tol`.
pub fn run(drive: &Drive, tol: f64, method: Method) -> Result<Run, String> {
    let vehicle = drive.vehicle;
    let evals = Cell::new(0u64);
    let fail = |e: IntegrationError| format!("{}: {e}", method.name());
    let mut boundaries = Vec::with_capacity(drive.modes.len() + 1);
    let mut events = Vec::new();
    let mut steps = 0u64;
    let mut y = Y::zeros();
    let mut top = TopSpeed::default();
    for m in &drive.modes {
        let segment = Segment {
            vehicle,
            mode: *m,
            evals: &evals,
        };
        boundaries.push((m.t0, y.into()));
        let mut t = m.t0;
        while t < m.t1 {
            let mut f0 = Y::zeros();
            vehicle.rhs(m, t, y.as_slice(), f0.as_mut_slice());
            top.restart(t, vehicle.speed(y.as_slice()), f0[MOMENTUM] / vehicle.mass);
            let mut watch = Watch {
                prev: (t, y, f0),
                crossing: None,
                top,
            };
            let watched = Watched {
                segment,
                watch: &mut watch,
            };
            let (stats, y_end) =
                integrate(method, watched, (t, y), m.t1, tol, 0.0).map_err(fail)?;
            steps += u64::from(stats.accepted_steps);
            top = watch.top;
            match watch.crossing {
                None => {
                    y = y_end;
                    t = m.t1;
                }
                Some(c) => {
                    let (tc, yc, work) = locate(method, segment, c, tol).map_err(fail)?;
                    steps += work;
                    events.push((tc, if c.root == 0 { 1 } else { -1 }));
                    t = tc;
                    y = yc;
                }
            }
        }
    }
    boundaries.push((drive.modes[drive.modes.len() - 1].t1, y.into()));
    Ok(Run {
        boundaries,
        events,
        top_speed: (top.t, top.v),
        steps,
        rhs_evals: evals.get(),
        jac_evals: None,
    })
}

/// The crossing inside `[c.ta, c.tb]` to 1e-12 s, by Illinois regula falsi on the method's own
/// solution there; returns the time just past the crossing, the state there and the steps
/// spent.
fn locate(
    method: Method,
    segment: Segment<'_>,
    c: Crossing,
    tol: f64,
) -> Result<(f64, Y, u64), IntegrationError> {
    const TIME_TOL: f64 = 1e-12;
    let v = segment.vehicle;
    let mut steps = 0u64;
    let h = c.tb - c.ta;
    // The state at a time inside the step.
    let mut model = ContinuousOutputModel::<f64, Y>::new();
    let mut at: Box<dyn FnMut(f64) -> Result<Y, IntegrationError>> = match method {
        Method::Dopri5 => {
            // Redo the step with the same h to get its dense output.
            let mut s = Dopri5::from_param(
                segment,
                c.ta,
                c.tb,
                h,
                c.ya,
                tol,
                tol,
                0.9,
                0.04,
                0.2,
                10.0,
                h,
                h,
                2_000_000,
                u32::MAX,
                OutputType::Continuous,
            );
            steps += u64::from(
                s.integrate_with_continuous_output_model(&mut model)?
                    .accepted_steps,
            );
            let model = &model;
            Box::new(move |t| Ok(model.evaluate(t).unwrap_or(c.ya)))
        }
        Method::Dop853 => Box::new(|t| {
            if t <= c.ta {
                return Ok(c.ya);
            }
            let (stats, y) = integrate(method, segment, (c.ta, c.ya), t, tol, t - c.ta)?;
            steps += u64::from(stats.accepted_steps);
            Ok(y)
        }),
    };
    let g = |y: &Y| v.band_edges(y.as_slice())[c.root];
    let (mut ta, mut ga) = (c.ta, g(&c.ya));
    let mut yb = at(c.tb)?;
    let (mut tb, mut gb) = (c.tb, g(&yb));
    let mut side = 0i8;
    while tb - ta > TIME_TOL && gb != 0.0 {
        let tm = (ta - ga * (tb - ta) / (gb - ga)).clamp(ta + 0.1 * TIME_TOL, tb - 0.1 * TIME_TOL);
        let tm = if tm.is_finite() { tm } else { 0.5 * (ta + tb) };
        let ym = at(tm)?;
        let gm = g(&ym);
        if (gm > 0.0) == (ga > 0.0) {
            (ta, ga) = (tm, gm);
            if side == -1 {
                gb *= 0.5;
            }
            side = -1;
        } else {
            (tb, gb, yb) = (tm, gm, ym);
            if side == 1 {
                ga *= 0.5;
            }
            side = 1;
        }
    }
    drop(at);
    Ok((tb, yb, steps))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫ cos t dt on a non-autonomous right-hand side. ode_solvers 0.6.2's DOP853 tableau has
    /// c12 = 0 instead of 1, so its twelfth stage sees the step's start time: order is lost on
    /// any non-autonomous problem (the bench's drive is one: θ ramps on four segments). When
    /// this test fails the crate is fixed, and the bench's note on Dop853 must go.
    #[test]
    fn dop853_of_ode_solvers_0_6_2_evaluates_a_stage_at_the_wrong_time() {
        struct Quadrature;
        impl System<f64, SVector<f64, 1>> for Quadrature {
            fn system(&self, t: f64, _y: &SVector<f64, 1>, dy: &mut SVector<f64, 1>) {
                dy[0] = t.cos();
            }
        }
        let tol = 1e-9;
        let error = |method| {
            let end = match method {
                Method::Dopri5 => {
                    let mut s = Dopri5::new(Quadrature, 0.0, 1.0, 1.0, SVector::zeros(), tol, tol);
                    s.set_output(OutputType::Sparse);
                    s.integrate().unwrap();
                    s.y_out().last().unwrap()[0]
                }
                Method::Dop853 => {
                    let mut s = Dop853::new(Quadrature, 0.0, 1.0, 1.0, SVector::zeros(), tol, tol);
                    s.set_output(OutputType::Sparse);
                    // The wrong stage also trips its stiffness test on this non-stiff problem.
                    if s.integrate().is_err() {
                        return f64::INFINITY;
                    }
                    s.y_out().last().unwrap()[0]
                }
            };
            (end - 1f64.sin()).abs()
        };
        assert!(
            error(Method::Dopri5) < 10.0 * tol,
            "{}",
            error(Method::Dopri5)
        );
        assert!(
            error(Method::Dop853) > 1e3 * tol,
            "{}",
            error(Method::Dop853)
        );
        // Autonomous problems do not see it: y' = y.
        struct Growth;
        impl System<f64, SVector<f64, 1>> for Growth {
            fn system(&self, _t: f64, y: &SVector<f64, 1>, dy: &mut SVector<f64, 1>) {
                dy[0] = y[0];
            }
        }
        let mut s = Dop853::new(Growth, 0.0, 1.0, 1.0, SVector::repeat(1.0), tol, tol);
        s.set_output(OutputType::Sparse);
        s.integrate().unwrap();
        let e = (s.y_out().last().unwrap()[0] - 1f64.exp()).abs();
        assert!(e < 10.0 * tol * 1f64.exp(), "{e}");
    }
}
