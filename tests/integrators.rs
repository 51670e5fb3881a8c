//! The shared integrator interface and event engine, on both backends, against analytic
//! solutions, analytic event times and Hairer's published DOPRI5 counts.

use evsim::ode::events::{Event, EventLocator, EventOptions, either_way};
use evsim::ode::{
    AbsTol, CallbackError, CallbackResult, Direction, Integrator, OdeSystem, SolverError,
    StepControl, StepOutcome, Tolerances,
};
use evsim::reference::{Arenstorf, Decay, FallingBall, GrazingOscillator, Oscillator, Ramp};
use evsim::rk45::{Rk45, Rk45Config};

/// Every backend this build has, on the same problem, start and tolerances.
fn backends<P: OdeSystem + Clone + 'static>(
    problem: &P,
    t0: f64,
    y0: &[f64],
    tol: Tolerances,
    step: StepControl,
) -> Vec<Box<dyn Integrator<Problem = P>>> {
    let rk = Rk45Config {
        tolerances: tol.clone(),
        step: step.clone(),
        ..Default::default()
    };
    #[cfg_attr(not(feature = "sundials"), allow(unused_mut))]
    let mut all: Vec<Box<dyn Integrator<Problem = P>>> =
        vec![Box::new(Rk45::new(problem.clone(), t0, y0, &rk).unwrap())];
    #[cfg(feature = "sundials")]
    {
        use evsim::cvode::{Cvode, CvodeConfig};
        let cv = CvodeConfig {
            tolerances: tol,
            step,
            ..Default::default()
        };
        all.push(Box::new(Cvode::new(problem.clone(), t0, y0, &cv).unwrap()));
    }
    all
}

/// Integrate to `t_end`, locating events; `on_event` may return a new state to restart from.
fn run_with_events<P: OdeSystem>(
    integ: &mut dyn Integrator<Problem = P>,
    locator: &mut EventLocator,
    t_end: f64,
    mut on_event: impl FnMut(&[Event], &[f64]) -> Option<Vec<f64>>,
) -> Result<Vec<Event>, SolverError> {
    let mut found = Vec::new();
    let mut y = vec![0.0; integ.problem().dim()];
    integ.set_stop_time(t_end)?;
    locator_start(integ, locator)?;
    loop {
        let outcome = integ.step()?;
        while let Some(events) = next_event(integ, locator)? {
            let t = events[0].t;
            integ.dense(t, 0, &mut y)?;
            found.extend_from_slice(&events);
            if let Some(y_new) = on_event(&events, &y) {
                integ.reinit(t, &y_new)?;
                integ.set_stop_time(t_end)?;
                locator_start(integ, locator)?;
                break;
            }
        }
        if outcome == StepOutcome::StopTime && integ.t() == t_end {
            return Ok(found);
        }
    }
}

fn locator_start<P: OdeSystem>(
    i: &mut dyn Integrator<Problem = P>,
    l: &mut EventLocator,
) -> Result<(), SolverError> {
    l.start(i)
}
fn next_event<P: OdeSystem>(
    i: &mut dyn Integrator<Problem = P>,
    l: &mut EventLocator,
) -> Result<Option<Vec<Event>>, SolverError> {
    l.next_event(i)
}

#[test]
fn decay_error_shrinks_in_proportion_to_the_tolerance() {
    let p = Decay { lambda: 0.7 };
    let exact = p.exact(1.0, 10.0);
    for name in ["rk45", "cvode"] {
        let mut errors = Vec::new();
        for tol in [1e-4, 1e-6, 1e-8, 1e-10] {
            let Some(mut integ) = backends(
                &p,
                0.0,
                &[1.0],
                Tolerances::new(tol, tol * 1e-3),
                StepControl::default(),
            )
            .into_iter()
            .find(|b| b.name() == name) else {
                continue;
            };
            let mut y = [0.0];
            integ.advance(10.0, &mut y).unwrap();
            let err = ((y[0] - exact) / exact).abs();
            assert!(err < 100.0 * tol, "{name} tol {tol}: relative error {err}");
            errors.push(err);
        }
        if errors.len() == 4 {
            // Six decades of tolerance buy at least four decades of accuracy.
            assert!(errors[0] / errors[3] > 1e4, "{name}: errors {errors:?}");
        }
    }
}

