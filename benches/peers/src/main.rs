//! `cargo run --release -p evsim-peers -- [--rounds N] …`: evsim's built-in drives on every
//! evsim backend and on the Rust crates a user would pick instead (diffsol, ode_solvers),
//! each port written from `docs/MODEL.md`. Every solver is first checked against a
//! high-accuracy evsim reference, then all are timed interleaved; the results go to a
//! Markdown table and a JSON-lines file. `--throughput N` then runs N varied scenarios through
//! evsim's library on one thread and on all cores.

mod diffsol_port;
mod drive;
mod ode_solvers_port;
mod run;
mod solvers;
mod throughput;
mod timing;

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use evsim::sim::SolverKind;
use serde_json::json;

use run::Run;
use solvers::{Errors, Prepared, Solver, errors};
use timing::{Contender, Summary, interleave};

const USAGE: &str = "usage: evsim-peers [--rounds N] [--batch-ms MS] [--drives seed,full-stop] \
[--rtols 1e-4,1e-6,1e-8,1e-10] [--out DIR] [--check-only] [--throughput-only] [--throughput N] [--seed S] \
[--throughput-rtol R] [--throughput-repeats K] [--threads N] [--explain SOLVER:DRIVE:RTOL]";

/// The accuracy gate: a peer further than this from the reference at rtol 1e-8 has a bug in
/// its port, not a tolerance problem.
const GATE_RTOL: f64 = 1e-8;
const GATE_ERROR: f64 = 1e-4;
/// The reference's tolerance.
const REFERENCE_RTOL: f64 = 1e-13;

struct Args {
    rounds: usize,
    batch_seconds: f64,
    drives: Vec<String>,
    tols: Vec<f64>,
    out: PathBuf,
    check_only: bool,
    throughput_only: bool,
    throughput: usize,
    seed: u64,
    throughput_tol: f64,
    throughput_repeats: usize,
    threads: usize,
    /// `solver:drive:rtol`: print that run's boundaries against the reference, and stop.
    explain: Option<String>,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        rounds: 15,
        batch_seconds: 0.02,
        drives: vec!["seed".into(), "full-stop".into()],
        tols: vec![1e-4, 1e-6, 1e-8, 1e-10],
        out: PathBuf::from("target/peers"),
        check_only: false,
        throughput_only: false,
        throughput: 1000,
        seed: 2026,
        throughput_tol: 1e-8,
        throughput_repeats: 3,
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        explain: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        if flag == "--check-only" {
            a.check_only = true;
            continue;
        }
        if flag == "--throughput-only" {
            a.throughput_only = true;
            continue;
        }
        if flag == "--help" || flag == "-h" {
            return Err(USAGE.into());
        }
        let value = it
            .next()
            .ok_or_else(|| format!("{flag} needs a value; {USAGE}"))?;
        let bad = |what: &str| format!("{flag} {value}: {what}");
        let positive = |v: &str| -> Result<usize, String> {
            v.parse::<usize>()
                .ok()
                .filter(|n| *n >= 1)
                .ok_or_else(|| bad("must be a whole number >= 1"))
        };
        match flag.as_str() {
            "--rounds" => a.rounds = positive(&value)?,
            "--threads" => a.threads = positive(&value)?,
            "--throughput-repeats" => a.throughput_repeats = positive(&value)?,
            "--throughput" => {
                a.throughput = value
                    .parse()
                    .map_err(|_| bad("must be a whole number (0: skip)"))?
            }
            "--seed" => a.seed = value.parse().map_err(|_| bad("must be a whole number"))?,
            "--batch-ms" => {
                a.batch_seconds = value
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite() && *v > 0.0)
                    .ok_or_else(|| bad("must be a number > 0"))?
                    / 1e3
            }
            "--throughput-rtol" => a.throughput_tol = tolerance(&value).map_err(|e| bad(&e))?,
            "--drives" => a.drives = value.split(',').map(str::to_string).collect(),
            "--rtols" => {
                a.tols = value
                    .split(',')
                    .map(tolerance)
                    .collect::<Result<_, _>>()
                    .map_err(|e| bad(&e))?
            }
            "--out" => a.out = PathBuf::from(value),
            "--explain" => a.explain = Some(value),
            _ => return Err(format!("unknown flag {flag}; {USAGE}")),
        }
    }
    Ok(a)
}

