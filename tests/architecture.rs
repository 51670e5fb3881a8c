//! The driver's promises: every model evaluation is counted (against a counter of the test's
//! own, wrapped around the model), backend settings reach the backend, and a new observer
//! plugs in without touching the driver.

use std::cell::Cell;
use std::rc::Rc;

use evsim::model::{EvModel, N_STATES, StickProfile};
use evsim::ode::events::Event;
use evsim::ode::{
    CallbackResult, Direction, DriverOptions, EventAction, HybridSystem, Observer, OdeSystem,
    PointView, SolverError, StepView,
};
use evsim::scenario::Scenario;
use evsim::sim::{
    CvodeSettings, MultistepMethod, SimOptions, SolverKind, StepLimits, integrate, simulate,
};

/// The EV model with evaluation counters of this test's own.
struct Counting {
    model: EvModel,
    rhs: Rc<Cell<u64>>,
    roots: Rc<Cell<u64>>,
    jac: Rc<Cell<u64>>,
    quadratures: Rc<Cell<u64>>,
}

impl OdeSystem for Counting {
    fn dim(&self) -> usize {
        self.model.dim()
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        self.rhs.set(self.rhs.get() + 1);
        self.model.rhs(t, y, dy)
    }
    fn has_jacobian(&self) -> bool {
        self.model.has_jacobian()
    }
    fn jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        fy: &[f64],
        j: nalgebra::DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        self.jac.set(self.jac.get() + 1);
        self.model.jacobian(t, y, fy, j)
    }
    fn num_roots(&self) -> usize {
        self.model.num_roots()
    }
    fn roots(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        self.roots.set(self.roots.get() + 1);
        self.model.roots(t, y, g)
    }
    fn has_time_derivative(&self) -> bool {
        self.model.has_time_derivative()
    }
    fn time_derivative(&mut self, t: f64, y: &[f64], fy: &[f64], d: &mut [f64]) -> CallbackResult {
        self.model.time_derivative(t, y, fy, d)
    }
    fn has_quadrature_time_derivative(&self) -> bool {
        self.model.has_quadrature_time_derivative()
    }
    fn quadrature_time_derivative(&mut self, t: f64, y: &[f64], d: &mut [f64]) -> CallbackResult {
        self.model.quadrature_time_derivative(t, y, d)
    }
    fn num_quadratures(&self) -> usize {
        self.model.num_quadratures()
    }
    fn quadrature_rhs(&mut self, t: f64, y: &[f64], dq: &mut [f64]) -> CallbackResult {
        self.quadratures.set(self.quadratures.get() + 1);
        self.model.quadrature_rhs(t, y, dq)
    }
    fn rhs_with_quadratures(
        &mut self,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
        dq: &mut [f64],
    ) -> CallbackResult {
        self.rhs.set(self.rhs.get() + 1);
        self.model.rhs_with_quadratures(t, y, dy, dq)
    }
    fn has_quadrature_jacobian(&self) -> bool {
        self.model.has_quadrature_jacobian()
    }
    fn quadrature_jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        j: nalgebra::DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        self.model.quadrature_jacobian(t, y, j)
    }
}

impl HybridSystem for Counting {
    fn schedule(&self) -> &[f64] {
        self.model.schedule()
    }
    fn enter_piece(&mut self, k: usize, y: &[f64]) {
        self.model.enter_piece(k, y)
    }
    fn root_directions(&self) -> Vec<Direction> {
        self.model.root_directions()
    }
    fn on_events(&mut self, t: f64, y: &mut [f64], events: &[Event]) -> EventAction {
        self.model.on_events(t, y, events)
    }
}

/// An observer that asks for the step-end derivative (as the peak tracker does) and counts
/// steps and restarts.
#[derive(Default)]
struct StepCounter {
    steps: u64,
    cut: u64,
    last_cut: f64,
    restarts: u64,
    pieces: u64,
}

impl<S> Observer<S> for StepCounter {
    fn wants_derivative(&self) -> bool {
        true
    }
    fn piece_start(&mut self, _at: &PointView<'_, S>) -> Result<(), SolverError> {
        self.pieces += 1;
        self.last_cut = f64::NAN;
        Ok(())
    }
    fn step(&mut self, step: &StepView<'_, S>) -> Result<(), SolverError> {
        assert!(step.cut_by_event || step.f.is_some());
        // The views of one step partition it: a view that starts where the last cut one
        // ended, with no restart between, is the rest of the same step.
        if step.t_start == self.last_cut {
            self.cut -= 1;
        }
        self.last_cut = f64::NAN;
        if step.cut_by_event {
            self.cut += 1;
            self.last_cut = step.t;
        } else {
            self.steps += 1;
        }
        Ok(())
    }
    fn restart(&mut self, _at: &PointView<'_, S>) -> Result<(), SolverError> {
        self.restarts += 1;
        self.last_cut = f64::NAN;
        Ok(())
    }
}

