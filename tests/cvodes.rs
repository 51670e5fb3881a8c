//! CVODES' quadratures and forward sensitivities through the safe wrapper, against exact
//! solutions: `y' = -λ y` with the integrals `∫y`, `∫cos ωt` and `∫t·y`, and the
//! sensitivities of all four to λ, ω and the initial value, in closed form.
#![cfg(feature = "sundials")]

use std::panic::{AssertUnwindSafe, catch_unwind};

use evsim::cvode::{
    Cvode, CvodeConfig, Method, SensitivityConfig, SensitivityMethod, SensitivityOutput,
    SensitivityRhs, SensitivityTolerances, Task,
};
use evsim::ode::{
    AbsTol, CallbackError, CallbackResult, Counted, Integrator, OdeSystem, ParametricSystem,
    QuadratureControl, SolverError, StepOutcome, Tolerances,
};
use nalgebra::DMatrixViewMut;

/// How a [`Books`] callback misbehaves, for the failure tests.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    None,
    /// The quadrature integrands fail (fatally) from this time on.
    QuadratureFails(f64),
    /// The quadrature integrands panic from this time on.
    QuadraturePanics(f64),
    /// The sensitivity right-hand side fails (fatally) from this time on.
    SensitivityFails(f64),
    /// The sensitivity right-hand side panics from this time on.
    SensitivityPanics(f64),
}

/// `y' = -λ y`, `Q0' = y`, `Q1' = cos ωt`, `Q2' = t y`. Parameters: λ, ω and `y0`, which
/// only the initial value depends on.
#[derive(Debug, Clone, Copy)]
struct Books {
    lambda: f64,
    omega: f64,
    y0: f64,
    /// Whether the analytic Jacobian and sensitivity right-hand sides are offered.
    analytic: bool,
    fault: Fault,
}

impl Books {
    fn new(analytic: bool) -> Self {
        Books {
            lambda: 0.7,
            omega: 3.0,
            y0: 1.5,
            analytic,
            fault: Fault::None,
        }
    }

    /// y, Q0, Q1, Q2 at `t` from `y(0) = y0`, `Q(0) = 0`.
    fn exact(&self, t: f64) -> [f64; 4] {
        let (l, w, y0) = (self.lambda, self.omega, self.y0);
        let e = (-l * t).exp();
        [
            y0 * e,
            y0 * (1.0 - e) / l,
            (w * t).sin() / w,
            y0 * (1.0 / (l * l) - e * (t / l + 1.0 / (l * l))),
        ]
    }

    /// ∂(y, Q0, Q1, Q2)/∂(λ, ω, y0) at `t`, one row per parameter.
    fn exact_sensitivities(&self, t: f64) -> [[f64; 4]; 3] {
        let (l, w, y0) = (self.lambda, self.omega, self.y0);
        let e = (-l * t).exp();
        let q2 = 1.0 / (l * l) - e * (t / l + 1.0 / (l * l));
        let dq2_dl = -2.0 / (l * l * l)
            + t * e * (t / l + 1.0 / (l * l))
            + e * (t / (l * l) + 2.0 / (l * l * l));
        [
            [-t * y0 * e, -y0 * q2, 0.0, y0 * dq2_dl],
            [
                0.0,
                0.0,
                t * (w * t).cos() / w - (w * t).sin() / (w * w),
                0.0,
            ],
            [e, (1.0 - e) / l, 0.0, q2],
        ]
    }
}

impl OdeSystem for Books {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        dy[0] = -self.lambda * y[0];
        Ok(())
    }
    fn has_jacobian(&self) -> bool {
        self.analytic
    }
    fn jacobian(
        &mut self,
        _t: f64,
        _y: &[f64],
        _fy: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        j[(0, 0)] = -self.lambda;
        Ok(())
    }
    fn num_quadratures(&self) -> usize {
        3
    }
    fn quadrature_rhs(&mut self, t: f64, y: &[f64], dq: &mut [f64]) -> CallbackResult {
        match self.fault {
            Fault::QuadratureFails(tf) if t >= tf => {
                return Err(CallbackError::Fatal("no books after tf".into()));
            }
            Fault::QuadraturePanics(tf) if t >= tf => panic!("books panic at t = {t}"),
            _ => {}
        }
        dq[0] = y[0];
        dq[1] = (self.omega * t).cos();
        dq[2] = t * y[0];
        Ok(())
    }
}

