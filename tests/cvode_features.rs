//! The general CVODE features of the safe API, each against something independent: SUNDIALS'
//! published outputs (cvRoberts_dns_uw, _constraints and _negsol, run here as SUNDIALS runs
//! them), exact solutions, invariants, and the counts CVODE's documentation implies.
#![cfg(feature = "sundials")]

use std::path::Path;
use std::process::Command;

use evsim::cvode::{
    Constraint, Cvode, CvodeConfig, ErrorWeights, IterationLimits, JacobianSource,
    LinearSolverKind, LinearSolverStats, Method, NonlinearSolverKind, Outcome, Projection,
    ProjectionOptions, RootDirection, SUNDIALS_VERSION, Task,
};
use evsim::ode::{
    AbsTol, BandMatrixMut, CallbackError, CallbackResult, Integrator, OdeSystem, SolverError,
    StepControl, StepOutcome, Tolerances,
};
use evsim::reference::{Decay, Oscillator};
use nalgebra::DMatrixViewMut;

// ---------------------------------------------------------------------------------------
// Robertson's kinetics, as in SUNDIALS' cvRoberts_dns family.

#[derive(Clone)]
struct Roberts {
    /// cvRoberts_dns_negsol's switch: refuse (recoverably) states with a negative component.
    refuse_negative: bool,
    /// The uw and constraints variants have the analytic Jacobian, negsol does not.
    jacobian: bool,
    /// Root functions y1 − 1e-4 and y3 − 0.01 (not in negsol).
    roots: bool,
    /// cvRoberts_dns_uw's error weights: 1 / (rtol |y_i| + atol_i).
    weights: Option<(f64, [f64; 3])>,
}

impl OdeSystem for Roberts {
    fn dim(&self) -> usize {
        3
    }
    fn rhs(&mut self, _t: f64, y: &[f64], ydot: &mut [f64]) -> CallbackResult {
        if self.refuse_negative && y.iter().any(|v| *v < 0.0) {
            return Err(CallbackError::Recoverable("negative concentration".into()));
        }
        let yd1 = -0.04 * y[0] + 1.0e4 * y[1] * y[2];
        let yd3 = 3.0e7 * y[1] * y[1];
        ydot[0] = yd1;
        ydot[2] = yd3;
        ydot[1] = -yd1 - yd3;
        Ok(())
    }
    fn has_jacobian(&self) -> bool {
        self.jacobian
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
        if self.roots { 2 } else { 0 }
    }
    fn roots(&mut self, _t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        g[0] = y[0] - 0.0001;
        g[1] = y[2] - 0.01;
        Ok(())
    }
}

impl ErrorWeights for Roberts {
    fn error_weights(&mut self, y: &[f64], ewt: &mut [f64]) -> CallbackResult {
        let (rtol, atol) = self.weights.expect("weights configured");
        for i in 0..3 {
            let ww = rtol * y[i].abs() + atol[i];
            if ww <= 0.0 {
                return Err(CallbackError::Fatal("non-positive weight".into()));
            }
            ewt[i] = 1.0 / ww;
        }
        Ok(())
    }
}

/// C's `%.{prec}e`.
fn c_exp(x: f64, prec: usize) -> String {
    let s = format!("{x:.prec$e}");
    let (m, e) = s.split_once('e').unwrap();
    let e: i32 = e.parse().unwrap();
    format!("{m}e{}{:02}", if e < 0 { '-' } else { '+' }, e.abs())
}

/// The solution and root lines the C programs print, for 12 or 14 decades of output.
fn roberts_lines(solver: &mut Cvode<Roberts>, nout: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let (mut y, mut tout, mut iout) = ([0.0; 3], 0.4, 0);
    while iout < nout {
        // The C programs print whatever CVode hands back, failure or not.
        let (t, outcome) = match solver.solve(tout, &mut y, Task::Normal) {
            Ok(r) => r,
            Err(_) => (solver.t(), Outcome::Reached),
        };
        lines.push(format!(
            "At t = {}      y ={:>14}  {:>14}  {:>14}",
            c_exp(t, 4),
            c_exp(y[0], 6),
            c_exp(y[1], 6),
            c_exp(y[2], 6)
        ));
        if let Outcome::Roots(events) = outcome {
            let mut found = [0; 2];
            for e in events {
                found[e.index] = if e.direction == RootDirection::Increasing {
                    1
                } else {
                    -1
                };
            }
            lines.push(format!("    rootsfound[] = {:3} {:3}", found[0], found[1]));
        } else {
            iout += 1;
            tout *= 10.0;
        }
    }
    lines
}