fn tolerance(s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|v| *v > REFERENCE_RTOL && *v < 1.0)
        .ok_or_else(|| format!("tolerance '{s}' must lie in ({REFERENCE_RTOL}, 1)"))
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "?".into())
}

fn time(s: f64) -> String {
    if s >= 1e-1 {
        format!("{s:.3} s")
    } else if s >= 1e-3 {
        format!("{:.3} ms", s * 1e3)
    } else {
        format!("{:.1} µs", s * 1e6)
    }
}

/// The work-precision plots show the evsim backends and one line per peer family worth a
/// reader's comparison; TR-BDF2 (order 2) and Dop853 (its crate's tableau bug, see
/// `ode_solvers_port`) are in the tables only, which keeps the six-colour palette unambiguous.
fn in_plot(s: Solver) -> bool {
    !matches!(
        s,
        Solver::Diffsol(diffsol_port::Method::TrBdf2)
            | Solver::OdeSolvers(ode_solvers_port::Method::Dop853)
    )
}

fn tolerance_span(tols: &[f64]) -> String {
    match (tols.first(), tols.last()) {
        (Some(a), Some(b)) if tols.len() > 1 => format!("{a:.0e}…{b:.0e}"),
        (Some(a), _) => format!("{a:.0e}"),
        _ => String::new(),
    }
}

/// One solver's check run on one drive and tolerance.
struct Check {
    solver: Solver,
    run: Result<Run, String>,
    errors: Option<Errors>,
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    match bench(&args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("{e}");
            ExitCode::from(1)
        }
    }
}

