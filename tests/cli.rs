//! The `evsim` binary: outputs, files and exit codes.

use std::path::Path;
use std::process::{Command, Output};

fn evsim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_evsim"))
        .args(args)
        .output()
        .expect("run evsim")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn solver() -> &'static str {
    if cfg!(feature = "sundials") {
        "cvode"
    } else {
        "rk45"
    }
}

/// Bad input: exit code 2, exactly one line on stderr that contains `needle`, no panic.
fn assert_input_error(o: &Output, needle: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.lines().count(), 1, "one line expected: {err:?}");
    assert!(err.contains(needle), "{err:?} should mention {needle:?}");
    assert!(
        !err.contains("panicked") && !err.contains("RUST_BACKTRACE"),
        "{err}"
    );
}

#[test]
fn simulate_prints_a_summary() {
    let o = evsim(&["simulate", "--solver", solver()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    for needle in [
        "top speed",
        "distance",
        "charge drawn",
        "charge regenerated",
        "state of charge",
        "events",
        "steps",
    ] {
        assert!(out.contains(needle), "missing {needle:?} in\n{out}");
    }
    // The top speed docs/MODEL.md gives (10.5 m/s), read back from the summary line.
    let top: f64 = out
        .lines()
        .find(|l| l.trim_start().starts_with("top speed"))
        .and_then(|l| l.split_whitespace().nth(2))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no top speed in\n{out}"));
    assert!((top - 10.55).abs() < 0.01, "top speed {top}");
    assert!(o.stderr.is_empty(), "nothing on stderr: {}", stderr(&o));
}

#[test]
fn simulate_writes_csv_with_units_and_an_svg() {
    let dir = tempfile::tempdir().unwrap();
    let (csv, svg) = (dir.path().join("run.csv"), dir.path().join("run.svg"));
    let o = evsim(&[
        "simulate",
        "--solver",
        solver(),
        "--csv",
        csv.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut rdr = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    for col in [
        "t [s]",
        "speed [m/s]",
        "battery_charge [C]",
        "battery_voltage [V]",
        "battery_current [A]",
        "wheel_torque [N*m]",
        "distance [m]",
        "charging [bool]",
    ] {
        assert!(
            header.iter().any(|h| h == col),
            "no column {col:?} in {header:?}"
        );
    }
    let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
    // 621 grid times minus the 9 breakpoint times, plus the 16 boundary rows (8 segments),
    // plus the current's one sign change (regeneration starts).
    assert_eq!(rows.len(), 629);
    let t_col = header.iter().position(|h| h == "t [s]").unwrap();
    let last_t: f64 = rows.last().unwrap()[t_col].parse().unwrap();
    assert_eq!(last_t, 62.0);
    let svg_text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        svg_text.starts_with("<svg")
            && svg_text.contains("speed")
            && svg_text.contains("battery voltage")
    );
}

#[test]
fn simulate_json_has_the_documented_fields() {
    let o = evsim(&[
        "simulate",
        "--scenario",
        "full-stop",
        "--solver",
        solver(),
        "--rtol",
        "1e-9",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("one JSON object");
    for key in [
        "scenario",
        "solver",
        "rtol",
        "final",
        "v_max",
        "charge_drawn_C",
        "charge_regenerated_C",
        "events",
        "stats",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    for key in ["t", "q1", "p11", "q_batt", "v", "x"] {
        assert!(v["final"].get(key).is_some(), "missing final.{key}");
    }
    for key in ["steps", "rhs_evals", "jac_evals", "error_test_failures"] {
        assert!(v["stats"][key].is_u64(), "missing stats.{key}");
    }
    assert_eq!(v["scenario"], "full-stop");
    assert_eq!(v["rtol"], 1e-9);
    assert!((v["v_max"].as_f64().unwrap() - 10.5387).abs() < 1e-3);
    // Charge bookkeeping: drawn − regenerated = net = q1 − q10.
    let net = v["charge_drawn_C"].as_f64().unwrap() - v["charge_regenerated_C"].as_f64().unwrap();
    let q1 = v["final"]["q1"].as_f64().unwrap();
    assert!(
        (net - (q1 - 648_000.0)).abs() < 1e-6,
        "{net} vs {}",
        q1 - 648_000.0
    );
    let kinds: Vec<&str> = v["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["kind"].as_str().unwrap())
        .collect();
    assert!(kinds.contains(&"band-entry"), "{kinds:?}");
}

#[test]
fn events_lists_the_band_entry_of_the_full_stop() {
    let o = evsim(&["events", "--scenario", "full-stop", "--solver", solver()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    let entry = out
        .lines()
        .find(|l| l.starts_with("band-entry"))
        .unwrap_or_else(|| panic!("{out}"));
    let t: f64 = entry.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!((52.0..54.0).contains(&t), "{entry}");
    assert_eq!(
        out.lines().filter(|l| l.starts_with("breakpoint")).count(),
        9
    );
}

#[test]
fn scenario_show_round_trips_through_a_file() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["seed", "full-stop"] {
        let shown = evsim(&["scenario", "show", name]);
        assert!(shown.status.success());
        let path = dir.path().join(format!("{name}.toml"));
        std::fs::write(&path, &shown.stdout).unwrap();
        let from_file = evsim(&[
            "simulate",
            "--scenario",
            path.to_str().unwrap(),
            "--solver",
            solver(),
            "--json",
        ]);
        let builtin = evsim(&[
            "simulate",
            "--scenario",
            name,
            "--solver",
            solver(),
            "--json",
        ]);
        assert!(from_file.status.success(), "{}", stderr(&from_file));
        // The same run, but a file never takes a built-in's name: it is named by its path.
        let mut a: serde_json::Value = serde_json::from_str(&stdout(&from_file)).unwrap();
        let mut b: serde_json::Value = serde_json::from_str(&stdout(&builtin)).unwrap();
        assert_eq!(a["scenario"], path.to_str().unwrap());
        assert_eq!(b["scenario"], name);
        a["scenario"] = "".into();
        b["scenario"] = "".into();
        assert_eq!(a, b, "{name}: file and built-in differ");
        // And `show` of the file prints it back, but for the name.
        let again = stdout(&evsim(&["scenario", "show", path.to_str().unwrap()]));
        let renamed = stdout(&shown).replacen(
            &format!("name = \"{name}\""),
            &format!("name = \"{}\"", path.to_str().unwrap()),
            1,
        );
        let strip = |t: &str| -> Vec<String> {
            t.lines()
                .map(|l| l.split(" # ").next().unwrap().trim_end().to_string())
                .collect()
        };
        assert_eq!(strip(&again), strip(&renamed));
    }
    let list = stdout(&evsim(&["scenario", "list"]));
    assert!(list.contains("seed") && list.contains("full-stop"));
}

#[test]
fn study_reports_errors_costs_and_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    let (csv, svg) = (dir.path().join("wp.csv"), dir.path().join("wp.svg"));
    let o = evsim(&[
        "study",
        "--rtol-from",
        "1e-4",
        "--rtol-to",
        "1e-7",
        "--repeats",
        "1",
        "--csv",
        csv.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("reference:"), "{out}");
    let rows = std::fs::read_to_string(&csv).unwrap();
    let n_solvers = if cfg!(feature = "sundials") { 2 } else { 1 };
    assert_eq!(rows.lines().count(), 1 + 4 * n_solvers, "{rows}");
    // Tighter tolerance, smaller error (for each solver, first against last).
    let mut rdr = csv::Reader::from_reader(rows.as_bytes());
    let recs: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
    for chunk in recs.chunks(4) {
        let e0: f64 = chunk[0][2].parse().unwrap();
        let e3: f64 = chunk[3][2].parse().unwrap();
        assert!(e3 < e0 && e3 > 0.0, "{} errors {e0} -> {e3}", &chunk[0][0]);
    }
    assert!(
        std::fs::read_to_string(&svg)
            .unwrap()
            .contains("work-precision")
    );
}

#[test]
fn compare_overlays_two_scenarios() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("cmp.svg");
    let o = evsim(&[
        "compare",
        "--scenario",
        "seed",
        "--scenario",
        "full-stop",
        "--solver",
        solver(),
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("full-stop") && stdout(&o).contains("band entries"));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        text.contains("seed") && text.contains("full-stop"),
        "legend names both runs"
    );
}

#[test]
fn bad_input_gets_one_line_and_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let malformed = write("bad.toml", "cycles = [1,\n");
    let negative_mass = write("mass.toml", "[parameters]\nmass = -200.0\n");
    let empty_profile = write("empty.toml", "[profile]\npoints = []\n");
    let decreasing = write(
        "dec.toml",
        "[profile]\npoints = [[0.0, 0.0], [2.0, 10.0], [1.0, 0.0]]\n",
    );
    let unwritable = dir.path().join("no/such/dir/out.csv");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["simulate", "--scenario", "nope"],
            "unknown scenario 'nope'",
        ),
        (vec!["simulate", "--scenario", &malformed], "bad.toml"),
        (vec!["simulate", "--scenario", &negative_mass], "mass"),
        (
            vec!["simulate", "--scenario", &empty_profile],
            "at least two",
        ),
        (
            vec!["simulate", "--scenario", &decreasing],
            "does not increase",
        ),
        (vec!["simulate", "--rtol", "0"], "--rtol"),
        (vec!["simulate", "--rtol", "1"], "--rtol"),
        (vec!["simulate", "--rtol", "NaN"], "not a finite number"),
        (vec!["simulate", "--atol", "inf"], "not a finite number"),
        (vec!["simulate", "--solver", "euler"], "euler"),
        (vec!["simulate", "--cycles", "-1"], "--cycles"),
        (
            vec!["simulate", "--solver", "rk45", "--jacobian", "analytic"],
            "--jacobian",
        ),
        (
            vec!["simulate", "--csv", unwritable.to_str().unwrap()],
            "cannot write",
        ),
        (
            vec!["study", "--rtol-from", "1e-8", "--rtol-to", "1e-4"],
            "rtol-to",
        ),
        (vec!["frobnicate"], "frobnicate"),
    ];
    for (args, needle) in cases {
        let o = evsim(&args);
        assert_input_error(&o, needle);
        assert!(
            o.stdout.is_empty(),
            "{args:?}: nothing on stdout on bad input"
        );
    }
}

#[test]
fn a_solver_failure_exits_1_and_keeps_the_trajectory_beside_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("run.csv");
    std::fs::write(&csv, "the user's earlier run\n").unwrap();
    let o = evsim(&[
        "simulate",
        "--solver",
        solver(),
        "--max-steps",
        "20",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("at t = 2.0") && err.contains("run.partial.csv"),
        "{err}"
    );
    // The requested file keeps what it had; the partial trajectory is named as such.
    assert_eq!(
        std::fs::read_to_string(&csv).unwrap(),
        "the user's earlier run\n"
    );
    let rows = std::fs::read_to_string(dir.path().join("run.partial.csv")).unwrap();
    assert!(rows.lines().count() > 20, "partial trajectory kept");
    assert!(
        rows.lines().last().unwrap().ends_with("failure"),
        "last row marks the failure"
    );
    // The summary of what was computed still reaches stdout.
    assert!(stdout(&o).contains("top speed"));
}

#[test]
fn help_and_version_exit_0() {
    assert!(evsim(&["--help"]).status.success());
    assert!(evsim(&["study", "--help"]).status.success());
    assert!(stdout(&evsim(&["study", "--help"])).contains("The error of a run"));
    assert!(evsim(&["--version"]).status.success());
}

#[test]
fn the_main_job_writes_into_the_folder_it_names() {
    // What `make run` does, into a temporary folder.
    let dir = tempfile::tempdir().unwrap();
    let (csv, svg) = (dir.path().join("seed.csv"), dir.path().join("seed.svg"));
    let o = evsim(&[
        "simulate",
        "--csv",
        csv.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    assert!(Path::new(&csv).is_file() && Path::new(&svg).is_file());
}

/// A key of the seed scenario's TOML form set to `value` (one `key = …` line replaced).
fn seed_with(dir: &Path, key: &str, value: f64) -> String {
    let toml = stdout(&evsim(&["scenario", "show", "seed"]));
    let prefix = format!("{key} = ");
    let mut found = false;
    let text: String = toml
        .lines()
        .map(|l| {
            if l.starts_with(&prefix) {
                found = true;
                format!("{prefix}{value:?}\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    assert!(found, "{key} in\n{toml}");
    let path = dir.join(format!("{key}-{value}.toml"));
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

fn json_of(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", stderr(o));
    serde_json::from_str(&stdout(o)).expect("one JSON object")
}

#[test]
fn sensitivity_json_has_the_documented_shape_and_matches_differences_of_runs() {
    if !cfg!(feature = "sundials") {
        return;
    }
    let o = evsim(&[
        "sensitivity",
        "--params",
        "mass,parameters.tire_radius",
        "--rtol",
        "1e-10",
        "--json",
    ]);
    let v = json_of(&o);
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
    assert_eq!(keys, ["outputs", "rtol", "scenario", "sensitivities"]);
    assert_eq!(v["scenario"], "seed");
    assert_eq!(v["rtol"], 1e-10);
    let outputs = v["outputs"].as_object().unwrap();
    let names = [
        "net_charge_drawn",
        "charge_drawn",
        "charge_regenerated",
        "distance",
        "final_speed",
        "top_speed",
    ];
    assert_eq!(outputs.len(), 6);
    let entries = v["sensitivities"].as_array().unwrap();
    assert_eq!(entries.len(), 6 * 2);
    for e in entries {
        let fields: Vec<&str> = e.as_object().unwrap().keys().map(|k| k.as_str()).collect();
        assert_eq!(fields, ["normalized", "output", "parameter", "value"]);
        assert!(names.contains(&e["output"].as_str().unwrap()));
        let p = match e["parameter"].as_str().unwrap() {
            "mass" => 200.0,
            "tire_radius" => 0.3,
            other => panic!("parameter {other}"),
        };
        let y = outputs[e["output"].as_str().unwrap()].as_f64().unwrap();
        let (d, n) = (
            e["value"].as_f64().unwrap(),
            e["normalized"].as_f64().unwrap(),
        );
        assert!((n - p / y * d).abs() <= 1e-12 * n.abs().max(1e-300), "{e}");
    }
    // The results are simulate's, and dY/dmass is the central difference of two simulate
    // runs of the seed drive with the mass 1e-3 relative either side (at rtol 1e-12: the
    // difference's truncation, ~(1e-3)^2, and its rounding, ~1e-12/1e-3, are below 1e-5).
    let base = json_of(&evsim(&["simulate", "--rtol", "1e-10", "--json"]));
    let dir = tempfile::tempdir().unwrap();
    let run = |mass: f64| {
        let file = seed_with(dir.path(), "mass", mass);
        json_of(&evsim(&[
            "simulate",
            "--scenario",
            &file,
            "--rtol",
            "1e-12",
            "--json",
        ]))
    };
    let h = 200.0 * 1e-3;
    let (up, down) = (run(200.0 + h), run(200.0 - h));
    for (output, field) in [
        ("net_charge_drawn", "/net_charge_drawn_C"),
        ("charge_drawn", "/charge_drawn_C"),
        ("charge_regenerated", "/charge_regenerated_C"),
        ("distance", "/final/x"),
        ("final_speed", "/final/v"),
        ("top_speed", "/v_max"),
    ] {
        let y = outputs[output].as_f64().unwrap();
        let simulated = base.pointer(field).unwrap().as_f64().unwrap();
        assert!(
            (y - simulated).abs() <= 1e-7 * y.abs(),
            "{output}: {y} vs simulate's {simulated}"
        );
        let fd = (up.pointer(field).unwrap().as_f64().unwrap()
            - down.pointer(field).unwrap().as_f64().unwrap())
            / (2.0 * h);
        let e = entries
            .iter()
            .find(|e| e["output"] == output && e["parameter"] == "mass")
            .unwrap();
        let d = e["value"].as_f64().unwrap();
        assert!(
            (d - fd).abs() <= 1e-4 * d.abs(),
            "d {output}/d mass: {d} against the difference {fd}"
        );
    }
}

#[test]
fn sensitivity_table_is_ranked_and_files_hold_every_pair() {
    if !cfg!(feature = "sundials") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (csv, svg) = (dir.path().join("s.csv"), dir.path().join("s.svg"));
    let o = evsim(&[
        "sensitivity",
        "--scenario",
        "full-stop",
        "--csv",
        csv.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
        "--trajectory",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    // Rows: rank, output, parameter, dY/dp, normalised ("-" where Y is not resolved).
    let rows: Vec<Vec<&str>> = out
        .lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .filter(|w| w.len() == 5 && w[0].parse::<usize>().is_ok())
        .collect();
    assert_eq!(rows.len(), 6 * 12, "{out}");
    let size = |w: &Vec<&str>| w[4].parse::<f64>().map_or(-1.0, f64::abs);
    for pair in rows.windows(2) {
        assert!(size(&pair[0]) >= size(&pair[1]), "{pair:?} out of order");
    }
    for (k, w) in rows.iter().enumerate() {
        assert_eq!(w[0], (k + 1).to_string());
    }
    // The full stop ends at rest: no digit of its final speed is resolved, so none of its
    // normalised sensitivities is given, and they rank last.
    assert!(
        rows.iter()
            .rev()
            .take(12)
            .all(|w| w[1] == "final_speed" && w[4] == "-")
    );

    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "kind,t,output,parameter,output_value,parameter_value,value,normalized"
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == 8));
    assert_eq!(rows.iter().filter(|r| r[0] == "result").count(), 6 * 12);
    // The histories: speed and battery charge, every parameter, on the 0.1 s grid to 62 s
    // (the grid and the segment boundaries).
    let history: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == "history").collect();
    let times = |name: &str| {
        history
            .iter()
            .filter(|r| r[2] == name && r[3] == "mass")
            .map(|r| r[1].parse::<f64>().unwrap())
            .collect::<Vec<_>>()
    };
    let speed_times = times("speed");
    assert_eq!(speed_times, times("battery_charge"));
    assert!(
        speed_times.len() >= 621,
        "{} grid points",
        speed_times.len()
    );
    assert_eq!(speed_times[0], 0.0);
    assert_eq!(*speed_times.last().unwrap(), 62.0);
    assert_eq!(history.len(), 2 * 12 * speed_times.len());
    // At t = 0 nothing has moved yet: every sensitivity of the speed is 0.
    assert!(
        history
            .iter()
            .filter(|r| r[2] == "speed" && r[1].parse::<f64>().unwrap() == 0.0)
            .all(|r| r[6].parse::<f64>().unwrap() == 0.0)
    );

    let svg = std::fs::read_to_string(&svg).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    for name in ["net_charge_drawn", "top_speed", "torque_constant", "mass"] {
        assert!(svg.contains(name), "{name} in the chart");
    }
}

#[test]
fn sensitivity_bad_input_is_one_line_and_exit_2() {
    let sundials = cfg!(feature = "sundials");
    for (args, needle) in [
        (&["--params", "mass,foo"][..], "foo"),
        (&["--params", "mass,mass"][..], "named twice"),
        (&["--params", "mass,,delta"][..], "empty name"),
        (&["--params", ""][..], "empty name"),
        (&["--rtol", "2"][..], "--rtol"),
        (&["--trajectory"][..], "--csv"),
        (&["--scenario", "nowhere.toml"][..], "nowhere.toml"),
    ] {
        let o = evsim(&[&["sensitivity"][..], args].concat());
        if sundials || needle != "foo" {
            assert_input_error(&o, needle);
        }
    }
    // The elements' parameters have no ∂f/∂p: a scenario with any of them on is refused,
    // naming them.
    if sundials {
        let o = evsim(&["sensitivity", "--scenario", "realistic"]);
        assert_input_error(&o, "road load");
    }
    // The output files are checked before the run (without SUNDIALS the command is refused
    // first, for want of CVODES, which the loop above checks).
    let dir = tempfile::tempdir().unwrap();
    let o = evsim(&[
        "sensitivity",
        "--plot",
        dir.path().join("missing/s.svg").to_str().unwrap(),
    ]);
    assert_input_error(
        &o,
        if sundials {
            "missing"
        } else {
            "not in this build"
        },
    );
}

/// The cycle's and the sensitivities' figures are SVG only: a .png is refused before any
/// run, and nothing is written.
#[test]
fn svg_only_figures_refuse_png() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("f.png");
    let png = png.to_str().unwrap();
    let cycle = ["cycle", "--cycle", "udds", "--plot", png];
    let sensitivity = ["sensitivity", "--params", "mass", "--plot", png];
    let mut runs = vec![&cycle[..]];
    if cfg!(feature = "sundials") {
        runs.push(&sensitivity[..]);
    }
    for args in runs {
        let o = evsim(args);
        assert_input_error(&o, "SVG only");
        assert!(!std::path::Path::new(png).exists());
    }
}
