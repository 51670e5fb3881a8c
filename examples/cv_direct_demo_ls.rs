//! SUNDIALS' `cvDirectDemo_ls.c` (examples/cvode/serial), written against evsim's safe CVODE
//! API: every combination of method, nonlinear solver and direct linear solver the C program
//! runs, on two problems.
//!
//! - Problem 1, the Van der Pol oscillator `x'' − 3(1 − x²)x' + x = 0`, x(0) = 2, x'(0) = 0:
//!   Adams and BDF, each with fixed-point iteration and with Newton on a dense user Jacobian,
//!   a dense difference-quotient Jacobian and the diagonal approximation.
//! - Problem 2, `y' = A y` with A banded lower triangular (a 5×5 grid of 2-D advection):
//!   Adams and BDF, each with fixed-point iteration and with Newton on the diagonal
//!   approximation, a band user Jacobian and a band difference-quotient Jacobian.
//!
//! All runs use rtol = 0 and atol = 1e-6. The C program reuses one CVODE memory through
//! `CVodeReInit`, swapping solvers in between; here each run is a new solver, which CVODE
//! treats the same. The output is the C program's, line for line (`tests/sundials_examples.rs`
//! compares it with `cvDirectDemo_ls.out`). The "CVode … workspace length" lines are those of
//! the CVODES library the wrapper runs on, as in `cvsDirectDemo_ls.out`.

use evsim::cvode::{
    Cvode, CvodeConfig, JacobianSource, LinearSolverKind, Method, NonlinearSolverKind, Task,
};
use evsim::ode::{BandMatrixMut, CallbackResult, Integrator, OdeSystem, Tolerances};
use nalgebra::DMatrixViewMut;

#[path = "common/c_format.rs"]
mod c_format;
use c_format::{exp_w, fixed_w, g};

const ATOL: f64 = 1.0e-6;
const RTOL: f64 = 0.0;

const P1_NEQ: usize = 2;
const P1_ETA: f64 = 3.0;
const P1_NOUT: usize = 4;
const P1_T0: f64 = 0.0;
const P1_T1: f64 = 1.39283880203;
const P1_DTOUT: f64 = 2.214773875;
const P1_TOL_FACTOR: f64 = 1.0e4;

const P2_MESHX: usize = 5;
const P2_MESHY: usize = 5;
const P2_NEQ: usize = P2_MESHX * P2_MESHY;
const P2_ALPH1: f64 = 1.0;
const P2_ALPH2: f64 = 1.0;
const P2_NOUT: usize = 5;
const P2_ML: usize = 5;
const P2_MU: usize = 0;
const P2_T0: f64 = 0.0;
const P2_T1: f64 = 0.01;
const P2_TOUT_MULT: f64 = 10.0;
const P2_TOL_FACTOR: f64 = 1.0e3;

/// The C program's `miter`: which iteration and linear solver a run uses.
#[derive(Clone, Copy, PartialEq)]
enum Miter {
    Func,
    DenseUser,
    DenseDq,
    Diag,
    BandUser,
    BandDq,
}

/// Problem 1: the Van der Pol oscillator as a first-order system.
struct VanDerPol;

impl OdeSystem for VanDerPol {
    fn dim(&self) -> usize {
        P1_NEQ
    }

    fn rhs(&mut self, _t: f64, y: &[f64], ydot: &mut [f64]) -> CallbackResult {
        let (y0, y1) = (y[0], y[1]);
        ydot[0] = y1;
        ydot[1] = (1.0 - y0 * y0) * P1_ETA * y1 - y0;
        Ok(())
    }

    fn has_jacobian(&self) -> bool {
        true
    }

    fn jacobian(
        &mut self,
        _t: f64,
        y: &[f64],
        _fy: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        let (y0, y1) = (y[0], y[1]);
        j[(0, 1)] = 1.0;
        j[(1, 0)] = -2.0 * P1_ETA * y0 * y1 - 1.0;
        j[(1, 1)] = P1_ETA * (1.0 - y0 * y0);
        Ok(())
    }
}

/// Problem 2: `y' = A y` on the 5×5 grid, lower triangular with bandwidth 5.
struct Advection;

impl OdeSystem for Advection {
    fn dim(&self) -> usize {
        P2_NEQ
    }

    fn rhs(&mut self, _t: f64, y: &[f64], ydot: &mut [f64]) -> CallbackResult {
        for j in 0..P2_MESHY {
            for i in 0..P2_MESHX {
                let k = i + j * P2_MESHX;
                let mut d = -2.0 * y[k];
                if i != 0 {
                    d += P2_ALPH1 * y[k - 1];
                }
                if j != 0 {
                    d += P2_ALPH2 * y[k - P2_MESHX];
                }
                ydot[k] = d;
            }
        }
        Ok(())
    }

    fn has_band_jacobian(&self) -> bool {
        true
    }

