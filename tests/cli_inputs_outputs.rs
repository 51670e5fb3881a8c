//! The command line's scenario inputs (--set, --profile, stdin, file names) and outputs
//! (--columns, the CSV's comment block and row kinds, --csv -, the JSON keys, compare), each
//! through the built binary and checked against another way to the same result.

use std::io::Write;
use std::path::Path;
use std::process::{Command, Output, Stdio};

fn evsim_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_evsim"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("run evsim")
}

fn evsim(args: &[&str]) -> Output {
    evsim_in(Path::new("."), args)
}

fn evsim_stdin(args: &[&str], input: &[u8]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_evsim"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run evsim");
    child.stdin.take().unwrap().write_all(input).unwrap();
    child.wait_with_output().unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", stderr(o));
    stdout(o)
}

fn json(o: &Output) -> serde_json::Value {
    serde_json::from_str(&ok(o)).expect("JSON")
}

const SOLVER: &str = if cfg!(feature = "sundials") {
    "cvode"
} else {
    "rk45"
};

/// Bad input: exit code 2, one line on stderr that contains every needle.
fn assert_input_error(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.lines().count(), 1, "one line expected: {err:?}");
    for n in needles {
        assert!(err.contains(n), "{err:?} should mention {n:?}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

/// Equal to within the few ulps serde_json's float parsing may be off by (the CSV's cells
/// and evsim's JSON are written exactly).
fn assert_close(a: f64, b: f64) {
    assert!(
        (a - b).abs() <= 8.0 * f64::EPSILON * b.abs().max(a.abs()),
        "{a} vs {b}"
    );
}

/// A run's JSON summary without its scenario name (which says where the scenario came from).
fn unnamed(mut v: serde_json::Value) -> serde_json::Value {
    v["scenario"] = "".into();
    v
}

#[test]
fn set_gives_the_run_a_file_with_that_key_gives() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("heavy.toml");
    std::fs::write(
        &file,
        "cutoff = \"non-positive\"\n[parameters]\nmass = 250.0\ndelta = 0.01\n",
    )
    .unwrap();
    let from_file = json(&evsim(&[
        "simulate",
        "--scenario",
        file.to_str().unwrap(),
        "--solver",
        SOLVER,
        "--json",
    ]));
    let from_flags = json(&evsim(&[
        "simulate",
        "--solver",
        SOLVER,
        "--json",
        "--set",
        "parameters.mass=250",
        "--set",
        "cutoff=non-positive",
        "--delta",
        "0.01",
    ]));
    assert_eq!(unnamed(from_file.clone()), unnamed(from_flags));
    assert_ne!(
        unnamed(from_file),
        unnamed(json(&evsim(&["simulate", "--solver", SOLVER, "--json"]))),
        "the keys changed the run"
    );
    // The summary says what was changed.
    let text = ok(&evsim(&[
        "simulate",
        "--solver",
        SOLVER,
        "--set",
        "parameters.mass=250",
    ]));
    assert!(text.contains("parameters.mass=250"), "{text}");
    // Validated like a file, with a hint for a typo.
    assert_input_error(
        &evsim(&["simulate", "--set", "parameters.mas=250"]),
        &["parameters.mas", "did you mean parameters.mass"],
    );
    assert_input_error(
        &evsim(&["simulate", "--set", "parameters.mass=-1"]),
        &["mass"],
    );
    assert_input_error(&evsim(&["simulate", "--set", "mass"]), &["KEY=VALUE"]);
    assert_input_error(
        &evsim(&[
            "simulate",
            "--delta",
            "0.1",
            "--set",
            "parameters.delta=0.2",
        ]),
        &["--delta", "parameters.delta", "give one"],
    );
    // Every command that takes a scenario takes --set.
    let shown = ok(&evsim(&[
        "scenario",
        "show",
        "--set",
        "parameters.mass=250",
    ]));
    assert!(
        shown.lines().any(|l| l.starts_with("mass = 250.0")),
        "{shown}"
    );
    let events = json(&evsim(&[
        "events", "--json", "--solver", SOLVER, "--set", "t_end=30",
    ]));
    assert!(
        events
            .as_array()
            .unwrap()
            .iter()
            .all(|e| e["t"].as_f64().unwrap() <= 30.0)
    );
}

#[test]
fn a_profile_csv_of_the_seed_points_gives_the_seed_run() {
    let dir = tempfile::tempdir().unwrap();
    // The seed profile, from `scenario show`'s TOML (an independent path to the same points).
    let shown = ok(&evsim(&["scenario", "show", "seed"]));
    let table: toml::Table = toml::from_str(&shown).unwrap();
    let points = table["profile"]["points"].as_array().unwrap();
    let rows: Vec<String> = points
        .iter()
        .map(|p| {
            let p = p.as_array().unwrap();
            format!("{},{}", p[0].as_float().unwrap(), p[1].as_float().unwrap())
        })
        .collect();
    let seed = unnamed(json(&evsim(&["simulate", "--solver", SOLVER, "--json"])));
    for (name, text) in [
        (
            "with-header.csv",
            format!("t_s,angle_deg\n{}\n", rows.join("\n")),
        ),
        ("bare.csv", format!("# measured\n{}\n\n", rows.join("\r\n"))),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let run = json(&evsim(&[
            "simulate",
            "--solver",
            SOLVER,
            "--json",
            "--profile",
            path.to_str().unwrap(),
        ]));
        assert_eq!(unnamed(run), seed, "{name}");
    }
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    for (text, needles) in [
        ("t_s,angle_deg\n0,0\n1,inf\n", &["line 3", "not finite"][..]),
        ("0,0\n2,10\n2,20\n", &["line 3", "does not increase"]),
        ("0,0\n2,10\n1,20\n", &["line 3", "does not increase"]),
        ("0,0\n1,2,3\n", &["line 2", "3 fields"]),
        ("time,angle\n0,0\n1,1\n", &["line 1", "t_s,angle_deg"]),
        ("0,0\n1,x\n", &["line 2", "not a number"]),
        ("0,0\n1,90\n", &["45"]),
        ("t_s,angle_deg\n0,0\n", &["at least two"]),
    ] {
        let p = write("bad.csv", text);
        assert_input_error(&evsim(&["simulate", "--profile", &p]), needles);
    }
    assert_input_error(
        &evsim(&["simulate", "--profile", dir.path().to_str().unwrap()]),
        &["directory"],
    );
    let p = write("ok.csv", "0,0\n1,1\n");
    assert_input_error(
        &evsim(&[
            "simulate",
            "--profile",
            &p,
            "--set",
            "profile.points=[[0,0],[1,1]]",
        ]),
        &["give one"],
    );
    // The profile file is an input: no output may overwrite it.
    assert_input_error(
        &evsim(&["simulate", "--profile", &p, "--csv", &p]),
        &["same file"],
    );
}

#[test]
fn a_scenario_from_stdin_runs_like_the_file() {
    let shown = ok(&evsim(&["scenario", "show", "full-stop"]));
    let piped = json(&evsim_stdin(
        &["simulate", "--scenario", "-", "--solver", SOLVER, "--json"],
        shown.as_bytes(),
    ));
    // Named by where it came from, never by the built-in's name.
    assert_eq!(piped["scenario"], "stdin");
    let builtin = json(&evsim(&[
        "simulate",
        "--scenario",
        "full-stop",
        "--solver",
        SOLVER,
        "--json",
    ]));
    assert_eq!(unnamed(piped), unnamed(builtin));
    let o = evsim_stdin(&["simulate", "--scenario", "-"], b"[parameters]\nmas = 1\n");
    assert_input_error(&o, &["stdin", "mas"]);
    let o = evsim_stdin(
        &["compare", "--scenario", "-", "--scenario", "-"],
        shown.as_bytes(),
    );
    assert_input_error(&o, &["once"]);
}

#[test]
fn a_bare_name_is_a_built_in_and_a_path_a_file() {
    let dir = tempfile::tempdir().unwrap();
    // A file named like a built-in, with another mass.
    std::fs::write(
        dir.path().join("seed"),
        "name = \"seed\"\n[parameters]\nmass = 300.0\n",
    )
    .unwrap();
    let builtin = json(&evsim_in(
        dir.path(),
        &[
            "simulate",
            "--scenario",
            "seed",
            "--json",
            "--solver",
            SOLVER,
        ],
    ));
    assert_eq!(builtin["scenario"], "seed");
    let file = json(&evsim_in(
        dir.path(),
        &[
            "simulate",
            "--scenario",
            "./seed",
            "--json",
            "--solver",
            SOLVER,
        ],
    ));
    // Its `name` is a built-in's: the path names it instead.
    assert_eq!(file["scenario"], "./seed");
    assert_ne!(file["v_max"], builtin["v_max"]);
    std::fs::write(dir.path().join("mine.toml"), "name = \"uphill\"\n").unwrap();
    let named = json(&evsim_in(
        dir.path(),
        &[
            "simulate",
            "--scenario",
            "mine.toml",
            "--json",
            "--solver",
            SOLVER,
        ],
    ));
    assert_eq!(named["scenario"], "uphill");
    assert_input_error(
        &evsim_in(dir.path(), &["simulate", "--scenario", "mine"]),
        &[
            "unknown scenario 'mine'",
            "seed, full-stop, realistic",
            "./mine",
        ],
    );
    let help = ok(&evsim(&["simulate", "--help"]));
    assert!(help.contains("./NAME") && help.contains(".toml"), "{help}");
}

/// The CSV's `#` lines and its rows (read as pandas reads it with comment='#').
fn read_csv(text: &str) -> (Vec<String>, Vec<String>, Vec<Vec<String>>) {
    let comments: Vec<String> = text
        .lines()
        .take_while(|l| l.starts_with('#'))
        .map(String::from)
        .collect();
    let body: Vec<&str> = text.lines().skip(comments.len()).collect();
    assert!(
        body.iter().all(|l| !l.contains('#')),
        "a data row holds '#'"
    );
    let mut rdr = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let header = rdr.headers().unwrap().iter().map(String::from).collect();
    let rows = rdr
        .records()
        .map(|r| r.unwrap().iter().map(String::from).collect())
        .collect();
    (comments, header, rows)
}

#[test]
fn the_csv_documents_itself_and_keeps_the_chosen_columns() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full.csv");
    let some = dir.path().join("some.csv");
    ok(&evsim(&[
        "simulate",
        "--solver",
        SOLVER,
        "--rtol",
        "1e-7",
        "--set",
        "parameters.mass=250",
        "--csv",
        full.to_str().unwrap(),
    ]));
    ok(&evsim(&[
        "simulate",
        "--solver",
        SOLVER,
        "--rtol",
        "1e-7",
        "--set",
        "parameters.mass=250",
        "--csv",
        some.to_str().unwrap(),
        "--columns",
        "kind,t,battery_current,speed",
    ]));
    let (comments, header, rows) = read_csv(&std::fs::read_to_string(&full).unwrap());
    let block = comments.join("\n");
    for needle in [
        concat!("evsim ", env!("CARGO_PKG_VERSION")),
        "scenario: seed",
        "parameters.mass=250",
        &format!("solver: {SOLVER}, rtol 1e-7"),
        "battery_current [A]: positive while charging",
        "battery_power [W]: e1 * i; positive while discharging",
        "kind:",
    ] {
        assert!(block.contains(needle), "{needle:?} not in\n{block}");
    }
    // One comment line per column.
    assert_eq!(
        comments.iter().filter(|l| l.starts_with("#   ")).count(),
        header.len()
    );
    let (_, picked, picked_rows) = read_csv(&std::fs::read_to_string(&some).unwrap());
    assert_eq!(
        picked,
        ["kind", "t [s]", "battery_current [A]", "speed [m/s]"]
    );
    // The chosen columns are the full file's, cell for cell.
    let at = |name: &str| header.iter().position(|h| h == name).unwrap();
    assert_eq!(rows.len(), picked_rows.len());
    for (r, p) in rows.iter().zip(&picked_rows) {
        assert_eq!(
            [
                &r[at("kind")],
                &r[at("t [s]")],
                &r[at("battery_current [A]")],
                &r[at("speed [m/s]")]
            ],
            [&p[0], &p[1], &p[2], &p[3]]
        );
    }
    // At the breakpoint t = 2 s: `before` has the battery cut off, `after` the stall current
    // i = V_n / R_bA = 48 / 1.5001 A drawn (battery_current is -i).
    let kind = at("kind");
    let at2: Vec<&Vec<String>> = rows.iter().filter(|r| r[at("t [s]")] == "2").collect();
    assert_eq!(
        at2.iter().map(|r| r[kind].as_str()).collect::<Vec<_>>(),
        ["before", "after"]
    );
    let current = |r: &Vec<String>| r[at("battery_current [A]")].parse::<f64>().unwrap();
    assert_eq!(current(at2[0]), 0.0);
    assert!(
        (current(at2[1]) + 48.0 / 1.5001).abs() < 1e-9,
        "{}",
        current(at2[1])
    );
    assert_eq!(rows.first().unwrap()[kind], "start");
    assert_eq!(rows.last().unwrap()[kind], "end");
    // --csv - writes the same file to stdout, and nothing else.
    let piped = ok(&evsim(&[
        "simulate",
        "--solver",
        SOLVER,
        "--rtol",
        "1e-7",
        "--set",
        "parameters.mass=250",
        "--csv",
        "-",
    ]));
    assert_eq!(piped, std::fs::read_to_string(&full).unwrap());
    assert_input_error(&evsim(&["simulate", "--csv", "-", "--json"]), &["stdout"]);
    assert_input_error(
        &evsim(&[
            "simulate",
            "--csv",
            some.to_str().unwrap(),
            "--columns",
            "t,sped",
        ]),
        &["sped", "did you mean speed", "battery_current"],
    );
    assert_input_error(&evsim(&["simulate", "--columns", "t"]), &["--csv"]);
}

