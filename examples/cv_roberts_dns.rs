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
//! `cvRoberts_dns.out` line by line (`tests/sundials_examples.rs` does).

use evsim::cvode::{Cvode, CvodeConfig, Outcome, RootDirection, Task};
use evsim::ode::{AbsTol, CallbackResult, OdeSystem, Tolerances};
use nalgebra::DMatrixViewMut;

#[path = "common/c_format.rs"]
mod c_format;
use c_format::exp as c_exp;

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

    // CVodePrintAllStats(cvode_mem, stdout, SUN_OUTPUTFORMAT_TABLE)
    println!("\nFinal Statistics:\n{}", solver.cvode_stats());
    Ok(())
}
