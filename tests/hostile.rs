//! Hostile input, huge requests and failing outputs (issue 13), through the built binary.
//!
//! Every case runs `evsim` in a fresh directory holding the user's files, under a time limit
//! (killed after 30 s) and a memory limit (peak RSS, `VmHWM` in `/proc/<pid>/status`, under
//! 1 GiB; an address-space limit through `ulimit -v` guards the machine should a case
//! regress). It must end with the exit code given, print at most one short stderr line (none
//! on success) without a panic or a backtrace, and leave every file the user had byte for
//! byte as it was, unless the case expects it to change.

use std::collections::BTreeMap;
use std::fs;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::thread;
use std::time::{Duration, Instant};

const TIME_LIMIT: Duration = Duration::from_secs(30);
const RSS_LIMIT_KB: u64 = 1 << 20;
/// "evsim: " and a message capped at 300 characters, plus the ellipsis.
const MAX_ERR_CHARS: usize = 310;

/// Where the child's stdout goes.
#[derive(Clone, Copy, PartialEq)]
enum Stdout {
    /// Read in full.
    Pipe,
    /// A pipe whose reader leaves after the first line, like `| head -1`.
    HeadOne,
    /// `> /dev/full`.
    Full,
}

/// How the run must end.
#[derive(Clone, Copy, PartialEq, Debug)]
enum End {
    Code(i32),
    /// Either of two codes (a result that depends on the machine, e.g. running as root).
    Either(i32, i32),
    /// Killed by the signal the case sends, or finished (exit 0) before it arrived.
    SignalOrSuccess,
}