/// The published output of a cvRoberts_dns variant for the SUNDIALS version bound.
fn published(name: &str) -> String {
    let file = match SUNDIALS_VERSION {
        (7, 1, 1) => format!("{name}-7.1.1.out"),
        _ => format!("{name}.out"),
    };
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data")
            .join(file),
    )
    .unwrap()
}

/// "name = value" pairs of the lines after `Final Statistics:` (each block).
fn final_stats(text: &str) -> Vec<Vec<(String, u64)>> {
    text.split("Final Statistics:")
        .skip(1)
        .map(|block| {
            let mut pairs = Vec::new();
            for line in block.lines().skip(1).take_while(|l| !l.trim().is_empty()) {
                let tokens: Vec<&str> = line.split_whitespace().collect();
                for w in tokens.windows(3) {
                    if w[1] == "=" {
                        pairs.push((w[0].to_string(), w[2].parse().unwrap()));
                    }
                }
            }
            pairs
        })
        .collect()
}

fn solution_lines(text: &str) -> Vec<String> {
    text.lines()
        .filter(|l| l.starts_with("At t =") || l.starts_with("    rootsfound"))
        .map(str::to_string)
        .collect()
}

fn roberts_config(atol: [f64; 3]) -> CvodeConfig {
    CvodeConfig {
        tolerances: Tolerances {
            rtol: 1e-4,
            atol: AbsTol::Vector(atol.to_vec()),
        },
        native_roots: true,
        ..Default::default()
    }
}