#[test]
fn oscillator_matches_the_analytic_solution_on_both_backends() {
    let p = Oscillator { omega: 2.0 };
    let y0 = [1.0, 0.5];
    let exact = p.exact(y0, 10.0);
    for tol in [1e-6, 1e-9] {
        let budget = StepControl {
            max_steps: Some(100_000),
            ..Default::default()
        };
        for mut integ in backends(&p, 0.0, &y0, Tolerances::new(tol, tol), budget) {
            let mut y = [0.0; 2];
            let (t, _) = integ.advance(10.0, &mut y).unwrap();
            assert_eq!(t, 10.0);
            let err = (y[0] - exact[0]).abs().max((y[1] - exact[1]).abs());
            // Global error over three periods: BDF's phase error accumulates on an undamped
            // oscillator, so the bound is a multiple of the (local) tolerance.
            assert!(err < 1e3 * tol, "{} tol {tol}: error {err}", integ.name());
            // Dense output inside the last step, and its derivative, agree with the solution.
            let (lo, hi) = (integ.last_step_start(), integ.t());
            let mid = 0.5 * (lo + hi);
            let (mut ym, mut dym) = ([0.0; 2], [0.0; 2]);
            integ.dense(mid, 0, &mut ym).unwrap();
            integ.dense(mid, 1, &mut dym).unwrap();
            let e = p.exact(y0, mid);
            assert!(
                (ym[0] - e[0]).abs() < 500.0 * tol,
                "{} dense {ym:?} vs {e:?}",
                integ.name()
            );
            assert!(
                (dym[0] - e[1]).abs() < 1e3 * tol.sqrt(),
                "{} dense' {dym:?} vs {e:?}",
                integ.name()
            );
        }
    }
}

#[test]
fn stop_time_is_landed_on_exactly_and_never_passed() {
    let p = Decay { lambda: 1.0 };
    for mut integ in backends(
        &p,
        0.0,
        &[1.0],
        Tolerances::new(1e-8, 1e-10),
        StepControl::default(),
    ) {
        let tstop = 0.1 + 0.2; // not representable as a step sum
        integ.set_stop_time(tstop).unwrap();
        loop {
            let out = integ.step().unwrap();
            assert!(
                integ.t() <= tstop,
                "{} stepped to {} past {tstop}",
                integ.name(),
                integ.t()
            );
            if out == StepOutcome::StopTime {
                break;
            }
        }
        assert_eq!(integ.t(), tstop, "{}", integ.name());
        let err = (integ.y()[0] - (-tstop).exp()).abs();
        assert!(
            err < 1e-7,
            "{}: y = {}, error {err}",
            integ.name(),
            integ.y()[0]
        );
    }
}