impl ParametricSystem for Books {
    fn num_parameters(&self) -> usize {
        3
    }
    fn parameters(&self, p: &mut [f64]) {
        p.copy_from_slice(&[self.lambda, self.omega, self.y0]);
    }
    fn set_parameters(&mut self, p: &[f64]) -> CallbackResult {
        (self.lambda, self.omega, self.y0) = (p[0], p[1], p[2]);
        Ok(())
    }
    fn has_sensitivity_rhs(&self) -> bool {
        self.analytic
    }
    fn sensitivity_rhs(
        &mut self,
        t: f64,
        y: &[f64],
        _fy: &[f64],
        j: usize,
        s: &[f64],
        ds: &mut [f64],
    ) -> CallbackResult {
        match self.fault {
            Fault::SensitivityFails(tf) if t >= tf => {
                return Err(CallbackError::Fatal("no sensitivities after tf".into()));
            }
            Fault::SensitivityPanics(tf) if t >= tf => panic!("sensitivity panic at t = {t}"),
            _ => {}
        }
        ds[0] = -self.lambda * s[0] - if j == 0 { y[0] } else { 0.0 };
        Ok(())
    }
    fn has_quadrature_sensitivity_rhs(&self) -> bool {
        self.analytic
    }
    fn quadrature_sensitivity_rhs(
        &mut self,
        t: f64,
        _y: &[f64],
        _gy: &[f64],
        j: usize,
        s: &[f64],
        dsq: &mut [f64],
    ) -> CallbackResult {
        dsq[0] = s[0];
        dsq[1] = if j == 1 {
            -t * (self.omega * t).sin()
        } else {
            0.0
        };
        dsq[2] = t * s[0];
        Ok(())
    }
}

fn config(method: Method, tol: f64, quadratures: QuadratureControl) -> CvodeConfig {
    CvodeConfig {
        method,
        tolerances: Tolerances::new(tol, tol),
        quadratures,
        ..CvodeConfig::default()
    }
}

/// The largest error of y and the three books against the exact solution at `t`.
fn errors(p: &Books, y: &[f64], t: f64) -> [f64; 4] {
    let want = p.exact(t);
    std::array::from_fn(|k| (y[k] - want[k]).abs())
}

fn y0(p: &Books) -> [f64; 4] {
    [p.y0, 0.0, 0.0, 0.0]
}