fn ours_stats(solver: &Cvode<Roberts>) -> Vec<(String, u64)> {
    let s = solver.cvode_stats();
    [
        ("nst", s.steps),
        ("nfe", s.rhs_evals),
        ("nsetups", s.ls_setups),
        ("nfeLS", s.ls_rhs_evals),
        ("nje", s.jac_evals),
        ("nni", s.nonlinear_iters),
        ("nnf", s.nonlinear_conv_failures),
        ("netf", s.error_test_failures),
        ("ncfn", s.step_solve_failures),
        ("nge", s.root_evals),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// Every pair the C program printed, with our value of the same counter.
fn assert_counters(ours: &[(String, u64)], theirs: &[(String, u64)], what: &str) {
    assert!(!theirs.is_empty());
    for (name, value) in theirs {
        let mine = ours.iter().find(|(k, _)| k == name).map(|(_, v)| *v);
        assert_eq!(mine, Some(*value), "{what}: counter {name}");
    }
}

/// cvRoberts_dns_uw: the error weights come from the problem (`CVodeWFtolerances`).
#[test]
fn user_error_weights_reproduce_cv_roberts_dns_uw() {
    let problem = Roberts {
        refuse_negative: false,
        jacobian: true,
        roots: true,
        weights: Some((1e-4, [1e-8, 1e-14, 1e-6])),
    };
    // The configured tolerances are replaced by the weights; make them different on purpose.
    let mut solver = Cvode::new(problem, 0.0, &[1.0, 0.0, 0.0], &roberts_config([1.0; 3])).unwrap();
    solver.use_error_weights().unwrap();
    let lines = roberts_lines(&mut solver, 12);
    let reference = published("cvRoberts_dns_uw");
    assert_eq!(lines, solution_lines(&reference));
    assert_counters(&ours_stats(&solver), &final_stats(&reference)[0], "uw");
}

#[test]
fn a_failing_error_weight_function_is_the_callbacks_error() {
    let problem = Roberts {
        refuse_negative: false,
        jacobian: true,
        roots: false,
        // A zero weight denominator: rtol 0 and atol 0.
        weights: Some((0.0, [0.0; 3])),
    };
    let mut solver = Cvode::new(problem, 0.0, &[1.0, 0.0, 0.0], &CvodeConfig::default()).unwrap();
    solver.use_error_weights().unwrap();
    let err = solver.solve(1.0, &mut [0.0; 3], Task::Normal).unwrap_err();
    let SolverError::Callback { what, t, source } = &err else {
        panic!("{err}")
    };
    assert_eq!(*what, "error weights");
    assert_eq!(*t, 0.0);
    assert!(source.to_string().contains("non-positive weight"), "{err}");
}

/// cvRoberts_dns_constraints: y ≥ 0 for every component (`CVodeSetConstraints`).
#[test]
fn constraints_reproduce_cv_roberts_dns_constraints() {
    let problem = Roberts {
        refuse_negative: false,
        jacobian: true,
        roots: true,
        weights: None,
    };
    let config = CvodeConfig {
        constraints: Some(vec![Constraint::NonNegative; 3]),
        ..roberts_config([1e-6, 1e-11, 1e-5])
    };
    let mut solver = Cvode::new(problem, 0.0, &[1.0, 0.0, 0.0], &config).unwrap();
    let lines = roberts_lines(&mut solver, 12);
    let reference = published("cvRoberts_dns_constraints");
    assert_eq!(lines, solution_lines(&reference));
    assert_counters(
        &ours_stats(&solver),
        &final_stats(&reference)[0],
        "constraints",
    );
    // The constraint held at every output (the unconstrained run goes negative: negsol).
    assert!(lines.iter().all(|l| !l.contains("y = -")));
}

/// cvRoberts_dns_negsol: once without, once with a right-hand side that refuses negative
/// states recoverably, restarted with `reinit`; its `ncfn` is CVodeGetNumStepSolveFails.
#[test]
fn recoverable_failures_and_a_restart_reproduce_cv_roberts_dns_negsol() {
    let problem = Roberts {
        refuse_negative: false,
        jacobian: false,
        roots: false,
        weights: None,
    };
    let config = CvodeConfig {
        native_roots: false,
        ..roberts_config([1e-7, 1e-13, 1e-5])
    };
    let reference = published("cvRoberts_dns_negsol");
    let cases: Vec<&str> = reference.split("Final Statistics:").collect();
    let expected_stats = final_stats(&reference);
    let mut solver = Cvode::new(problem, 0.0, &[1.0, 0.0, 0.0], &config).unwrap();
    for (case, refuse) in [false, true].into_iter().enumerate() {
        if refuse {
            solver.problem_mut().refuse_negative = true;
            solver.reinit(0.0, &[1.0, 0.0, 0.0]).unwrap();
        }
        let lines = roberts_lines(&mut solver, 14);
        assert_eq!(lines, solution_lines(cases[case]), "case {case}");
        assert_counters(&ours_stats(&solver), &expected_stats[case], "negsol");
    }
    // Case 2 refused steps and recovered: CVODE counts them as failed step solves.
    assert!(solver.cvode_stats().step_solve_failures > 0);
}

/// With one nonlinear iteration allowed per solve, every nonlinear solve CVODE starts makes
/// exactly one iteration. A solve either succeeds (the step then passes or fails its error
/// test) or fails to converge, so the iterations count the solves: nni = nst + netf + nnf.
/// With CVODE's default of three, solves iterate more and the identity breaks.
#[test]
fn the_nonlinear_iteration_limit_caps_the_iterations_per_solve() {
    let run = |limit: Option<u32>| {
        let problem = Roberts {
            refuse_negative: false,
            jacobian: true,
            roots: false,
            weights: None,
        };
        let config = CvodeConfig {
            limits: IterationLimits {
                max_nonlinear_iters: limit,
                ..Default::default()
            },
            step: StepControl {
                max_steps: Some(100_000),
                ..Default::default()
            },
            ..roberts_config([1e-8, 1e-14, 1e-6])
        };
        let mut s = Cvode::new(problem, 0.0, &[1.0, 0.0, 0.0], &config).unwrap();
        s.solve(4e10, &mut [0.0; 3], Task::Normal).unwrap();
        let st = s.cvode_stats();
        let solves = st.steps + st.error_test_failures + st.nonlinear_conv_failures;
        (st.nonlinear_iters, solves)
    };
    let (nni, solves) = run(Some(1));
    assert_eq!(nni, solves, "one iteration per nonlinear solve");
    let (nni, solves) = run(None);
    assert!(nni > solves, "default: {nni} iterations in {solves} solves");
}

// ---------------------------------------------------------------------------------------
// Linear and nonlinear solvers on the heat equation, whose semi-discretisation has an exact
// solution: sin(πx) is an eigenvector of the second-difference matrix.

/// u_t = u_xx on (0, 1), u = 0 at both ends, N interior points.
#[derive(Clone)]
struct Heat {
    n: usize,
}

impl Heat {
    fn dx(&self) -> f64 {
        1.0 / (self.n + 1) as f64
    }
    fn initial(&self) -> Vec<f64> {
        let dx = self.dx();
        (1..=self.n)
            .map(|i| (std::f64::consts::PI * i as f64 * dx).sin())
            .collect()
    }
    /// The semi-discrete solution from `initial`: e^{λt} sin(πx_i), λ = −(4/dx²) sin²(π dx/2).
    fn exact(&self, t: f64) -> Vec<f64> {
        let dx = self.dx();
        let lambda = -4.0 / (dx * dx) * (std::f64::consts::PI * dx / 2.0).sin().powi(2);
        self.initial()
            .iter()
            .map(|u| u * (lambda * t).exp())
            .collect()
    }
}

impl OdeSystem for Heat {
    fn dim(&self) -> usize {
        self.n
    }
    fn rhs(&mut self, _t: f64, u: &[f64], du: &mut [f64]) -> CallbackResult {
        let c = 1.0 / (self.dx() * self.dx());
        for i in 0..self.n {
            let left = if i > 0 { u[i - 1] } else { 0.0 };
            let right = if i + 1 < self.n { u[i + 1] } else { 0.0 };
            du[i] = c * (left - 2.0 * u[i] + right);
        }
        Ok(())
    }
    fn has_jacobian(&self) -> bool {
        true
    }
    fn jacobian(
        &mut self,
        _t: f64,
        _u: &[f64],
        _fu: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        let c = 1.0 / (self.dx() * self.dx());
        for i in 0..self.n {
            j[(i, i)] = -2.0 * c;
            if i > 0 {
                j[(i, i - 1)] = c;
                j[(i - 1, i)] = c;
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
        mut j: BandMatrixMut<'_>,
    ) -> CallbackResult {
        let c = 1.0 / (self.dx() * self.dx());
        for i in 0..self.n {
            j[(i, i)] = -2.0 * c;
            if i > 0 {
                j[(i, i - 1)] = c;
                j[(i - 1, i)] = c;
            }
        }
        Ok(())
    }
}

/// Dense, band and diagonal linear solvers, with user and difference-quotient Jacobians, all
/// reach the exact solution; their counters are the ones CVODE's algorithms imply.
#[test]
fn every_linear_solver_reaches_the_exact_heat_solution() {
    let heat = Heat { n: 20 };
    let exact = heat.exact(0.1);
    let tridiagonal = LinearSolverKind::Band { upper: 1, lower: 1 };
    for (linear_solver, jacobian) in [
        (LinearSolverKind::Dense, JacobianSource::Analytic),
        (LinearSolverKind::Dense, JacobianSource::DifferenceQuotient),
        (tridiagonal, JacobianSource::Analytic),
        (tridiagonal, JacobianSource::DifferenceQuotient),
        (LinearSolverKind::Diagonal, JacobianSource::Analytic),
    ] {
        let config = CvodeConfig {
            tolerances: Tolerances::new(1e-9, 1e-12),
            linear_solver,
            jacobian,
            step: StepControl {
                max_steps: Some(100_000),
                ..Default::default()
            },
            ..Default::default()
        };
        let what = format!("{linear_solver:?} {jacobian:?}");
        let mut s = Cvode::new(heat.clone(), 0.0, &heat.initial(), &config).unwrap();
        let mut u = vec![0.0; heat.n];
        s.solve(0.1, &mut u, Task::Normal).unwrap();
        let err = u
            .iter()
            .zip(&exact)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-8, "{what}: error {err}");
        let st = s.cvode_stats();
        let ls = st.linear_solver_workspace.expect("a linear solver");
        assert!(ls.real > 0, "{what}: workspace {ls:?}");
        match (linear_solver, jacobian) {
            (LinearSolverKind::Diagonal, _) => {
                assert_eq!(st.linear_solver, LinearSolverStats::Diagonal);
                // CVDiag forms its diagonal from one extra f per setup.
                assert_eq!(st.ls_rhs_evals, st.ls_setups, "{what}");
                assert_eq!(st.jac_evals, 0);
            }
            (_, JacobianSource::Analytic) => {
                assert!(st.jac_evals > 0, "{what}");
                assert_eq!(st.ls_rhs_evals, 0, "{what}");
            }
            (LinearSolverKind::Dense, JacobianSource::DifferenceQuotient) => {
                // One f per column.
                assert_eq!(st.ls_rhs_evals, heat.n as u64 * st.jac_evals, "{what}");
            }
            (LinearSolverKind::Band { upper, lower }, JacobianSource::DifferenceQuotient) => {
                // Columns in groups of mu + ml + 1: one f per group.
                let groups = (upper + lower + 1) as u64;
                assert_eq!(st.ls_rhs_evals, groups * st.jac_evals, "{what}");
            }
        }
    }
}

/// A band Jacobian that writes outside its band is a bug of the caller: the panic comes
/// back to the caller (after CVODE returned), it does not corrupt the matrix.
#[test]
fn a_band_jacobian_written_outside_its_band_panics_in_the_caller() {
    #[derive(Clone)]
    struct Sloppy(Heat);
    impl OdeSystem for Sloppy {
        fn dim(&self) -> usize {
            self.0.n
        }
        fn rhs(&mut self, t: f64, u: &[f64], du: &mut [f64]) -> CallbackResult {
            self.0.rhs(t, u, du)
        }
        fn has_band_jacobian(&self) -> bool {
            true
        }
        fn band_jacobian(
            &mut self,
            _t: f64,
            _u: &[f64],
            _fu: &[f64],
            mut j: BandMatrixMut<'_>,
        ) -> CallbackResult {
            j[(5, 0)] = 1.0;
            Ok(())
        }
    }
    let config = CvodeConfig {
        linear_solver: LinearSolverKind::Band { upper: 1, lower: 1 },
        ..Default::default()
    };
    let heat = Heat { n: 8 };
    let mut s = Cvode::new(Sloppy(heat.clone()), 0.0, &heat.initial(), &config).unwrap();
    let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        s.solve(0.1, &mut [0.0; 8], Task::Normal)
    }));
    let payload = caught.expect_err("the panic reaches the caller");
    let text = payload
        .downcast_ref::<String>()
        .cloned()
        .unwrap_or_default();
    assert!(text.contains("outside the 8x8 band matrix"), "{text}");
}