/// A file system object the case creates before the run.
enum Setup {
    File(&'static str, Vec<u8>),
    Dir(&'static str),
    Fifo(&'static str),
    Symlink(&'static str, &'static str),
    Mode(&'static str, u32),
}

type Check = Box<dyn Fn(&Path, &Outcome) -> Result<(), String> + Send + Sync>;

struct Case {
    what: String,
    setup: Vec<Setup>,
    args: Vec<String>,
    stdout: Stdout,
    stderr_full: bool,
    signal: Option<(&'static str, Duration)>,
    end: End,
    needle: Option<String>,
    /// Files of the user's that the run may change.
    may_change: Vec<&'static str>,
    check: Option<Check>,
}

struct Outcome {
    code: Option<i32>,
    stdout: Vec<u8>,
    stderr: String,
    peak_kb: u64,
    elapsed: Duration,
    timed_out: bool,
}

fn case(what: impl Into<String>, args: &[&str]) -> Case {
    Case {
        what: what.into(),
        setup: Vec::new(),
        args: args.iter().map(|s| s.to_string()).collect(),
        stdout: Stdout::Pipe,
        stderr_full: false,
        signal: None,
        end: End::Code(0),
        needle: None,
        may_change: Vec::new(),
        check: None,
    }
}

impl Case {
    fn file(mut self, name: &'static str, text: impl Into<Vec<u8>>) -> Self {
        self.setup.push(Setup::File(name, text.into()));
        self
    }
    fn with(mut self, s: Setup) -> Self {
        self.setup.push(s);
        self
    }
    fn exit(mut self, code: i32) -> Self {
        self.end = End::Code(code);
        self
    }
    fn ends(mut self, end: End) -> Self {
        self.end = end;
        self
    }
    fn needle(mut self, n: &str) -> Self {
        self.needle = Some(n.to_string());
        self
    }
    fn stdout(mut self, s: Stdout) -> Self {
        self.stdout = s;
        self
    }
    fn signal(mut self, name: &'static str, after: Duration) -> Self {
        self.signal = Some((name, after));
        self.end = End::SignalOrSuccess;
        self
    }
    fn may_change(mut self, name: &'static str) -> Self {
        self.may_change.push(name);
        self
    }
    fn check(
        mut self,
        f: impl Fn(&Path, &Outcome) -> Result<(), String> + Send + Sync + 'static,
    ) -> Self {
        self.check = Some(Box::new(f));
        self
    }
}

fn solver() -> &'static str {
    if cfg!(feature = "sundials") {
        "cvode"
    } else {
        "rk45"
    }
}

fn solvers() -> Vec<&'static str> {
    if cfg!(feature = "sundials") {
        vec!["cvode", "rk45"]
    } else {
        vec!["rk45"]
    }
}

fn peak_rss_kb(pid: u32) -> Option<u64> {
    let status = fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn run(case: &Case, dir: &Path) -> Outcome {
    let mut cmd = Command::new("sh");
    cmd.arg("-c")
        .arg("ulimit -v 6000000 2>/dev/null; exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_evsim"))
        .args(&case.args)
        .current_dir(dir)
        .stdin(Stdio::null());
    cmd.stdout(match case.stdout {
        Stdout::Pipe | Stdout::HeadOne => Stdio::piped(),
        Stdout::Full => Stdio::from(
            fs::OpenOptions::new()
                .write(true)
                .open("/dev/full")
                .unwrap(),
        ),
    });
    cmd.stderr(if case.stderr_full {
        Stdio::from(
            fs::OpenOptions::new()
                .write(true)
                .open("/dev/full")
                .unwrap(),
        )
    } else {
        Stdio::piped()
    });
    let start = Instant::now();
    let mut child = cmd.spawn().expect("spawn evsim");
    let pid = child.id();
    let out_reader = child.stdout.take().map(|out| {
        let head = case.stdout == Stdout::HeadOne;
        thread::spawn(move || {
            let mut bytes = Vec::new();
            if head {
                let _ = BufReader::new(out).read_until(b'\n', &mut bytes);
            } else {
                let mut out = out;
                let _ = out.read_to_end(&mut bytes);
            }
            bytes
        })
    });
    let err_reader = child.stderr.take().map(|mut err| {
        thread::spawn(move || {
            let mut bytes = Vec::new();
            let _ = err.read_to_end(&mut bytes);
            bytes
        })
    });
    let mut peak_kb = 0;
    let mut timed_out = false;
    let mut signalled = false;
    let status = loop {
        if let Some(kb) = peak_rss_kb(pid) {
            peak_kb = peak_kb.max(kb);
        }
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        if let Some((sig, after)) = case.signal
            && !signalled
            && start.elapsed() >= after
        {
            let _ = Command::new("sh")
                .arg("-c")
                .arg(format!("kill -{sig} {pid}"))
                .status();
            signalled = true;
        }
        if start.elapsed() > TIME_LIMIT {
            timed_out = true;
            let _ = child.kill();
            break child.wait().expect("wait");
        }
        thread::sleep(Duration::from_millis(2));
    };
    let elapsed = start.elapsed();
    let stdout = out_reader.map(|h| h.join().unwrap()).unwrap_or_default();
    let stderr = err_reader.map(|h| h.join().unwrap()).unwrap_or_default();
    Outcome {
        code: status.code(),
        stdout,
        stderr: String::from_utf8_lossy(&stderr).into_owned(),
        peak_kb,
        elapsed,
        timed_out,
    }
}

fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut files = BTreeMap::new();
    for entry in fs::read_dir(dir).unwrap().flatten() {
        let path = entry.path();
        // Regular files only (not through symlinks: the link's target is listed itself).
        if entry.file_type().is_ok_and(|t| t.is_file())
            && let Ok(bytes) = fs::read(&path)
        {
            files.insert(path, bytes);
        }
    }
    files
}

fn prepare(case: &Case, dir: &Path) {
    for s in &case.setup {
        match s {
            Setup::File(name, bytes) => fs::write(dir.join(name), bytes).unwrap(),
            Setup::Dir(name) => fs::create_dir_all(dir.join(name)).unwrap(),
            Setup::Fifo(name) => {
                let ok = Command::new("mkfifo").arg(dir.join(name)).status();
                assert!(ok.is_ok_and(|s| s.success()), "mkfifo");
            }
            Setup::Symlink(name, target) => {
                std::os::unix::fs::symlink(target, dir.join(name)).unwrap()
            }
            Setup::Mode(name, mode) => {
                use std::os::unix::fs::PermissionsExt;
                fs::set_permissions(dir.join(name), fs::Permissions::from_mode(*mode)).unwrap()
            }
        }
    }
}

/// Run one case; `Err` says what went wrong.
fn verify(case: &Case) -> Result<String, String> {
    let dir = tempfile::tempdir().unwrap();
    prepare(case, dir.path());
    let before = snapshot(dir.path());
    let o = run(case, dir.path());
    let summary = format!(
        "exit {:?}, {:.2} s, peak RSS {} MiB",
        o.code,
        o.elapsed.as_secs_f64(),
        o.peak_kb / 1024
    );
    let fail = |why: String| -> Result<String, String> {
        Err(format!(
            "{}: {why} ({summary}); stderr {:?}",
            case.what, o.stderr
        ))
    };
    if o.timed_out {
        return fail(format!("still running after {TIME_LIMIT:?}"));
    }
    if o.peak_kb >= RSS_LIMIT_KB {
        return fail("peak RSS of 1 GiB or more".into());
    }
    let ok_end = match (case.end, o.code) {
        (End::Code(c), Some(got)) => got == c,
        (End::Either(a, b), Some(got)) => got == a || got == b,
        (End::SignalOrSuccess, None | Some(0)) => true,
        _ => false,
    };
    if !ok_end {
        return fail(format!("expected {:?}", case.end));
    }
    let err = o.stderr.as_str();
    for bad in ["panicked", "backtrace", "RUST_BACKTRACE"] {
        if err.contains(bad) {
            return fail(format!("stderr has {bad:?}"));
        }
    }
    if o.code == Some(0) && !err.is_empty() {
        return fail("stderr not empty on success".into());
    }
    if !case.stderr_full && o.code.is_some_and(|c| c != 0) {
        if err.lines().count() != 1 || !err.ends_with('\n') {
            return fail("not exactly one stderr line".into());
        }
        if err.trim_end().chars().count() > MAX_ERR_CHARS {
            return fail(format!("stderr line of {} characters", err.chars().count()));
        }
        if err.trim_end().chars().any(char::is_control) {
            return fail("control characters on stderr".into());
        }
    }
    if let Some(n) = &case.needle
        && !err.to_lowercase().contains(&n.to_lowercase())
    {
        return fail(format!("stderr does not mention {n:?}"));
    }
    // The user's files: unchanged unless the case allows it.
    for (path, bytes) in &before {
        let name = path.file_name().unwrap().to_string_lossy();
        if case.may_change.iter().any(|m| *m == name) {
            continue;
        }
        match fs::read(path) {
            Ok(now) if &now == bytes => {}
            Ok(now) => {
                return fail(format!(
                    "{name} changed ({} bytes, was {})",
                    now.len(),
                    bytes.len()
                ));
            }
            Err(e) => return fail(format!("{name} is gone: {e}")),
        }
    }
    // No temporary file is left behind by a run that was not killed.
    if o.code.is_some() {
        for entry in fs::read_dir(dir.path()).unwrap().flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.ends_with(".evsim-tmp") {
                return fail(format!("temporary file {name} left behind"));
            }
        }
    }
    if let Some(check) = &case.check {
        if let Err(why) = check(dir.path(), &o) {
            return fail(why);
        }
    }
    Ok(format!("{}: {summary}", case.what))
}

/// Run cases on two threads and report every failure together.
fn verify_all(cases: Vec<Case>) {
    let total = cases.len();
    let cases = std::sync::Arc::new(std::sync::Mutex::new(cases.into_iter()));
    let workers: Vec<_> = (0..2)
        .map(|_| {
            let cases = cases.clone();
            thread::spawn(move || {
                let mut results = Vec::new();
                loop {
                    let next = cases.lock().unwrap().next();
                    let Some(case) = next else { break };
                    results.push(verify(&case));
                }
                results
            })
        })
        .collect();
    let results: Vec<Result<String, String>> = workers
        .into_iter()
        .flat_map(|w| w.join().unwrap())
        .collect();
    for r in results.iter().flatten() {
        println!("ok   {r}");
    }
    let failures: Vec<&String> = results.iter().filter_map(|r| r.as_ref().err()).collect();
    assert!(
        failures.is_empty(),
        "{} of {total} cases failed:\n{}",
        failures.len(),
        failures
            .iter()
            .map(|f| f.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    );
}

fn scenario(text: &str) -> Vec<u8> {
    text.as_bytes().to_vec()
}

fn last_csv_row_kind(path: &Path) -> Result<String, String> {
    let text = fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let last = text.lines().last().ok_or("empty CSV")?;
    Ok(last.rsplit(',').next().unwrap_or("").to_string())
}

/// The cases the issue lists: runs that never stopped.
#[test]
fn runs_always_end() {
    let mut cases = vec![
        case(
            "full stop, rk45, delta 1e-9, --max-steps 1000",
            &[
                "simulate",
                "--scenario",
                "full-stop",
                "--solver",
                "rk45",
                "--delta",
                "1e-9",
                "--max-steps",
                "1000",
            ],
        )
        .exit(1)
        .needle("chattering"),
        case(
            "full stop, rk45, delta 1e-5, rtol 1e-3 (chatters)",
            &[
                "simulate",
                "--scenario",
                "full-stop",
                "--solver",
                "rk45",
                "--delta",
                "1e-5",
                "--rtol",
                "1e-3",
            ],
        )
        .exit(1)
        .needle("chattering"),
        case(
            "full stop, rk45, delta 1e-5 (stiff)",
            &[
                "simulate",
                "--scenario",
                "full-stop",
                "--solver",
                "rk45",
                "--delta",
                "1e-5",
            ],
        )
        .exit(1)
        .needle("--solver rodas"),
        case(
            "full stop, rk45, delta 1e-12",
            &[
                "simulate",
                "--scenario",
                "full-stop",
                "--solver",
                "rk45",
                "--delta",
                "1e-12",
            ],
        )
        .exit(1),
        case(
            "full stop, 3 cycles, --max-events 2",
            &[
                "simulate",
                "--scenario",
                "full-stop",
                "--solver",
                "rk45",
                "--cycles",
                "3",
                "--max-events",
                "2",
            ],
        )
        .exit(1)
        .needle("--max-events"),
        case(
            "delta-study with a failing delta",
            &[
                "delta-study",
                "--scenario",
                "full-stop",
                "--solvers",
                "rk45",
                "--deltas",
                "1e-2,1e-9",
            ],
        )
        .exit(1)
        .needle("1 of 2 delta-study points failed")
        .check(|_, o| {
            let out = String::from_utf8_lossy(&o.stdout);
            if out.contains("1e-2") && out.contains("failed") {
                Ok(())
            } else {
                Err(format!("table: {out}"))
            }
        }),
    ];
    if cfg!(feature = "sundials") {
        // The reference (CVODE) succeeds; every RK45 point chatters.
        cases.push(
            case(
                "study whose points chatter",
                &[
                    "study",
                    "--scenario",
                    "full-stop",
                    "--delta",
                    "1e-5",
                    "--solvers",
                    "rk45",
                    "--reference-solver",
                    solver(),
                    "--rtol-from",
                    "1e-3",
                    "--rtol-to",
                    "1e-4",
                    "--repeats",
                    "1",
                    "--csv",
                    "st.csv",
                ],
            )
            .exit(1)
            .needle("2 of 2 study points failed")
            .check(|dir, _| {
                // Written anyway: the header and both points, marked failed.
                let text = fs::read_to_string(dir.join("st.csv")).map_err(|e| e.to_string())?;
                let rows = text.lines().filter(|l| l.contains("chattering")).count();
                if rows == 2 {
                    Ok(())
                } else {
                    Err(format!("st.csv: {text}"))
                }
            }),
        );
    }
    for s in solvers() {
        for tol in ["1e-300", "5e-324", "1e-30"] {
            // CVODE meets a vanishing absolute tolerance by the relative one alone, now that
            // no book in its error test sits at exactly 0 until a kink (the quadratures of
            // max(±i, 0) are out of it: sim::quadrature_control); but not the denormal 5e-324.
            let ends = if s == "cvode" && tol != "5e-324" {
                0
            } else {
                1
            };
            cases.push(
                case(
                    format!("{s}: --atol {tol}"),
                    &["simulate", "--solver", s, "--atol", tol],
                )
                .exit(ends),
            );
        }
        for tol in ["5e-324", "1e-300", "1e-20"] {
            cases.push(
                case(
                    format!("{s}: --rtol {tol}"),
                    &["simulate", "--solver", s, "--rtol", tol],
                )
                .exit(1),
            );
        }
    }
    if cfg!(feature = "sundials") {
        for d in ["1e-5", "1e-9"] {
            cases.push(case(
                format!("full stop, cvode, delta {d}"),
                &[
                    "simulate",
                    "--scenario",
                    "full-stop",
                    "--solver",
                    "cvode",
                    "--delta",
                    d,
                ],
            ));
        }
        // A nearly discontinuous brake holds CVODE to tiny steps: at a loose tolerance
        // (~1e-6 s), or at delta 1e-12 (~4e-12 s). At the loose tolerance, with the brake's
        // energy in the error test, the steps zigzag across the band's edge and the chattering
        // test fires first: either diagnosis ends the run.
        for (d, rtol) in [("1e-9", "1e-3"), ("1e-12", "1e-3")] {
            cases.push(
                case(
                    format!("full stop, cvode, delta {d}, rtol {rtol}"),
                    &[
                        "simulate",
                        "--scenario",
                        "full-stop",
                        "--solver",
                        "cvode",
                        "--delta",
                        d,
                        "--rtol",
                        rtol,
                    ],
                )
                .exit(1)
                .check(|_, o| {
                    let err = &o.stderr;
                    if err.contains("collapsed") || err.contains("chattering") {
                        Ok(())
                    } else {
                        Err(format!(
                            "stderr names neither a collapse nor chattering: {err}"
                        ))
                    }
                }),
            );
        }
        cases.push(
            case(
                "full stop, cvode, delta 1e-12, rtol 1e-8",
                &[
                    "simulate",
                    "--scenario",
                    "full-stop",
                    "--solver",
                    "cvode",
                    "--delta",
                    "1e-12",
                    "--rtol",
                    "1e-8",
                ],
            )
            .exit(1)
            .needle("collapsed"),
        );
    }
    verify_all(cases);
}

/// Requests that exhausted memory, and files that are not scenario files.
#[test]
fn size_checks_come_before_work() {
    let mut cases = Vec::new();
    for dt in ["1e-6", "1e-12", "5e-324", "1e-5"] {
        cases.push(
            case(
                format!("--output-step {dt}"),
                &["simulate", "--solver", "rk45", "--output-step", dt],
            )
            .exit(2)
            .needle("--max-rows"),
        );
    }
    cases.extend([
        case(
            "study --output-step 1e-6",
            &["study", "--output-step", "1e-6"],
        )
        .exit(2)
        .needle("rows"),
        case(
            "compare --output-step 1e-5",
            &[
                "compare",
                "--scenario",
                "seed",
                "--scenario",
                "full-stop",
                "--output-step",
                "1e-5",
            ],
        )
        .exit(2)
        .needle("rows"),
        case("--max-rows 100", &["simulate", "--max-rows", "100"])
            .exit(2)
            .needle("rows"),
        case(
            "--output-step 2e-4 within the limit",
            &[
                "simulate",
                "--solver",
                "rk45",
                "--output-step",
                "2e-4",
                "--csv",
                "big.csv",
            ],
        )
        .check(|dir, _| {
            let rows = fs::read_to_string(dir.join("big.csv"))
                .map_err(|e| e.to_string())?
                .lines()
                .count();
            if rows > 310_000 {
                Ok(())
            } else {
                Err(format!("{rows} rows"))
            }
        }),
        case(
            "--output-step 1e308",
            &["simulate", "--output-step", "1e308"],
        ),
        case(
            "profile ending at t = 1e9",
            &["simulate", "--scenario", "long.toml"],
        )
        .file("long.toml", "[profile]\npoints = [[0,0],[1e9,0]]\n")
        .exit(2)
        .needle("rows"),
        case(
            "profile ending at t = 1e9, output step 1e7",
            &[
                "simulate",
                "--scenario",
                "long.toml",
                "--output-step",
                "1e7",
            ],
        )
        .file("long.toml", "[profile]\npoints = [[0,0],[1e9,0]]\n"),
        case(
            "profile ending at t = 1e10",
            &["simulate", "--scenario", "long.toml"],
        )
        .file("long.toml", "[profile]\npoints = [[0,0],[1e10,0]]\n")
        .exit(2)
        .needle("1e9"),
        case(
            "profile time 1e308",
            &["simulate", "--scenario", "long.toml"],
        )
        .file("long.toml", "[profile]\npoints = [[0,0],[1e308,0]]\n")
        .exit(2),
        case(
            "--cycles 1000000000",
            &["simulate", "--cycles", "1000000000"],
        )
        .exit(2)
        .needle("--cycles"),
        case(
            "--cycles 1000000 (too many breakpoints)",
            &["simulate", "--cycles", "1000000"],
        )
        .exit(2)
        .needle("breakpoints"),
        case(
            "--cycles 99999999999",
            &["simulate", "--cycles", "99999999999"],
        )
        .exit(2)
        .needle("at most 1000000"),
        case(
            "cycles = 4294967295 in a file",
            &["simulate", "--scenario", "c.toml"],
        )
        .file(
            "c.toml",
            "cycles = 4294967295\n[profile]\npoints = [[0,0],[1,10],[2,0]]\n",
        )
        .exit(2)
        .needle("cycles"),
        case(
            "cycles = 9223372036854775807",
            &["simulate", "--scenario", "c.toml"],
        )
        .file("c.toml", "cycles = 9223372036854775807\n")
        .exit(2)
        .needle("cycles"),
        case(
            "cycles = 9223372036854775808 (TOML overflow)",
            &["simulate", "--scenario", "c.toml"],
        )
        .file("c.toml", "cycles = 9223372036854775808\n")
        .exit(2),
        case(
            "cycles = -9223372036854775808",
            &["simulate", "--scenario", "c.toml"],
        )
        .file("c.toml", "cycles = -9223372036854775808\n")
        .exit(2)
        .needle("cycles"),
        case(
            "--max-steps 18446744073709551615",
            &["simulate", "--max-steps", "18446744073709551615"],
        )
        .exit(2)
        .needle("at most"),
        case("--max-steps 1e6", &["simulate", "--max-steps", "1e6"])
            .exit(2)
            .needle("whole number"),
        case(
            "--max-rows 99999999999",
            &["simulate", "--max-rows", "99999999999"],
        )
        .exit(2)
        .needle("at most"),
        case("--max-rows 0", &["simulate", "--max-rows", "0"])
            .exit(2)
            .needle(">= 1"),
        case("--max-events 0", &["simulate", "--max-events", "0"])
            .exit(2)
            .needle(">= 1"),
        case(
            "--repeats 99999999999",
            &["study", "--repeats", "99999999999"],
        )
        .exit(2)
        .needle("--repeats"),
        case(
            "--scenario /dev/zero",
            &["simulate", "--scenario", "/dev/zero"],
        )
        .exit(2)
        .needle("regular file"),
        case(
            "--scenario /dev/null",
            &["simulate", "--scenario", "/dev/null"],
        )
        .exit(2)
        .needle("regular file"),
        case(
            "a FIFO as the scenario",
            &["simulate", "--scenario", "./fifo"],
        )
        .with(Setup::Fifo("fifo"))
        .exit(2)
        .needle("regular file"),
        case(
            "a directory as the scenario",
            &["simulate", "--scenario", "./dir"],
        )
        .with(Setup::Dir("dir"))
        .exit(2)
        .needle("directory"),
        case(
            "a symlink to a directory as the scenario",
            &["simulate", "--scenario", "./link"],
        )
        .with(Setup::Dir("dir"))
        .with(Setup::Symlink("link", "dir"))
        .exit(2)
        .needle("directory"),
        case(
            "a dangling symlink as the scenario",
            &["simulate", "--scenario", "./link"],
        )
        .with(Setup::Symlink("link", "nowhere.toml"))
        .exit(2)
        .needle("No such file"),
        case(
            "a symlink loop as the scenario",
            &["simulate", "--scenario", "a.toml"],
        )
        .with(Setup::Symlink("a.toml", "b.toml"))
        .with(Setup::Symlink("b.toml", "a.toml"))
        .exit(2),
        case(
            "an unreadable scenario (readable as root)",
            &["simulate", "--scenario", "s.toml"],
        )
        .file("s.toml", "cycles = 1\n")
        .with(Setup::Mode("s.toml", 0o000))
        .ends(End::Either(0, 2)),
        case("a 17 MiB scenario", &["simulate", "--scenario", "big.toml"])
            .file("big.toml", vec![b'#'; 17 << 20])
            .exit(2)
            .needle("16 MiB"),
        case("a 15 MiB comment", &["simulate", "--scenario", "big.toml"]).file(
            "big.toml",
            [b"# ".as_slice(), &vec![b'x'; 15 << 20], b"\n"].concat(),
        ),
        case("2 million values", &["simulate", "--scenario", "flat.toml"])
            .file("flat.toml", format!("x = [{}]\n", "0,".repeat(2_000_000)))
            .exit(2)
            .needle("values"),
        case(
            "1.2 million profile points",
            &["simulate", "--scenario", "p.toml"],
        )
        .file(
            "p.toml",
            format!(
                "[profile]\npoints = [{}]\n",
                (0..1_200_000)
                    .map(|k| format!("[{k},0]"))
                    .collect::<Vec<_>>()
                    .join(",")
            ),
        )
        .exit(2),
        case(
            "200 000 profile points",
            &[
                "simulate",
                "--scenario",
                "p.toml",
                "--solver",
                "rk45",
                "--output-step",
                "1000",
            ],
        )
        .file(
            "p.toml",
            format!(
                "[profile]\npoints = [{}]\n",
                (0..200_000)
                    .map(|k| format!("[{k},{}]", (k % 7) as f64 - 3.0))
                    .collect::<Vec<_>>()
                    .join(",")
            ),
        )
        .exit(1)
        .needle("steps"),
    ]);
    verify_all(cases);
}

/// Outputs are written atomically, never over an input or each other; partial results are
/// named as such.
#[test]
fn outputs_never_destroy_a_file() {
    let old = b"the user's old file\n".to_vec();
    let mut cases = vec![
        case(
            "study whose reference fails, over existing r.csv and r.svg",
            &[
                "study",
                "--scenario",
                "full-stop",
                "--delta",
                "1e-9",
                "--solvers",
                "rk45",
                "--reference-solver",
                "rk45",
                "--rtol-to",
                "1e-4",
                "--csv",
                "r.csv",
                "--plot",
                "r.svg",
            ],
        )
        .file("r.csv", old.clone())
        .file("r.svg", old.clone())
        .exit(1),
        case(
            "compare --plot c.svg with a failing scenario",
            &[
                "compare",
                "--scenario",
                "seed",
                "--scenario",
                "full-stop",
                "--solver",
                "rk45",
                "--max-steps",
                "100",
                "--plot",
                "c.svg",
            ],
        )
        .file("c.svg", old.clone())
        .exit(1),
        case(
            "--csv equal to the scenario",
            &["simulate", "--scenario", "s.toml", "--csv", "s.toml"],
        )
        .file("s.toml", "cycles = 1\n")
        .exit(2)
        .needle("scenario file"),
        case(
            "--plot equal to the scenario through ./",
            &["simulate", "--scenario", "s.toml", "--plot", "./s.toml"],
        )
        .file("s.toml", "cycles = 1\n")
        .exit(2)
        .needle("scenario file"),
        case(
            "--csv a symlink to the scenario",
            &["simulate", "--scenario", "s.toml", "--csv", "link.csv"],
        )
        .file("s.toml", "cycles = 1\n")
        .with(Setup::Symlink("link.csv", "s.toml"))
        .exit(2)
        .needle("scenario file"),
        case(
            "--csv x --plot x",
            &["simulate", "--csv", "x", "--plot", "x"],
        )
        .file("x", old.clone())
        .exit(2)
        .needle("same file"),
        case(
            "--plot is --csv's partial name",
            &["simulate", "--csv", "r.csv", "--plot", "r.partial.csv"],
        )
        .exit(2)
        .needle("partial"),
        case(
            "compare --plot equal to a scenario",
            &[
                "compare",
                "--scenario",
                "seed",
                "--scenario",
                "s.toml",
                "--plot",
                "s.toml",
            ],
        )
        .file("s.toml", "cycles = 1\n")
        .exit(2)
        .needle("scenario file"),
        case(
            "a partial trajectory beside an existing p.csv",
            &[
                "simulate",
                "--max-steps",
                "20",
                "--csv",
                "p.csv",
                "--plot",
                "p.svg",
            ],
        )
        .file("p.csv", old.clone())
        .file("p.svg", old.clone())
        .exit(1)
        .needle("p.partial.csv")
        .check(|dir, _| {
            let kind = last_csv_row_kind(&dir.join("p.partial.csv"))?;
            let svg = fs::read_to_string(dir.join("p.partial.svg")).map_err(|e| e.to_string())?;
            if kind == "failure" && svg.starts_with("<svg") {
                Ok(())
            } else {
                Err(format!("last row {kind:?}"))
            }
        }),
        case(
            "a successful run replaces the user's file",
            &["simulate", "--csv", "out.csv"],
        )
        .file("out.csv", old.clone())
        .may_change("out.csv")
        .check(|dir, _| {
            let kind = last_csv_row_kind(&dir.join("out.csv"))?;
            if kind == "end" {
                Ok(())
            } else {
                Err(format!("last row {kind:?}"))
            }
        }),
        case(
            "--csv through a symlink: the target is replaced, the link kept",
            &["simulate", "--csv", "link.csv"],
        )
        .file("data.csv", old.clone())
        .with(Setup::Symlink("link.csv", "data.csv"))
        .may_change("data.csv")
        .check(|dir, _| {
            let link = fs::symlink_metadata(dir.join("link.csv")).map_err(|e| e.to_string())?;
            let kind = last_csv_row_kind(&dir.join("data.csv"))?;
            if link.file_type().is_symlink() && kind == "end" {
                Ok(())
            } else {
                Err("link or target wrong".into())
            }
        }),
        case(
            "--csv a dangling symlink",
            &["simulate", "--csv", "link.csv"],
        )
        .with(Setup::Symlink("link.csv", "made.csv"))
        .check(|dir, _| last_csv_row_kind(&dir.join("made.csv")).map(|_| ())),
        case("--csv a symlink loop", &["simulate", "--csv", "a.csv"])
            .with(Setup::Symlink("a.csv", "b.csv"))
            .with(Setup::Symlink("b.csv", "a.csv"))
            .exit(2)
            .needle("symbolic links"),
        case(
            "--plot and --csv through two links to one file",
            &["simulate", "--csv", "a", "--plot", "b"],
        )
        .file("t", old.clone())
        .with(Setup::Symlink("a", "t"))
        .with(Setup::Symlink("b", "t"))
        .exit(2)
        .needle("same file"),
        case(
            "--csv into a nonexistent directory",
            &["simulate", "--csv", "no/such/x.csv"],
        )
        .exit(2)
        .needle("does not exist"),
        case("--csv a directory", &["simulate", "--csv", "dir"])
            .with(Setup::Dir("dir"))
            .exit(2)
            .needle("directory"),
        case("--plot ending in a slash", &["simulate", "--plot", "new/"]).exit(2),
        case("--csv an empty path", &["simulate", "--csv", ""])
            .exit(2)
            .needle("--csv"),
        case("--csv under a file", &["simulate", "--csv", "s.toml/x.csv"])
            .file("s.toml", "cycles = 1\n")
            .exit(2)
            .needle("not a directory"),
        case(
            "--csv /dev/null",
            &["simulate", "--csv", "/dev/null", "--plot", "/dev/null"],
        )
        .exit(2)
        .needle("same file"),
        case("--csv /dev/null alone", &["simulate", "--csv", "/dev/null"]),
        case("--csv /dev/full", &["simulate", "--csv", "/dev/full"])
            .exit(1)
            .needle("No space"),
    ];
    cases.push(
        case("--csv a FIFO nobody reads", &["simulate", "--csv", "fifo"])
            .with(Setup::Fifo("fifo"))
            .exit(1)
            .needle("nobody reads"),
    );
    cases.push(
        case(
            "--csv /dev/stdout (a pipe)",
            &["simulate", "--csv", "/dev/stdout"],
        )
        .check(|_, o| {
            let out = String::from_utf8_lossy(&o.stdout);
            if out.starts_with("# evsim") && out.contains("\nt [s],") && out.contains("top speed") {
                Ok(())
            } else {
                Err(format!("stdout: {}", &out[..out.len().min(200)]))
            }
        }),
    );
    if cfg!(feature = "sundials") {
        // The reference (CVODE) succeeds, the RK45 points fail.
        cases.push(
            case(
                "study with failed points writes the rest",
                &[
                    "study",
                    "--scenario",
                    "full-stop",
                    "--solvers",
                    "rk45",
                    "--reference-solver",
                    solver(),
                    "--delta",
                    "1e-5",
                    "--rtol-from",
                    "1e-3",
                    "--rtol-to",
                    "1e-4",
                    "--repeats",
                    "1",
                    "--csv",
                    "r.csv",
                    "--plot",
                    "r.svg",
                ],
            )
            .file("r.csv", old.clone())
            .may_change("r.csv")
            .may_change("r.svg")
            .exit(1)
            .needle("points failed"),
        );
    }
    // Signals during the run and during the write of a large CSV: the old file stays, or the
    // new one is complete.
    for (sig, ms) in [
        ("TERM", 30),
        ("TERM", 120),
        ("INT", 250),
        ("TERM", 400),
        ("INT", 700),
        ("TERM", 1000),
        ("INT", 1500),
    ] {
        cases.push(
            case(
                format!("SIG{sig} after {ms} ms while writing a large CSV"),
                &[
                    "simulate",
                    "--solver",
                    "rk45",
                    "--output-step",
                    "2e-4",
                    "--csv",
                    "big.csv",
                ],
            )
            .file("big.csv", old.clone())
            .may_change("big.csv")
            .signal(sig, Duration::from_millis(ms))
            .check(|dir, o| {
                let bytes = fs::read(dir.join("big.csv")).map_err(|e| e.to_string())?;
                if o.code.is_none() && bytes == b"the user's old file\n" {
                    return Ok(());
                }
                let kind = last_csv_row_kind(&dir.join("big.csv"))?;
                if kind == "end" {
                    Ok(())
                } else {
                    Err(format!("big.csv truncated: last row {kind:?}"))
                }
            }),
        );
    }
    cases.push(
        case(
            "SIGTERM during a long study",
            &[
                "study",
                "--solvers",
                "rk45",
                "--repeats",
                "1000",
                "--csv",
                "r.csv",
                "--plot",
                "r.svg",
            ],
        )
        .file("r.csv", old.clone())
        .file("r.svg", old.clone())
        .signal("TERM", Duration::from_millis(300)),
    );
    verify_all(cases);
}

#[test]
fn a_hard_link_to_the_scenario_is_the_scenario() {
    let dir = tempfile::tempdir().unwrap();
    fs::write(dir.path().join("s.toml"), "cycles = 1\n").unwrap();
    fs::hard_link(dir.path().join("s.toml"), dir.path().join("hard.csv")).unwrap();
    let c = case(
        "--csv a hard link to the scenario",
        &["simulate", "--scenario", "s.toml", "--csv", "hard.csv"],
    )
    .exit(2);
    let o = run(&c, dir.path());
    assert_eq!(o.code, Some(2), "{}", o.stderr);
    assert!(o.stderr.contains("scenario file"), "{}", o.stderr);
    assert_eq!(
        fs::read_to_string(dir.path().join("s.toml")).unwrap(),
        "cycles = 1\n"
    );
}

/// Stdout that closes or fills up.
#[test]
fn stdout_failures_never_panic() {
    let mut cases = Vec::new();
    let commands: Vec<Vec<&str>> = vec![
        vec!["compare", "--scenario", "seed", "--scenario", "full-stop"],
        vec![
            "compare",
            "--scenario",
            "seed",
            "--scenario",
            "full-stop",
            "--json",
        ],
        vec!["simulate", "--json"],
        vec!["simulate"],
        vec!["events", "--json"],
        vec!["events"],
        vec!["scenario", "show"],
        vec!["scenario", "list"],
        vec![
            "study",
            "--solvers",
            "rk45",
            "--repeats",
            "1",
            "--rtol-to",
            "1e-4",
        ],
        vec!["delta-study", "--solvers", "rk45", "--deltas", "1e-2"],
        vec!["--help"],
    ];
    for args in &commands {
        cases.push(case(format!("{} | head -1", args.join(" ")), args).stdout(Stdout::HeadOne));
        if args[0] != "--help" {
            cases.push(
                case(format!("{} > /dev/full", args.join(" ")), args)
                    .stdout(Stdout::Full)
                    .exit(1)
                    .needle("stdout"),
            );
        }
    }
    // A solver failure with a closed pipe still says so.
    cases.push(
        case(
            "a failing run | head -1",
            &["simulate", "--max-steps", "20"],
        )
        .stdout(Stdout::HeadOne)
        .exit(1)
        .needle("steps"),
    );
    // stderr full: nothing can be said, but the exit code holds and nothing panics.
    let mut c = case(
        "bad input with stderr on /dev/full",
        &["simulate", "--rtol", "2"],
    )
    .exit(2);
    c.stderr_full = true;
    cases.push(c);
    let mut c = case(
        "solver failure with stderr on /dev/full",
        &["simulate", "--max-steps", "20"],
    )
    .exit(1);
    c.stderr_full = true;
    cases.push(c);
    verify_all(cases);
}

/// Valid-looking profiles and parameters that ended in a cryptic solver failure.
#[test]
fn profile_and_parameter_hygiene() {
    let mut cases = Vec::new();
    for s in solvers() {
        let sim = |file: &'static str| -> Vec<String> {
            ["simulate", "--solver", s, "--scenario", file]
                .iter()
                .map(|x| x.to_string())
                .collect()
        };
        let mk = |what: &str, text: &str| {
            let mut c = case(format!("{s}: {what}"), &[]).file("c.toml", scenario(text));
            c.args = sim("c.toml");
            c
        };
        cases.extend([
            mk(
                "breakpoints a hair apart",
                "[profile]\npoints = [[0,0],[1,0],[1.0000000000000002,10],[5,10]]\n",
            )
            .exit(2)
            .needle("points 1 and 2"),
            mk(
                "breakpoints 1e-11 apart (above the tolerance)",
                "[profile]\npoints = [[0,0],[1,0],[1.00000000001,10],[5,10]]\n",
            ),
            mk(
                "breakpoints a subnormal apart",
                "[profile]\npoints = [[0,0],[5e-324,1],[1,0]]\n",
            )
            .exit(2)
            .needle("apart"),
            mk("t_end = 2.0000000000000004", "t_end = 2.0000000000000004\n")
                .exit(2)
                .needle("t_end"),
            mk("t_end = 1e-300", "t_end = 1e-300\n")
                .exit(2)
                .needle("t_end"),
            mk("t_end = 5e-324", "t_end = 5e-324\n")
                .exit(2)
                .needle("t_end"),
            mk("t_end = 0", "t_end = 0.0\n").exit(2).needle("t_end"),
            mk("t_end = -0.0", "t_end = -0.0\n").exit(2).needle("t_end"),
            mk("t_end = 1e308", "t_end = 1e308\n")
                .exit(2)
                .needle("t_end"),
            mk("t_end inside a segment", "t_end = 33.3\n"),
            mk(
                "t_end just before a breakpoint",
                "t_end = 11.999999999999998\n",
            ),
            mk(
                "noisy point [2, -1e-14]",
                "[profile]\npoints = [[0,0],[1,10],[2,-1e-14],[3,0]]\n",
            )
            .check(|_, o| {
                // The tiny negative angle is a brake segment: the summary counts its
                // breakpoints, and no sliver of a segment is added.
                let out = String::from_utf8_lossy(&o.stdout);
                if out.contains("4 breakpoints, 0 zero crossings") {
                    Ok(())
                } else {
                    Err(out.into_owned())
                }
            }),
            mk(
                "[[0,10],[2,-1e-14]]",
                "[profile]\npoints = [[0,10],[2,-1e-14]]\n",
            ),
            mk(
                "[[0,10],[1,-1e-300],[2,0]]",
                "[profile]\npoints = [[0,10],[1,-1e-300],[2,0]]\n",
            ),
            mk(
                "[[0,-1e-300],[1,10]]",
                "[profile]\npoints = [[0,-1e-300],[1,10]]\n",
            ),
            mk(
                "subnormal angles",
                "[profile]\npoints = [[0,0],[1,5e-324],[2,-5e-324],[3,0]]\n",
            ),
            mk(
                "a profile at t = 1e9",
                "[profile]\npoints = [[999999990,0],[999999995,45],[1e9,-45]]\n",
            ),
            mk("capacity_ah = 1e308", "[parameters]\ncapacity_ah = 1e308\n")
                .exit(2)
                .needle("capacity_ah"),
            mk(
                "capacity_ah = 1.7976931348623157e308",
                "[parameters]\ncapacity_ah = 1.7976931348623157e308\n",
            )
            .exit(2)
            .needle("capacity_ah"),
            mk(
                "capacity_ah = 1e152 (energy overflows)",
                "[parameters]\ncapacity_ah = 1e152\n",
            )
            .exit(2)
            .needle("energy"),
            mk(
                "capacity_ah = 5e-324",
                "[parameters]\ncapacity_ah = 5e-324\n",
            )
            .exit(2)
            .needle("capacity"),
            mk("mass = 5e-324", "[parameters]\nmass = 5e-324\n")
                .exit(2)
                .needle("mass"),
            mk(
                "tire_radius = 1e-320",
                "[parameters]\ntire_radius = 1e-320\n",
            )
            .exit(2)
            .needle("tire_radius"),
            mk("delta = 5e-324", "[parameters]\ndelta = 5e-324\n")
                .exit(2)
                .needle("delta"),
            mk(
                "brake_torque = 1e308",
                "[parameters]\nbrake_torque = 1e308\n",
            )
            .exit(2)
            .needle("brake"),
            mk(
                "nominal_voltage = 1e-310",
                "[parameters]\nnominal_voltage = 1e-310\n",
            )
            .exit(2)
            .needle("nominal_voltage"),
            mk("ratio_min = 1e-320", "[parameters]\nratio_min = 1e-320\n")
                .exit(2)
                .needle("ratio_min"),
            mk("mass = 1e-300", "[parameters]\nmass = 1e-300\n")
                .ends(End::Either(0, 1))
                .check(|_, o| {
                    let out = String::from_utf8_lossy(&o.stdout);
                    match out.lines().find(|l| l.chars().count() > 200) {
                        None => Ok(()),
                        Some(l) => Err(format!("long line: {l}")),
                    }
                }),
            mk("mass = 1e308", "[parameters]\nmass = 1e308\n").ends(End::Either(0, 1)),
            mk("ratio_max = 1e308", "[parameters]\nratio_max = 1e308\n").ends(End::Either(0, 1)),
        ]);
    }
    cases.push(
        case("scenario show prints short numbers", &["scenario", "show", "c.toml"])
            .file("c.toml", "t_end = 1.5e-5\n[parameters]\nmass = 1e-200\ndelta = 5e-7\n[profile]\npoints = [[0,0],[1e-5,1e-30],[2e-5,0]]\n")
            .check(|_, o| {
                let out = String::from_utf8_lossy(&o.stdout);
                // Each key's value, without the comment `show` adds after it.
                let long = out
                    .lines()
                    .filter(|l| !l.starts_with("points"))
                    .map(|l| l.split(" # ").next().unwrap_or(l).trim_end())
                    .find(|l| l.len() > 60);
                if let Some(l) = long {
                    return Err(format!("long line {l}"));
                }
                for needle in ["mass = 1e-200", "delta = 5e-7", "[1e-5, 1e-30]", "t_end = 1.5e-5"] {
                    if !out.contains(needle) {
                        return Err(format!("no {needle:?} in {out}"));
                    }
                }
                Ok(())
            }),
    );
    verify_all(cases);
}

/// NaN and infinity in every spelling TOML and the command line accept, and other numbers
/// that are not numbers.
#[test]
fn nan_and_infinity_in_every_spelling() {
    let mut cases = Vec::new();
    for v in ["nan", "+nan", "-nan", "inf", "+inf", "-inf"] {
        for (key, text) in [
            ("mass", format!("[parameters]\nmass = {v}\n")),
            ("delta", format!("[parameters]\ndelta = {v}\n")),
            ("t_end", format!("t_end = {v}\n")),
            ("time", format!("[profile]\npoints = [[0,0],[{v},0]]\n")),
            ("angle", format!("[profile]\npoints = [[0,0],[1,{v}]]\n")),
        ] {
            cases.push(
                case(
                    format!("TOML {key} = {v}"),
                    &["simulate", "--solver", "rk45", "--scenario", "c.toml"],
                )
                .file("c.toml", text)
                .exit(2),
            );
        }
    }
    for v in ["1e400", "-1e400", "1e-400"] {
        cases.push(
            case(
                format!("TOML mass = {v}"),
                &["simulate", "--scenario", "c.toml"],
            )
            .file("c.toml", format!("[parameters]\nmass = {v}\n"))
            .exit(2),
        );
    }
    let spellings = [
        "NaN",
        "nan",
        "-NaN",
        "+nan",
        "inf",
        "+inf",
        "-inf",
        "infinity",
        "-Infinity",
        "INF",
        "1e400",
        "-1e400",
        "0x10",
        "",
        " ",
        "1,5",
        "1e",
        "--",
        "٣",
    ];
    for flag in ["--rtol", "--atol", "--delta", "--output-step"] {
        for v in spellings {
            cases.push(
                case(format!("{flag} {v:?}"), &["simulate", flag, v])
                    .exit(2)
                    .needle(flag),
            );
        }
    }
    for v in ["nan", "inf", "-1", "0", "1e400", "1e-2,nan"] {
        cases.push(
            case(format!("--deltas {v}"), &["delta-study", "--deltas", v])
                .exit(2)
                .needle("--deltas"),
        );
    }
    for v in ["nan", "inf", "0", "1"] {
        cases.push(
            case(format!("--rtol-from {v}"), &["study", "--rtol-from", v])
                .exit(2)
                .needle("--rtol-from"),
        );
    }
    cases.extend([
        case(
            "--rtol 1e-400 (underflows to 0)",
            &["simulate", "--rtol", "1e-400"],
        )
        .exit(2)
        .needle("--rtol"),
        case("--delta 1e-400", &["simulate", "--delta", "1e-400"])
            .exit(2)
            .needle("--delta"),
        case(
            "--delta 5e-324 (subnormal)",
            &["simulate", "--delta", "5e-324"],
        )
        .exit(2)
        .needle("delta"),
        case("--delta 1e308", &["simulate", "--delta", "1e308"]),
        case("--cycles nan", &["simulate", "--cycles", "nan"])
            .exit(2)
            .needle("--cycles"),
        case("--cycles 1.0", &["simulate", "--cycles", "1.0"])
            .exit(2)
            .needle("whole number"),
        case("--cycles -0", &["simulate", "--cycles", "-0"])
            .exit(2)
            .needle("--cycles"),
        case("--max-steps -1", &["simulate", "--max-steps", "-1"])
            .exit(2)
            .needle("--max-steps"),
    ]);
    verify_all(cases);
}

/// Odd files: empty, not UTF-8, duplicate keys, deep nesting, huge lines, names with
/// control characters.
#[test]
fn odd_scenario_files() {
    let long_line = format!("name = \"{}\n", "x".repeat(15_000_000));
    let cases = vec![
        case("an empty file", &["simulate", "--scenario", "e.toml"]).file("e.toml", ""),
        case("whitespace only", &["simulate", "--scenario", "e.toml"])
            .file("e.toml", " \n\t\n\r\n"),
        case("comments only", &["simulate", "--scenario", "e.toml"])
            .file("e.toml", "# nothing\n# here\n"),
        case("a byte-order mark", &["simulate", "--scenario", "e.toml"])
            .file("e.toml", "\u{feff}cycles = 1\n")
            .ends(End::Either(0, 2)),
        case("not UTF-8", &["simulate", "--scenario", "e.toml"])
            .file("e.toml", b"name = \"\xff\xfe\"\n".to_vec())
            .exit(2)
            .needle("UTF-8"),
        case("a NUL byte", &["simulate", "--scenario", "e.toml"])
            .file("e.toml", b"cycles = 1\0\n".to_vec())
            .exit(2),
        case("duplicate key", &["simulate", "--scenario", "d.toml"])
            .file("d.toml", "[parameters]\nmass = 1.0\nmass = 2.0\n")
            .exit(2)
            .needle("duplicate"),
        case("duplicate table", &["simulate", "--scenario", "d.toml"])
            .file(
                "d.toml",
                "[parameters]\nmass = 1.0\n[parameters]\ndelta = 2.0\n",
            )
            .exit(2),
        case("duplicate name", &["simulate", "--scenario", "d.toml"])
            .file("d.toml", "name = \"a\"\nname = \"b\"\n")
            .exit(2),
        case(
            "100 000 nested arrays",
            &["simulate", "--scenario", "n.toml"],
        )
        .file(
            "n.toml",
            format!("x = {}{}\n", "[".repeat(100_000), "]".repeat(100_000)),
        )
        .exit(2),
        case(
            "100 000 nested inline tables",
            &["simulate", "--scenario", "n.toml"],
        )
        .file(
            "n.toml",
            format!("x = {}1{}\n", "{a=".repeat(100_000), "}".repeat(100_000)),
        )
        .exit(2),
        case(
            "nested profile points",
            &["simulate", "--scenario", "n.toml"],
        )
        .file("n.toml", "[profile]\npoints = [[[0,0]],[1,0]]\n")
        .exit(2),
        case("a 15 MB line", &["simulate", "--scenario", "l.toml"])
            .file("l.toml", long_line)
            .exit(2)
            .needle("TOML"),
        case("a 5 MB unknown key", &["simulate", "--scenario", "l.toml"])
            .file("l.toml", format!("{} = 1\n", "k".repeat(5_000_000)))
            .exit(2),
        case("a 5 MB bad value", &["simulate", "--scenario", "l.toml"])
            .file(
                "l.toml",
                format!("cutoff = \"{}\"\n", "z".repeat(5_000_000)),
            )
            .exit(2),
        case(
            "a name with control characters",
            &[
                "simulate",
                "--scenario",
                "n.toml",
                "--plot",
                "n.svg",
                "--csv",
                "n.csv",
            ],
        )
        .file(
            "n.toml",
            "name = \"bell\\u0007 esc\\u001b[31m red\\nnewline\\r\\u202e\"\n",
        )
        .check(|dir, o| {
            let out = String::from_utf8_lossy(&o.stdout);
            if out.chars().any(|c| c.is_control() && c != '\n') {
                return Err(format!("control characters on stdout: {out:?}"));
            }
            let svg = fs::read_to_string(dir.join("n.svg")).map_err(|e| e.to_string())?;
            if svg.contains('\u{7}') || svg.contains('\u{1b}') || svg.contains('\u{202e}') {
                return Err("control characters in the SVG".into());
            }
            Ok(())
        }),
        case(
            "a name of 10 000 characters",
            &["simulate", "--scenario", "n.toml"],
        )
        .file("n.toml", format!("name = \"{}\"\n", "é".repeat(10_000)))
        .exit(2)
        .needle("name"),
        case("a unicode name", &["simulate", "--scenario", "n.toml"])
            .file("n.toml", "name = \"Ω-テスト-🚗\"\n")
            .check(|_, o| {
                if String::from_utf8_lossy(&o.stdout).contains("'Ω-テスト-🚗'") {
                    Ok(())
                } else {
                    Err("name not shown".into())
                }
            }),
        case(
            "a file name with a newline and a bad value",
            &["simulate", "--scenario", "a\nb.toml"],
        )
        .file("a\nb.toml", "[parameters]\nmass = = -1.0\n")
        .exit(2)
        .needle("a?b.toml: TOML parse error"),
        case(
            "a file name with an escape sequence as the scenario",
            &["simulate", "--scenario", "\u{1b}[31mred"],
        )
        .exit(2)
        .needle("unknown scenario"),
        case(
            "a 100 kB scenario name on the command line",
            &["simulate", "--scenario", &"s".repeat(100_000)],
        )
        .exit(2)
        .needle("unknown scenario"),
        case(
            "a 100 kB --rtol value",
            &["simulate", "--rtol", &"9".repeat(100_000)],
        )
        .exit(2)
        .needle("invalid value"),
        case(
            "unknown key with a huge value",
            &["simulate", "--scenario", "u.toml"],
        )
        .file(
            "u.toml",
            format!("colour = \"{}\"\n", "r".repeat(1_000_000)),
        )
        .exit(2)
        .needle("colour"),
        case(
            "delta-study --delta 0.5",
            &["delta-study", "--delta", "0.5", "--deltas", "1e-2"],
        )
        .exit(2)
        .needle("--delta"),
        case(
            "study rtol range 1e-3 to 5e-4 includes both ends",
            &[
                "study",
                "--solvers",
                "rk45",
                "--repeats",
                "1",
                "--rtol-from",
                "1e-3",
                "--rtol-to",
                "5e-4",
                "--json",
            ],
        )
        .check(|_, o| {
            let v: serde_json::Value =
                serde_json::from_slice(&o.stdout).map_err(|e| e.to_string())?;
            let rtols: Vec<f64> = v["points"]
                .as_array()
                .ok_or("no points")?
                .iter()
                .filter_map(|p| p["rtol"].as_f64())
                .collect();
            if rtols == [1e-3, 5e-4] {
                Ok(())
            } else {
                Err(format!("rtols {rtols:?}"))
            }
        }),
        case(
            "study --solvers rk45,rk45",
            &["study", "--solvers", "rk45,rk45"],
        )
        .exit(2)
        .needle("twice"),
        case(
            "delta-study with 10 000 deltas",
            &[
                "delta-study",
                "--solvers",
                "rk45",
                "--deltas",
                &vec!["1e-2"; 10_000].join(","),
            ],
        )
        .exit(2)
        .needle("more than 100"),
        case("study --per-decade 21", &["study", "--per-decade", "21"])
            .exit(2)
            .needle("--per-decade"),
    ];
    verify_all(cases);
}