/// The end of the run, inside the last step (dense output, value and derivative) and the
/// derivative of the states alone, against the exact solution; with BDF and Adams, the
/// analytic Jacobian and difference quotients, the books in and out of the error test.
#[test]
fn quadratures_match_their_exact_integrals() {
    let tol = 1e-10;
    for method in [Method::Bdf, Method::Adams] {
        for analytic in [true, false] {
            let p = Books::new(analytic);
            for control in [
                QuadratureControl::Off,
                QuadratureControl::On(AbsTol::Scalar(tol)),
                QuadratureControl::On(AbsTol::Vector(vec![tol, f64::INFINITY, tol])),
            ] {
                let label = format!("{method:?} analytic {analytic} {control:?}");
                let mut cv =
                    Cvode::new(p, 0.0, &y0(&p), &config(method, tol, control.clone())).unwrap();
                cv.set_stop_time(5.0).unwrap();
                let mut worst = [0.0f64; 4];
                while cv.step().unwrap() != StepOutcome::StopTime {
                    let e = errors(&p, cv.y(), cv.t());
                    for k in 0..4 {
                        worst[k] = worst[k].max(e[k]);
                    }
                }
                assert_eq!(cv.t(), 5.0);
                assert_eq!(cv.y().len(), 4, "{label}");
                assert_eq!(cv.quadratures(), &cv.y()[1..], "{label}");
                let tm = cv.last_step_start() + 0.3 * (5.0 - cv.last_step_start());
                let mut mid = [0.0; 4];
                cv.dense(tm, 0, &mut mid).unwrap();
                let mid = errors(&p, &mid, tm);
                // In the error test the books are as accurate as the state; out of it,
                // ∫cos 3t (which y's steps know nothing of) rides on the steps of y' = -λy.
                let controlled = |k: usize| k == 0 || control.controls(k - 1);
                let bound = |k: usize| if controlled(k) { 2e-8 } else { 1e-4 };
                // ∫cos 3t out of the test is visibly less accurate than in it.
                assert_eq!(
                    worst[2] > 1e-7,
                    !controlled(2),
                    "{label}: ∫cos 3t errs by {:e}",
                    worst[2]
                );
                for k in 0..4 {
                    assert!(
                        worst[k] < bound(k) && mid[k] < bound(k),
                        "{label}: component {k} errs by {:e} at step ends, {:e} inside the last step",
                        worst[k],
                        mid[k]
                    );
                }
                let y_end = cv.y().to_vec();
                let f = cv.derivative().unwrap().to_vec();
                assert_eq!(
                    f,
                    vec![-p.lambda * y_end[0]],
                    "{label}: f of the state alone"
                );
                let mut dy = [0.0; 4];
                cv.dense(5.0, 1, &mut dy).unwrap();
                let g = [y_end[0], (5.0 * p.omega).cos(), 5.0 * y_end[0]];
                for k in 0..3 {
                    assert!(
                        (dy[k + 1] - g[k]).abs() < 1e-5 * g[k].abs().max(1.0),
                        "{label}: the interpolant's dQ{k}/dt = {} vs g = {}",
                        dy[k + 1],
                        g[k]
                    );
                }
                let stats = cv.cvode_stats();
                let q = stats.quadratures.expect("quadrature counters");
                assert!(q.rhs_evals >= stats.steps, "{label}: {stats}");
                assert!(stats.to_string().contains("Quad fn evals"), "{label}");
                if control == QuadratureControl::Off {
                    assert_eq!(q.error_test_failures, 0, "{label}");
                }
            }
        }
    }
}

/// A quadrature in the error test shrinks the steps to its own accuracy; out of it, it
/// takes the state's steps: the same steps as without the quadratures at all (and the same
/// state but for the last bits of CVODES' fused vector operations).
#[test]
fn error_control_decides_the_steps() {
    let p = Books::new(true);
    let steps = |control: QuadratureControl| {
        let mut cv = Cvode::new(p, 0.0, &y0(&p), &config(Method::Bdf, 1e-8, control)).unwrap();
        cv.set_stop_time(10.0).unwrap();
        while cv.step().unwrap() != StepOutcome::StopTime {}
        (cv.cvode_stats().steps, cv.y()[0])
    };
    let (off, y_off) = steps(QuadratureControl::Off);
    let (huge, y_huge) = steps(QuadratureControl::On(AbsTol::Scalar(f64::INFINITY)));
    let (on, _) = steps(QuadratureControl::On(AbsTol::Scalar(1e-8)));
    /// The state alone, no quadratures.
    struct Decay(f64);
    impl OdeSystem for Decay {
        fn dim(&self) -> usize {
            1
        }
        fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
            dy[0] = -self.0 * y[0];
            Ok(())
        }
    }
    let mut alone = Cvode::new(
        Decay(p.lambda),
        0.0,
        &[p.y0],
        &config(Method::Bdf, 1e-8, QuadratureControl::Off),
    )
    .unwrap();
    alone.set_stop_time(10.0).unwrap();
    while alone.step().unwrap() != StepOutcome::StopTime {}
    assert_eq!(off, alone.cvode_stats().steps);
    assert!(
        (y_off - alone.y()[0]).abs() <= 1e-13 * y_off.abs(),
        "{y_off} vs {}",
        alone.y()[0]
    );
    assert_eq!(
        (huge, y_huge.to_bits()),
        (off, y_off.to_bits()),
        "infinite atol is off"
    );
    assert!(
        on > off,
        "∫cos 3t in the error test needs more steps: {on} vs {off}"
    );
}