    fn band_jacobian(
        &mut self,
        _t: f64,
        _y: &[f64],
        _fy: &[f64],
        mut jac: BandMatrixMut<'_>,
    ) -> CallbackResult {
        for j in 0..P2_MESHY {
            for i in 0..P2_MESHX {
                let k = i + j * P2_MESHX;
                jac[(k, k)] = -2.0;
                if i != P2_MESHX - 1 {
                    jac[(k + 1, k)] = P2_ALPH1;
                }
                if j != P2_MESHY - 1 {
                    jac[(k + P2_MESHX, k)] = P2_ALPH2;
                }
            }
        }
        Ok(())
    }
}

/// The exact solution of problem 2 against `y`: max |y − y_exact(t)|.
fn max_error(y: &[f64], t: f64) -> f64 {
    if t == 0.0 {
        return 0.0;
    }
    let ex = if t <= 30.0 { (-2.0 * t).exp() } else { 0.0 };
    let (mut max, mut jfact_inv) = (0.0f64, 1.0);
    for j in 0..P2_MESHY {
        let mut ifact_inv = 1.0;
        for i in 0..P2_MESHX {
            let k = i + j * P2_MESHX;
            let yt = t.powf((i + j) as f64) * ex * ifact_inv * jfact_inv;
            let er = (y[k] - yt).abs();
            if er > max {
                max = er;
            }
            ifact_inv /= (i + 1) as f64;
        }
        jfact_inv /= (j + 1) as f64;
    }
    max
}

/// The solver configuration of one run (C's `PrepareNextRun`), and its header lines.
fn prepare_next_run(method: Method, miter: Miter) -> CvodeConfig {
    print!("\n\n-------------------------------------------------------------");
    print!("\n\nLinear Multistep Method : ");
    println!(
        "{}",
        if method == Method::Adams {
            "ADAMS"
        } else {
            "BDF"
        }
    );
    print!("Iteration               : ");
    let mut config = CvodeConfig {
        method,
        tolerances: Tolerances::new(RTOL, ATOL),
        ..Default::default()
    };
    if miter == Miter::Func {
        println!("FIXEDPOINT");
        config.nonlinear_solver = NonlinearSolverKind::FixedPoint {
            acceleration_vectors: 0,
        };
        return config;
    }
    println!("NEWTON");
    print!("Linear Solver           : ");
    let band = LinearSolverKind::Band {
        upper: P2_MU,
        lower: P2_ML,
    };
    let (label, linear_solver, jacobian) = match miter {
        Miter::DenseUser => (
            "Dense, User-Supplied Jacobian",
            LinearSolverKind::Dense,
            JacobianSource::Analytic,
        ),
        Miter::DenseDq => (
            "Dense, Difference Quotient Jacobian",
            LinearSolverKind::Dense,
            JacobianSource::DifferenceQuotient,
        ),
        Miter::Diag => (
            "Diagonal Jacobian",
            LinearSolverKind::Diagonal,
            JacobianSource::Analytic,
        ),
        Miter::BandUser => (
            "Band, User-Supplied Jacobian",
            band,
            JacobianSource::Analytic,
        ),
        Miter::BandDq => (
            "Band, Difference Quotient Jacobian",
            band,
            JacobianSource::DifferenceQuotient,
        ),
        Miter::Func => unreachable!("handled above"),
    };
    println!("{label}");
    config.linear_solver = linear_solver;
    config.jacobian = jacobian;
    config
}

fn print_err_output(tol_factor: f64) {
    print!("\n\n Error exceeds {} * tolerance \n\n", g(tol_factor));
}

fn print_final_stats<P: OdeSystem>(solver: &Cvode<P>, miter: Miter, ero: f64) {
    let s = solver.cvode_stats();
    println!("\n Final statistics for this run:\n");
    println!(
        " CVode real workspace length              = {:4} ",
        s.workspace.real
    );
    println!(
        " CVode integer workspace length           = {:4} ",
        s.workspace.integer
    );
    println!(" Number of steps                          = {:4} ", s.steps);
    println!(
        " Number of f-s                            = {:4} ",
        s.rhs_evals
    );
    println!(
        " Number of setups                         = {:4} ",
        s.ls_setups
    );
    println!(
        " Number of nonlinear iterations           = {:4} ",
        s.nonlinear_iters
    );
    println!(
        " Number of nonlinear convergence failures = {:4} ",
        s.nonlinear_conv_failures
    );
    println!(
        " Number of error test failures            = {:4} \n",
        s.error_test_failures
    );
    if miter != Miter::Func {
        let ls = s.linear_solver_workspace.unwrap_or_default();
        // The diagonal solver has no Jacobian counter: C prints its setups there.
        let nje = if miter == Miter::Diag {
            s.ls_setups
        } else {
            s.jac_evals
        };
        println!(" Linear solver real workspace length      = {:4} ", ls.real);
        println!(
            " Linear solver integer workspace length   = {:4} ",
            ls.integer
        );
        println!(" Number of Jacobian evaluations           = {:4} ", nje);
        println!(
            " Number of f evals. in linear solver      = {:4} \n",
            s.ls_rhs_evals
        );
    }
    println!(" Error overrun = {} ", fixed_w(ero, 0, 3));
}