/// Fixed-point iteration (no linear solver at all), plain and with Anderson acceleration, on
/// a non-stiff oscillator with Adams.
#[test]
fn fixed_point_iteration_solves_a_nonstiff_problem_without_a_linear_solver() {
    let p = Oscillator { omega: 1.0 };
    let y0 = [1.0, 0.0];
    let t_end = 2.0 * std::f64::consts::PI;
    let exact = p.exact(y0, t_end);
    for m in [0, 3] {
        let config = CvodeConfig {
            method: Method::Adams,
            tolerances: Tolerances::new(1e-10, 1e-12),
            nonlinear_solver: NonlinearSolverKind::FixedPoint {
                acceleration_vectors: m,
            },
            step: StepControl {
                max_steps: Some(100_000),
                ..Default::default()
            },
            ..Default::default()
        };
        let mut s = Cvode::new(p, 0.0, &y0, &config).unwrap();
        let mut y = [0.0; 2];
        s.solve(t_end, &mut y, Task::Normal).unwrap();
        let err = (y[0] - exact[0]).abs().max((y[1] - exact[1]).abs());
        assert!(err < 1e-7, "m = {m}: error {err}");
        let st = s.cvode_stats();
        assert_eq!(st.linear_solver, LinearSolverStats::None);
        assert_eq!(st.linear_solver_workspace, None);
        assert_eq!((st.ls_setups, st.jac_evals), (0, 0), "m = {m}");
        assert!(st.nonlinear_iters >= st.steps, "m = {m}");
        // No Jacobian: every f CVODE evaluated is a fixed-point iteration or a step start.
        assert_eq!(s.stats().ls_rhs_evals, 0);
    }
}