/// `advance` interpolates the books at the output time; CVODE's own root finding stops at
/// the root with the books there; a restart takes the books it is given.
#[test]
fn advance_roots_and_restarts_carry_the_books() {
    /// Books with the root y = y0/2, at t = ln 2 / λ.
    #[derive(Clone, Copy)]
    struct Halving(Books);
    impl OdeSystem for Halving {
        fn dim(&self) -> usize {
            1
        }
        fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
            self.0.rhs(t, y, dy)
        }
        fn num_quadratures(&self) -> usize {
            3
        }
        fn quadrature_rhs(&mut self, t: f64, y: &[f64], dq: &mut [f64]) -> CallbackResult {
            self.0.quadrature_rhs(t, y, dq)
        }
        fn num_roots(&self) -> usize {
            1
        }
        fn roots(&mut self, _t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
            assert_eq!(y.len(), 1, "root functions see the states only");
            g[0] = y[0] - 0.5 * self.0.y0;
            Ok(())
        }
    }
    let p = Books::new(true);
    let tol = 1e-10;
    let cfg = CvodeConfig {
        native_roots: true,
        ..config(Method::Bdf, tol, QuadratureControl::On(AbsTol::Scalar(tol)))
    };
    let mut cv = Cvode::new(Halving(p), 0.0, &y0(&p), &cfg).unwrap();
    let mut y = [0.0; 4];
    let (t, outcome) = cv.advance(0.25, &mut y).unwrap();
    assert_eq!((t, outcome), (0.25, StepOutcome::Step));
    assert!(
        cv.internal_time() > 0.25,
        "CVODE stepped past the output time"
    );
    for (k, e) in errors(&p, &y, t).iter().enumerate() {
        assert!(*e < 1e-8, "interpolated component {k} errs by {e:e}");
    }
    let (t_root, outcome) = cv.advance(5.0, &mut y).unwrap();
    assert!(matches!(outcome, StepOutcome::Events(_)), "{outcome:?}");
    let exact_root = 2f64.ln() / p.lambda;
    assert!(
        (t_root - exact_root).abs() < 1e-7,
        "{t_root} vs {exact_root}"
    );
    assert_eq!(cv.y(), &y[..]);
    for (k, e) in errors(&p, &y, t_root).iter().enumerate() {
        assert!(*e < 1e-7, "component {k} at the root errs by {e:e}");
    }
    // Restart at the root from the books there, then on to t = 5.
    cv.reinit(t_root, &y).unwrap();
    assert_eq!(cv.quadratures(), &y[1..]);
    cv.init_roots(0, None).unwrap();
    let (t, _) = cv.solve(5.0, &mut y, Task::Normal).unwrap();
    assert_eq!(t, 5.0);
    for (k, e) in errors(&p, &y, 5.0).iter().enumerate() {
        assert!(*e < 1e-8, "after the restart component {k} errs by {e:e}");
    }
}