fn bench(args: &Args) -> Result<ExitCode, String> {
    if let Some(what) = &args.explain {
        return explain(what);
    }
    if args.throughput_only {
        let mut print = |v: serde_json::Value| -> Result<(), String> {
            println!("{v}");
            Ok(())
        };
        throughput_report(args, &mut print)?;
        return Ok(ExitCode::SUCCESS);
    }
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    let machine = format!("{}, {cores} cores", cpu_model());
    println!(
        "machine: {machine}; load average at start {}",
        load_average()
    );
    println!(
        "evsim backends: {}; peers: diffsol 0.19.0 (nalgebra, NalgebraLU), ode_solvers 0.6.2",
        SolverKind::available_kinds()
            .iter()
            .map(|k| k.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    let jsonl_path = args.out.join("peers.jsonl");
    let mut jsonl =
        std::fs::File::create(&jsonl_path).map_err(|e| format!("{}: {e}", jsonl_path.display()))?;
    let mut emit = |v: serde_json::Value| -> Result<(), String> {
        writeln!(jsonl, "{v}").map_err(|e| format!("{}: {e}", jsonl_path.display()))
    };
    let solvers = Solver::all();
    let reference_kind = solvers::reference_kind();

    // Accuracy first.
    let mut prepared = Vec::new();
    let mut checks: Vec<Vec<Vec<Check>>> = Vec::new();
    let mut references = Vec::new();
    let mut gate_failures = Vec::new();
    for name in &args.drives {
        let p = Prepared::builtin(name)?;
        let mass = p.drive.vehicle.mass;
        let reference = solvers::run_evsim(&p.scenario, reference_kind, REFERENCE_RTOL)
            .map_err(|e| format!("{name}: reference run: {e}"))?;
        println!(
            "\n{name}: reference evsim-{reference_kind} at rtol {REFERENCE_RTOL:e}: {} steps, events {:?}, top speed {:.6} m/s",
            reference.steps, reference.events, reference.top_speed.1
        );
        emit(
            json!({"kind": "reference", "drive": name, "solver": format!("evsim-{reference_kind}"),
            "rtol": REFERENCE_RTOL, "steps": reference.steps, "events": reference.events,
            "top_speed": reference.top_speed.1, "boundaries": reference.boundaries}),
        )?;
        for other in SolverKind::available_kinds()
            .into_iter()
            .filter(|k| *k != reference_kind)
        {
            let cross = solvers::run_evsim(&p.scenario, other, REFERENCE_RTOL)?;
            let e = errors(&cross, &reference, mass)?;
            println!(
                "  evsim-{other} at {REFERENCE_RTOL:e} against it: error {:.2e}",
                e.max
            );
            emit(
                json!({"kind": "reference-check", "drive": name, "reference": format!("evsim-{reference_kind}"),
                "solver": format!("evsim-{other}"), "rtol": REFERENCE_RTOL, "error": e}),
            )?;
        }
        let mut per_tol = Vec::new();
        for &tol in &args.tols {
            let mut row = Vec::new();
            for &solver in &solvers {
                let run = solvers::run(solver, &p, tol);
                let errors = match &run {
                    Ok(r) => Some(errors(r, &reference, mass)?),
                    Err(_) => None,
                };
                row.push(Check {
                    solver,
                    run,
                    errors,
                });
            }
            per_tol.push(row);
        }
        println!(
            "  {:<20} {:>7} {:>10} {:>10} {:>10} {:>10} {:>9}  events",
            "solver", "rtol", "error", "charge", "speed", "distance", "top speed"
        );
        for (tol, row) in args.tols.iter().zip(&per_tol) {
            for c in row {
                match (&c.run, &c.errors) {
                    (Ok(r), Some(e)) => {
                        println!(
                            "  {:<20} {tol:>7.0e} {:>10.2e} {:>10.2e} {:>10.2e} {:>10.2e} {:>9.1e}  {}",
                            c.solver.name(),
                            e.max,
                            e.charge,
                            e.speed,
                            e.distance,
                            e.top_speed,
                            r.events
                                .iter()
                                .map(|(t, edge)| format!("{t:.6}({edge:+})"))
                                .collect::<Vec<_>>()
                                .join(" ")
                        );
                        if *tol == GATE_RTOL
                            && !c.solver.is_evsim()
                            && (e.max.is_nan() || e.max > GATE_ERROR)
                        {
                            gate_failures.push(format!(
                                "{name} {}: error {:.2e} at rtol {GATE_RTOL:e}",
                                c.solver.name(),
                                e.max
                            ));
                        }
                    }
                    (Err(e), _) => {
                        println!("  {:<20} {tol:>7.0e} failed: {e}", c.solver.name());
                        if *tol == GATE_RTOL && !c.solver.is_evsim() {
                            gate_failures.push(format!("{name} {}: {e}", c.solver.name()));
                        }
                    }
                    _ => {}
                }
            }
        }
        references.push(reference);
        checks.push(per_tol);
        prepared.push(p);
    }
    if !gate_failures.is_empty() {
        eprintln!(
            "accuracy check failed (error above {GATE_ERROR:e} at rtol {GATE_RTOL:e}): {}",
            gate_failures.join("; ")
        );
        return Ok(ExitCode::from(1));
    }
    if args.check_only {
        return Ok(ExitCode::SUCCESS);
    }

    // Then time, interleaved.
    let load_start = load_average();
    println!(
        "\ntiming: {} rounds, batches of ~{} ms; load average {load_start}",
        args.rounds,
        args.batch_seconds * 1e3
    );
    let mut md = String::new();
    let _ = writeln!(
        md,
        "Machine: {machine}. {} rounds, interleaved (order reversed every other round), each a batch of ~{} ms; \
median time per drive, min–max over rounds; atol = rtol, no output grid. \
Error: largest relative error of net charge, speed and distance at the segment boundaries against evsim-{reference_kind} at rtol {REFERENCE_RTOL:e}. \
× best evsim: median time over the median of the fastest evsim backend in the same group.\n",
        args.rounds,
        args.batch_seconds * 1e3
    );
    let mut summary_rows: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let mut plots = Vec::new();
    for ((p, per_tol), _reference) in prepared.iter().zip(&checks).zip(&references) {
        let name = &p.scenario.name;
        // Work-precision points per solver: (median seconds, error).
        let mut points: Vec<(Solver, Vec<(f64, f64)>)> =
            solvers.iter().map(|&s| (s, Vec::new())).collect();
        let _ = writeln!(md, "#### `{name}`\n");
        let _ = writeln!(
            md,
            "| rtol | solver | median | min–max | steps | f evals | J evals | error | top-speed error | × best evsim |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
        for (&tol, row) in args.tols.iter().zip(per_tol) {
            let ok: Vec<&Check> = row.iter().filter(|c| c.run.is_ok()).collect();
            let mut contenders: Vec<Contender<'_>> = ok
                .iter()
                .map(|c| {
                    let solver = c.solver;
                    Contender::new(move || solvers::run(solver, p, tol))
                })
                .collect();
            interleave(&mut contenders, args.rounds, args.batch_seconds);
            let summaries: Vec<Summary> =
                contenders.iter().map(|c| Summary::of(&c.times)).collect();
            let best = ok
                .iter()
                .zip(&summaries)
                .filter(|(c, _)| c.solver.is_evsim())
                .min_by(|a, b| a.1.median.total_cmp(&b.1.median))
                .map(|(c, s)| (c.solver, *s));
            let mut wide = Vec::new();
            for ((c, s), contender) in ok.iter().zip(&summaries).zip(&contenders) {
                let r = c.run.as_ref().map_err(Clone::clone)?;
                let e = c.errors.expect("errors of a successful run");
                let ratio = best.map(|(_, b)| s.median / b.median);
                let _ = writeln!(
                    md,
                    "| {tol:.0e} | {} | {} | {}–{} | {} | {} | {} | {:.1e} | {:.1e} | {} |",
                    c.solver.name(),
                    time(s.median),
                    time(s.min),
                    time(s.max),
                    r.steps,
                    r.rhs_evals,
                    r.jac_evals.map_or("–".into(), |j| j.to_string()),
                    e.max,
                    e.top_speed,
                    ratio.map_or("–".into(), |x| format!("{x:.2}")),
                );
                wide.push((s.median, e.max));
                if let Some(entry) = points.iter_mut().find(|(s, _)| *s == c.solver) {
                    entry.1.push((s.median, e.max));
                }
                emit(json!({
                    "kind": "timing", "drive": name, "rtol": tol, "solver": c.solver.name(),
                    "median_s": s.median, "min_s": s.min, "max_s": s.max,
                    "rounds": args.rounds, "reps_per_batch": contender.reps(), "times_s": contender.times,
                    "steps": r.steps, "rhs_evals": r.rhs_evals, "jac_evals": r.jac_evals,
                    "error": e, "events": r.events, "top_speed": r.top_speed.1,
                    "fastest_evsim": best.map(|(b, _)| b.name()),
                    "ratio_to_fastest_evsim": ratio,
                    "machine": machine, "load_average_start": load_start,
                }))?;
            }
            for c in row.iter().filter(|c| c.run.is_err()) {
                let why = c.run.as_ref().err().cloned().unwrap_or_default();
                let _ = writeln!(
                    md,
                    "| {tol:.0e} | {} | failed: {why} | | | | | | | |",
                    c.solver.name()
                );
                emit(
                    json!({"kind": "timing", "drive": name, "rtol": tol, "solver": c.solver.name(), "failure": why}),
                )?;
            }
            summary_rows.push((format!("{name} {tol:.0e}"), wide));
            eprintln!("  timed {name} rtol {tol:.0e}");
        }
        md.push('\n');
        plots.push((name.clone(), points));
    }
    for (name, points) in &plots {
        let series: Vec<evsim::plot::Series> = points
            .iter()
            .filter(|(s, _)| in_plot(*s))
            .map(|(s, p)| evsim::plot::Series {
                label: s.name().to_string(),
                points: p.clone(),
                failed: Vec::new(),
            })
            .collect();
        let path = args.out.join(format!("work-precision-{name}.svg"));
        evsim::plot::log_log(
            &path,
            &format!(
                "{name}: error against time per drive, rtol = atol {}",
                tolerance_span(&args.tols)
            ),
            "median time per drive [s]",
            "error against the reference",
            &series,
        )
        .map_err(|e| e.to_string())?;
    }
    // The compact form for PERFORMANCE.md: one row per drive and tolerance.
    let names: Vec<String> = solvers.iter().map(|s| s.name()).collect();
    let _ = writeln!(md, "#### Summary: median per drive (error)\n");
    let _ = writeln!(md, "| drive, rtol | {} |", names.join(" | "));
    let _ = writeln!(md, "|---|{}", "---|".repeat(names.len()));
    for (label, wide) in &summary_rows {
        let cells: Vec<String> = wide
            .iter()
            .map(|(t, e)| format!("{} ({e:.0e})", time(*t)))
            .collect();
        let _ = writeln!(md, "| {label} | {} |", cells.join(" | "));
    }
    let load_end = load_average();
    let _ = writeln!(
        md,
        "\nLoad average: {load_start} at the start, {load_end} at the end."
    );
    println!("\n{md}");
    let md_path = args.out.join("peers.md");
    std::fs::write(&md_path, &md).map_err(|e| format!("{}: {e}", md_path.display()))?;

    if args.throughput > 0 {
        throughput_report(args, &mut emit)?;
    }
    println!("wrote {} and {}", md_path.display(), jsonl_path.display());
    Ok(ExitCode::SUCCESS)
}

/// One run, boundary by boundary, against the reference: where a port goes wrong.
fn explain(what: &str) -> Result<ExitCode, String> {
    let parts: Vec<&str> = what.split(':').collect();
    let [solver, drive, tol] = parts[..] else {
        return Err(format!("--explain {what}: expected SOLVER:DRIVE:RTOL"));
    };
    let solver = Solver::all()
        .into_iter()
        .find(|s| s.name() == solver)
        .ok_or_else(|| format!("--explain: no solver '{solver}'"))?;
    let tol = tolerance(tol)?;
    let p = Prepared::builtin(drive)?;
    let reference = solvers::run_evsim(&p.scenario, solvers::reference_kind(), REFERENCE_RTOL)?;
    let run = solvers::run(solver, &p, tol)?;
    let m = p.drive.vehicle.mass;
    println!(
        "{:>10} {:>16} {:>10} {:>16} {:>10} {:>16} {:>10}",
        "t", "charge", "rel", "speed", "rel", "distance", "rel"
    );
    for ((t, a), (_, b)) in run.boundaries.iter().zip(&reference.boundaries) {
        let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1e-300);
        println!(
            "{t:>10.4} {:>16.10} {:>10.2e} {:>16.10} {:>10.2e} {:>16.10} {:>10.2e}",
            a[0],
            rel(a[0], b[0]),
            a[1] / m,
            rel(a[1], b[1]),
            a[2],
            rel(a[2], b[2])
        );
    }
    println!(
        "top speed {:?} (reference {:?})",
        run.top_speed, reference.top_speed
    );
    println!("events {:?} (reference {:?})", run.events, reference.events);
    println!(
        "steps {}, f {}, J {:?}",
        run.steps, run.rhs_evals, run.jac_evals
    );
    println!("{:?}", errors(&run, &reference, m)?);
    Ok(ExitCode::SUCCESS)
}

fn throughput_report(
    args: &Args,
    emit: &mut impl FnMut(serde_json::Value) -> Result<(), String>,
) -> Result<(), String> {
    let batch = throughput::scenarios(args.throughput, args.seed)?;
    println!(
        "throughput: {} scenarios (seed {}), rtol {:e}, 1 and {} threads, median of {} passes each; load average {}",
        batch.len(),
        args.seed,
        args.throughput_tol,
        args.threads,
        args.throughput_repeats,
        load_average()
    );
    println!(
        "| backend | 1 thread | {} threads | scaling | failures |",
        args.threads
    );
    println!("|---|---|---|---|---|");
    for kind in SolverKind::available_kinds() {
        // Passes alternate (1 thread, all threads, all threads, 1 thread, …) so that a burst
        // of other work on the machine lands on both; the medians are reported.
        let (mut ones, mut alls) = (Vec::new(), Vec::new());
        let mut serial_ends = None;
        for r in 0..args.throughput_repeats {
            let order = if r % 2 == 0 {
                [1, args.threads]
            } else {
                [args.threads, 1]
            };
            for threads in order {
                let (pass, ends) = throughput::pass(&batch, kind, args.throughput_tol, threads);
                match &serial_ends {
                    None => serial_ends = Some(ends),
                    Some(first) if *first != ends => {
                        return Err(format!(
                            "evsim-{kind}: a {threads}-thread pass ended drives in other states than the first pass"
                        ));
                    }
                    Some(_) => {}
                }
                if threads == 1 {
                    ones.push(pass)
                } else {
                    alls.push(pass)
                }
            }
        }
        let med = |v: &[throughput::Pass]| {
            timing::median(&v.iter().map(|p| p.drives_per_second).collect::<Vec<_>>())
        };
        let (one, all) = (med(&ones), med(&alls));
        let scaling = all / one;
        println!(
            "| evsim-{kind} | {one:.0} drives/s ({:.2} s) | {all:.0} drives/s ({:.2} s) | {scaling:.2}× | {} |",
            batch.len() as f64 / one,
            batch.len() as f64 / all,
            ones.iter().chain(&alls).map(|p| p.failures).sum::<usize>()
        );
        emit(
            json!({"kind": "throughput", "solver": format!("evsim-{kind}"), "scenarios": batch.len(),
            "seed": args.seed, "rtol": args.throughput_tol, "threads": args.threads,
            "one_thread_drives_per_second": one, "all_threads_drives_per_second": all,
            "one_thread_passes": ones, "all_threads_passes": alls,
            "scaling": scaling, "load_average_end": load_average()}),
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    //! Each port against evsim: an independent implementation of the same model on other
    //! integrators must agree with evsim's reference to the tolerance asked.

    use super::*;

    #[test]
    fn every_peer_agrees_with_evsim_at_rtol_1e_8() {
        for name in ["seed", "full-stop"] {
            let p = Prepared::builtin(name).unwrap();
            let reference =
                solvers::run_evsim(&p.scenario, solvers::reference_kind(), 1e-12).unwrap();
            for solver in Solver::all() {
                let run = solvers::run(solver, &p, 1e-8).unwrap();
                let e = errors(&run, &reference, p.drive.vehicle.mass).unwrap();
                // Global error grows past the local tolerance over 62 s and 8 restarts; 1e-5
                // is three decades above it and still far below any port bug.
                assert!(e.max < 1e-5, "{name} {}: {e:?}", solver.name());
                assert!(e.top_speed < 1e-5, "{name} {}: {e:?}", solver.name());
                assert_eq!(
                    run.events.iter().map(|e| e.1).collect::<Vec<_>>(),
                    reference.events.iter().map(|e| e.1).collect::<Vec<_>>(),
                    "{name} {}",
                    solver.name()
                );
                for (a, b) in run.events.iter().zip(&reference.events) {
                    assert!(
                        (a.0 - b.0).abs() < 1e-6,
                        "{name} {}: event at {} vs {}",
                        solver.name(),
                        a.0,
                        b.0
                    );
                }
            }
        }
    }

    /// docs/MODEL.md §10.2: the full stop enters the band once, at t = 52.014283 s.
    #[test]
    fn the_band_entry_of_the_full_stop() {
        let p = Prepared::builtin("full-stop").unwrap();
        for solver in Solver::all().into_iter().filter(|s| !s.is_evsim()) {
            let run = solvers::run(solver, &p, 1e-10).unwrap();
            assert_eq!(run.events.len(), 1, "{}", solver.name());
            let (t, edge) = run.events[0];
            assert_eq!(edge, 1);
            assert!((t - 52.014283).abs() < 1e-6, "{}: {t}", solver.name());
        }
    }
}
