//! Sweeps: each row against a plain `simulate` of the same variant, independence from the
//! thread count and the sharding, a real kill-and-resume of the binary, merges that must
//! fail, and bad specs.

/// Without the `sweep` feature the commands are there, and say so.
#[cfg(not(feature = "sweep"))]
#[test]
fn without_the_feature_sweep_and_merge_are_bad_input() {
    for args in [
        &["sweep", "spec.toml", "--out", "r.parquet"][..],
        &["merge", "a.parquet", "--out", "b.parquet"],
    ] {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_evsim"))
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains("`sweep` feature") && err.lines().count() == 1,
            "{err}"
        );
    }
}

#[cfg(feature = "sweep")]
mod with_the_feature {
    use std::io::Write as _;
    use std::path::{Path, PathBuf};
    use std::process::{Command, Output, Stdio};
    use std::time::{Duration, Instant};

    use evsim::model::Params;
    use evsim::report::Summary;
    use evsim::scenario::Scenario;
    use evsim::sim::{SimOptions, SolverKind, simulate};
    use evsim::sweep::{
        Checkpoint, InputValue, OUTPUTS, Plan, RunRow, STATS, Shard, Table, TableMeta, execute,
        merge, read_parquet, write_parquet,
    };

    fn evsim(args: &[&str]) -> Output {
        Command::new(env!("CARGO_BIN_EXE_evsim"))
            .args(args)
            .output()
            .expect("run evsim")
    }

    fn stderr(o: &Output) -> String {
        String::from_utf8_lossy(&o.stderr).into_owned()
    }

    fn plan(text: &str) -> Plan {
        Plan::parse(text, "<test>", Path::new(".")).unwrap_or_else(|e| panic!("{e}\n{text}"))
    }

    fn run_all(plan: &Plan, shard: Shard, threads: usize) -> Table {
        let rows = execute(plan, shard, threads, Vec::new(), |_| Ok(()), |_, _| {}).unwrap();
        Table {
            inputs: plan.input_columns(),
            rows,
            meta: TableMeta {
                fingerprint: plan.fingerprint(),
                total_runs: plan.total_runs(),
                shard: (shard != Shard::ALL).then_some(shard),
                spec: plan.spec().into(),
            },
        }
    }

