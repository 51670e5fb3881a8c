//! Error paths of the CVODE wrapper: recoverable and fatal callback failures, a panicking
//! callback, a solver dropped in the middle of a run, bad options. Run under valgrind by
//! `scripts/memcheck.sh` to show that none of them leaks.
#![cfg(feature = "sundials")]

use std::panic::{AssertUnwindSafe, catch_unwind};

use evsim::cvode::{Cvode, CvodeConfig, Task};
use evsim::ode::{
    CallbackError, CallbackResult, Integrator, OdeSystem, SolverError, StepOutcome, Tolerances,
};
use evsim::reference::Decay;

/// y' = -y, failing as told once t passes `from`.
#[derive(Clone)]
struct Faulty {
    from: f64,
    kind: Fault,
    calls: u64,
    failures: u32,
}

#[derive(Clone, Copy, PartialEq)]
enum Fault {
    /// Recoverable, on every call past `from`.
    Recoverable,
    Fatal,
    Panic,
    NaN,
    /// Recoverable on the first two calls past `from` only (a transient fault): CVODE
    /// retries with a smaller step and goes on.
    Transient,
}

impl OdeSystem for Faulty {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        self.calls += 1;
        dy[0] = -y[0];
        if t <= self.from {
            return Ok(());
        }
        match self.kind {
            Fault::Recoverable => Err(CallbackError::Recoverable("outside the table".into())),
            Fault::Fatal => Err(CallbackError::Fatal("sensor lost".into())),
            Fault::Panic => panic!("user code panicked at t = {t}"),
            Fault::NaN => {
                dy[0] = f64::NAN;
                Ok(())
            }
            Fault::Transient if self.failures < 2 => {
                self.failures += 1;
                Err(CallbackError::Recoverable("try again".into()))
            }
            Fault::Transient => Ok(()),
        }
    }
}

fn solver(kind: Fault) -> Cvode<Faulty> {
    let cfg = CvodeConfig {
        tolerances: Tolerances::new(1e-8, 1e-10),
        ..Default::default()
    };
    Cvode::new(
        Faulty {
            from: 0.5,
            kind,
            calls: 0,
            failures: 0,
        },
        0.0,
        &[1.0],
        &cfg,
    )
    .unwrap()
}

fn run_to(s: &mut Cvode<Faulty>, t: f64) -> Result<(f64, evsim::cvode::Outcome), SolverError> {
    let mut y = [0.0];
    s.solve(t, &mut y, Task::Normal)
}

#[test]
fn a_recoverable_failure_that_persists_ends_in_the_callbacks_error_with_the_time() {
    let mut s = solver(Fault::Recoverable);
    let err = run_to(&mut s, 1.0).unwrap_err();
    let SolverError::Callback { what, t, source } = &err else {
        panic!("{err}")
    };
    assert_eq!(*what, "right-hand side");
    assert!(*t > 0.5 && *t < 1.0, "failed at {t}");
    let CallbackError::Recoverable(message) = source else {
        panic!("{source}")
    };
    assert!(message.contains("outside the table"), "{message}");
    // CVODE crept up to t = 0.5 with ever smaller steps until its step budget ran out; its
    // flag stays visible.
    assert!(message.contains("(CVode returned CV_"), "{message}");
    // The solver is still usable: its state is where CVODE stopped, before the failure.
    assert!(s.t() >= 0.0 && s.t() <= 0.5 + 1e-9, "t = {}", s.t());
    assert!((s.y()[0] - (-s.t()).exp()).abs() < 1e-6, "y = {:?}", s.y());
}

#[test]
fn a_transient_recoverable_failure_is_retried_and_the_run_succeeds() {
    let mut s = solver(Fault::Transient);
    let mut y = [0.0];
    let (t, _) = s.solve(2.0, &mut y, Task::Normal).unwrap();
    assert_eq!(t, 2.0);
    assert!((y[0] - (-2.0f64).exp()).abs() < 1e-6);
    assert_eq!(s.problem().failures, 2, "the fault did happen");
}

#[test]
fn a_fatal_failure_stops_at_once_with_cvodes_flag() {
    let mut s = solver(Fault::Fatal);
    let err = run_to(&mut s, 1.0).unwrap_err();
    let SolverError::Callback {
        what,
        source: CallbackError::Fatal(message),
        ..
    } = &err
    else {
        panic!("{err}")
    };
    assert_eq!(*what, "right-hand side");
    assert!(message.contains("sensor lost"), "{message}");
    assert!(message.contains("CV_RHSFUNC_FAIL"), "{message}");
    let text = err.to_string();
    assert!(text.starts_with("right-hand side failed at t = "), "{text}");
}

