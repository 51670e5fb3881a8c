//! RK45 on fixed-size arrays against RK45 on the heap: the same arithmetic, so the same
//! steps and bit-identical states, dense output and counters (and so Hairer's published
//! DOPRI5 counts on the Arenstorf orbit, pinned in tests/integrators.rs, hold for both),
//! with and without native quadratures.

mod support;

use evsim::ode::{Integrator, OdeSystem, StepOutcome, Tolerances};
use evsim::reference::{Arenstorf, VanDerPol};
use evsim::rk45::{Rk45, Rk45Config};
use evsim::scenario::Scenario;
use evsim::storage::Fixed;

/// Step both to the stop time, comparing every step's time, state and an interior dense
/// value bit for bit.
fn lockstep<P: OdeSystem, A: Integrator<Problem = P>, B: Integrator<Problem = P>>(
    a: &mut A,
    b: &mut B,
    t_end: f64,
) {
    a.set_stop_time(t_end).unwrap();
    b.set_stop_time(t_end).unwrap();
    let n = a.y().len();
    let (mut da, mut db) = (vec![0.0; n], vec![0.0; n]);
    loop {
        let (oa, ob) = (a.step().unwrap(), b.step().unwrap());
        assert_eq!(oa, ob);
        assert_eq!(a.t().to_bits(), b.t().to_bits(), "t {} vs {}", a.t(), b.t());
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(a.y()), bits(b.y()), "at t = {}", a.t());
        let tm = a.last_step_start() + 0.37 * (a.t() - a.last_step_start());
        a.dense(tm, 0, &mut da).unwrap();
        b.dense(tm, 0, &mut db).unwrap();
        assert_eq!(bits(&da), bits(&db), "dense output at {tm}");
        if oa == StepOutcome::StopTime {
            break;
        }
    }
    assert_eq!(a.stats(), b.stats());
}

#[test]
fn rk45_fixed_is_bit_identical_to_heap_on_arenstorf() {
    let cfg = Rk45Config {
        tolerances: Tolerances::new(1e-7, 1e-7),
        ..Rk45Config::default()
    };
    let mut heap = Rk45::new(Arenstorf, 0.0, &Arenstorf::Y0, &cfg).unwrap();
    let mut fixed = Rk45::new_fixed(Arenstorf, 0.0, &Arenstorf::Y0, &cfg).unwrap();
    lockstep(&mut heap, &mut fixed, Arenstorf::PERIOD);
    // Hairer's published DOPRI5 counts for this run (tests/integrators.rs).
    assert_eq!(fixed.stats().steps, 216);
}

#[test]
fn rk45_fixed_is_bit_identical_to_heap_on_a_stiff_problem() {
    // Stability-bound and full of rejections: every branch of the controller runs.
    let vdp = VanDerPol { epsilon: 1e-3 };
    let cfg = Rk45Config {
        tolerances: Tolerances::new(1e-6, 1e-6),
        ..Rk45Config::default()
    };
    let mut heap = Rk45::new(vdp, 0.0, &VanDerPol::Y0, &cfg).unwrap();
    let mut fixed = Rk45::new_fixed(vdp, 0.0, &VanDerPol::Y0, &cfg).unwrap();
    lockstep(&mut heap, &mut fixed, 2.0);
    assert!(heap.stats().error_test_failures > 0);
}

/// The EV drives, quadratures as 9 states (`Fixed<9>`) and native as `sim::integrate`
/// runs them (2 states and 7 quadratures in vectors 10 wide, `Fixed<2, 10>`, with the
/// simulation's quadrature control), fixed against heap.
#[test]
fn rk45_fixed_is_bit_identical_to_heap_on_the_ev_drives() {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for scenario in [Scenario::seed(), Scenario::full_stop()] {
        for rtol in [1e-6, 1e-8] {
            let (model, segments, y0) = support::drive::setup(&scenario);
            let cfg = Rk45Config {
                tolerances: Tolerances::new(rtol, rtol),
                ..Rk45Config::default()
            };
            let mut heap = Rk45::new(model.clone(), segments[0].t0, &y0, &cfg).unwrap();
            let mut fixed = Rk45::new_fixed(model, segments[0].t0, &y0, &cfg).unwrap();
            let a = support::drive::drive(&mut heap, &segments).unwrap();
            let b = support::drive::drive(&mut fixed, &segments).unwrap();
            assert_eq!(bits(&a.y), bits(&b.y), "{} rtol {rtol:e}", scenario.name);
            assert_eq!(a.stats, b.stats);
            assert_eq!(a.events, b.events);

            let (model, segments, y0) = support::drive::setup_native(&scenario);
            let cfg = Rk45Config {
                quadratures: evsim::sim::quadrature_control(&evsim::model::Layout::base(), rtol),
                ..cfg
            };
            let mut heap = Rk45::new(model.clone(), segments[0].t0, &y0, &cfg).unwrap();
            let mut fixed =
                Rk45::<_, Fixed<2, 10>>::with_storage(model, segments[0].t0, &y0, &cfg).unwrap();
            let a = support::drive::drive(&mut heap, &segments).unwrap();
            let b = support::drive::drive(&mut fixed, &segments).unwrap();
            assert_eq!(
                bits(&a.y),
                bits(&b.y),
                "native, {} rtol {rtol:e}",
                scenario.name
            );
            assert_eq!(a.stats, b.stats);
            assert_eq!(a.events, b.events);
        }
    }
}
