//! The figures through the built binary: `--plot` as SVG or PNG, `--plot-vars`, what the
//! titles and the log-log diagrams show, and `study --min-time`.

use std::path::Path;
use std::process::{Command, Output};

fn evsim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_evsim"))
        .args(args)
        .output()
        .expect("run evsim")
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

/// Bad input: exit code 2 and one line naming `needle`.
fn assert_input_error(o: &Output, needle: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.lines().count(), 1, "one line expected: {err:?}");
    assert!(err.contains(needle), "{err:?} should mention {needle:?}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Width and height of a PNG, after checking its signature and that it is complete
/// (IHDR first, IEND last).
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert!(bytes.len() > 1000, "{} bytes", bytes.len());
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    assert_eq!(&bytes[bytes.len() - 8..bytes.len() - 4], b"IEND");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

/// An SVG document of the nominal size, complete, with finer coordinates in its viewBox.
fn assert_svg(text: &str, width: u32) {
    assert!(
        text.starts_with(&format!("<svg width=\"{width}\"")),
        "{}",
        &text[..80.min(text.len())]
    );
    assert!(text.contains(&format!("viewBox=\"0 0 {} ", 4 * width)));
    assert!(text.trim_end().ends_with("</svg>"));
    assert_eq!(text.matches("<svg").count(), 1);
}

fn path(dir: &tempfile::TempDir, name: &str) -> String {
    dir.path().join(name).to_str().unwrap().to_string()
}

#[test]
fn plot_writes_png_or_svg_by_extension() {
    let dir = tempfile::tempdir().unwrap();
    let (png, svg, upper) = (
        path(&dir, "run.png"),
        path(&dir, "run.svg"),
        path(&dir, "RUN.PNG"),
    );
    for file in [&png, &svg, &upper] {
        let o = evsim(&["simulate", "--solver", solver(), "--plot", file]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    for file in [&png, &upper] {
        assert_eq!(png_size(&std::fs::read(file).unwrap()).0, 1500);
    }
    let text = std::fs::read_to_string(&svg).unwrap();
    assert_svg(&text, 1500);
    assert!(text.contains("brake torque") && text.contains("t [s]"));
    // No temporary file is left beside them.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 3, "{names:?}");
}

#[test]
fn plot_refuses_other_extensions_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["run.pdf", "run", "run.svg.txt"] {
        let file = path(&dir, name);
        for command in [
            vec!["simulate", "--plot", &file],
            vec![
                "compare",
                "--scenario",
                "seed",
                "--scenario",
                "full-stop",
                "--plot",
                &file,
            ],
            vec!["study", "--plot", &file],
            vec!["delta-study", "--plot", &file],
        ] {
            let o = evsim(&command);
            assert_input_error(&o, ".svg or .png");
            assert!(!Path::new(&file).exists());
        }
    }
}

#[test]
fn plot_vars_choose_the_panels() {
    let dir = tempfile::tempdir().unwrap();
    let (png, svg) = (path(&dir, "two.png"), path(&dir, "two.svg"));
    for file in [&png, &svg] {
        let o = evsim(&[
            "simulate",
            "--solver",
            solver(),
            "--plot",
            file,
            "--plot-vars",
            "speed,battery_current",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    // Two panels side by side: two of the three columns, one row.
    let (w, h) = png_size(&std::fs::read(&png).unwrap());
    assert_eq!(w, 1000);
    assert!(h < 500, "{h}");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert_svg(&text, 1000);
    assert!(text.contains("speed [m/s]") && text.contains("battery current"));
    assert!(!text.contains("brake torque"));

    let o = evsim(&[
        "compare",
        "--scenario",
        "seed",
        "--scenario",
        "full-stop",
        "--plot",
        &svg,
        "--plot-vars",
        "brake_torque",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("brake torque") && !text.contains("speed [m/s]"));
}

#[test]
fn unknown_plot_vars_list_the_valid_ones() {
    let dir = tempfile::tempdir().unwrap();
    let svg = path(&dir, "x.svg");
    let o = evsim(&["simulate", "--plot", &svg, "--plot-vars", "speed,sped"]);
    assert_input_error(&o, "'sped'");
    for name in ["stick_angle", "battery_current", "energy_battery"] {
        assert!(stderr(&o).contains(name), "{}", stderr(&o));
    }
    assert_input_error(
        &evsim(&["simulate", "--plot", &svg, "--plot-vars", "speed,speed"]),
        "twice",
    );
    assert!(!Path::new(&svg).exists());
}

#[test]
fn every_override_is_in_the_title() {
    let dir = tempfile::tempdir().unwrap();
    let svg = path(&dir, "o.svg");
    let o = evsim(&[
        "simulate",
        "--solver",
        "rk45",
        "--rtol",
        "1e-5",
        "--atol",
        "1e-7",
        "--delta",
        "0.02",
        "--cutoff",
        "non-positive",
        "--output-step",
        "0.5",
        "--plot",
        &svg,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&svg).unwrap();
    for needle in [
        "parameters.delta=0.02",
        "cutoff=&quot;non-positive&quot;",
        "rk45 at rtol 1e-5",
        "atol 1e-7",
        "output step 0.5 s",
    ] {
        assert!(text.contains(needle), "title lacks {needle:?}");
    }
}

#[test]
fn failed_points_are_marked_not_dropped() {
    // RK45 on the full stop with a δ far too narrow runs into its step budget (stiffness).
    let dir = tempfile::tempdir().unwrap();
    let svg = path(&dir, "d.svg");
    let o = evsim(&[
        "delta-study",
        "--scenario",
        "full-stop",
        "--solvers",
        "rk45",
        "--deltas",
        "1e-1,1e-7",
        "--plot",
        &svg,
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("failed (1)"), "no failure in the legend");
}

#[test]
fn study_repeats_until_the_minimum_time() {
    let base = [
        "study",
        "--solvers",
        "rk45",
        "--rtol-from",
        "1e-3",
        "--rtol-to",
        "1e-4",
        "--json",
    ];
    let runs = |extra: &[&str]| -> Vec<u64> {
        let o = evsim(&[&base[..], extra].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["runs"].as_u64().unwrap())
            .collect()
    };
    // No minimum time: exactly the fewest runs asked for.
    assert_eq!(runs(&["--min-time", "0", "--repeats", "3"]), [3, 3]);
    // A minimum time: at least that many, at most the cap.
    for r in runs(&["--min-time", "0.05", "--repeats", "2"]) {
        assert!((2..=1000).contains(&r), "{r}");
    }
    assert_input_error(&evsim(&["study", "--min-time", "-1"]), "--min-time");
}

#[test]
fn log_axes_under_a_decade_are_labelled() {
    // Two tolerances close together: the error axis spans less than a decade.
    let dir = tempfile::tempdir().unwrap();
    let svg = path(&dir, "wp.svg");
    let o = evsim(&[
        "study",
        "--solvers",
        "rk45",
        "--rtol-from",
        "1e-6",
        "--rtol-to",
        "5e-7",
        "--min-time",
        "0",
        "--plot",
        &svg,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&svg).unwrap();
    // Tick labels are e-notation numbers: at least two on each axis.
    let labels = text
        .split('>')
        .filter_map(|s| s.split('<').next())
        .map(str::trim)
        .filter(|s| {
            s.split_once('e')
                .is_some_and(|(m, e)| m.parse::<f64>().is_ok() && e.parse::<i32>().is_ok())
        })
        .count();
    assert!(labels >= 4, "{labels} tick labels");
}