/// The quadratures' failures are the callback's error with the time and CVODES' flag; a
/// panic in them resumes in the caller, after CVODE has returned; bad options are errors.
#[test]
fn quadrature_failures_and_bad_options_are_errors() {
    let mut p = Books::new(true);
    p.fault = Fault::QuadratureFails(1.0);
    let mut cv = Cvode::new(
        p,
        0.0,
        &y0(&p),
        &config(Method::Bdf, 1e-8, QuadratureControl::Off),
    )
    .unwrap();
    cv.set_stop_time(2.0).unwrap();
    let err = loop {
        match cv.step() {
            Ok(StepOutcome::StopTime) => panic!("the books failed silently"),
            Ok(_) => {}
            Err(e) => break e,
        }
    };
    match &err {
        SolverError::Callback { what, t, source } => {
            assert_eq!(*what, "quadrature integrands");
            assert!(*t >= 1.0, "{err}");
            assert!(source.to_string().contains("QRHSFUNC"), "{err}");
        }
        other => panic!("{other}"),
    }

    p.fault = Fault::QuadraturePanics(1.0);
    let mut cv = Cvode::new(
        p,
        0.0,
        &y0(&p),
        &config(Method::Bdf, 1e-8, QuadratureControl::Off),
    )
    .unwrap();
    cv.set_stop_time(2.0).unwrap();
    let caught = catch_unwind(AssertUnwindSafe(|| {
        while cv.step().unwrap() != StepOutcome::StopTime {}
    }));
    let payload = caught.expect_err("the panic resumes in the caller");
    let text = payload
        .downcast_ref::<String>()
        .cloned()
        .unwrap_or_default();
    assert!(text.contains("books panic"), "{text}");
    drop(cv);

    let p = Books::new(true);
    let bad = [
        config(
            Method::Bdf,
            1e-8,
            QuadratureControl::On(AbsTol::Vector(vec![1e-8; 2])),
        ),
        config(
            Method::Bdf,
            1e-8,
            QuadratureControl::On(AbsTol::Scalar(-1.0)),
        ),
        CvodeConfig {
            tolerances: Tolerances::new(0.0, 1e-8),
            ..config(Method::Bdf, 0.0, QuadratureControl::On(AbsTol::Scalar(0.0)))
        },
    ];
    for cfg in bad {
        assert!(matches!(
            Cvode::new(p, 0.0, &y0(&p), &cfg),
            Err(SolverError::InvalidOption { .. })
        ));
    }
    let cfg = config(Method::Bdf, 1e-8, QuadratureControl::Off);
    assert!(matches!(
        Cvode::new(p, 0.0, &[1.0], &cfg),
        Err(SolverError::InvalidOption { .. })
    ));
    let mut cv = Cvode::new(p, 0.0, &y0(&p), &cfg).unwrap();
    assert!(cv.reinit(0.0, &[1.0, 0.0]).is_err());
    // The states and quadratures (4), or the states alone (1); nothing else.
    for len in [0, 2, 3, 5] {
        assert!(
            cv.dense(0.0, 0, &mut vec![0.0; len]).is_err(),
            "{len} entries"
        );
    }
    while cv.t() < 0.5 {
        cv.step().unwrap();
    }
    let (mut full, mut states) = ([0.0; 4], [0.0; 1]);
    let t = 0.5 * (cv.last_step_start() + cv.t());
    cv.dense(t, 0, &mut full).unwrap();
    cv.dense(t, 0, &mut states).unwrap();
    assert_eq!(states[0], full[0]);
    assert_eq!(cv.states(), &cv.y()[..1]);
}

// ---------------------------------------------------------------------------------------
// Sensitivities.

fn sensitivity_config(method: SensitivityMethod, rhs: SensitivityRhs) -> SensitivityConfig {
    // ∂/∂y0 starts at 1 in y (and 0 in the books); the others at 0.
    let mut initial = vec![0.0; 3 * 4];
    initial[2 * 4] = 1.0;
    SensitivityConfig {
        parameters: vec![0, 1, 2],
        method,
        rhs,
        initial: Some(initial),
        ..SensitivityConfig::default()
    }
}

/// The largest error of every sensitivity at `t` against the exact ones.
fn sensitivity_errors(p: &Books, s: &[f64], t: f64) -> [[f64; 4]; 3] {
    let want = p.exact_sensitivities(t);
    std::array::from_fn(|j| std::array::from_fn(|k| (s[4 * j + k] - want[j][k]).abs()))
}