#[test]
fn events_json_carries_the_table_columns() {
    let args = ["events", "--scenario", "full-stop", "--solver", SOLVER];
    let table = ok(&evsim(&args));
    let v = json(&evsim(&[&args[..], &["--json"]].concat()));
    let events = v.as_array().unwrap();
    let lines: Vec<&str> = table.lines().skip(1).collect();
    assert_eq!(events.len(), lines.len());
    for (e, line) in events.iter().zip(lines) {
        let cells: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(e["kind"], cells[0]);
        let close = |a: f64, b: &str, tol: f64| (a - b.parse::<f64>().unwrap()).abs() <= tol;
        assert!(close(e["t"].as_f64().unwrap(), cells[1], 1e-12), "{line}");
        assert!(
            close(
                e["v"].as_f64().unwrap(),
                cells[2],
                1e-6 * (1.0 + e["v"].as_f64().unwrap().abs())
            ),
            "{line}"
        );
        assert!(
            close(e["stick_angle"].as_f64().unwrap(), cells[3], 1e-4),
            "{line}"
        );
        assert_eq!(
            e["edge_label"].as_str().unwrap_or(""),
            cells.get(4).copied().unwrap_or("")
        );
    }
}

#[test]
fn study_takes_atol_and_max_steps_and_follows_the_summary_keys() {
    let args = [
        "study",
        "--solvers",
        "rk45",
        "--reference-solver",
        "rk45",
        "--rtol-from",
        "1e-4",
        "--rtol-to",
        "1e-4",
        "--repeats",
        "1",
        "--reference-rtol",
        "1e-9",
        "--json",
    ];
    let v = json(&evsim(&[&args[..], &["--atol", "1e-3"]].concat()));
    let p = &v["points"][0];
    assert_eq!(p["atol"], 1e-3);
    assert_eq!(p["status"], "ok");
    for key in ["max", "net_charge_drawn", "v", "x"] {
        assert!(p["rel_error"][key].as_f64().unwrap() >= 0.0, "{key}");
    }
    let loose = p["stats"]["steps"].as_u64().unwrap();
    let tight = json(&evsim(&args))["points"][0]["stats"]["steps"]
        .as_u64()
        .unwrap();
    assert!(
        loose < tight,
        "a looser atol takes fewer steps: {loose} vs {tight}"
    );
    // A step budget below the run's: the reference fails, before any point.
    let o = evsim(&[&args[..], &["--max-steps", "50"]].concat());
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("50"), "{}", stderr(&o));
}

