//! The drive on diffsol, written as its book writes hybrid problems with Rust closures.
//!
//! - One problem and one solver for the whole drive. The segment's modes live in a `Cell`
//!   the closures read: diffsol's parameters `p` would need `&mut` access to the problem,
//!   which the solver borrows for its whole life.
//! - Segment boundaries: `set_stop_time(t1)` and `step()` until `TstopReached`, then the new
//!   modes and `state_mut()` with dy = f(t, y) under them — the restart of the book's
//!   `performance-solver-events` example (BDF then starts again at order 1).
//! - Band edges: diffsol's root finder (`OdeBuilder::root`, SUNDIALS' modified secant on the
//!   solver's interpolant) on ω_w/δ ∓ 1, active only in brake segments (elsewhere the root
//!   functions are held at 1). At `RootFound(t)`: `state_mut_back(t)` moves the state to the
//!   crossing from the interpolant, dy is set to f(t, y) and stepping goes on: a restart.
//! - The analytic Jacobian through `rhs_implicit`'s Jacobian-vector product; diffsol forms
//!   the dense Jacobian from it column by column.
//! - Top speed: `state().dy` at step ends, and `interpolate_dy` bisected inside a step.

use std::cell::Cell;

use diffsol::{
    NalgebraLU, NalgebraMat, NalgebraVec, NonLinearOp, OdeBuilder, OdeEquations, OdeSolverMethod,
    OdeSolverStopReason, Op, Vector, VectorCommon,
};

use crate::drive::{Drive, MOMENTUM, Mode, N, State, Vehicle};
use crate::run::{Run, TopSpeed};

type M = NalgebraMat<f64>;
type V = NalgebraVec<f64>;
type LS = NalgebraLU<f64>;

/// diffsol's methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Variable-order BDF (NDF), Newton with the analytic Jacobian.
    Bdf,
    /// Tsitouras 5(4), explicit.
    Tsit45,
    /// TR-BDF2, an ESDIRK of order 2.
    TrBdf2,
    /// ESDIRK34, order 3.
    Esdirk34,
}

impl Method {
    /// Every method.
    pub const ALL: [Method; 4] = [
        Method::Bdf,
        Method::Tsit45,
        Method::TrBdf2,
        Method::Esdirk34,
    ];

    /// The name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Method::Bdf => "diffsol-bdf",
            Method::Tsit45 => "diffsol-tsit45",
            Method::TrBdf2 => "diffsol-tr-bdf2",
            Method::Esdirk34 => "diffsol-esdirk34",
        }
    }

    /// Whether it takes a Jacobian.
    pub fn implicit(self) -> bool {
        self != Method::Tsit45
    }
}

/// Run `drive` on `method` with rtol = atol = `tol`.
pub fn run(drive: &Drive, tol: f64, method: Method) -> Result<Run, String> {
    let vehicle = drive.vehicle;
    let mode = Cell::new(drive.modes[0]);
    let mut problem = OdeBuilder::<M>::new()
        .t0(drive.t0())
        .rtol(tol)
        .atol([tol; N])
        .rhs_implicit(
            |y, _p, t, dy| vehicle.rhs(&mode.get(), t, y, dy),
            |y, _p, t, v, jv| vehicle.jacobian_times(&mode.get(), t, y, v, jv),
        )
        .root(
            |y, _p, _t, g| {
                if mode.get().brakes {
                    g.copy_from_slice(&vehicle.band_edges(y));
                } else {
                    g.fill(1.0);
                }
            },
            2,
        )
        .init(|_p, _t, y| y.fill(0.0), N)
        .build()
        .map_err(|e| e.to_string())?;
    // diffsol stops at 5000 steps by default; the explicit method needs ~34 000 in the full
    // stop's brake band. evsim's budget.
    problem.ode_options.max_number_timesteps = 2_000_000;
    let fail = |e: diffsol::DiffsolError| format!("{}: {e}", method.name());
    let mut run = match method {
        Method::Bdf => drive_on(problem.bdf::<LS>().map_err(fail)?, drive, &mode, Some(1)),
        Method::Tsit45 => drive_on(problem.tsit45().map_err(fail)?, drive, &mode, None),
        Method::TrBdf2 => drive_on(problem.tr_bdf2::<LS>().map_err(fail)?, drive, &mode, None),
        Method::Esdirk34 => drive_on(problem.esdirk34::<LS>().map_err(fail)?, drive, &mode, None),
    }
    .map_err(fail)?;
    let stats = problem.eqn.rhs().statistics();
    run.rhs_evals = stats.number_of_calls as u64;
    // Each dense Jacobian is built from N products J e_k.
    run.jac_evals = method
        .implicit()
        .then_some(stats.number_of_matrix_evals as u64);
    Ok(run)
}

fn state_of(v: &V) -> State {
    let mut s = [0.0; N];
    s.copy_from_slice(v.inner().as_slice());
    s
}