/// Every corrector, with the problem's sensitivity right-hand sides and with CVODES'
/// difference quotients, the quadratures' sensitivities in the error test: the
/// sensitivities at the step ends and inside the last step, against their closed forms.
#[test]
fn sensitivities_match_their_closed_forms() {
    let tol = 1e-9;
    for method in [
        SensitivityMethod::Simultaneous,
        SensitivityMethod::Staggered,
        SensitivityMethod::Staggered1,
    ] {
        for rhs in [SensitivityRhs::Analytic, SensitivityRhs::DifferenceQuotient] {
            let p = Books::new(true);
            let label = format!("{method:?} {rhs:?}");
            let cfg = config(Method::Bdf, tol, QuadratureControl::On(AbsTol::Scalar(tol)));
            let mut cv = Cvode::with_sensitivities(
                Counted::new(p),
                0.0,
                &y0(&p),
                &cfg,
                &sensitivity_config(method, rhs),
            )
            .unwrap();
            assert!(cv.sensitivity_output().is_some());
            cv.set_stop_time(4.0).unwrap();
            let mut s = vec![0.0; 12];
            let mut worst = 0.0f64;
            while cv.step().unwrap() != StepOutcome::StopTime {
                cv.sensitivities(cv.t(), &mut s).unwrap();
                for (j, row) in sensitivity_errors(&p, &s, cv.t()).iter().enumerate() {
                    for (k, e) in row.iter().enumerate() {
                        let scale = p.exact_sensitivities(cv.t())[j][k].abs().max(1.0);
                        worst = worst.max(e / scale);
                    }
                }
                // The difference quotients leave the problem with its own values.
                let mut now = [0.0; 3];
                cv.problem().parameters(&mut now);
                assert_eq!(now, [p.lambda, p.omega, p.y0], "{label}");
            }
            assert!(
                worst < 1e-6,
                "{label}: relative error {worst:e} at the step ends"
            );
            let tm = cv.last_step_start() + 0.5 * (4.0 - cv.last_step_start());
            cv.sensitivity_dense(tm, 0, &mut s).unwrap();
            for (j, row) in sensitivity_errors(&p, &s, tm).iter().enumerate() {
                for (k, e) in row.iter().enumerate() {
                    assert!(
                        *e < 1e-6,
                        "{label}: ∂y{k}/∂p{j} inside the last step errs by {e:e}"
                    );
                }
            }
            // The interpolant's derivative at the end is the sensitivity right-hand side.
            let mut ds = vec![0.0; 12];
            cv.sensitivity_dense(4.0, 1, &mut ds).unwrap();
            cv.sensitivities(4.0, &mut s).unwrap();
            let y = cv.y()[0];
            let want_ds0 = [-p.lambda * s[0] - y, -p.lambda * s[4], -p.lambda * s[8]];
            for j in 0..3 {
                assert!(
                    (ds[4 * j] - want_ds0[j]).abs() < 1e-4 * want_ds0[j].abs().max(1e-3),
                    "{label}: ds{j}/dt = {} vs {}",
                    ds[4 * j],
                    want_ds0[j]
                );
            }
            let stats = cv.cvode_stats();
            let sens = stats.sensitivities.clone().expect("sensitivity counters");
            let counts = cv.problem().counts();
            match rhs {
                SensitivityRhs::Analytic => {
                    assert_eq!(sens.rhs_evals, counts.sensitivity_rhs, "{label}");
                    assert_eq!(sens.dq_rhs_evals, 0, "{label}");
                    assert!(counts.quadrature_sensitivity_rhs > 0, "{label}");
                }
                SensitivityRhs::DifferenceQuotient => {
                    assert_eq!(counts.sensitivity_rhs, 0, "{label}");
                    assert!(sens.dq_rhs_evals > 0, "{label}");
                }
            }
            assert_eq!(
                sens.staggered.is_some(),
                method != SensitivityMethod::Simultaneous
            );
            assert_eq!(
                sens.staggered1.as_ref().map(Vec::len),
                (method == SensitivityMethod::Staggered1).then_some(3)
            );
            assert!(stats.quadrature_sensitivities.is_some(), "{label}");
            assert!(stats.to_string().contains("Sens fn evals"), "{label}");
        }
    }
}

