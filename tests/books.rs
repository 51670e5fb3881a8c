//! The charge books — drawn `∫ max(i, 0) dt` and regenerated `∫ max(−i, 0) dt` — against
//! independent references (issue 14, item 3): on every backend they converge with the
//! tolerance like the net charge does, `drawn − regenerated` is the net charge at every
//! sample, and they agree with a fine quadrature of `max(±i, 0)` of the run's own current,
//! sampled densely and split at its located sign changes.

use evsim::model::EventKind;
use evsim::scenario::Scenario;
use evsim::sim::{SampleKind, SimOptions, Simulation, SolverKind, simulate};

/// The case issue 14 found (default parameters): RK45's charge regenerated was off by 3.8e-6 C
/// at rtol 1e-8, its net charge by ~1e-12 C.
const MINIMAL: &str = "name = \"books-minimal\"\n[profile]\npoints = [[0.0, -24.26], [3.204, 1.03], [11.957, -9.58]]\n";

fn minimal() -> Scenario {
    Scenario::from_toml_str(MINIMAL).unwrap()
}

fn run(scenario: &Scenario, solver: SolverKind, rtol: f64, dense: bool) -> Simulation {
    let options = SimOptions {
        dense_output: dense,
        ..SimOptions::new(solver, rtol)
    };
    simulate(scenario, &options).unwrap_or_else(|e| panic!("{solver} at {rtol:e}: {e}"))
}

/// Largest absolute error of (net charge, drawn, regenerated) over the rows every run shares
/// (grid and boundaries), against `reference`.
fn errors(run: &Simulation, reference: &Simulation) -> [f64; 3] {
    let (a, b): (Vec<_>, Vec<_>) = (
        run.shared_rows().collect(),
        reference.shared_rows().collect(),
    );
    assert_eq!(a.len(), b.len(), "shared rows");
    let mut worst = [0.0f64; 3];
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.out.t, y.out.t);
        let d = [
            x.out.net_charge_drawn - y.out.net_charge_drawn,
            x.out.charge_drawn - y.out.charge_drawn,
            x.out.charge_regenerated - y.out.charge_regenerated,
        ];
        for (w, d) in worst.iter_mut().zip(d) {
            *w = w.max(d.abs());
        }
    }
    worst
}

/// The largest |value| of each quantity in a run: the scale its error is measured against.
fn scales(run: &Simulation) -> [f64; 3] {
    run.samples.iter().fold([0.0f64; 3], |m, s| {
        [
            m[0].max(s.out.net_charge_drawn.abs()),
            m[1].max(s.out.charge_drawn.abs()),
            m[2].max(s.out.charge_regenerated.abs()),
        ]
    })
}

/// On each backend, at rtol 1e-6, 1e-8 and 1e-10, the books' errors against the backend's own
/// rtol-1e-12 run stay within 10× the net charge's error (or 10× of rtol·1e-3 of the scale,
/// below which the net charge's error is luck) and below rtol times the charge's scale (the
/// largest of the net charge and the books: a book's error is that of the net charge's
/// changes, however small the book). The references themselves agree across backends.
#[test]
fn the_books_converge_like_the_net_charge() {
    let s = minimal();
    let references: Vec<_> = SolverKind::available_kinds()
        .into_iter()
        .map(|solver| (solver, run(&s, solver, 1e-12, false)))
        .collect();
    let scale = scales(&references[0].1);
    assert!(
        scale[1] > 10.0 && scale[2] > 0.1,
        "both books move: {scale:?}"
    );
    for (solver, reference) in &references {
        let e = errors(reference, &references[0].1);
        for (k, (e, scale)) in e.iter().zip(scale).enumerate() {
            assert!(
                *e <= 1e-9 * scale,
                "{solver} reference [{k}] off by {e:.1e}"
            );
        }
        for rtol in [1e-6, 1e-8, 1e-10] {
            let e = errors(&run(&s, *solver, rtol, false), reference);
            println!(
                "{solver} rtol {rtol:e}: net {:.2e}  drawn {:.2e}  regenerated {:.2e}",
                e[0], e[1], e[2]
            );
            for (k, what) in [(1, "drawn"), (2, "regenerated")] {
                let allowed = 10.0 * e[0].max(1e-3 * rtol * scale[0]);
                assert!(
                    e[k] <= allowed,
                    "{solver} at rtol {rtol:e}: {what} off by {:.2e}, net charge by {:.2e}",
                    e[k],
                    e[0]
                );
                assert!(
                    e[k] <= rtol * scale[0].max(scale[k]),
                    "{solver} at rtol {rtol:e}: {what} off by {:.2e} of {:.3}",
                    e[k],
                    scale[k]
                );
            }
        }
    }
}