// ---------------------------------------------------------------------------------------
// Projection: a rotation whose invariant, the unit circle, BDF alone does not keep.

#[derive(Clone, Copy)]
struct Rotation;

impl OdeSystem for Rotation {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        dy[0] = -y[1];
        dy[1] = y[0];
        Ok(())
    }
}

impl Projection for Rotation {
    fn project(
        &mut self,
        _t: f64,
        y: &[f64],
        corr: &mut [f64],
        _eps: f64,
        err: Option<&mut [f64]>,
    ) -> CallbackResult {
        let r = y[0].hypot(y[1]);
        let n = [y[0] / r, y[1] / r];
        corr[0] = n[0] - y[0];
        corr[1] = n[1] - y[1];
        if let Some(e) = err {
            // Keep the error's component tangent to the circle.
            let along = e[0] * n[0] + e[1] * n[1];
            e[0] -= along * n[0];
            e[1] -= along * n[1];
        }
        Ok(())
    }
}

/// Each step ends on the circle to rounding with projection; without it BDF drifts off.
#[test]
fn projection_keeps_the_solution_on_its_invariant() {
    let run = |project: bool| {
        let config = CvodeConfig {
            tolerances: Tolerances::new(1e-4, 1e-6),
            step: StepControl {
                max_steps: Some(100_000),
                ..Default::default()
            },
            stop_time: Some(100.0),
            ..Default::default()
        };
        let mut s = Cvode::new(Rotation, 0.0, &[1.0, 0.0], &config).unwrap();
        if project {
            s.set_projection(&ProjectionOptions::default()).unwrap();
        }
        let mut worst: f64 = 0.0;
        loop {
            let outcome = s.step().unwrap();
            let y = s.y();
            worst = worst.max((y[0].hypot(y[1]) - 1.0).abs());
            if outcome == StepOutcome::StopTime {
                break;
            }
        }
        // Still the solution (cos t, sin t) to the loose tolerance, after 16 turns.
        let y = s.y();
        assert!(
            (y[0] - 100f64.cos()).abs() < 0.05 && (y[1] - 100f64.sin()).abs() < 0.05,
            "{y:?}"
        );
        (worst, s.cvode_stats())
    };
    let (drift, plain) = run(false);
    let (kept, projected) = run(true);
    assert!(drift > 1e-3, "BDF alone drifts off the circle: {drift}");
    assert!(kept < 1e-14, "projected steps end on the circle: {kept}");
    let (evals, fails) = projected.projection.expect("projection counters");
    let attempts = projected.steps + projected.error_test_failures + projected.step_solve_failures;
    assert!(
        evals >= projected.steps && evals <= attempts,
        "{evals} in {attempts} attempts"
    );
    assert_eq!(fails, 0);
    assert_eq!(plain.projection, None);
    assert!(
        projected.to_string().contains("Projection fn evals"),
        "{projected}"
    );
}