/// Integrate the drive segment by segment on `solver`, whose problem reads its modes from
/// `mode`; after a restart the method runs at `restart_order` (`None`: its fixed order).
fn drive_on<'a, Eqn, S>(
    mut solver: S,
    drive: &Drive,
    mode: &Cell<Mode>,
    restart_order: Option<usize>,
) -> Result<Run, diffsol::DiffsolError>
where
    Eqn: OdeEquations<T = f64, V = V, M = M, C = diffsol::NalgebraContext> + 'a,
    S: OdeSolverMethod<'a, Eqn>,
{
    let vehicle: Vehicle = drive.vehicle;
    let mut boundaries = Vec::with_capacity(drive.modes.len() + 1);
    let mut events = Vec::new();
    let mut top = TopSpeed::default();
    let mut dy = V::zeros(N, Default::default());
    let mut work = V::zeros(N, Default::default());
    let mut accel_at = V::zeros(N, Default::default());
    let order = restart_order.unwrap_or_else(|| solver.order());
    for (k, m) in drive.modes.iter().enumerate() {
        if k > 0 {
            mode.set(*m);
            restart(&mut solver, &mut dy, order)?;
        }
        let t0 = solver.state().t;
        let y0 = state_of(solver.state().y);
        boundaries.push((t0, y0));
        top.restart(
            t0,
            vehicle.speed(&y0),
            solver.state().dy.get_index(MOMENTUM) / vehicle.mass,
        );
        solver.set_stop_time(m.t1)?;
        loop {
            let reason = solver.step()?;
            if let OdeSolverStopReason::RootFound(t_root, root) = reason {
                solver.state_mut_back(t_root)?;
                let y = state_of(solver.state().y);
                events.push((t_root, if root == 0 { 1 } else { -1 }));
                restart(&mut solver, &mut dy, order)?;
                top.restart(
                    t_root,
                    vehicle.speed(&y),
                    dy.get_index(MOMENTUM) / vehicle.mass,
                );
                continue;
            }
            // dv/dt at the step end from the interpolant: BDF's `state().dy` is the last
            // backward difference over h, not the derivative there.
            let t = solver.state().t;
            solver.interpolate_dy_inplace(t, &mut accel_at)?;
            let a = accel_at.get_index(MOMENTUM) / vehicle.mass;
            let v = vehicle.speed(solver.state().y.inner().as_slice());
            let solver_ref = &solver;
            top.step_end(t, v, a, |ta, tb| {
                locate_maximum(solver_ref, ta, tb, &mut work, vehicle.mass)
            });
            if reason == OdeSolverStopReason::TstopReached {
                break;
            }
        }
    }
    let end = solver.state();
    boundaries.push((end.t, state_of(end.y)));
    Ok(Run {
        boundaries,
        events,
        top_speed: (top.t, top.v),
        steps: solver.get_statistics().number_of_steps as u64,
        rhs_evals: 0,
        jac_evals: None,
    })
}

/// A restart at the solver's current point: dy = f(t, y) under the current modes, through
/// the problem's own operator (so diffsol counts the evaluation), and a fresh first step from
/// diffsol's own initial-step rule (Hairer–Wanner II.4.2, as a new solver would take) at the
/// order the method restarts with (1 for BDF). `state_mut()` marks the state as changed, so
/// the next `step()` rebuilds BDF's history and the root finder's lower bracket.
fn restart<'a, Eqn, S>(
    solver: &mut S,
    dy: &mut V,
    restart_order: usize,
) -> Result<(), diffsol::DiffsolError>
where
    Eqn: OdeEquations<T = f64, V = V, M = M, C = diffsol::NalgebraContext> + 'a,
    S: OdeSolverMethod<'a, Eqn>,
{
    let problem = solver.problem();
    let t = solver.state().t;
    problem.eqn.rhs().call_inplace(solver.state().y, t, dy);
    let mut state = solver.state_mut();
    state.dy.copy_from(dy);
    state.set_step_size(
        1.0,
        &problem.atol,
        problem.rtol,
        &problem.eqn,
        restart_order,
    );
    Ok(())
}

/// The speed maximum inside `[ta, tb]`: bisection on the interpolant's dv/dt.
fn locate_maximum<'a, Eqn, S>(
    solver: &S,
    ta: f64,
    tb: f64,
    work: &mut V,
    mass: f64,
) -> Option<(f64, f64)>
where
    Eqn: OdeEquations<T = f64, V = V, M = M, C = diffsol::NalgebraContext> + 'a,
    S: OdeSolverMethod<'a, Eqn>,
{
    let (mut a, mut b) = (ta, tb);
    solver.interpolate_dy_inplace(a, work).ok()?;
    if work.get_index(MOMENTUM) <= 0.0 {
        return None;
    }
    while b - a > 4.0 * f64::EPSILON * b.abs().max(1.0) {
        let mid = 0.5 * (a + b);
        if mid <= a || mid >= b {
            break;
        }
        solver.interpolate_dy_inplace(mid, work).ok()?;
        if work.get_index(MOMENTUM) > 0.0 {
            a = mid;
        } else {
            b = mid;
        }
    }
    let t = 0.5 * (a + b);
    solver.interpolate_inplace(t, work).ok()?;
    Some((t, work.get_index(MOMENTUM) / mass))
}