#[test]
fn compare_runs_lists_and_runs_with_their_own_flags() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("cmp.csv");
    let v = json(&evsim(&[
        "compare",
        "--solvers",
        "rk45",
        "--rtols",
        "1e-5,1e-8",
        "--set",
        "parameters.mass=250",
        "--run",
        "full-stop --solver rk45 --rtol 1e-6 --cycles 2",
        "--json",
        "--csv",
        csv.to_str().unwrap(),
    ]));
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 3);
    assert_eq!(runs[0]["rtol"], 1e-5);
    assert_eq!(runs[1]["rtol"], 1e-8);
    assert_eq!(runs[2]["scenario"], "full-stop");
    assert_eq!(runs[2]["final"]["t"], 124.0, "the run's --cycles 2");
    // Each run is what simulate gives with the same settings.
    let alone = json(&evsim(&[
        "simulate",
        "--solver",
        "rk45",
        "--rtol",
        "1e-8",
        "--set",
        "parameters.mass=250",
        "--json",
    ]));
    for key in ["v_max", "net_charge_drawn_C", "final", "stats"] {
        assert_eq!(runs[1][key], alone[key], "{key}");
    }
    // The run's own flags win, and compare's --set still applies to it.
    let full = json(&evsim(&[
        "simulate",
        "--scenario",
        "full-stop",
        "--solver",
        "rk45",
        "--rtol",
        "1e-6",
        "--cycles",
        "2",
        "--set",
        "parameters.mass=250",
        "--json",
    ]));
    assert_eq!(runs[2]["v_max"], full["v_max"]);
    // Differences against the first run.
    let d = &v["differences"][1];
    assert_eq!(d["run"], 3);
    let diff = d["net_charge_drawn_C"].as_f64().unwrap();
    let want = runs[2]["net_charge_drawn_C"].as_f64().unwrap()
        - runs[0]["net_charge_drawn_C"].as_f64().unwrap();
    assert_close(diff, want);
    // The CSV: one row per run, the same figures.
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 3);
    let col = header
        .iter()
        .position(|h| h == "diff_net_charge_drawn_C")
        .unwrap();
    assert_close(rows[2][col].parse::<f64>().unwrap(), want);
    // The table names each run and has a differences block.
    let table = ok(&evsim(&[
        "compare",
        "--scenario",
        "seed",
        "--scenario",
        "full-stop",
        "--solver",
        SOLVER,
    ]));
    assert!(
        table.contains("run 2: full-stop") && table.contains("difference from run 1"),
        "{table}"
    );
    assert_input_error(
        &evsim(&["compare", "--run", "seed --bogus 1", "--run", "seed"]),
        &["--run 'seed --bogus 1'", "--bogus"],
    );
    assert_input_error(&evsim(&["compare", "--scenario", "seed"]), &["two or more"]);
}

