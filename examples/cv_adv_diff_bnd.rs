//! SUNDIALS' `cvAdvDiff_bnd.c` (examples/cvode/serial), written against evsim's safe CVODE API.
//!
//! The 2-D advection-diffusion equation
//!
//! ```text
//! du/dt = d²u/dx² + 0.5 du/dx + d²u/dy²
//! ```
//!
//! on 0 ≤ x ≤ 2, 0 ≤ y ≤ 1 with u = 0 on the boundary, central differences on a 10×5 interior
//! mesh (50 equations), u(0) = x(2 − x)y(1 − y)e^(5xy). BDF with Newton on a band linear
//! solver (both half-bandwidths 5) and the band user Jacobian; rtol = 0, atol = 1e-5; output
//! every 0.1 up to t = 1. Prints what the C program prints (`tests/sundials_examples.rs`
//! compares it with `cvAdvDiff_bnd.out`).

use evsim::cvode::{Cvode, CvodeConfig, LinearSolverKind, Task};
use evsim::ode::{BandMatrixMut, CallbackResult, OdeSystem, Tolerances};

#[path = "common/c_format.rs"]
mod c_format;
use c_format::{exp_w, fixed_w, g};

const XMAX: f64 = 2.0;
const YMAX: f64 = 1.0;
const MX: usize = 10;
const MY: usize = 5;
const NEQ: usize = MX * MY;
const ATOL: f64 = 1.0e-5;
const T0: f64 = 0.0;
const T1: f64 = 0.1;
const DTOUT: f64 = 0.1;
const NOUT: usize = 10;

/// u at mesh point (i, j), 1 ≤ i ≤ MX, 1 ≤ j ≤ MY, ordered by y within x (C's `IJth`).
fn ij(i: usize, j: usize) -> usize {
    (j - 1) + (i - 1) * MY
}

/// The grid's coefficients (C's `UserData`).
struct AdvectionDiffusion {
    dx: f64,
    dy: f64,
    hdcoef: f64,
    hacoef: f64,
    vdcoef: f64,
}

impl AdvectionDiffusion {
    fn new() -> Self {
        let dx = XMAX / (MX + 1) as f64;
        let dy = YMAX / (MY + 1) as f64;
        AdvectionDiffusion {
            dx,
            dy,
            hdcoef: 1.0 / (dx * dx),
            hacoef: 0.5 / (2.0 * dx),
            vdcoef: 1.0 / (dy * dy),
        }
    }

    fn initial_condition(&self) -> Vec<f64> {
        let mut u = vec![0.0; NEQ];
        for j in 1..=MY {
            let y = j as f64 * self.dy;
            for i in 1..=MX {
                let x = i as f64 * self.dx;
                u[ij(i, j)] = x * (XMAX - x) * y * (YMAX - y) * (5.0 * x * y).exp();
            }
        }
        u
    }
}

impl OdeSystem for AdvectionDiffusion {
    fn dim(&self) -> usize {
        NEQ
    }

    fn rhs(&mut self, _t: f64, u: &[f64], udot: &mut [f64]) -> CallbackResult {
        let (hordc, horac, verdc) = (self.hdcoef, self.hacoef, self.vdcoef);
        for j in 1..=MY {
            for i in 1..=MX {
                let uij = u[ij(i, j)];
                let udn = if j == 1 { 0.0 } else { u[ij(i, j - 1)] };
                let uup = if j == MY { 0.0 } else { u[ij(i, j + 1)] };
                let ult = if i == 1 { 0.0 } else { u[ij(i - 1, j)] };
                let urt = if i == MX { 0.0 } else { u[ij(i + 1, j)] };
                let hdiff = hordc * (ult - 2.0 * uij + urt);
                let hadv = horac * (urt - ult);
                let vdiff = verdc * (uup - 2.0 * uij + udn);
                udot[ij(i, j)] = hdiff + hadv + vdiff;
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
        _u: &[f64],
        _fu: &[f64],
        mut jac: BandMatrixMut<'_>,
    ) -> CallbackResult {
        let (hordc, horac, verdc) = (self.hdcoef, self.hacoef, self.vdcoef);
        for j in 1..=MY {
            for i in 1..=MX {
                let k = ij(i, j);
                jac[(k, k)] = -2.0 * (verdc + hordc);
                if i != 1 {
                    jac[(k - MY, k)] = hordc + horac;
                }
                if i != MX {
                    jac[(k + MY, k)] = hordc - horac;
                }
                if j != 1 {
                    jac[(k - 1, k)] = verdc;
                }
                if j != MY {
                    jac[(k + 1, k)] = verdc;
                }
            }
        }
        Ok(())
    }
}

fn max_norm(u: &[f64]) -> f64 {
    u.iter().fold(0.0, |m, v| m.max(v.abs()))
}

fn main() -> Result<(), evsim::ode::SolverError> {
    let problem = AdvectionDiffusion::new();
    let u0 = problem.initial_condition();
    let (reltol, abstol) = (0.0, ATOL);
    let config = CvodeConfig {
        tolerances: Tolerances::new(reltol, abstol),
        // Storage for the band LU's fill-in is SUNBandMatrix's business; the Jacobian's
        // half-bandwidths are MY both ways.
        linear_solver: LinearSolverKind::Band {
            upper: MY,
            lower: MY,
        },
        ..Default::default()
    };
    let mut solver = Cvode::new(problem, T0, &u0, &config)?;

    println!("\n2-D Advection-Diffusion Equation");
    println!("Mesh dimensions = {MX} X {MY}");
    println!("Total system size = {NEQ}");
    println!(
        "Tolerance parameters: reltol = {}   abstol = {}\n",
        g(reltol),
        g(abstol)
    );
    println!(
        "At t = {}      max.norm(u) ={} ",
        g(T0),
        exp_w(max_norm(&u0), 14, 6)
    );

    let mut u = vec![0.0; NEQ];
    let mut tout = T1;
    for _ in 1..=NOUT {
        match solver.solve(tout, &mut u, Task::Normal) {
            Ok((t, _)) => {
                let nst = solver.cvode_stats().steps;
                println!(
                    "At t = {}   max.norm(u) ={}   nst = {nst:4}",
                    fixed_w(t, 4, 2),
                    exp_w(max_norm(&u), 14, 6)
                );
            }
            Err(err) => {
                eprintln!("\nSUNDIALS_ERROR: CVode() failed: {err}\n");
                break;
            }
        }
        tout += DTOUT;
    }

    let s = solver.cvode_stats();
    println!("\nFinal Statistics:");
    println!(
        "nst = {:<6} nfe  = {:<6} nsetups = {:<6} nfeLS = {:<6} nje = {}",
        s.steps, s.rhs_evals, s.ls_setups, s.ls_rhs_evals, s.jac_evals
    );
    println!(
        "nni = {:<6} ncfn = {:<6} netf = {}",
        s.nonlinear_iters, s.nonlinear_conv_failures, s.error_test_failures
    );
    Ok(())
}