/// A restart carries the sensitivities over: from the end of a stop, from inside the last
/// step (an event), and explicitly given.
#[test]
fn restarts_carry_the_sensitivities_over() {
    let p = Books::new(true);
    let tol = 1e-10;
    let cfg = config(Method::Bdf, tol, QuadratureControl::On(AbsTol::Scalar(tol)));
    let scfg = sensitivity_config(SensitivityMethod::Simultaneous, SensitivityRhs::Analytic);
    let mut cv = Cvode::with_sensitivities(p, 0.0, &y0(&p), &cfg, &scfg).unwrap();
    let mut y = [0.0; 4];
    let mut s = vec![0.0; 12];
    // At a stop time.
    cv.set_stop_time(1.0).unwrap();
    while cv.step().unwrap() != StepOutcome::StopTime {}
    y.copy_from_slice(cv.y());
    cv.reinit(1.0, &y).unwrap();
    // Inside the next step.
    cv.set_stop_time(3.0).unwrap();
    cv.step().unwrap();
    cv.step().unwrap();
    let te = 0.5 * (cv.last_step_start() + cv.t());
    cv.dense(te, 0, &mut y).unwrap();
    cv.reinit(te, &y).unwrap();
    cv.sensitivities(te, &mut s).unwrap();
    for (j, row) in sensitivity_errors(&p, &s, te).iter().enumerate() {
        for (k, e) in row.iter().enumerate() {
            assert!(*e < 1e-7, "∂y{k}/∂p{j} carried to {te} errs by {e:e}");
        }
    }
    cv.set_stop_time(3.0).unwrap();
    while cv.step().unwrap() != StepOutcome::StopTime {}
    cv.sensitivities(3.0, &mut s).unwrap();
    for (j, row) in sensitivity_errors(&p, &s, 3.0).iter().enumerate() {
        for (k, e) in row.iter().enumerate() {
            assert!(*e < 1e-7, "∂y{k}/∂p{j} after two restarts errs by {e:e}");
        }
    }
    // Outside the last step there is nothing to carry over.
    assert!(matches!(
        cv.reinit(1.0, &y),
        Err(SolverError::InvalidOption { .. })
    ));
    // Given explicitly: ∂y/∂y0 doubled at t = 3; its equation s' = -λ s has no forcing, so it
    // decays from the doubled value.
    y.copy_from_slice(cv.y());
    let exact3 = p.exact_sensitivities(3.0);
    let mut s0 = vec![0.0; 12];
    for j in 0..3 {
        for k in 0..4 {
            s0[4 * j + k] = exact3[j][k];
        }
    }
    s0[8] *= 2.0; // ∂y/∂y0 doubled: as if the initial value had been 2 y0 sensitive
    cv.reinit_with_sensitivities(3.0, &y, &s0).unwrap();
    cv.set_stop_time(4.0).unwrap();
    while cv.step().unwrap() != StepOutcome::StopTime {}
    cv.sensitivities(4.0, &mut s).unwrap();
    let e = (-p.lambda).exp(); // decay over the last unit of time
    let want = 2.0 * exact3[2][0] * e;
    assert!((s[8] - want).abs() < 1e-8, "{} vs {want}", s[8]);
    assert!(cv.reinit_with_sensitivities(4.0, &y, &s0[..5]).is_err());
}

