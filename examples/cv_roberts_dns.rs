//! SUNDIALS' `cvRoberts_dns.c` (examples/cvode/serial), written against evsim's safe CVODE API.
//!
//! The Robertson chemical kinetics problem, stiff, with two root functions:
//!
//! ```text
//! dy1/dt = -0.04 y1 + 1e4 y2 y3
//! dy2/dt =  0.04 y1 - 1e4 y2 y3 - 3e7 y2^2
//! dy3/dt =  3e7 y2^2
//! g1 = y1 - 1e-4,  g2 = y3 - 0.01
//! ```
//!
//! on 0 <= t <= 4e10, BDF with a dense user Jacobian, rtol 1e-4 and atol (1e-8, 1e-14, 1e-6).
//! Prints the same lines as the C program, so its output can be compared with
//! `cvRoberts_dns.out` line by line (`tests/cv_roberts_dns.rs` does).

use evsim::cvode::{Cvode, CvodeConfig, Outcome, RootDirection, Task};
use evsim::ode::{AbsTol, CallbackResult, Integrator, OdeSystem, Tolerances};
use nalgebra::DMatrixViewMut;

const RTOL: f64 = 1.0e-4;
const ATOL: [f64; 3] = [1.0e-8, 1.0e-14, 1.0e-6];
const T0: f64 = 0.0;
const T1: f64 = 0.4;
const TMULT: f64 = 10.0;
const NOUT: usize = 12;

struct Roberts;

impl OdeSystem for Roberts {
    fn dim(&self) -> usize {
        3
    }

    fn rhs(&mut self, _t: f64, y: &[f64], ydot: &mut [f64]) -> CallbackResult {
        let yd1 = -0.04 * y[0] + 1.0e4 * y[1] * y[2];
        let yd3 = 3.0e7 * y[1] * y[1];
        ydot[0] = yd1;
        ydot[2] = yd3;
        ydot[1] = -yd1 - yd3;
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
        let (y2, y3) = (y[1], y[2]);
        j[(0, 0)] = -0.04;
        j[(0, 1)] = 1.0e4 * y3;
        j[(0, 2)] = 1.0e4 * y2;
        j[(1, 0)] = 0.04;
        j[(1, 1)] = -1.0e4 * y3 - 6.0e7 * y2;
        j[(1, 2)] = -1.0e4 * y2;
        j[(2, 1)] = 6.0e7 * y2;
        Ok(())
    }

    fn num_roots(&self) -> usize {
        2
    }

    fn roots(&mut self, _t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        g[0] = y[0] - 0.0001;
        g[1] = y[2] - 0.01;
        Ok(())
    }
}

/// C's `%.{prec}e`: the exponent has a sign and at least two digits.
fn c_exp(x: f64, prec: usize) -> String {
    let s = format!("{x:.prec$e}");
    let (mantissa, exponent) = s.split_once('e').expect("`{:e}` always has an exponent");
    let exponent: i32 = exponent.parse().expect("`{:e}` exponents are integers");
    let sign = if exponent < 0 { '-' } else { '+' };
    format!("{mantissa}e{sign}{:02}", exponent.abs())
}

/// C's `%.{prec}g`.
fn c_general(x: f64, prec: usize) -> String {
    if x == 0.0 {
        return "0".into();
    }
    let exp_form = format!("{x:.*e}", prec - 1);
    let exponent: i32 = exp_form
        .split_once('e')
        .map_or(0, |(_, e)| e.parse().unwrap_or(0));
    let strip = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if exponent < -4 || exponent >= prec as i32 {
        let s = c_exp(x, prec - 1);
        let (m, e) = s.split_once('e').expect("c_exp has an exponent");
        format!("{}e{e}", strip(m.to_string()))
    } else {
        let decimals = (prec as i32 - 1 - exponent).max(0) as usize;
        strip(format!("{x:.decimals$}"))
    }
}

fn print_output(t: f64, y: &[f64]) {
    println!(
        "At t = {}      y ={:>14}  {:>14}  {:>14}",
        c_exp(t, 4),
        c_exp(y[0], 6),
        c_exp(y[1], 6),
        c_exp(y[2], 6)
    );
}

fn main() -> Result<(), evsim::ode::SolverError> {
    let config = CvodeConfig {
        tolerances: Tolerances {
            rtol: RTOL,
            atol: AbsTol::Vector(ATOL.to_vec()),
        },
        native_roots: true,
        root_directions: Some(vec![RootDirection::Either; 2]),
        ..Default::default()
    };
    let mut solver = Cvode::new(Roberts, T0, &[1.0, 0.0, 0.0], &config)?;

    println!(" \n3-species kinetics problem\n");
    let mut y = [0.0; 3];
    let (mut iout, mut tout) = (0, T1);
    loop {
        match solver.solve(tout, &mut y, Task::Normal) {
            Ok((t, outcome)) => {
                print_output(t, &y);
                match outcome {
                    Outcome::Roots(hits) => {
                        let mut found = [0i32; 2];
                        for hit in hits {
                            found[hit.index] = if hit.direction == RootDirection::Increasing {
                                1
                            } else {
                                -1
                            };
                        }
                        println!("    rootsfound[] = {:3} {:3}", found[0], found[1]);
                    }
                    Outcome::Reached | Outcome::StopTime => {
                        iout += 1;
                        tout *= TMULT;
                    }
                }
            }
            Err(err) => {
                eprintln!("\nSUNDIALS_ERROR: {err}\n");
                break;
            }
        }
        if iout == NOUT {
            break;
        }
    }

    let stats = solver.stats();
    let int = |label: &str, v: u64| println!("{label:<29}= {v}");
    let real = |label: &str, v: f64| println!("{label:<29}= {}", c_general(v, 16));
    println!("\nFinal Statistics:");
    real("Current time", solver.internal_time());
    int("Steps", stats.steps);
    int("Error test fails", stats.error_test_failures);
    real("Initial step size", stats.initial_step);
    real("Last step size", stats.last_step);
    real("Current step size", stats.current_step);
    int("Last method order", stats.last_order.into());
    int("Current method order", stats.current_order.into());
    int("RHS fn evals", stats.rhs_evals);
    int("NLS iters", stats.nonlinear_iters);
    int("NLS fails", stats.nonlinear_conv_failures);
    real(
        "NLS iters per step",
        stats.nonlinear_iters as f64 / stats.steps as f64,
    );
    int("LS setups", stats.ls_setups);
    int("Jac fn evals", stats.jac_evals);
    int("LS RHS fn evals", stats.ls_rhs_evals);
    int("Root fn evals", stats.root_evals);
    Ok(())
}