#[test]
fn a_nan_derivative_is_reported_with_the_time() {
    let mut s = solver(Fault::NaN);
    let err = run_to(&mut s, 1.0).unwrap_err();
    let SolverError::Callback { what, t, source } = &err else {
        panic!("{err}")
    };
    assert_eq!(*what, "right-hand side");
    assert!(source.to_string().contains("non-finite"), "{source}");
    assert!(*t > 0.5 && *t < 1.0);
}

#[test]
fn a_panic_in_the_rhs_comes_back_to_the_caller_and_the_process_goes_on() {
    let mut s = solver(Fault::Panic);
    let caught = catch_unwind(AssertUnwindSafe(|| run_to(&mut s, 1.0)));
    let payload = caught.expect_err("the panic is resumed in the caller");
    let text = payload
        .downcast_ref::<String>()
        .cloned()
        .unwrap_or_default();
    assert!(
        text.contains("user code panicked"),
        "original payload: {text:?}"
    );
    // The solver can be dropped normally afterwards (valgrind checks nothing leaks), and a new
    // one works.
    drop(s);
    let mut fresh = solver(Fault::Fatal);
    let mut y = [0.0];
    assert!(fresh.solve(0.4, &mut y, Task::Normal).is_ok());
}

#[test]
fn a_solver_dropped_in_the_middle_of_a_run_frees_everything() {
    for _ in 0..50 {
        let cfg = CvodeConfig {
            tolerances: Tolerances::new(1e-9, 1e-12),
            ..Default::default()
        };
        let mut s = Cvode::new(Decay { lambda: 3.0 }, 0.0, &[1.0], &cfg).unwrap();
        s.set_stop_time(10.0).unwrap();
        for _ in 0..7 {
            assert_eq!(s.step().unwrap(), StepOutcome::Step);
        }
        drop(s); // mid-run: CVODE memory, solver, matrix, vectors and context all freed
    }
}

#[test]
fn nonsensical_options_are_errors_not_panics() {
    let bad = [
        CvodeConfig {
            tolerances: Tolerances::new(-1.0, 1e-8),
            ..Default::default()
        },
        CvodeConfig {
            tolerances: Tolerances::new(1e-6, f64::NAN),
            ..Default::default()
        },
        CvodeConfig {
            max_order: Some(9),
            ..Default::default()
        },
        CvodeConfig {
            step: evsim::ode::StepControl {
                max_step: Some(-1.0),
                ..Default::default()
            },
            ..Default::default()
        },
        CvodeConfig {
            step: evsim::ode::StepControl {
                max_steps: Some(0),
                ..Default::default()
            },
            ..Default::default()
        },
    ];
    for cfg in bad {
        let err = Cvode::new(Decay { lambda: 1.0 }, 0.0, &[1.0], &cfg)
            .err()
            .expect("rejected");
        assert!(matches!(err, SolverError::InvalidOption { .. }), "{err}");
    }
    let err = Cvode::new(
        Decay { lambda: 1.0 },
        0.0,
        &[1.0, 2.0],
        &CvodeConfig::default(),
    )
    .err()
    .unwrap();
    assert!(err.to_string().contains("y0"), "{err}");
    // Dense output outside the last step is an error with the interval, not CVODE noise.
    let mut s = Cvode::new(Decay { lambda: 1.0 }, 0.0, &[1.0], &CvodeConfig::default()).unwrap();
    let mut y = [0.0];
    s.solve(1.0, &mut y, Task::Normal).unwrap();
    let err = s.dense(-5.0, 0, &mut y).unwrap_err();
    assert!(matches!(err, SolverError::TimeOutOfRange { .. }), "{err}");
    assert!(s.warnings().is_empty(), "{:?}", s.warnings());
}

#[test]
fn too_much_accuracy_is_cvodes_error_with_the_partial_trajectory_kept() {
    use evsim::scenario::Scenario;
    use evsim::sim::{SimOptions, SolverKind, simulate};
    // Below machine precision: CVODE's test uround·‖y‖ > 1 fails at its first step.
    let options = SimOptions {
        solver: SolverKind::Cvode,
        rtol: 1e-17,
        ..Default::default()
    };
    let err = simulate(&Scenario::seed(), &options).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("CV_TOO_MUCH_ACC") && msg.contains("at t ="),
        "{msg}"
    );
    let partial = err.partial.expect("partial trajectory");
    assert!(!partial.samples.is_empty());
    assert_eq!(
        partial.samples.last().unwrap().kind,
        evsim::sim::SampleKind::Failure
    );
}
