//! `orchestrator sim` from the command line: outputs, determinism, refusals.

use std::time::Duration;

use quad_e2e::{orchestrator, out_dir, stderr, stdout};

const LIMIT: Duration = Duration::from_secs(120);

fn sim(out: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let mut a = vec!["sim", "--out", out.to_str().expect("utf8 path")];
    a.extend_from_slice(extra);
    orchestrator(&a, LIMIT)
}

#[test]
fn sim_writes_trajectory_and_metrics_with_the_documented_columns() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("sim-cols");
    let o = sim(&out, &["--scenario", "A"]);
    assert!(o.status.success(), "sim failed: {}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory.csv");
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    for col in [
        "t",
        "phi",
        "phidot",
        "theta",
        "thetadot",
        "psi",
        "psidot",
        "z",
        "zdot",
        "x",
        "xdot",
        "y",
        "ydot",
        "phi_hat",
        "phidot_hat",
        "u1",
        "u2",
        "u3",
        "u4",
        "Omega",
        "x_ref",
        "y_ref",
        "z_ref",
        "s_phi",
        "s_x",
    ] {
        assert!(
            header.contains(&col),
            "column {col} missing from {header:?}"
        );
    }
    assert_eq!(
        csv.lines().count(),
        1 + 5000,
        "5 s at 1 ms: header + 5000 rows"
    );
    let m: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("metrics.json")).expect("metrics.json"),
    )
    .expect("json");
    assert_eq!(m["completed"], true);
    assert!(m["metrics"]["phi"]["rms_error"].as_f64().expect("rms") > 0.0);
    assert!(stdout(&o).contains("settling"), "prints the metrics table");
}

#[test]
fn same_seed_gives_byte_identical_trajectory_other_seed_does_not() {
    let _lock = quad_e2e::serial::shared();
    let (a, b, c) = (out_dir("det-a"), out_dir("det-b"), out_dir("det-c"));
    for (d, seed) in [(&a, "5"), (&b, "5"), (&c, "6")] {
        let o = sim(d, &["--scenario", "B", "--duration", "5", "--seed", seed]);
        assert!(o.status.success(), "sim failed: {}", stderr(&o));
    }
    let read = |d: &std::path::Path| std::fs::read(d.join("trajectory.csv")).expect("read csv");
    assert!(
        read(&a) == read(&b),
        "same config and seed must give identical bytes"
    );
    assert!(
        read(&a) != read(&c),
        "another seed must give another trajectory"
    );
}

#[test]
fn bad_values_are_refused_with_the_field_named_and_exit_code_2() {
    let _lock = quad_e2e::serial::shared();
    let cases: &[(&[&str], &str)] = &[
        (&["--set", "plant.params.mass_kg=0"], "plant.params.mass_kg"),
        (&["--dt", "-0.001"], "dt_s"),
        (
            &["--set", "plant.params.ix_kgm2=nan"],
            "plant.params.ix_kgm2",
        ),
        (&["--set", "control.nsmc.phi.q=2.0"], "phi"),
        (&["--set", "plant.bogus=1"], "bogus"),
        (&["--controller", "lqr"], "controller"),
        (&["--set", "seed=\"abc\""], "seed"),
        // Refused by clap's value enums and parsers, still on one line.
        (&["--observer", "kalman"], "--observer"),
        (&["--integrator", "euler"], "--integrator"),
        (&["--scenario", "D"], "--scenario"),
        (&["--seed", "abc"], "--seed"),
        (&["--swap-controller-at", "1"], "--to"),
        (&["--set", "novalue"], "--set"),
    ];
    for (args, field) in cases {
        let out = out_dir("bad");
        let o = sim(&out, args);
        let err = stderr(&o);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{args:?}: exit code 2, got {:?}: {err}",
            o.status.code()
        );
        assert!(
            err.contains(field),
            "{args:?}: message `{err}` should name `{field}`"
        );
        assert_eq!(
            err.trim().lines().count(),
            1,
            "{args:?}: one-line error, got `{err}`"
        );
        assert!(
            !out.join("trajectory.csv").exists(),
            "{args:?}: nothing flown"
        );
    }
}