    fn write_spec(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    /// Both backends where the build has CVODE, and an axis over the mass and the variant.
    fn mixed_spec() -> String {
        let solvers = if SolverKind::Cvode.available() {
            r#"["rk45", "cvode"]"#
        } else {
            r#"["rk45"]"#
        };
        format!(
            r#"
    scenario = "seed"
    rtol = 1e-6

    [[axis]]
    key = "solver"
    values = {solvers}

    [[axis]]
    key = "battery_voltage"
    values = ["seed", "consistent"]

    [[axis]]
    key = "parameters.mass"
    linear = {{ from = 150.0, to = 250.0, count = 5 }}
    "#
        )
    }

    #[test]
    fn every_row_is_the_summary_of_a_plain_simulation() {
        let plan = plan(&mixed_spec());
        let table = run_all(&plan, Shard::ALL, 2);
        assert_eq!(table.rows.len() as u64, plan.total_runs());
        for row in &table.rows {
            // The same variant built by hand, run with simulate's default output grid.
            let [
                InputValue::Text(solver),
                InputValue::Text(variant),
                InputValue::Float(mass),
            ] = row.inputs.as_slice()
            else {
                panic!("inputs {:?}", row.inputs);
            };
            let scenario = Scenario::seed()
                .with(|s| {
                    s.params = Params {
                        mass: *mass,
                        ..Params::default()
                    };
                    s.variants.battery_voltage = match variant.as_str() {
                        "seed" => evsim::model::BatteryVoltage::Seed,
                        _ => evsim::model::BatteryVoltage::Consistent,
                    };
                })
                .unwrap();
            let options = SimOptions::new(solver.parse().unwrap(), 1e-6);
            let sim = simulate(&scenario, &options).unwrap();
            let summary = Summary::new(&sim, None);
            let out = row.outputs.as_ref().expect("outputs");
            assert_eq!(row.status(), "ok");
            for (k, (name, _, get)) in OUTPUTS.iter().enumerate() {
                assert_eq!(
                    out.values[k].to_bits(),
                    get(&summary).to_bits(),
                    "run {} {name}",
                    row.run
                );
            }
            let entries = summary
                .events
                .iter()
                .filter(|e| e.kind == evsim::sim::EventKind::BandEntry)
                .count();
            assert_eq!(out.events[0], entries as u64);
            assert_eq!(
                row.stats,
                STATS.map(|(_, get)| get(&sim.stats)),
                "run {}",
                row.run
            );
        }
        // Product order: the last axis varies fastest.
        assert_eq!(plan.inputs(1)[2], InputValue::Float(175.0));
        assert_eq!(plan.inputs(5)[1], InputValue::Text("consistent".into()));
    }

    #[test]
    fn rows_do_not_depend_on_the_thread_count_or_the_sharding() {
        let plan = plan(&mixed_spec());
        let one = run_all(&plan, Shard::ALL, 1);
        let two = run_all(&plan, Shard::ALL, 2);
        let four = run_all(&plan, Shard::ALL, 4);
        assert!(one.same_results(&two) && one.same_results(&four));
        assert!(one.rows.iter().map(|r| r.run).eq(0..plan.total_runs()));

        let dir = tempfile::tempdir().unwrap();
        let mut paths = Vec::new();
        for i in 0..3 {
            let shard = run_all(&plan, Shard::new(i, 3).unwrap(), 2);
            assert!(shard.rows.iter().all(|r| r.run % 3 == i));
            let p = dir.path().join(format!("s{i}.parquet"));
            write_parquet(&shard, &p).unwrap();
            assert!(read_parquet(&p).unwrap().same_results(&shard));
            paths.push(p);
        }
        paths.reverse(); // the order of the shards does not matter
        let merged = merge(&paths).unwrap();
        assert!(merged.same_results(&one));
        assert_eq!(merged.meta.shard, None);
    }

    #[test]
    fn zipped_latin_hypercube_axes_stratify_each_key() {
        let plan = plan(
            r#"
    combine = "zip"
    solver = "rk45"
    rtol = 1e-5
    [[axis]]
    key = "parameters.mass"
    lhs = { from = 150.0, to = 250.0, count = 20, seed = 7 }
    [[axis]]
    key = "parameters.brake_torque"
    lhs = { from = 1e2, to = 1e3, count = 20, seed = 7, scale = "log" }
    "#,
        );
        assert_eq!(plan.total_runs(), 20);
        let strata = |k: usize, f: &dyn Fn(f64) -> f64| {
            let mut s: Vec<usize> = (0..20)
                .map(|id| match plan.inputs(id)[k] {
                    InputValue::Float(x) => (f(x) * 20.0).floor() as usize,
                    ref v => panic!("{v:?}"),
                })
                .collect();
            s.sort_unstable();
            s
        };
        let all: Vec<usize> = (0..20).collect();
        assert_eq!(strata(0, &|m| (m - 150.0) / 100.0), all);
        assert_eq!(strata(1, &|t| t.log10() - 2.0), all);
        // Same seed, different keys: different orders, not one sample twice.
        let order = |k: usize| {
            (0..20)
                .map(|id| format!("{}", plan.inputs(id)[k]))
                .collect::<Vec<_>>()
        };
        assert_ne!(
            strata(0, &|m| m),
            strata(1, &|t| t),
            "{:?} {:?}",
            order(0),
            order(1)
        );
        let table = run_all(&plan, Shard::ALL, 2);
        assert!(table.failed().next().is_none());
    }

    #[test]
    fn combinations_that_break_a_rule_are_failed_rows() {
        // Each value is valid against the base (m_max = 10, m_min = 0.1); (5, 4) is not.
        let plan = plan(
            r#"
    solver = "rk45"
    rtol = 1e-4
    [[axis]]
    key = "parameters.ratio_min"
    values = [0.1, 5.0]
    [[axis]]
    key = "parameters.ratio_max"
    values = [4.0, 10.0]
    "#,
        );
        let table = run_all(&plan, Shard::ALL, 2);
        let status: Vec<_> = table
            .rows
            .iter()
            .map(|r| (r.status(), r.outputs.is_some()))
            .collect();
        assert_eq!(
            status,
            [("ok", true), ("ok", true), ("failed", false), ("ok", true)]
        );
        let e = table.rows[2].error.as_deref().unwrap();
        assert!(e.contains("ratio_min") && e.contains("ratio_max"), "{e}");
    }

    #[test]
    fn a_sweep_reads_back_from_parquet_and_csv_alike() {
        let dir = tempfile::tempdir().unwrap();
        let spec = write_spec(dir.path(), "s.toml", &mixed_spec());
        let (out, csv) = (dir.path().join("r.parquet"), dir.path().join("r.csv"));
        let o = evsim(&[
            "sweep",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--csv",
            csv.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let table = read_parquet(&out).unwrap();
        let columns = table.inputs.clone();
        let mut reader = csv::Reader::from_path(&csv).unwrap();
        let header: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
        assert_eq!(header, evsim::sweep::csv_header(&columns));
        let from_csv: Vec<RunRow> = reader
            .records()
            .map(|r| evsim::sweep::parse_record(&r.unwrap(), &columns).unwrap())
            .collect();
        assert_eq!(from_csv.len(), table.rows.len());
        for (a, b) in from_csv.iter().zip(&table.rows) {
            assert!(a.same_results(b) && a.wall_time.to_bits() == b.wall_time.to_bits());
        }
        assert!(
            !dir.path().join("r.parquet.checkpoint").exists(),
            "checkpoint left behind"
        );
    }

    /// Lines of the checkpoint (header lines included), 0 while it does not exist.
    fn checkpoint_lines(path: &Path) -> usize {
        std::fs::read(path)
            .map(|b| b.iter().filter(|&&c| c == b'\n').count())
            .unwrap_or(0)
    }

    #[test]
    fn killed_halfway_and_rerun_it_completes_with_every_run_once() {
        let dir = tempfile::tempdir().unwrap();
        let runs = 1500;
        let spec_text = format!(
            r#"
    solver = "rk45"
    rtol = 1e-6
    [[axis]]
    key = "parameters.mass"
    random = {{ from = 150.0, to = 250.0, count = {runs}, seed = 3 }}
    "#
        );
        let spec = write_spec(dir.path(), "s.toml", &spec_text);
        let out = dir.path().join("r.parquet");
        let checkpoint = dir.path().join("r.parquet.checkpoint");
        let args = [
            "sweep",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--threads",
            "2",
        ];

        let mut child = Command::new(env!("CARGO_BIN_EXE_evsim"))
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let start = Instant::now();
        while checkpoint_lines(&checkpoint) < 2 + runs / 3 {
            assert!(
                child.try_wait().unwrap().is_none(),
                "the sweep ended before it was killed"
            );
            assert!(start.elapsed() < Duration::from_secs(120), "no progress");
            std::thread::sleep(Duration::from_millis(5));
        }
        child.kill().unwrap(); // SIGKILL: no chance to clean up
        child.wait().unwrap();
        let done = checkpoint_lines(&checkpoint) - 2;
        assert!(
            done < runs,
            "killed too late to test anything ({done} runs done)"
        );
        assert!(!out.exists(), "a table was written by a killed sweep");
        // A line torn by a crash in the middle of a write: dropped, its run done again.
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&checkpoint)
            .unwrap();
        f.write_all(b"999,150.5,ok,,62,0.13").unwrap();
        drop(f);

        let o = evsim(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stderr(&o).contains("resuming"), "{}", stderr(&o));
        assert!(!checkpoint.exists());
        let resumed = read_parquet(&out).unwrap();
        assert!(
            resumed.rows.iter().map(|r| r.run).eq(0..runs as u64),
            "missing or duplicate runs"
        );

        let whole = dir.path().join("whole.parquet");
        let o = evsim(&[
            "sweep",
            spec.to_str().unwrap(),
            "--out",
            whole.to_str().unwrap(),
            "--threads",
            "1",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(read_parquet(&whole).unwrap().same_results(&resumed));
    }

    /// The workers append to the checkpoint side by side: read back, it holds every row
    /// whole and bit for bit (wall time too), and a sweep resumed from it runs nothing again.
    #[test]
    fn rows_checkpointed_by_two_workers_read_back_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let plan = plan(&mixed_spec());
        let path = dir.path().join("r.parquet.checkpoint");
        let (checkpoint, none) = Checkpoint::open(&path, &plan, Shard::ALL).unwrap();
        assert!(none.is_empty());
        let rows = execute(
            &plan,
            Shard::ALL,
            2,
            Vec::new(),
            |row| checkpoint.append(row),
            |_, _| {},
        )
        .unwrap();
        drop(checkpoint);
        let (_, mut back) = Checkpoint::open(&path, &plan, Shard::ALL).unwrap();
        back.sort_by_key(|r| r.run);
        assert_eq!(back.len(), rows.len());
        for (b, r) in back.iter().zip(&rows) {
            assert!(b.same_results(r), "{b:?}\n{r:?}");
            assert_eq!(b.wall_time.to_bits(), r.wall_time.to_bits());
        }
        let again = execute(
            &plan,
            Shard::ALL,
            2,
            back,
            |row| panic!("run {} done again", row.run),
            |_, _| {},
        )
        .unwrap();
        assert!(again.iter().zip(&rows).all(|(a, r)| a.same_results(r)));
        assert_eq!(again.len(), rows.len());
    }

    /// A checkpoint that cannot be written stops the sweep with that error, not a table.
    #[test]
    fn an_error_from_finished_stops_the_sweep() {
        let plan = plan(&mixed_spec());
        let calls = std::sync::atomic::AtomicUsize::new(0);
        let result = execute(
            &plan,
            Shard::ALL,
            2,
            Vec::new(),
            |_| {
                if calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed) == 3 {
                    Err(evsim::sweep::SweepError::Table("disk full".into()))
                } else {
                    Ok(())
                }
            },
            |_, _| {},
        );
        assert_eq!(result.unwrap_err().to_string(), "disk full");
        // The runs in flight finish; none starts after the error.
        assert!(calls.into_inner() < plan.total_runs() as usize);
    }

    #[test]
    fn a_checkpoint_of_another_sweep_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let spec = write_spec(
            dir.path(),
            "s.toml",
            "solver = \"rk45\"\n[[axis]]\nkey = \"cycles\"\nvalues = [1, 2]\n",
        );
        let out = dir.path().join("r.parquet");
        let checkpoint = dir.path().join("r.parquet.checkpoint");
        std::fs::write(
            &checkpoint,
            "# evsim sweep checkpoint: fingerprint 0123456789abcdef, shard 0/1, 2 runs\n",
        )
        .unwrap();
        let o = evsim(&[
            "sweep",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(
            stderr(&o).contains("another sweep") && stderr(&o).lines().count() == 1,
            "{}",
            stderr(&o)
        );
        assert!(
            std::fs::read_to_string(&checkpoint)
                .unwrap()
                .contains("0123456789abcdef"),
            "overwritten"
        );
        // Another shard of the same sweep is another checkpoint too.
        std::fs::remove_file(&checkpoint).unwrap();
        let o = evsim(&[
            "sweep",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--shard",
            "0/2",
            "--dry-run",
        ]);
        assert!(o.status.success());
        let plan = Plan::from_file(&spec).unwrap();
        evsim::sweep::Checkpoint::open(&checkpoint, &plan, Shard::new(0, 2).unwrap()).unwrap();
        let err = evsim::sweep::Checkpoint::open(&checkpoint, &plan, Shard::ALL).unwrap_err();
        assert!(err.to_string().contains("shard 0/2"), "{err}");
    }

    #[test]
    fn merge_names_missing_and_duplicated_runs() {
        let dir = tempfile::tempdir().unwrap();
        let spec = write_spec(
            dir.path(),
            "s.toml",
            "solver = \"rk45\"\nrtol = 1e-4\n[[axis]]\nkey = \"parameters.mass\"\nlinear = { from = 150.0, to = 250.0, count = 8 }\n",
        );
        let shard = |i: u32| {
            let p = dir.path().join(format!("s{i}.parquet"));
            let o = evsim(&[
                "sweep",
                spec.to_str().unwrap(),
                "--out",
                p.to_str().unwrap(),
                "--shard",
                &format!("{i}/4"),
            ]);
            assert!(o.status.success(), "{}", stderr(&o));
            p.to_str().unwrap().to_string()
        };
        let s: Vec<String> = (0..4).map(shard).collect();
        let all = dir.path().join("all.parquet");
        let all = all.to_str().unwrap();
        let o = evsim(&["merge", &s[0], &s[1], &s[3], "--out", all]);
        assert_eq!(o.status.code(), Some(1));
        assert!(
            stderr(&o).contains("2 of 8 runs missing: 2, 6"),
            "{}",
            stderr(&o)
        );
        let o = evsim(&["merge", &s[0], &s[1], &s[2], &s[3], &s[1], "--out", all]);
        assert_eq!(o.status.code(), Some(1));
        assert!(
            stderr(&o).contains("2 runs more than once: 1, 5"),
            "{}",
            stderr(&o)
        );
        assert!(!Path::new(all).exists());
        let o = evsim(&["merge", &s[0], &s[1], &s[2], &s[3], "--out", all]);
        assert!(o.status.success(), "{}", stderr(&o));
        // Environment of a Slurm array task: shard 2 of 4.
        let env_shard = dir.path().join("env.parquet");
        let o = Command::new(env!("CARGO_BIN_EXE_evsim"))
            .args([
                "sweep",
                spec.to_str().unwrap(),
                "--out",
                env_shard.to_str().unwrap(),
            ])
            .env("SLURM_ARRAY_TASK_ID", "12")
            .env("SLURM_ARRAY_TASK_COUNT", "4")
            .env("SLURM_ARRAY_TASK_MIN", "10")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        let t = read_parquet(&env_shard).unwrap();
        assert_eq!(t.meta.shard, Some(Shard::new(2, 4).unwrap()));
        assert!(t.same_results(&read_parquet(Path::new(&s[2])).unwrap()));
        // Tables of another sweep do not merge.
        let other = write_spec(
            dir.path(),
            "o.toml",
            "solver = \"rk45\"\n[[axis]]\nkey = \"parameters.mass\"\nvalues = [150.0]\n",
        );
        let op = dir.path().join("o.parquet");
        assert!(
            evsim(&[
                "sweep",
                other.to_str().unwrap(),
                "--out",
                op.to_str().unwrap()
            ])
            .status
            .success()
        );
        let o = evsim(&["merge", &s[0], op.to_str().unwrap(), "--out", all]);
        assert_eq!(o.status.code(), Some(2));
        assert!(stderr(&o).contains("different sweeps"), "{}", stderr(&o));
    }

    #[test]
    fn failed_runs_are_written_and_exit_1() {
        // RK45 takes 1240 steps for the seed drive at rtol 1e-5 and 1938 at 1e-10.
        let dir = tempfile::tempdir().unwrap();
        let spec = write_spec(
            dir.path(),
            "s.toml",
            "solver = \"rk45\"\nmax_steps = 1600\n[[axis]]\nkey = \"rtol\"\nvalues = [1e-5, 1e-10]\n",
        );
        let (out, csv) = (dir.path().join("r.parquet"), dir.path().join("r.csv"));
        let o = evsim(&[
            "sweep",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--csv",
            csv.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        assert!(
            stderr(&o).contains("1 of 2 runs failed (first: run 1"),
            "{}",
            stderr(&o)
        );
        let t = read_parquet(&out).unwrap();
        assert_eq!(
            t.rows.iter().map(RunRow::status).collect::<Vec<_>>(),
            ["ok", "failed"]
        );
        // The failed run keeps what it computed: the partial run up to where it stopped.
        let failed = &t.rows[1];
        assert!(
            failed.error.as_deref().unwrap().contains("1600 steps"),
            "{failed:?}"
        );
        let reached = failed.outputs.as_ref().unwrap().get("final_t").unwrap();
        assert!(reached > 0.0 && reached < 62.0, "{reached}");
        assert_eq!(failed.stats[0], 1600);
        assert_eq!(std::fs::read_to_string(&csv).unwrap().lines().count(), 3);
    }

    #[test]
    fn bad_specs_are_one_line_and_exit_2() {
        let dir = tempfile::tempdir().unwrap();
        let cases: &[(&str, &str)] = &[
            (
                "[[axis]]\nkey = \"parameters.mas\"\nvalues = [1.0]\n",
                "parameters.mass",
            ),
            (
                "[[axis]]\nkey = \"parameters.mass\"\nvalues = [-1.0]\n",
                "must be > 0",
            ),
            (
                "[[axis]]\nkey = \"parameters.mass\"\nvalues = [\"heavy\"]\n",
                "must be a number",
            ),
            (
                "[[axis]]\nkey = \"parameters.mass\"\nvalues = []\n",
                "at least one value",
            ),
            ("[[axis]]\nkey = \"parameters.mass\"\n", "exactly one of"),
            (
                "[[axis]]\nkey = \"parameters.mass\"\nvalues = [1.0]\nlinear = { from = 1.0, to = 2.0, count = 2 }\n",
                "exactly one of",
            ),
            (
                "[[axis]]\nkey = \"parameters.mass\"\nlog = { from = 0.0, to = 2.0, count = 2 }\n",
                "log scale",
            ),
            (
                "[[axis]]\nkey = \"parameters.mass\"\nlinear = { from = 1.0, to = 2.0, count = 0 }\n",
                "count",
            ),
            (
                "[[axis]]\nkey = \"parameters.mass\"\nlinear = { from = 1.0, to = 2.0 }\n",
                "count",
            ),
            (
                "[[axis]]\nkey = \"cycles\"\nlinear = { from = 1.0, to = 3.0, count = 3 }\n",
                "values = [...]",
            ),
            (
                "[[axis]]\nkey = \"solver\"\nvalues = [\"euler\"]\n",
                "euler",
            ),
            ("[[axis]]\nkey = \"rtol\"\nvalues = [2.0]\n", "rtol"),
            (
                "combine = \"zip\"\n[[axis]]\nkey = \"cycles\"\nvalues = [1, 2]\n[[axis]]\nkey = \"parameters.mass\"\nvalues = [1.0]\n",
                "one count",
            ),
            (
                "[[axis]]\nkey = \"cycles\"\nvalues = [1]\n[[axis]]\nkey = \"cycles\"\nvalues = [2]\n",
                "two axes",
            ),
            (
                "[set]\nparameters.mass = 1.0\n[[axis]]\nkey = \"parameters.mass\"\nvalues = [2.0]\n",
                "both",
            ),
            ("[set]\nparameters.mas = 1.0\n", "parameters.mas"),
            ("scenario = \"nowhere.toml\"\n", "nowhere.toml"),
            // The command line's naming rule: a bare name is a built-in, never a file.
            ("scenario = \"s0\"\n", "'s0'"),
            ("colour = 1\n", "colour"),
            (
                "[[axis]]\nkey = \"parameters.mass\"\nlinear = { from = 1.0, to = 2.0, count = 100000 }\n[[axis]]\nkey = \"parameters.delta\"\nlinear = { from = 1.0, to = 2.0, count = 100000 }\n",
                "more than",
            ),
        ];
        for (k, (text, needle)) in cases.iter().enumerate() {
            let spec = write_spec(dir.path(), &format!("s{k}.toml"), text);
            let out = dir.path().join(format!("r{k}.parquet"));
            let o = evsim(&[
                "sweep",
                spec.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ]);
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{text}: {err}");
            assert_eq!(err.lines().count(), 1, "{text}: {err}");
            assert!(err.contains(needle), "{text}: {err:?} lacks {needle:?}");
            assert!(!out.exists() && !dir.path().join(format!("r{k}.parquet.checkpoint")).exists());
        }
        let spec = write_spec(
            dir.path(),
            "ok.toml",
            "[[axis]]\nkey = \"cycles\"\nvalues = [1]\n",
        );
        for (args, needle) in [
            (vec!["--shard", "4/4", "--out", "x.parquet"], "shard"),
            (
                vec!["--out", "/nonexistent/dir/x.parquet"],
                "no such directory",
            ),
            (vec!["--threads", "0", "--out", "x.parquet"], "threads"),
            (vec![], "--out"),
        ] {
            let mut all = vec!["sweep", spec.to_str().unwrap()];
            all.extend(args);
            let o = evsim(&all);
            assert_eq!(o.status.code(), Some(2), "{all:?}: {}", stderr(&o));
            assert!(stderr(&o).contains(needle), "{all:?}: {}", stderr(&o));
        }
    }

    #[test]
    fn dry_run_prints_the_count_and_the_first_runs() {
        let dir = tempfile::tempdir().unwrap();
        let spec = write_spec(dir.path(), "s.toml", &mixed_spec());
        let o = evsim(&[
            "sweep",
            spec.to_str().unwrap(),
            "--dry-run",
            "--shard",
            "1/2",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let text = String::from_utf8_lossy(&o.stdout);
        let n = plan(&mixed_spec()).total_runs();
        assert!(
            text.contains(&format!("{n} runs, product of solver")),
            "{text}"
        );
        assert!(
            text.contains(&format!("shard 1/2: {} runs", n / 2)),
            "{text}"
        );
        assert!(
            text.lines().any(|l| l.starts_with("1\trk45\tseed\t175")),
            "{text}"
        );
    }

    #[test]
    fn the_readme_spec_and_the_10k_spec_are_valid() {
        let readme =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
        let section = &readme[readme.find("## Sweeps").unwrap()..];
        let start = section.find("```toml\n").unwrap() + "```toml\n".len();
        let text = &section[start..start + section[start..].find("```").unwrap()];
        assert_eq!(plan(text).total_runs(), 3 * 5 * 4);
        let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts"));
        let p = Plan::from_file(&dir.join("sweep-seed-10k.toml")).unwrap();
        assert_eq!(p.total_runs(), 10_000);
        let keys: Vec<&str> = p.axes().iter().map(|a| a.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "parameters.mass",
                "parameters.capacity_ah",
                "parameters.brake_torque",
                "parameters.delta"
            ]
        );
    }
}