#[test]
fn delta_study_writes_csv_with_the_json_keys() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("d.csv");
    let v = json(&evsim(&[
        "delta-study",
        "--deltas",
        "1e-2,1e-3",
        "--solvers",
        "rk45",
        "--rtol",
        "1e-6",
        "--scenario",
        "full-stop",
        "--json",
        "--csv",
        csv.to_str().unwrap(),
    ]));
    let points = v.as_array().unwrap();
    assert_eq!(points.len(), 2);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
    for (p, row) in points.iter().zip(&rows) {
        let get = |name: &str| row[header.iter().position(|h| h == name).unwrap()].to_string();
        assert_close(
            get("delta").parse::<f64>().unwrap(),
            p["delta"].as_f64().unwrap(),
        );
        assert_close(
            get("net_charge_drawn_C").parse::<f64>().unwrap(),
            p["net_charge_drawn_C"].as_f64().unwrap(),
        );
        assert_close(
            get("final_v").parse::<f64>().unwrap(),
            p["final"]["v"].as_f64().unwrap(),
        );
        assert_eq!(p["status"], "ok");
    }
    // The same run through simulate gives the same figures.
    let alone = json(&evsim(&[
        "simulate",
        "--scenario",
        "full-stop",
        "--solver",
        "rk45",
        "--rtol",
        "1e-6",
        "--delta",
        "1e-2",
        "--json",
    ]));
    assert_eq!(points[0]["net_charge_drawn_C"], alone["net_charge_drawn_C"]);
    assert_eq!(points[0]["final"]["v"], alone["final"]["v"]);
}
