//! Runs `examples/cv_roberts_dns.rs` and compares its output with SUNDIALS' published
//! `cvRoberts_dns.out` (copied to `tests/data/`). CVODE is deterministic for the same
//! settings, so any difference is a wrapper bug.
#![cfg(feature = "sundials")]

use std::path::PathBuf;
use std::process::Command;

/// The example binary cargo built beside this test (`target/<profile>/examples/`).
fn example_binary() -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    let profile_dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("target/<profile>");
    let path = profile_dir.join("examples").join("cv_roberts_dns");
    assert!(
        path.is_file(),
        "{} not built; `cargo test` builds examples unless told not to",
        path.display()
    );
    path
}

fn lines_starting<'a>(text: &'a str, prefixes: &[&str]) -> Vec<&'a str> {
    text.lines()
        .filter(|l| prefixes.iter().any(|p| l.trim_start().starts_with(p)))
        .collect()
}

fn counter(text: &str, label: &str) -> u64 {
    let line = text
        .lines()
        .find(|l| l.split('=').next().is_some_and(|k| k.trim() == label))
        .unwrap_or_else(|| panic!("no `{label}` line in:\n{text}"));
    line.split('=')
        .nth(1)
        .unwrap()
        .trim()
        .parse()
        .unwrap_or_else(|_| panic!("bad counter line {line:?}"))
}

#[test]
fn output_matches_sundials_published_output() {
    let out = Command::new(example_binary())
        .output()
        .expect("run cv_roberts_dns");
    assert!(
        out.status.success(),
        "example failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.stderr.is_empty(),
        "CVODE printed to stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ours = String::from_utf8(out.stdout).unwrap();
    let reference = include_str!("data/cvRoberts_dns.out");

    let solution = ["At t =", "rootsfound[]"];
    let (ours_lines, ref_lines) = (
        lines_starting(&ours, &solution),
        lines_starting(reference, &solution),
    );
    assert_eq!(
        ref_lines.len(),
        16,
        "reference has 14 solution lines and 2 root lines"
    );
    assert_eq!(ours_lines, ref_lines);

    for label in [
        "Steps",
        "RHS fn evals",
        "Jac fn evals",
        "Error test fails",
        "NLS iters",
        "NLS fails",
        "LS setups",
        "Root fn evals",
    ] {
        assert_eq!(
            counter(&ours, label),
            counter(reference, label),
            "counter `{label}`"
        );
    }
    // The step sizes and the final internal time print with 16 significant digits, as C's %.16g.
    for label in [
        "Current time",
        "Initial step size",
        "Last step size",
        "Current step size",
    ] {
        let pick = |text: &str| {
            lines_starting(text, &[label])
                .first()
                .map(|s| s.to_string())
        };
        assert_eq!(pick(&ours), pick(reference), "line `{label}`");
    }
}