/// Sensitivity failures are the callback's error; a panic resumes in the caller; options
/// that do not fit the problem are errors.
#[test]
fn sensitivity_failures_and_bad_options_are_errors() {
    let cfg = config(Method::Bdf, 1e-8, QuadratureControl::Off);
    let scfg = sensitivity_config(SensitivityMethod::Simultaneous, SensitivityRhs::Analytic);
    let mut p = Books::new(true);
    p.fault = Fault::SensitivityFails(1.0);
    let mut cv = Cvode::with_sensitivities(p, 0.0, &y0(&p), &cfg, &scfg).unwrap();
    cv.set_stop_time(2.0).unwrap();
    let err = loop {
        match cv.step() {
            Ok(StepOutcome::StopTime) => panic!("the sensitivities failed silently"),
            Ok(_) => {}
            Err(e) => break e,
        }
    };
    assert!(
        matches!(&err, SolverError::Callback { what: "sensitivity right-hand side", t, .. } if *t >= 1.0),
        "{err}"
    );
    assert!(err.to_string().contains("SRHSFUNC"), "{err}");

    p.fault = Fault::SensitivityPanics(1.0);
    let mut cv = Cvode::with_sensitivities(p, 0.0, &y0(&p), &cfg, &scfg).unwrap();
    cv.set_stop_time(2.0).unwrap();
    let caught = catch_unwind(AssertUnwindSafe(|| {
        while cv.step().unwrap() != StepOutcome::StopTime {}
    }));
    let payload = caught.expect_err("the panic resumes in the caller");
    let text = payload
        .downcast_ref::<String>()
        .cloned()
        .unwrap_or_default();
    assert!(text.contains("sensitivity panic"), "{text}");
    drop(cv);

    let p = Books::new(true);
    let bad = [
        SensitivityConfig {
            parameters: vec![],
            ..scfg.clone()
        },
        SensitivityConfig {
            parameters: vec![0, 3],
            initial: None,
            ..scfg.clone()
        },
        SensitivityConfig {
            parameters: vec![1, 1],
            initial: None,
            ..scfg.clone()
        },
        SensitivityConfig {
            initial: Some(vec![0.0; 5]),
            ..scfg.clone()
        },
        SensitivityConfig {
            scales: Some(vec![1.0, 0.0, 1.0]),
            ..scfg.clone()
        },
        SensitivityConfig {
            tolerances: SensitivityTolerances::Scalar {
                rtol: 1e-6,
                atol: vec![1e-6],
            },
            ..scfg.clone()
        },
    ];
    for s in bad {
        assert!(
            matches!(
                Cvode::with_sensitivities(p, 0.0, &y0(&p), &cfg, &s),
                Err(SolverError::InvalidOption { .. })
            ),
            "{s:?}"
        );
    }
    let fixed_point = CvodeConfig {
        nonlinear_solver: evsim::cvode::NonlinearSolverKind::FixedPoint {
            acceleration_vectors: 0,
        },
        ..cfg.clone()
    };
    assert!(Cvode::with_sensitivities(p, 0.0, &y0(&p), &fixed_point, &scfg).is_err());
    // A solver without sensitivities says so.
    let plain = Cvode::new(p, 0.0, &y0(&p), &cfg).unwrap();
    assert!(plain.sensitivity_output().is_none());
    assert!(plain.sensitivities(0.0, &mut [0.0; 12]).is_err());
}

/// Given tolerances (scalar and per component) instead of estimated ones: the
/// sensitivities still match, and tighter ones take more steps.
#[test]
fn given_sensitivity_tolerances_are_used() {
    let p = Books::new(true);
    let cfg = config(
        Method::Bdf,
        1e-6,
        QuadratureControl::On(AbsTol::Scalar(1e-6)),
    );
    let run = |tolerances: SensitivityTolerances, quadrature_tolerances| {
        let scfg = SensitivityConfig {
            tolerances,
            quadrature_tolerances,
            ..sensitivity_config(SensitivityMethod::Staggered, SensitivityRhs::Analytic)
        };
        let mut cv = Cvode::with_sensitivities(p, 0.0, &y0(&p), &cfg, &scfg).unwrap();
        cv.set_stop_time(4.0).unwrap();
        while cv.step().unwrap() != StepOutcome::StopTime {}
        let mut s = vec![0.0; 12];
        cv.sensitivities(4.0, &mut s).unwrap();
        let worst = sensitivity_errors(&p, &s, 4.0)
            .iter()
            .flatten()
            .fold(0.0f64, |a, e| a.max(*e));
        (cv.cvode_stats().steps, worst)
    };
    let (loose, e_loose) = run(
        SensitivityTolerances::Estimated,
        SensitivityTolerances::Estimated,
    );
    let (tight, e_tight) = run(
        SensitivityTolerances::Scalar {
            rtol: 1e-10,
            atol: vec![1e-10; 3],
        },
        SensitivityTolerances::Vector {
            rtol: 1e-10,
            atol: vec![vec![1e-10; 3]; 3],
        },
    );
    assert!(tight > loose, "{tight} vs {loose} steps");
    assert!(e_tight < 1e-2 * e_loose, "{e_tight:e} vs {e_loose:e}");
}