#[test]
fn projection_needs_bdf() {
    let config = CvodeConfig {
        method: Method::Adams,
        ..Default::default()
    };
    let mut s = Cvode::new(Rotation, 0.0, &[1.0, 0.0], &config).unwrap();
    let err = s.set_projection(&ProjectionOptions::default()).unwrap_err();
    assert!(matches!(err, SolverError::InvalidOption { .. }), "{err}");
}

// ---------------------------------------------------------------------------------------
// CVODE's own root finding: the same outcome type as the event locator's, one internal step
// at a time.

/// y' = 1 from 0: g = y − 0.3 crosses upwards at t = 0.3.
#[derive(Clone, Copy)]
struct Clock;

impl OdeSystem for Clock {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, _y: &[f64], dy: &mut [f64]) -> CallbackResult {
        dy[0] = 1.0;
        Ok(())
    }
    fn num_roots(&self) -> usize {
        1
    }
    fn roots(&mut self, _t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        g[0] = y[0] - 0.3;
        Ok(())
    }
}

fn clock() -> Cvode<Clock> {
    let config = CvodeConfig {
        native_roots: true,
        step: StepControl {
            max_step: Some(0.25),
            ..Default::default()
        },
        ..Default::default()
    };
    Cvode::new(Clock, 0.0, &[0.0], &config).unwrap()
}

/// After `Events` the integrator is at the root, inside its last internal step; the next
/// `step()` hands out the rest of that step: `Step` at CVODE's internal time, no new step
/// counted. The step after that is a new one.
#[test]
fn after_native_events_the_next_step_is_the_rest_of_the_same_internal_step() {
    let mut s = clock();
    s.set_stop_time(1.0).unwrap();
    let events = loop {
        match s.step().unwrap() {
            StepOutcome::Events(events) => break events,
            StepOutcome::Step => continue,
            StepOutcome::StopTime => panic!("no root before the stop time"),
        }
    };
    assert_eq!(events.len(), 1);
    assert_eq!(
        (events[0].index, events[0].direction),
        (0, RootDirection::Increasing)
    );
    assert!((events[0].t - 0.3).abs() < 1e-12, "{events:?}");
    assert_eq!(s.t(), events[0].t);
    assert!((s.y()[0] - 0.3).abs() < 1e-12);
    let tn = s.internal_time();
    assert!(tn > s.t(), "the root lies inside the step");
    assert!(s.last_step_start() < s.t(), "dense output covers the root");
    let steps = s.stats().steps;

    assert_eq!(s.step().unwrap(), StepOutcome::Step);
    assert_eq!(s.t(), tn, "the rest of the same step");
    assert_eq!(s.stats().steps, steps, "no new internal step");
    assert!((s.y()[0] - tn).abs() < 1e-12);

    assert_eq!(s.step().unwrap(), StepOutcome::Step);
    assert_eq!(s.stats().steps, steps + 1);
    assert!(s.t() > tn);
    while s.step().unwrap() != StepOutcome::StopTime {}
    assert_eq!(s.t(), 1.0);
}

/// `advance` stops at a native root with `Events`, and goes on to the output time after.
#[test]
fn advance_stops_at_native_roots_with_events() {
    let mut s = clock();
    let mut y = [0.0];
    let (t, outcome) = s.advance(1.0, &mut y).unwrap();
    let StepOutcome::Events(events) = outcome else {
        panic!("{outcome:?}")
    };
    assert!((t - 0.3).abs() < 1e-12 && events[0].t == t);
    assert!((y[0] - 0.3).abs() < 1e-12);
    assert_eq!(s.advance(1.0, &mut y).unwrap(), (1.0, StepOutcome::Step));
    assert!((y[0] - 1.0).abs() < 1e-12);
}