#[test]
fn a_toml_file_is_read_and_unknown_keys_in_it_refused() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("toml");
    let good = out.join("good.toml");
    std::fs::write(
        &good,
        "scenario = \"A\"\nduration_s = 0.5\n[plant.params]\nmass_kg = 0.25\n",
    )
    .expect("write");
    let o = sim(&out, &["--config", good.to_str().expect("utf8")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 501);
    let bad = out.join("bad.toml");
    std::fs::write(&bad, "[plant.params]\nmas_kg = 0.25\n").expect("write");
    let o = sim(&out, &["--config", bad.to_str().expect("utf8")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("mas_kg"), "{}", stderr(&o));
}

/// Run `orchestrator args` with its stdout a pipe closed before anything
/// is written (as `orchestrator sim | head -0`); returns exit code and stderr.
fn with_closed_stdout(args: &[&str]) -> (Option<i32>, String) {
    use std::io::Read;
    let mut c = std::process::Command::new(quad_e2e::bin("orchestrator"));
    c.args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped());
    let mut child = c.spawn().expect("spawn");
    drop(child.stdout.take());
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    let st = child.wait().expect("wait");
    (st.code(), err)
}

#[test]
fn a_closed_stdout_ends_the_printing_quietly_with_exit_0() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("closed-stdout");
    let o = out.to_str().expect("utf8 path");
    let runs: [&[&str]; 3] = [
        &["sim", "--scenario", "A", "--duration", "0.5", "--out", o],
        &["plot", o],
        &["check-clean", "0123456789abcdef"],
    ];
    for args in runs {
        let (code, err) = with_closed_stdout(args);
        assert_eq!(code, Some(0), "{args:?} exits 0 on a closed stdout: {err}");
        assert!(
            !err.contains("panicked") && !err.contains("Broken pipe"),
            "{args:?} is quiet: {err}"
        );
    }
    // The results are written all the same.
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory.csv");
    assert_eq!(csv.lines().count(), 1 + 500);
    assert!(out.join("metrics.json").is_file() && out.join("fig5_attitude.png").is_file());
}

#[test]
fn a_run_that_fails_before_its_first_tick_prints_the_error_alone() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("fails-at-once");
    // Stages that exit at once: the pipeline fails before its first tick.
    let stages = quad_e2e::fake_stage_dir("fails-at-once-stages", None);
    let o = orchestrator(
        &[
            "launch",
            "--scenario",
            "A",
            "--duration",
            "0.5",
            "--stage-dir",
            stages.to_str().expect("utf8 path"),
            "--out",
            out.to_str().expect("utf8 path"),
        ],
        LIMIT,
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        !stdout(&o).contains("NaN") && !stdout(&o).contains("| channel"),
        "no metrics table: {}",
        stdout(&o)
    );
    assert!(
        stderr(&o).contains("error: "),
        "the error is printed: {}",
        stderr(&o)
    );
}

/// `live RUN_ID`: a malformed id and a bad `--idle` are refused (exit 2),
/// a run that is not flying is a failure naming it (exit 1), and the
/// observer leaves nothing in shared memory.
#[test]
fn live_refuses_a_bad_run_id_and_names_a_run_that_is_not_flying() {
    let _lock = quad_e2e::serial::shared();
    let o = orchestrator(&["live", "not-hex"], LIMIT);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a run id"), "{}", stderr(&o));
    let o = orchestrator(&["live", "0123456789abcdef", "--idle", "0"], LIMIT);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--idle"), "{}", stderr(&o));
    let o = orchestrator(&["live", "0123456789abcdef", "--idle", "0.2"], LIMIT);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("run 0123456789abcdef: cannot watch it") && err.contains("telemetry"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let o = orchestrator(&["check-clean", "0123456789abcdef"], LIMIT);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}
