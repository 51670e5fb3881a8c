//! SUNDIALS' C examples ported to evsim's safe CVODE API (`examples/cv_*.rs`), run and
//! compared with the output SUNDIALS publishes for them (copied to `tests/data/`): every
//! solution line and every counter. CVODE is deterministic for the same settings, so any
//! difference is a wrapper bug.
//!
//! The expected output is the one of the SUNDIALS version evsim is built against:
//! `NAME.out` is SUNDIALS 6.4.1's published output, `NAME-7.1.1.out` the C example compiled
//! against SUNDIALS 7.1.1 (`scripts/sundials-7-outputs.sh`).
#![cfg(feature = "sundials")]

use std::path::{Path, PathBuf};
use std::process::Command;

use evsim::cvode::SUNDIALS_VERSION;

/// The expected output of SUNDIALS example `name` for the version bound.
fn expected(name: &str) -> String {
    let file = match SUNDIALS_VERSION {
        (6, 4, 1) => format!("{name}.out"),
        (7, 1, 1) => format!("{name}-7.1.1.out"),
        (major, minor, patch) => panic!(
            "no expected output of {name} for SUNDIALS {major}.{minor}.{patch}: \
             add tests/data/{name}-{major}.{minor}.{patch}.out"
        ),
    };
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(file);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The example binary cargo built beside this test (`target/<profile>/examples/`).
fn example_binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    let profile_dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("target/<profile>");
    let path = profile_dir.join("examples").join(name);
    assert!(
        path.is_file(),
        "{} not built; `cargo test` builds examples unless told not to",
        path.display()
    );
    path
}

/// Run an example; it must succeed and print nothing on stderr (CVODE's messages go into
/// the wrapper's errors, never to the terminal).
fn run(name: &str) -> String {
    let out = Command::new(example_binary(name))
        .output()
        .unwrap_or_else(|e| panic!("run {name}: {e}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{name} failed: {stderr}");
    assert!(stderr.is_empty(), "{name} printed to stderr: {stderr}");
    String::from_utf8(out.stdout).expect("UTF-8 output")
}

/// Line-by-line equality, with the first difference in the message.
fn assert_same_lines(ours: &str, reference: &str, what: &str) {
    let (a, b): (Vec<&str>, Vec<&str>) = (ours.lines().collect(), reference.lines().collect());
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "{what}: line {} differs", i + 1);
    }
    assert_eq!(a.len(), b.len(), "{what}: line counts differ");
}

#[test]
fn cv_roberts_dns_matches_sundials_output_line_for_line() {
    let ours = run("cv_roberts_dns");
    let reference = expected("cvRoberts_dns");
    // Solution lines, root lines and the whole CVodePrintAllStats table (16 significant
    // digits of the step sizes and the final internal time).
    assert_eq!(
        reference
            .lines()
            .filter(|l| l.starts_with("At t ="))
            .count(),
        14
    );
    assert_same_lines(&ours, &reference, "cv_roberts_dns");
}

#[test]
fn cv_adv_diff_bnd_matches_sundials_output_line_for_line() {
    let ours = run("cv_adv_diff_bnd");
    let reference = expected("cvAdvDiff_bnd");
    assert_eq!(
        reference.lines().filter(|l| l.contains("nst =")).count(),
        11
    );
    assert_same_lines(&ours, &reference, "cv_adv_diff_bnd");
}

/// All 16 runs of cvDirectDemo_ls (two problems, Adams and BDF, fixed point and Newton with
/// dense, band and diagonal solvers, user and difference-quotient Jacobians). The wrapper runs
/// on CVODES, whose integrator workspace is larger than CVODE's: those two lines per run are
/// compared with CVODES' own output of the same program (`cvsDirectDemo_ls`), the rest with
/// CVODE's.
#[test]
fn cv_direct_demo_ls_matches_sundials_output_line_for_line() {
    let ours = run("cv_direct_demo_ls");
    let cvode = expected("cvDirectDemo_ls");
    let cvodes = expected("cvsDirectDemo_ls");
    let integrator_workspace =
        |l: &&str| l.trim_start().starts_with("CVode ") && l.contains("workspace");
    let without = |text: &str| {
        text.lines()
            .filter(|l| !integrator_workspace(l))
            .collect::<Vec<_>>()
            .join("\n")
    };
    let only = |text: &str| {
        text.lines()
            .filter(integrator_workspace)
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(cvode.matches("Final statistics for this run").count(), 16);
    assert_same_lines(&without(&ours), &without(&cvode), "cv_direct_demo_ls");
    let ours_ws = only(&ours);
    assert_eq!(ours_ws.lines().count(), 32, "two workspace lines per run");
    assert_same_lines(&ours_ws, &only(&cvodes), "cv_direct_demo_ls workspace");
    assert!(ours.contains("Number of errors encountered = 0"));
}