// ---------------------------------------------------------------------------------------
// Messages: CVODE's warnings land in `warnings()`, never on the terminal.

/// y' = −y from t = 1e18, where a step of any size the tolerance allows vanishes in t's
/// rounding: CVODE warns "t + h = t" (mxhnil times, then once more that it stops warning)
/// and runs out of steps.
fn hnil_run(max_hnil_warnings: Option<u32>) -> (SolverError, Vec<String>) {
    let config = CvodeConfig {
        tolerances: Tolerances::new(1e-6, 1e-9),
        limits: IterationLimits {
            max_hnil_warnings,
            ..Default::default()
        },
        // Few enough steps that the solution is still far above atol, where the steps
        // would grow large enough to move t.
        step: StepControl {
            max_steps: Some(100),
            ..Default::default()
        },
        ..Default::default()
    };
    let t0 = 1e18;
    let mut s = Cvode::new(Decay { lambda: 1.0 }, t0, &[1.0], &config).unwrap();
    let err = s.solve(t0 + 1e4, &mut [0.0], Task::Normal).unwrap_err();
    (err, s.warnings().to_vec())
}

#[test]
fn cvodes_warnings_are_kept_with_their_limit() {
    let (err, warnings) = hnil_run(None);
    let SolverError::Backend(f) = &err else {
        panic!("{err}")
    };
    assert_eq!(f.flag_name, "CV_TOO_MUCH_WORK");
    assert!(
        f.message.contains("mxstep"),
        "CVODE's own message: {}",
        f.message
    );
    // CVODE's default mxhnil is 10, then one last warning that it stops.
    assert_eq!(warnings.len(), 11, "{warnings:#?}");
    assert!(
        warnings[..10].iter().all(|w| w.contains("t + h = t")),
        "{warnings:#?}"
    );
    assert!(
        warnings[10].contains("will not be issued again"),
        "{}",
        warnings[10]
    );
    let (_, three) = hnil_run(Some(3));
    assert_eq!(three.len(), 4, "{three:#?}");
    let (_, none) = hnil_run(Some(0));
    assert!(none.is_empty(), "{none:#?}");
}

/// Run in a child process (this test binary again), so that whatever SUNDIALS would print is
/// captured: a run full of warnings and one that fails print nothing, on either version.
#[test]
fn cvodes_messages_never_reach_stdout_or_stderr() {
    const CHILD: &str = "EVSIM_MESSAGES_CHILD";
    if std::env::var_os(CHILD).is_some() {
        let (_, warnings) = hnil_run(None);
        assert_eq!(warnings.len(), 11, "the child did see CVODE's warnings");
        // CVODE's own argument check: an output time equal to the start.
        let mut s =
            Cvode::new(Decay { lambda: 1.0 }, 1.0, &[1.0], &CvodeConfig::default()).unwrap();
        let err = s.solve(1.0, &mut [0.0], Task::Normal).unwrap_err();
        assert!(err.to_string().contains("CV_TOO_CLOSE"), "{err}");
        return;
    }
    let exe = std::env::current_exe().unwrap();
    let out = Command::new(exe)
        .args([
            "--exact",
            "cvodes_messages_never_reach_stdout_or_stderr",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD, "1")
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "child failed:\n{stdout}\n{stderr}");
    assert!(
        stdout.contains("1 passed"),
        "the child ran the test: {stdout}"
    );
    for text in [&stdout, &stderr] {
        for marker in [
            "t + h = t",
            "mxstep",
            "CVODE",
            "CVode",
            "[WARNING]",
            "[ERROR]",
            "SUNDIALS",
        ] {
            assert!(!text.contains(marker), "{marker:?} printed:\n{text}");
        }
    }
}

// ---------------------------------------------------------------------------------------
// Options and statistics.