/// One solve to `tout`, as the C program does it: the solution where CVODE stopped is
/// printed even when it failed. Returns the time, the state, and whether it succeeded.
fn solve<P: OdeSystem>(solver: &mut Cvode<P>, tout: f64, y: &mut [f64]) -> (f64, bool) {
    match solver.solve(tout, y, Task::Normal) {
        Ok((t, _)) => (t, true),
        Err(err) => {
            eprintln!("\nSUNDIALS_ERROR: CVode() failed: {err}\n");
            y.copy_from_slice(solver.y());
            (solver.t(), false)
        }
    }
}

fn problem1() -> Result<usize, evsim::ode::SolverError> {
    let mut nerr = 0;
    println!("Demonstration program for CVODE package - direct linear solvers");
    print!("\n\n");
    println!("Problem 1: Van der Pol oscillator");
    println!(" xdotdot - 3*(1 - x^2)*xdot + x = 0, x(0) = 2, xdot(0) = 0");
    print!(
        " neq = {P1_NEQ},  reltol = {},  abstol = {}",
        c_format::general(RTOL, 2),
        c_format::general(ATOL, 2)
    );
    for method in [Method::Adams, Method::Bdf] {
        for miter in [Miter::Func, Miter::DenseUser, Miter::DenseDq, Miter::Diag] {
            let mut ero: f64 = 0.0;
            let config = prepare_next_run(method, miter);
            let mut solver = Cvode::new(VanDerPol, P1_T0, &[2.0, 0.0], &config)?;
            print!("\n     t           x              xdot         qu     hu \n");
            let mut y = [0.0; P1_NEQ];
            let mut tout = P1_T1;
            for iout in 1..=P1_NOUT {
                let (t, ok) = solve(&mut solver, tout, &mut y);
                let stats = solver.stats();
                println!(
                    "{}    {}   {}   {:2}    {}",
                    fixed_w(t, 10, 5),
                    exp_w(y[0], 12, 5),
                    exp_w(y[1], 12, 5),
                    stats.last_order,
                    exp_w(stats.last_step, 6, 4)
                );
                if !ok {
                    nerr += 1;
                    break;
                }
                if iout % 2 == 0 {
                    let er = y[0].abs() / ATOL;
                    ero = ero.max(er);
                    if er > P1_TOL_FACTOR {
                        nerr += 1;
                        print_err_output(P1_TOL_FACTOR);
                    }
                }
                tout += P1_DTOUT;
            }
            print_final_stats(&solver, miter, ero);
        }
    }
    Ok(nerr)
}

fn problem2() -> Result<usize, evsim::ode::SolverError> {
    let mut nerr = 0;
    print!("\n\n-------------------------------------------------------------");
    print!("\n-------------------------------------------------------------");
    println!("\n\nProblem 2: ydot = A * y, where A is a banded lower");
    println!("triangular matrix derived from 2-D advection PDE\n");
    println!(" neq = {P2_NEQ}, ml = {P2_ML}, mu = {P2_MU}");
    print!(
        " itol = CV_SS, reltol = {}, abstol = {}",
        c_format::general(RTOL, 2),
        c_format::general(ATOL, 2)
    );
    for method in [Method::Adams, Method::Bdf] {
        for miter in [Miter::Func, Miter::Diag, Miter::BandUser, Miter::BandDq] {
            let mut ero: f64 = 0.0;
            let config = prepare_next_run(method, miter);
            let mut y0 = [0.0; P2_NEQ];
            y0[0] = 1.0;
            let mut solver = Cvode::new(Advection, P2_T0, &y0, &config)?;
            print!("\n      t        max.err      qu     hu \n");
            let mut y = [0.0; P2_NEQ];
            let mut tout = P2_T1;
            for _ in 1..=P2_NOUT {
                let (t, ok) = solve(&mut solver, tout, &mut y);
                let erm = max_error(&y, t);
                let stats = solver.stats();
                println!(
                    "{}  {}   {:2}   {}",
                    fixed_w(t, 10, 3),
                    exp_w(erm, 12, 4),
                    stats.last_order,
                    exp_w(stats.last_step, 12, 4)
                );
                if !ok {
                    nerr += 1;
                    break;
                }
                let er = erm / ATOL;
                ero = ero.max(er);
                if er > P2_TOL_FACTOR {
                    nerr += 1;
                    print_err_output(P2_TOL_FACTOR);
                }
                tout *= P2_TOUT_MULT;
            }
            print_final_stats(&solver, miter, ero);
        }
    }
    Ok(nerr)
}

fn main() -> Result<(), evsim::ode::SolverError> {
    let nerr = problem1()? + problem2()?;
    print!("\n\n-------------------------------------------------------------");
    print!("\n-------------------------------------------------------------");
    println!("\n\n Number of errors encountered = {nerr} ");
    Ok(())
}