/// Drawn − regenerated is the net charge at every sample, to rounding, both books never
/// decrease, and a sample's state holds the same books as its outputs.
#[test]
fn drawn_minus_regenerated_is_the_net_charge_everywhere() {
    for scenario in [minimal(), Scenario::seed(), Scenario::full_stop()] {
        for solver in SolverKind::available_kinds() {
            let r = run(&scenario, solver, 1e-8, false);
            let l = r.layout;
            let mut last = (0.0, 0.0);
            for s in &r.samples {
                let o = &s.out;
                let rounding = 8.0 * f64::EPSILON * (o.charge_drawn + o.charge_regenerated);
                assert!(
                    (o.charge_drawn - o.charge_regenerated - o.net_charge_drawn).abs() <= rounding,
                    "{solver} {} t {}: {} − {} vs {}",
                    scenario.name,
                    o.t,
                    o.charge_drawn,
                    o.charge_regenerated,
                    o.net_charge_drawn
                );
                assert!(
                    o.charge_drawn >= last.0 - rounding
                        && o.charge_regenerated >= last.1 - rounding,
                    "{solver} {} t {} ({:?}): drawn {} after {}, regenerated {} after {}",
                    scenario.name,
                    o.t,
                    s.kind,
                    o.charge_drawn,
                    last.0,
                    o.charge_regenerated,
                    last.1
                );
                last = (o.charge_drawn, o.charge_regenerated);
                assert_eq!(
                    (s.state[l.drawn], s.state[l.regenerated]),
                    (o.charge_drawn, o.charge_regenerated)
                );
            }
        }
    }
}

/// ∫ max(±i, 0) dt of the run's own current, from its dense output sampled every 1 ms, split at
/// the sign changes (bisected on the interpolant) and the segment boundaries, each piece by
/// 5-point Gauss–Legendre: the books agree with it to the interpolant's accuracy. The located
/// regeneration events are where the current changes sign.
#[test]
fn the_books_match_a_fine_quadrature_of_the_current() {
    let s = minimal();
    for solver in SolverKind::available_kinds() {
        let r = run(&s, solver, 1e-10, true);
        let current = |t: f64| r.at(t).unwrap().out.motor_current;
        let (t0, t1) = (r.samples[0].out.t, r.last().unwrap().out.t);
        // Cuts: a 1 ms grid, the segment boundaries, and every sign change of i on the grid.
        let mut cuts: Vec<f64> = (0..)
            .map(|k| t0 + 1e-3 * k as f64)
            .take_while(|t| *t < t1)
            .chain(std::iter::once(t1))
            .chain(
                r.samples
                    .iter()
                    .filter(|s| s.kind == SampleKind::Boundary)
                    .map(|s| s.out.t),
            )
            .collect();
        cuts.sort_by(f64::total_cmp);
        cuts.dedup();
        let mut crossings = Vec::new();
        for w in cuts.windows(2) {
            // Just inside the pair: the current jumps at a boundary where the battery connects.
            let (mut a, mut b) = (w[0] + 1e-13, w[1] - 1e-13);
            let (ia, ib) = (current(a), current(b));
            if ia * ib < 0.0 {
                for _ in 0..60 {
                    let m = 0.5 * (a + b);
                    if current(m) * ia > 0.0 {
                        a = m;
                    } else {
                        b = m;
                    }
                }
                crossings.push(0.5 * (a + b));
            }
        }
        let located: Vec<f64> = r
            .events
            .iter()
            .filter(|e| {
                matches!(
                    e.kind,
                    EventKind::RegenerationStart | EventKind::RegenerationEnd
                )
            })
            .map(|e| e.t)
            .collect();
        assert!(!crossings.is_empty(), "{solver}: the current changes sign");
        assert_eq!(
            located.len(),
            crossings.len(),
            "{solver}: {located:?} vs {crossings:?}"
        );
        for (a, b) in located.iter().zip(&crossings) {
            assert!(
                (a - b).abs() < 1e-9,
                "{solver}: event at {a}, sign change at {b}"
            );
        }
        cuts.extend(&crossings);
        cuts.sort_by(f64::total_cmp);
        let (x, w) = gauss_legendre_5();
        let (mut drawn, mut regenerated) = (0.0, 0.0);
        for c in cuts.windows(2) {
            let (mid, half) = (0.5 * (c[0] + c[1]), 0.5 * (c[1] - c[0]));
            for (x, w) in x.iter().zip(&w) {
                let i = current(mid + half * x);
                drawn += half * w * i.max(0.0);
                regenerated += half * w * (-i).max(0.0);
            }
        }
        let end = r.last().unwrap().out;
        for (what, book, reference) in [
            ("drawn", end.charge_drawn, drawn),
            ("regenerated", end.charge_regenerated, regenerated),
        ] {
            assert!(
                (book - reference).abs() <= 1e-8 * reference,
                "{solver}: {what} {book} vs quadrature {reference} ({:.1e} relative)",
                (book - reference).abs() / reference
            );
        }
    }
}

/// Nodes and weights of 5-point Gauss–Legendre on [−1, 1].
fn gauss_legendre_5() -> ([f64; 5], [f64; 5]) {
    let a = 2.0 * (10.0f64 / 7.0).sqrt();
    let (x1, x2) = ((5.0 - a).sqrt() / 3.0, (5.0 + a).sqrt() / 3.0);
    let s = 13.0 * 70.0f64.sqrt();
    let (w1, w2) = ((322.0 + s) / 900.0, (322.0 - s) / 900.0);
    ([-x2, -x1, 0.0, x1, x2], [w2, w1, 128.0 / 225.0, w1, w2])
}