#[test]
fn stats_count_every_model_evaluation_on_every_backend() {
    for scenario in [Scenario::seed(), Scenario::full_stop()] {
        for solver in SolverKind::available_kinds() {
            let options = SimOptions::new(solver, 1e-8);
            let backend = options.validate().unwrap();
            let profile = scenario.drive_profile();
            let model = EvModel::new(scenario.params.clone(), scenario.variants, profile).unwrap();
            let counters: [Rc<Cell<u64>>; 4] = Default::default();
            let system = Counting {
                model,
                rhs: counters[0].clone(),
                roots: counters[1].clone(),
                jac: counters[2].clone(),
                quadratures: counters[3].clone(),
            };
            let mut observer = StepCounter {
                last_cut: f64::NAN,
                ..StepCounter::default()
            };
            let run = integrate(
                &backend,
                system,
                &[0.0; N_STATES],
                &DriverOptions::default(),
                &mut [&mut observer],
            )
            .unwrap();
            assert!(
                run.error.is_none(),
                "{solver} {}: {:?}",
                scenario.name,
                run.error
            );
            let label = format!("{solver} on {}", scenario.name);
            assert_eq!(run.stats.rhs_evals, counters[0].get(), "rhs evals, {label}");
            assert_eq!(
                run.stats.root_evals,
                counters[1].get(),
                "root evals, {label}"
            );
            assert_eq!(
                run.stats.jac_evals,
                counters[2].get(),
                "Jacobian evals, {label}"
            );
            assert_eq!(
                run.stats.quadrature_evals,
                counters[3].get(),
                "quadrature evals, {label}"
            );
            assert!(
                counters[1].get() > 0,
                "{label}: the brake phase has root functions"
            );
            // One accepted internal step per step view (a step cut short by an event is one
            // too); the restarts and pieces as the driver counts them.
            assert_eq!(
                run.stats.steps,
                observer.steps + observer.cut,
                "steps, {label}"
            );
            assert_eq!(
                run.stats.restarts,
                observer.restarts + observer.pieces - 1,
                "restarts, {label}"
            );
            // The same counts as the simulation proper reports.
            let sim = simulate(&scenario, &options).unwrap();
            assert_eq!(sim.stats.rhs_evals, run.stats.rhs_evals, "{label}");
            assert_eq!(sim.stats.steps, run.stats.steps, "{label}");
        }
    }
}

/// RK45 takes f at each step's end from its FSAL stage: the model is evaluated exactly as
/// often as the integrator's own counter says (6 per attempted step, 2 per start for the
/// initial-step heuristic).
#[test]
fn rk45_step_ends_cost_no_extra_evaluation() {
    let run = simulate(&Scenario::seed(), &SimOptions::new(SolverKind::Rk45, 1e-8)).unwrap();
    let st = &run.stats;
    let starts = st.restarts + 1;
    assert_eq!(st.rhs_evals, 6 * st.attempted_steps + 2 * starts, "{st}");
    // 10 % fewer than the 8986 counted + 1474 uncounted step-end evaluations of the driver
    // before the redesign.
    assert!(
        (st.rhs_evals as f64) <= 0.9 * (8986.0 + 1474.0),
        "{}",
        st.rhs_evals
    );
}

#[test]
fn backend_settings_reach_the_backend() {
    let scenario = Scenario::seed();
    let base = SimOptions::new(SolverKind::Rk45, 1e-8);
    let limited = SimOptions {
        step_limits: StepLimits {
            max: Some(0.01),
            ..StepLimits::default()
        },
        ..base.clone()
    };
    let a = simulate(&scenario, &base).unwrap();
    let b = simulate(&scenario, &limited).unwrap();
    assert!(
        b.stats.steps > a.stats.steps,
        "{} vs {}",
        b.stats.steps,
        a.stats.steps
    );
    assert!(b.stats.last_step <= 0.01);
    let loose = SimOptions {
        rk45: evsim::sim::Rk45Settings {
            safety: 0.5,
            ..Default::default()
        },
        ..base.clone()
    };
    let c = simulate(&scenario, &loose).unwrap();
    assert_ne!(
        c.stats.steps, a.stats.steps,
        "the controller's safety factor was used"
    );
    if SolverKind::Cvode.available() {
        let bdf = simulate(&scenario, &SimOptions::new(SolverKind::Cvode, 1e-9)).unwrap();
        let adams = simulate(
            &scenario,
            &SimOptions {
                cvode: CvodeSettings {
                    method: MultistepMethod::Adams,
                    max_order: Some(4),
                    ..CvodeSettings::default()
                },
                ..SimOptions::new(SolverKind::Cvode, 1e-9)
            },
        )
        .unwrap();
        assert_ne!(bdf.stats.steps, adams.stats.steps);
        assert!(adams.stats.last_order <= 4);
        let (x, y) = (bdf.last().unwrap().out, adams.last().unwrap().out);
        assert!((x.net_charge_drawn - y.net_charge_drawn).abs() < 1e-5 * x.net_charge_drawn);
    }
}

/// A profile made only of zero segments has no root functions anywhere: the locator is
/// never asked.
#[test]
fn root_functions_are_active_only_where_the_model_says() {
    let profile = StickProfile::new(&[(0.0, 0.0), (5.0, 0.0)]).unwrap();
    let model = EvModel::new(Default::default(), Default::default(), &profile).unwrap();
    assert_eq!(model.num_roots(), 0);
    let options = SimOptions::new(SolverKind::Rk45, 1e-8);
    let run = integrate(
        &options.validate().unwrap(),
        model,
        &[0.0; N_STATES],
        &DriverOptions::default(),
        &mut [],
    )
    .unwrap();
    assert_eq!(run.stats.root_evals, 0);
}