#[test]
fn inconsistent_options_are_refused_before_cvode_sees_them() {
    let n3 = [1.0, 0.0, 0.0];
    let roberts = Roberts {
        refuse_negative: false,
        jacobian: true,
        roots: false,
        weights: None,
    };
    for (config, option) in [
        (
            CvodeConfig {
                linear_solver: LinearSolverKind::Band { upper: 3, lower: 0 },
                ..Default::default()
            },
            "band widths",
        ),
        (
            CvodeConfig {
                constraints: Some(vec![Constraint::Positive; 2]),
                ..Default::default()
            },
            "constraints",
        ),
        (
            CvodeConfig {
                method: Method::Adams,
                stability_limit_detection: true,
                ..Default::default()
            },
            "stability_limit_detection",
        ),
        (
            CvodeConfig {
                limits: IterationLimits {
                    max_nonlinear_iters: Some(0),
                    ..Default::default()
                },
                ..Default::default()
            },
            "max_nonlinear_iters",
        ),
        (
            CvodeConfig {
                limits: IterationLimits {
                    nonlinear_convergence_coefficient: Some(-0.1),
                    ..Default::default()
                },
                ..Default::default()
            },
            "nonlinear_convergence_coefficient",
        ),
        (
            CvodeConfig {
                stop_time: Some(f64::NAN),
                ..Default::default()
            },
            "stop time",
        ),
    ] {
        let err = Cvode::new(roberts.clone(), 0.0, &n3, &config)
            .err()
            .expect(option);
        let SolverError::InvalidOption { name, .. } = &err else {
            panic!("{option}: {err}")
        };
        assert_eq!(name, option);
    }
    let mut s = Cvode::new(Rotation, 0.0, &[1.0, 0.0], &CvodeConfig::default()).unwrap();
    let bad = ProjectionOptions {
        fail_eta: Some(2.0),
        ..Default::default()
    };
    assert!(matches!(
        s.set_projection(&bad),
        Err(SolverError::InvalidOption { .. })
    ));
}

/// `Integrator::stats` is CvodeStats mapped into the shared counters, plus the evaluations the
/// wrapper makes itself.
#[test]
fn shared_stats_are_cvodes_counters_plus_the_wrappers_own_evaluations() {
    let mut s = Cvode::new(
        Decay { lambda: 2.0 },
        0.0,
        &[1.0],
        &CvodeConfig {
            stability_limit_detection: true,
            ..Default::default()
        },
    )
    .unwrap();
    s.solve(1.0, &mut [0.0], Task::Normal).unwrap();
    let f = s.derivative().unwrap()[0];
    assert!((f + 2.0 * s.y()[0]).abs() < 1e-15);
    let (mine, theirs) = (s.stats(), s.cvode_stats());
    assert_eq!(mine.steps, theirs.steps);
    assert_eq!(mine.rhs_evals, theirs.rhs_evals + 1);
    assert_eq!(mine.jac_evals, theirs.jac_evals);
    assert_eq!(mine.nonlinear_conv_failures, theirs.nonlinear_conv_failures);
    assert_eq!(
        (mine.last_order, mine.last_step),
        (theirs.last_order, theirs.last_step)
    );
    assert_eq!(theirs.current_time, s.internal_time());
    assert!(theirs.workspace.real > 0 && theirs.workspace.integer > 0);
    assert_eq!(theirs.tol_scale_factor, 1.0);
}

/// After `advance` CVODE's last internal step usually ends beyond the output time; a stop time
/// in between cannot be honoured and is refused like one behind t.
#[test]
fn a_stop_time_inside_the_last_internal_step_is_refused() {
    let mut s = Cvode::new(Decay { lambda: 1.0 }, 0.0, &[1.0], &CvodeConfig::default()).unwrap();
    let mut y = [0.0];
    let (t, _) = s.advance(1.0, &mut y).unwrap();
    let tn = s.internal_time();
    assert!(tn > t, "CVODE stepped past the output time");
    let err = s.set_stop_time(0.5 * (t + tn)).unwrap_err();
    let SolverError::InvalidOption { name, .. } = &err else {
        panic!("{err}")
    };
    assert_eq!(name, "stop time");
    s.set_stop_time(tn + 1.0).unwrap();
    assert_eq!(
        s.advance(tn + 2.0, &mut y).unwrap(),
        (tn + 1.0, StepOutcome::StopTime)
    );
}

/// The wrapper integrates forward only: an output time behind the last step is refused, one
/// inside it is interpolated, as CVODE's normal mode does.
#[test]
fn output_times_behind_the_last_step_are_refused() {
    let mut s = Cvode::new(Decay { lambda: 1.0 }, 1.0, &[1.0], &CvodeConfig::default()).unwrap();
    let mut y = [0.0];
    let err = s.solve(0.5, &mut y, Task::Normal).unwrap_err();
    assert!(matches!(err, SolverError::TimeOutOfRange { .. }), "{err}");
    s.solve(2.0, &mut y, Task::Normal).unwrap();
    let (lo, tn) = (s.last_step_start(), s.internal_time());
    let inside = 0.5 * (lo + tn);
    let (t, _) = s.solve(inside, &mut y, Task::Normal).unwrap();
    assert_eq!(t, inside);
    assert!((y[0] - (-(inside - 1.0)).exp()).abs() < 1e-5);
    let err = s.solve(lo - 0.1, &mut y, Task::Normal).unwrap_err();
    assert!(matches!(err, SolverError::TimeOutOfRange { .. }), "{err}");
}
