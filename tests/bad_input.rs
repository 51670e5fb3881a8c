//! The bad-input table: malformed scenario files and flags. Each must give exit code 2 and
//! exactly one line on stderr naming the problem, never a panic or a backtrace, and print
//! nothing on stdout.

use std::process::Command;

struct Case {
    what: &'static str,
    /// A scenario file's text, passed with --scenario; `None` for flag-only cases.
    file: Option<&'static str>,
    args: &'static [&'static str],
    /// What the one stderr line must contain.
    needle: &'static str,
}

const fn file(what: &'static str, text: &'static str, needle: &'static str) -> Case {
    Case {
        what,
        file: Some(text),
        args: &[],
        needle,
    }
}

const fn flags(what: &'static str, args: &'static [&'static str], needle: &'static str) -> Case {
    Case {
        what,
        file: None,
        args,
        needle,
    }
}

const CASES: &[Case] = &[
    // Scenario files: syntax.
    file("unterminated array", "cycles = [1,\n", "TOML parse error"),
    file("unterminated string", "name = \"seed\n", "TOML parse error"),
    file("not key = value", "cutoff zero\n", "TOML parse error"),
    file("duplicate key", "cycles = 1\ncycles = 2\n", "duplicate key"),
    // Wrong types.
    file(
        "string for a number",
        "[parameters]\nmass = \"heavy\"\n",
        "mass",
    ),
    file(
        "number for a variant",
        "battery_voltage = 3\n",
        "battery_voltage",
    ),
    file("unknown variant", "cutoff = \"sometimes\"\n", "sometimes"),
    file(
        "table for a number",
        "[parameters.mass]\nvalue = 1\n",
        "mass",
    ),
    file("fractional cycles", "cycles = 1.5\n", "cycles"),
    // Unknown keys.
    file("unknown top-level key", "colour = \"red\"\n", "colour"),
    file("unknown parameter", "[parameters]\nmas = 200.0\n", "mas"),
    file(
        "unknown profile key",
        "[profile]\npoints = [[0.0, 0.0], [1.0, 0.0]]\nspeed = 2\n",
        "speed",
    ),
    // Profile shape and values.
    file(
        "missing profile column",
        "[profile]\npoints = [[0.0, 0.0], [1.0]]\n",
        "point 1 has 1 values",
    ),
    file(
        "extra profile column",
        "[profile]\npoints = [[0.0, 0.0, 1.0], [1.0, 0.0]]\n",
        "point 0 has 3 values",
    ),
    file(
        "empty profile",
        "[profile]\npoints = []\n",
        "at least two points",
    ),
    file(
        "single point",
        "[profile]\npoints = [[0.0, 0.0]]\n",
        "at least two points",
    ),
    file(
        "repeated time",
        "[profile]\npoints = [[0.0, 0.0], [1.0, 5.0], [1.0, 6.0]]\n",
        "does not increase",
    ),
    file(
        "decreasing time",
        "[profile]\npoints = [[0.0, 0.0], [2.0, 5.0], [1.0, 6.0]]\n",
        "does not increase",
    ),
    file(
        "angle above 45",
        "[profile]\npoints = [[0.0, 0.0], [1.0, 45.5]]\n",
        "outside the stick's range",
    ),
    file(
        "angle below -45",
        "[profile]\npoints = [[0.0, -50.0], [1.0, 0.0]]\n",
        "outside the stick's range",
    ),
    file(
        "NaN angle",
        "[profile]\npoints = [[0.0, nan], [1.0, 0.0]]\n",
        "not a finite number",
    ),
    file(
        "infinite time",
        "[profile]\npoints = [[0.0, 0.0], [inf, 0.0]]\n",
        "not a finite number",
    ),
    // Parameters.
    file("zero mass", "[parameters]\nmass = 0.0\n", "mass = 0"),
    file(
        "negative resistance",
        "[parameters]\narmature_resistance = -1.5\n",
        "armature_resistance",
    ),
    file(
        "NaN torque constant",
        "[parameters]\ntorque_constant = nan\n",
        "torque_constant",
    ),
    file(
        "infinite capacity",
        "[parameters]\ncapacity_ah = inf\n",
        "capacity_ah",
    ),
    file(
        "ratio_min = ratio_max",
        "[parameters]\nratio_min = 10.0\n",
        "ratio_min",
    ),
    file(
        "ratio_min > ratio_max",
        "[parameters]\nratio_min = 5.0\nratio_max = 2.0\n",
        "ratio_min",
    ),
    file("zero delta", "[parameters]\ndelta = 0.0\n", "delta"),
    file("negative delta", "[parameters]\ndelta = -1e-3\n", "delta"),
    file("zero cycles", "cycles = 0\n", "cycles"),
    file("negative cycles in file", "cycles = -4\n", "cycles"),
    file("horizon past the profile", "t_end = 100.0\n", "t_end"),
    file(
        "profile that cannot repeat",
        "cycles = 2\n[profile]\npoints = [[0.0, 0.0], [1.0, 10.0]]\n",
        "cannot repeat",
    ),
    // Flags.
    flags("rtol zero", &["simulate", "--rtol", "0"], "--rtol"),
    flags("rtol one", &["simulate", "--rtol", "1"], "--rtol"),
    flags("rtol above one", &["simulate", "--rtol", "2.5"], "--rtol"),
    flags("rtol negative", &["simulate", "--rtol", "-1e-6"], "--rtol"),
    flags(
        "rtol NaN",
        &["simulate", "--rtol", "NaN"],
        "not a finite number",
    ),
    flags(
        "rtol not a number",
        &["simulate", "--rtol", "tight"],
        "not a number",
    ),
    flags("atol infinite", &["simulate", "--atol", "inf"], "--atol"),
    flags("atol zero", &["simulate", "--atol", "0"], "--atol"),
    flags(
        "unknown solver",
        &["simulate", "--solver", "euler"],
        "euler",
    ),
    flags(
        "negative cycles",
        &["simulate", "--cycles", "-2"],
        "--cycles",
    ),
    flags(
        "zero cycles flag",
        &["simulate", "--cycles", "0"],
        "--cycles",
    ),
    flags(
        "negative delta flag",
        &["simulate", "--delta", "-0.1"],
        "--delta",
    ),
    flags(
        "zero output step",
        &["simulate", "--output-step", "0"],
        "--output-step",
    ),
    flags(
        "zero max steps",
        &["simulate", "--max-steps", "0"],
        "--max-steps",
    ),
    flags(
        "unknown variant flag",
        &["simulate", "--cutoff", "never"],
        "never",
    ),
    flags("unknown flag", &["simulate", "--fast"], "--fast"),
    flags("unknown command", &["drive"], "drive"),
    flags(
        "unknown scenario",
        &["simulate", "--scenario", "monaco"],
        "unknown scenario 'monaco'",
    ),
    flags(
        "Jacobian with RK45",
        &["simulate", "--solver", "rk45", "--jacobian", "analytic"],
        "--jacobian",
    ),
    flags(
        "unwritable CSV",
        &["simulate", "--csv", "/nonexistent-dir/x.csv"],
        "cannot write /nonexistent-dir/x.csv",
    ),
    flags(
        "unwritable plot",
        &["simulate", "--plot", "/nonexistent-dir/x.svg"],
        "cannot write /nonexistent-dir/x.svg",
    ),
    flags(
        "study tolerances reversed",
        &["study", "--rtol-from", "1e-9", "--rtol-to", "1e-3"],
        "rtol-to",
    ),
    flags(
        "study zero repeats",
        &["study", "--repeats", "0"],
        "--repeats",
    ),
    flags(
        "study reference too loose",
        &["study", "--rtol-to", "1e-6", "--reference-rtol", "1e-5"],
        "reference rtol",
    ),
    flags(
        "compare with one scenario",
        &["compare", "--scenario", "seed"],
        "two or more",
    ),
    flags(
        "show unknown scenario",
        &["scenario", "show", "nope"],
        "unknown scenario 'nope'",
    ),
];

#[test]
fn every_bad_input_gets_one_clear_line_and_exit_code_2() {
    assert!(CASES.len() >= 30);
    let dir = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for (k, case) in CASES.iter().enumerate() {
        let mut args: Vec<String> = case.args.iter().map(|s| s.to_string()).collect();
        if let Some(text) = case.file {
            let path = dir.path().join(format!("case{k}.toml"));
            std::fs::write(&path, text).unwrap();
            args = vec![
                "simulate".into(),
                "--solver".into(),
                "rk45".into(),
                "--scenario".into(),
                path.display().to_string(),
            ];
        }
        let out = Command::new(env!("CARGO_BIN_EXE_evsim"))
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        let ok = out.status.code() == Some(2)
            && err.lines().count() == 1
            && err.contains(case.needle)
            && !err.contains("panicked")
            && out.stdout.is_empty();
        if !ok {
            failures.push(format!(
                "{}: exit {:?}, stderr {err:?}",
                case.what,
                out.status.code()
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        CASES.len(),
        failures.join("\n")
    );
}