/// Hairer's DOPRI5 on the Arenstorf orbit at rtol = atol = 1e-7: final state and counts as
/// published. With h0 = 1e-4: the values and counts that russell's `test_dopri5_arenstorf_debug`
/// takes from `dopri5.f`. With Hairer's automatic initial step: the counts printed by Hairer's
/// driver `dr_dop5.f` (fcn = 1442, step = 240, accpt = 216, rejct = 22).
#[test]
fn arenstorf_orbit_reproduces_hairers_dopri5() {
    let run = |h0: Option<f64>| {
        let cfg = Rk45Config {
            tolerances: Tolerances::new(1e-7, 1e-7),
            step: StepControl {
                initial_step: h0,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut s = Rk45::new(Arenstorf, 0.0, &Arenstorf::Y0, &cfg).unwrap();
        s.set_stop_time(Arenstorf::PERIOD).unwrap();
        while s.step().unwrap() != StepOutcome::StopTime {}
        assert_eq!(s.t(), Arenstorf::PERIOD);
        (s.y().to_vec(), s.stats())
    };
    let (y, st) = run(Some(1e-4));
    let published = [
        9.940021704030663e-01,
        9.040891036151961e-06,
        1.459758305600828e-03,
        -2.001245515834718e+00,
    ];
    for (i, (a, b)) in y.iter().zip(published).enumerate() {
        let tol = [1e-12, 1e-11, 1e-9, 1e-10][i];
        assert!((a - b).abs() < tol, "y[{i}] = {a}, published {b}");
    }
    assert!(
        (st.current_step - 5.258587607119909e-04).abs() < 1e-10,
        "h = {}",
        st.current_step
    );
    assert_eq!(
        (
            st.attempted_steps,
            st.steps,
            st.error_test_failures,
            st.rhs_evals
        ),
        (238, 217, 21, 1429)
    );

    let (y, st) = run(None);
    assert_eq!(
        (
            st.attempted_steps,
            st.steps,
            st.error_test_failures,
            st.rhs_evals
        ),
        (240, 216, 22, 1442)
    );
    // The orbit is periodic: after one period it is back where it started, to the tolerance's
    // order (the close approach to the Earth amplifies errors).
    assert!(
        (y[0] - Arenstorf::Y0[0]).abs() < 1e-3 && y[1].abs() < 1e-3,
        "{y:?}"
    );
}

#[test]
fn stiffness_test_fires_on_a_stiff_problem_only() {
    let run = |lambda: f64| {
        let cfg = Rk45Config {
            tolerances: Tolerances::new(1e-6, 1e-9),
            stiffness_check_interval: 100,
            ..Default::default()
        };
        let mut s = Rk45::new(Decay { lambda }, 0.0, &[1.0], &cfg).unwrap();
        let mut y = [0.0];
        s.advance(10.0, &mut y).unwrap();
        s.stats().stiffness_detected_at
    };
    assert!(
        !run(1e4).is_empty(),
        "λ = 1e4 over 10 s is stiff for an explicit method"
    );
    assert!(run(1.0).is_empty());
}

/// A ball bouncing with restitution 0.8: impact times are analytic, the ball restarts from
/// each impact with the root function exactly zero (no spurious event may follow).
#[test]
fn bouncing_ball_events_match_analytic_times_on_both_backends() {
    let ball = FallingBall { g: 9.81 };
    let (h0, e, n) = (10.0, 0.8, 6);
    let exact = ball.bounce_times(h0, e, n);
    let t_end = exact[n - 1] + 0.5 * (exact[n - 1] - exact[n - 2]);
    let mut event_lists = Vec::new();
    for mut integ in backends(
        &ball,
        0.0,
        &[h0, 0.0],
        Tolerances::new(1e-12, 1e-12),
        StepControl::default(),
    ) {
        let mut loc = EventLocator::new(vec![Direction::Decreasing], EventOptions::default());
        let events = run_with_events(integ.as_mut(), &mut loc, t_end, |_, y| {
            Some(vec![0.0, -e * y[1]])
        })
        .unwrap();
        let times: Vec<f64> = events.iter().map(|ev| ev.t).collect();
        assert_eq!(times.len(), n, "{}: {times:?}", integ.name());
        for (t, te) in times.iter().zip(&exact) {
            assert!(
                (t - te).abs() < 1e-10,
                "{}: event at {t}, exact {te}",
                integ.name()
            );
        }
        assert!(
            events
                .iter()
                .all(|ev| ev.direction == Direction::Decreasing)
        );
        event_lists.push(times);
    }
    // Same problem, same event list on both backends.
    for pair in event_lists.windows(2) {
        for (a, b) in pair[0].iter().zip(&pair[1]) {
            assert!((a - b).abs() < 1e-10);
        }
    }
}

/// Two thresholds crossed inside one step come out as two events, in time order.
#[test]
fn two_roots_inside_one_step_are_both_found_in_order() {
    let ramp = Ramp {
        rate: 2.0,
        levels: vec![1.4, 0.6],
    };
    let step = StepControl {
        initial_step: Some(5.0),
        ..Default::default()
    };
    for mut integ in backends(&ramp, 0.0, &[0.0], Tolerances::new(1e-10, 1e-12), step) {
        let mut loc = EventLocator::new(either_way(&ramp), EventOptions::default());
        let events = run_with_events(integ.as_mut(), &mut loc, 5.0, |_, _| None).unwrap();
        let got: Vec<(usize, f64)> = events.iter().map(|e| (e.index, e.t)).collect();
        assert_eq!(got.len(), 2, "{}: {got:?}", integ.name());
        assert_eq!(
            (got[0].0, got[1].0),
            (1, 0),
            "{}: order {got:?}",
            integ.name()
        );
        assert!(
            (got[0].1 - 0.3).abs() < 1e-10 && (got[1].1 - 0.7).abs() < 1e-10,
            "{}: {got:?}",
            integ.name()
        );
        if integ.name() == "rk45" {
            assert!(
                integ.stats().steps <= 2,
                "the test needs both roots inside one RK45 step"
            );
        }
    }
}

/// g = t - 1 with the stop time at 1: the root sits exactly on a step end. It is reported
/// once, at exactly 1, and not again when the integration goes on.
#[derive(Clone)]
struct ClockAlarm;
impl OdeSystem for ClockAlarm {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> evsim::ode::CallbackResult {
        dy[0] = -y[0];
        Ok(())
    }
    fn num_roots(&self) -> usize {
        1
    }
    fn roots(&mut self, t: f64, _y: &[f64], g: &mut [f64]) -> evsim::ode::CallbackResult {
        g[0] = t - 1.0;
        Ok(())
    }
}

#[test]
fn a_root_exactly_at_a_step_end_is_reported_once() {
    for mut integ in backends(
        &ClockAlarm,
        0.0,
        &[1.0],
        Tolerances::new(1e-8, 1e-10),
        StepControl::default(),
    ) {
        let mut loc = EventLocator::new(either_way(&ClockAlarm), EventOptions::default());
        let first = run_with_events(integ.as_mut(), &mut loc, 1.0, |_, _| None).unwrap();
        assert_eq!(first.len(), 1, "{}", integ.name());
        assert_eq!(first[0].t, 1.0, "{}", integ.name());
        assert_eq!(first[0].direction, Direction::Increasing);
        // Go on to t = 3 from where we are, without restarting the locator.
        integ.set_stop_time(3.0).unwrap();
        let mut more = Vec::new();
        loop {
            let out = integ.step().unwrap();
            while let Some(ev) = next_event(integ.as_mut(), &mut loc).unwrap() {
                more.extend(ev);
            }
            if out == StepOutcome::StopTime {
                break;
            }
        }
        assert!(more.is_empty(), "{}: spurious {more:?}", integ.name());
    }
}

/// x = cos t crosses 0.999 twice, 0.089 apart, around t = 2π. With the step bounded to 0.5
/// both crossings can fall between two checks at the step ends; interior checks find them.
#[test]
fn interior_checks_find_a_double_crossing_inside_one_step() {
    let p = GrazingOscillator { level: 0.999 };
    let half_width = 0.999f64.acos();
    let two_pi = 2.0 * std::f64::consts::PI;
    let step = StepControl {
        max_step: Some(0.5),
        initial_step: Some(0.5),
        ..Default::default()
    };
    let y0 = [0.1f64.cos(), -0.1f64.sin()];
    for checks in [0, 16] {
        let p2 = p;
        // RK45 at a loose tolerance takes the full 0.5 steps, so the double crossing falls
        // inside one step.
        let cfg = Rk45Config {
            tolerances: Tolerances::new(1e-3, 1e-3),
            step: step.clone(),
            ..Default::default()
        };
        let mut integ = Rk45::new(p2, 0.1, &y0, &cfg).unwrap();
        let mut loc = EventLocator::new(
            either_way(&p),
            EventOptions {
                interior_checks: checks,
                ..Default::default()
            },
        );
        let events = run_with_events(&mut integ, &mut loc, 7.0, |_, _| None).unwrap();
        if checks == 0 {
            // The case this test is about does occur: the step ends see no sign change.
            assert!(
                events.is_empty(),
                "expected the end-only check to miss: {events:?}"
            );
        } else {
            assert_eq!(events.len(), 2, "{events:?}");
            assert_eq!(events[0].direction, Direction::Increasing);
            assert_eq!(events[1].direction, Direction::Decreasing);
            // Located on the interpolant of a 1e-3 solution: accurate to that order.
            assert!(
                (events[0].t - (two_pi - half_width)).abs() < 2e-2,
                "{events:?}"
            );
            assert!(
                (events[1].t - (two_pi + half_width)).abs() < 2e-2,
                "{events:?}"
            );
            assert!(events[0].t < events[1].t);
        }
    }
}

#[test]
fn invalid_tolerances_are_errors_not_panics() {
    for (rtol, atol) in [
        (0.0, 0.0),
        (-1e-6, 1e-8),
        (1.0, 1e-8),
        (f64::NAN, 1e-8),
        (1e-6, -1.0),
        (1e-6, f64::INFINITY),
    ] {
        let cfg = Rk45Config {
            tolerances: Tolerances::new(rtol, atol),
            ..Default::default()
        };
        let err = Rk45::new(Decay { lambda: 1.0 }, 0.0, &[1.0], &cfg)
            .err()
            .expect("must fail");
        assert!(matches!(err, SolverError::InvalidOption { .. }), "{err}");
        #[cfg(feature = "sundials")]
        {
            use evsim::cvode::{Cvode, CvodeConfig};
            let cfg = CvodeConfig {
                tolerances: Tolerances::new(rtol, atol),
                ..Default::default()
            };
            let err = Cvode::new(Decay { lambda: 1.0 }, 0.0, &[1.0], &cfg)
                .err()
                .expect("must fail");
            assert!(matches!(err, SolverError::InvalidOption { .. }), "{err}");
        }
    }
}

/// rtol = 0 with a positive atol is a pure absolute error control (CVODE's cvDirectDemo_ls
/// runs that way): legal on both backends, and the absolute error follows atol even where
/// the solution is large.
#[test]
fn zero_rtol_with_positive_atol_is_a_pure_absolute_control_on_both_backends() {
    let p = Decay { lambda: 1.0 };
    let (y0, t_end) = (1e3, 2.0);
    let exact = p.exact(y0, t_end);
    let mut errors: Vec<(String, f64, f64)> = Vec::new();
    for atol in [1e-4, 1e-8] {
        for mut integ in backends(
            &p,
            0.0,
            &[y0],
            Tolerances::new(0.0, atol),
            StepControl {
                max_steps: Some(100_000),
                ..Default::default()
            },
        ) {
            let mut y = [0.0];
            integ.advance(t_end, &mut y).unwrap();
            let err = (y[0] - exact).abs();
            // A relative control of the same size would allow 1e3 times more: the absolute
            // one keeps the error within a small multiple of atol itself.
            assert!(
                err < 50.0 * atol,
                "{} atol {atol}: error {err}",
                integ.name()
            );
            errors.push((integ.name().to_string(), atol, err));
        }
    }
    for (name, _, coarse) in errors.iter().filter(|e| e.1 == 1e-4) {
        let (_, _, fine) = errors.iter().find(|e| &e.0 == name && e.1 == 1e-8).unwrap();
        assert!(coarse / fine > 1e2, "{name}: {coarse} vs {fine}");
    }
    // With rtol = 0 every absolute tolerance must be positive: a zero one is refused.
    let zero_component = Tolerances {
        rtol: 0.0,
        atol: AbsTol::Vector(vec![0.0]),
    };
    let err = Rk45::new(
        p,
        0.0,
        &[1.0],
        &Rk45Config {
            tolerances: zero_component.clone(),
            ..Default::default()
        },
    )
    .err()
    .expect("rk45 refuses it");
    assert!(err.to_string().contains("atol[0]"), "{err}");
    #[cfg(feature = "sundials")]
    {
        use evsim::cvode::{Cvode, CvodeConfig};
        let cfg = CvodeConfig {
            tolerances: zero_component,
            ..Default::default()
        };
        let err = Cvode::new(p, 0.0, &[1.0], &cfg).err().expect("cvode too");
        assert!(err.to_string().contains("atol[0]"), "{err}");
    }
}

/// `advance` to exactly the stop time reports `StopTime` (SUNDIALS 6.4's CVode itself returns
/// plain success there), and the stop time is then spent: the next step is an ordinary one.
#[test]
fn reaching_the_stop_time_as_the_output_time_reports_stop_time_on_both_backends() {
    let p = Decay { lambda: 1.0 };
    for mut integ in backends(
        &p,
        0.0,
        &[1.0],
        Tolerances::new(1e-8, 1e-10),
        StepControl::default(),
    ) {
        integ.set_stop_time(1.0).unwrap();
        let mut y = [0.0];
        let (t, outcome) = integ.advance(1.0, &mut y).unwrap();
        assert_eq!(
            (t, outcome),
            (1.0, StepOutcome::StopTime),
            "{}",
            integ.name()
        );
        assert!((y[0] - p.exact(1.0, 1.0)).abs() < 1e-7);
        let steps = integ.stats().steps;
        assert_eq!(integ.step().unwrap(), StepOutcome::Step, "{}", integ.name());
        assert!(integ.t() > 1.0 && integ.stats().steps == steps + 1);
        // A stop time at the current time is reached at once, without a step.
        let now = integ.t();
        integ.set_stop_time(now).unwrap();
        assert_eq!(
            integ.step().unwrap(),
            StepOutcome::StopTime,
            "{}",
            integ.name()
        );
        assert_eq!((integ.t(), integ.stats().steps), (now, steps + 1));
    }
}

/// A restart has no memory of the past: a stop time armed before `reinit` (reached or not)
/// no longer holds, whether the restart is later or earlier than that stop time.
#[test]
fn a_restart_after_an_advance_to_the_stop_time_forgets_it_on_both_backends() {
    let p = Decay { lambda: 1.0 };
    let tol = Tolerances::new(1e-9, 1e-12);
    for (restart_at, go_to) in [(2.0, 3.0), (0.5, 2.0)] {
        for mut integ in backends(&p, 0.0, &[1.0], tol.clone(), StepControl::default()) {
            let name = integ.name();
            integ.set_stop_time(1.0).unwrap();
            let mut y = [0.0];
            assert_eq!(
                integ.advance(1.0, &mut y).unwrap().1,
                StepOutcome::StopTime,
                "{name}"
            );
            integ.reinit(restart_at, &[1.0]).unwrap();
            let (t, outcome) = integ
                .advance(go_to, &mut y)
                .unwrap_or_else(|e| panic!("{name}: restart at {restart_at}: {e}"));
            assert_eq!((t, outcome), (go_to, StepOutcome::Step), "{name}");
            let exact = p.exact(1.0, go_to - restart_at);
            assert!((y[0] - exact).abs() < 1e-7, "{name}: {} vs {exact}", y[0]);
        }
    }
    // A stop time set but never reached does not survive a restart either.
    for mut integ in backends(&p, 0.0, &[1.0], tol, StepControl::default()) {
        integ.set_stop_time(5.0).unwrap();
        let mut y = [0.0];
        integ.advance(1.0, &mut y).unwrap();
        integ.reinit(0.0, &[1.0]).unwrap();
        let (t, outcome) = integ.advance(6.0, &mut y).unwrap();
        assert_eq!((t, outcome), (6.0, StepOutcome::Step), "{}", integ.name());
    }
}

#[test]
fn both_backends_refuse_the_same_stop_times_and_restarts() {
    let p = Decay { lambda: 1.0 };
    for mut integ in backends(
        &p,
        0.0,
        &[1.0],
        Tolerances::default(),
        StepControl::default(),
    ) {
        let name = integ.name();
        let mut y = [0.0];
        integ.advance(1.0, &mut y).unwrap();
        let now = integ.t();
        for bad in [now - 0.5, f64::NAN, f64::INFINITY] {
            let err = integ.set_stop_time(bad).unwrap_err();
            let SolverError::InvalidOption { name: option, .. } = &err else {
                panic!("{name}: {err}")
            };
            assert_eq!(option, "stop time", "{name}");
        }
        for (t0, y0, option) in [
            (1.0, f64::NAN, "y0[0]"),
            (1.0, f64::INFINITY, "y0[0]"),
            (f64::NAN, 1.0, "t0"),
        ] {
            let err = integ.reinit(t0, &[y0]).unwrap_err();
            let SolverError::InvalidOption { name: got, .. } = &err else {
                panic!("{name}: {err}")
            };
            assert_eq!(got, option, "{name}");
        }
        // Nothing was changed by the refused calls.
        assert_eq!(integ.t(), now, "{name}");
        integ.advance(2.0, &mut y).unwrap();
        assert!((y[0] - p.exact(1.0, 2.0)).abs() < 1e-5, "{name}");
    }
}

/// y' = -y whose right-hand side fails for good once t passes 0.5.
#[derive(Clone)]
struct BrokenSensor {
    recoverable: bool,
}

impl OdeSystem for BrokenSensor {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        dy[0] = -y[0];
        match (t > 0.5, self.recoverable) {
            (false, _) => Ok(()),
            (true, true) => Err(CallbackError::Recoverable("sensor out of range".into())),
            (true, false) => Err(CallbackError::Fatal("sensor lost".into())),
        }
    }
}

/// A failing right-hand side is the same typed error on both backends, and a failed solve
/// leaves the integrator where it stopped, with the solution there.
#[test]
fn a_failing_callback_is_the_same_error_on_both_backends() {
    for recoverable in [false, true] {
        let p = BrokenSensor { recoverable };
        for mut integ in backends(
            &p,
            0.0,
            &[1.0],
            Tolerances::new(1e-8, 1e-10),
            StepControl::default(),
        ) {
            let name = integ.name();
            let mut y = [0.0];
            let err = integ.advance(1.0, &mut y).unwrap_err();
            let SolverError::Callback { what, t, source } = &err else {
                panic!("{name}: {err}")
            };
            assert_eq!(*what, "right-hand side", "{name}");
            assert!(*t > 0.5 && *t <= 1.0, "{name}: failed at {t}");
            match source {
                CallbackError::Fatal(m) if !recoverable => assert!(m.contains("sensor lost")),
                CallbackError::Recoverable(m) if recoverable => {
                    assert!(m.contains("sensor out of range"))
                }
                other => panic!("{name}: {other}"),
            }
            assert_eq!(err.time(), Some(*t));
            // Where the integrator stopped: at or before the fault, on the solution.
            let (ts, ys) = (integ.t(), integ.y()[0]);
            assert!(ts > 0.0 && ts <= 0.5 + 1e-9, "{name}: stopped at {ts}");
            assert!((ys - p_exact(ts)).abs() < 1e-6, "{name}: y({ts}) = {ys}");
        }
    }
}

fn p_exact(t: f64) -> f64 {
    (-t).exp()
}

/// Out of steps: both backends stop with the solution where they got to, readable.
#[test]
fn a_solve_out_of_steps_keeps_the_state_it_reached_on_both_backends() {
    let p = Decay { lambda: 1.0 };
    let budget = StepControl {
        max_steps: Some(5),
        ..Default::default()
    };
    for mut integ in backends(&p, 0.0, &[1.0], Tolerances::new(1e-10, 1e-12), budget) {
        let name = integ.name();
        let mut y = [0.0];
        let err = integ.advance(10.0, &mut y).unwrap_err();
        let t = integ.t();
        assert!(t > 0.0 && t < 10.0, "{name}: {err}, t = {t}");
        assert_eq!(err.time(), Some(t), "{name}: {err}");
        assert!((integ.y()[0] - p.exact(1.0, t)).abs() < 1e-8, "{name}");
        assert_eq!(integ.stats().steps, 5, "{name}");
    }
}
