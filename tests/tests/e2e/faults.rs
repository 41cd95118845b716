//! Fault handling of `orchestrator launch` with real processes: killed,
//! hung and misbehaving stages, a killed or interrupted orchestrator, the
//! restart policy, hot swap, refused input and concurrent runs.
//!
//! Every test starts its own orchestrator through [`Launched`], whose drop
//! kills whatever of that run still runs, writes into its own `out_dir`, and
//! looks only at its own processes (children of its orchestrator, or its
//! run id) and its own run's iceoryx2 resources.

use std::path::Path;
use std::time::{Duration, Instant};

use quad_e2e::{
    alive, assert_continuous, assert_same_trajectory, bin, fake_stage_dir, leftovers, markers,
    out_dir, read_json, run_processes, signal, wait_for, Launched, OutDir,
};

/// Upper bound for any single run of these tests (they normally take well under a second or two).
const LIMIT: Duration = Duration::from_secs(60);
/// A flight far longer than any test: the run is certainly still going when we strike.
const LONG: [&str; 4] = ["--scenario", "B", "--duration", "600"];
/// How long a fault may take to end the run (kill to orchestrator exit).
const EXIT_WITHIN: Duration = Duration::from_secs(1);

fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}

/// For `launch` in tests that are not about timing: a tick deadline a busy
/// machine cannot miss (the default 500 ms was missed beside other
/// pipelines), so such tests run side by side with the others.
const PATIENT: [&str; 2] = ["--tick-timeout-ms", "10000"];

/// `args` followed by [`PATIENT`].
fn patient<'a>(args: &[&'a str]) -> Vec<&'a str> {
    let mut v = args.to_vec();
    v.extend_from_slice(&PATIENT);
    v
}

/// Run `orchestrator <sub>` to completion (`launch` with [`PATIENT`]); returns (exit code, stderr).
fn run(sub: &str, out: &Path, args: &[&str]) -> (Option<i32>, String) {
    let args = if sub == "launch" {
        patient(args)
    } else {
        args.to_vec()
    };
    let mut l = Launched::start(sub, out, &args, &[]);
    let st = l
        .wait_exit(LIMIT)
        .unwrap_or_else(|| panic!("{sub} {args:?} did not finish within {LIMIT:?}"));
    (st.code(), l.stderr())
}

fn run_ok(sub: &str, out: &Path, args: &[&str]) {
    let (code, err) = run(sub, out, args);
    assert_eq!(code, Some(0), "{sub} {args:?} failed: {err}");
}

/// The line of stderr that carries the orchestrator's final error.
fn error_line(stderr: &str) -> String {
    stderr
        .lines()
        .rev()
        .find(|l| l.starts_with("error: "))
        .unwrap_or_else(|| panic!("no `error:` line in stderr:\n{stderr}"))
        .to_string()
}

/// The number after `at tick ` in `line`.
fn tick_in(line: &str) -> u64 {
    let i = line
        .find("at tick ")
        .unwrap_or_else(|| panic!("no `at tick` in `{line}`"))
        + "at tick ".len();
    line[i..]
        .chars()
        .take_while(char::is_ascii_digit)
        .collect::<String>()
        .parse()
        .unwrap_or_else(|_| panic!("no tick number in `{line}`"))
}

/// After the run of `run_id` ended: no process of it and nothing of it in iceoryx2, within ~1 s.
fn assert_gone(run_id: &str) {
    let clean = wait_for(Duration::from_millis(1000), || {
        run_processes(run_id).is_empty() && leftovers(run_id).is_empty()
    });
    assert!(
        clean.is_some(),
        "run {run_id} left processes {:?} / resources {:?}",
        run_processes(run_id),
        leftovers(run_id)
    );
}

/// latency.json of an interrupted run: incomplete, counting exactly the rows written.
fn assert_incomplete_report(out: &Path, rows: u64) -> serde_json::Value {
    let l = read_json(&out.join("latency.json"));
    assert_eq!(l["complete"], false, "{l}");
    assert_eq!(
        l["ticks_completed"].as_u64(),
        Some(rows),
        "latency.json counts the rows of trajectory.csv"
    );
    l
}

/// Start a long flight and wait until its three stages run and it has flown
/// a little; with its output folder (removed when dropped: keep it to the end).
fn start_long(tag: &str, extra: &[&str]) -> (Launched, String, OutDir) {
    let out = out_dir(tag);
    let mut args = LONG.to_vec();
    args.extend_from_slice(extra);
    let mut l = Launched::start("launch", &out, &args, &[]);
    l.wait_stages(3, Duration::from_secs(10));
    l.wait_flying(Duration::from_secs(10));
    // Let the chain connect and fly some ticks (lockstep: thousands; real time: a few hundred).
    std::thread::sleep(Duration::from_millis(400));
    assert!(
        l.try_wait().is_none(),
        "the long flight ended early: {}",
        l.stderr()
    );
    let run_id = l
        .run_id
        .clone()
        .expect("run id from the stages' command lines");
    (l, run_id, out)
}

// ---------------------------------------------------------------------------
// 1. A stage is SIGKILLed.

fn stage_killed(stage: &str, extra: &[&str]) {
    stage_killed_as(stage, stage, extra);
}

/// Kill the stage process named `process`, which the orchestrator calls `stage`.
fn stage_killed_as(process: &str, stage: &str, extra: &[&str]) {
    let (mut l, run_id, _out) = start_long(&format!("kill-{process}"), extra);
    let victim = l.stage(process);
    let t0 = Instant::now();
    let killed_ns = quad_wire::wire::monotonic_ns();
    assert!(signal(victim.pid, libc::SIGKILL));
    let st = l
        .wait_exit(Duration::from_secs(10))
        .expect("the orchestrator exits after a stage is killed");
    let took = t0.elapsed();
    let noticed_ns = read_json(&l.out.join("latency.json"))["error_noticed_monotonic_ns"]
        .as_u64()
        .expect("failure time in latency.json");
    let noticed_ms = noticed_ns.saturating_sub(killed_ns) as f64 / 1e6;
    eprintln!("[faults] SIGKILL {stage} {extra:?}: noticed after {noticed_ms:.1} ms, orchestrator exited {st:?} after {:.1} ms", took.as_secs_f64() * 1e3);
    assert!(
        noticed_ms < 100.0,
        "the orchestrator noticed the dead {stage} after {noticed_ms:.1} ms (limit 100 ms)"
    );
    assert_eq!(
        st.code(),
        Some(1),
        "non-zero (run-time failure) exit: {}",
        l.stderr()
    );
    assert!(
        took < EXIT_WITHIN,
        "the orchestrator took {took:?} to exit after the {stage} was killed"
    );
    let err = error_line(&l.stderr());
    assert!(
        err.contains(&format!("stage {stage}")) && err.contains("SIGKILL"),
        "error names the stage and the kill: {err}"
    );
    let rows = assert_continuous(&l.out.join("trajectory.csv"));
    assert!(rows > 0, "some ticks were flown before the kill");
    assert_eq!(
        tick_in(&err),
        rows,
        "the failing tick is the first one not written: {err}"
    );
    assert_incomplete_report(&l.out, rows);
    assert_gone(&run_id);
    // The machine is usable right away: a short run right after works (also item 7).
    let again = out_dir(&format!("kill-{stage}-again"));
    run_ok("launch", &again, &["--scenario", "A", "--duration", "0.5"]);
    assert_eq!(assert_continuous(&again.join("trajectory.csv")), 500);
}

#[test]
fn killed_plant_stops_the_run_within_a_second() {
    let _lock = quad_e2e::serial::exclusive();
    stage_killed("plant", &[]);
}

#[test]
fn killed_estimator_stops_the_run_within_a_second() {
    let _lock = quad_e2e::serial::exclusive();
    stage_killed("estimator", &[]);
}

#[test]
fn killed_controller_stops_the_run_within_a_second() {
    let _lock = quad_e2e::serial::exclusive();
    stage_killed("controller", &[]);
}

#[test]
fn killed_estimator_in_real_time_stops_the_run_within_a_second() {
    let _lock = quad_e2e::serial::exclusive();
    stage_killed("estimator", &["--rate", "1000"]);
}

#[test]
fn killed_python_controller_stops_the_run_within_a_second() {
    let _lock = quad_e2e::serial::exclusive();
    let py = quad_e2e::python::python();
    let script = quad_e2e::workspace_root().join("python/examples/nsmc.py");
    let cmd = format!("{} {}", py.display(), script.display());
    // The stage is found by its program's name.
    let name = py
        .file_name()
        .and_then(|n| n.to_str())
        .expect("python name");
    stage_killed_as(name, "controller", &["--controller-cmd", &cmd]);
}

#[test]
fn killed_controller_under_yield_stops_the_run_within_a_second() {
    let _lock = quad_e2e::serial::exclusive();
    stage_killed("controller", &["--wait", "yield"]);
}

/// A killed stage is noticed within 100 ms whatever shape the run
/// flies: either wake-up event, blocking or yielding, each placement `auto`
/// may choose (the defaults above fly `auto` with the futex event).
#[test]
fn a_killed_stage_is_noticed_under_every_event_and_placement() {
    let _lock = quad_e2e::serial::exclusive();
    for (stage, placement, wait, event) in [
        ("controller", "one-core", "block", "socket"),
        ("estimator", "alternate", "block", "futex"),
        ("controller", "alternate", "yield", "socket"),
        ("estimator", "orch-alone", "yield", "futex"),
        ("plant", "orch-alone", "block", "futex"),
    ] {
        let ev = format!("pipeline.event={event}");
        let extra = ["--placement", placement, "--wait", wait, "--set", &ev];
        stage_killed(stage, &extra);
    }
}

// ---------------------------------------------------------------------------
// 2. The orchestrator is killed or interrupted.

#[test]
fn stages_exit_by_themselves_when_the_orchestrator_is_killed() {
    let _lock = quad_e2e::serial::exclusive();
    orchestrator_killed("orch-kill", &[]);
}

/// Regression: yielding stages poll only a few times per sample in lockstep,
/// never reached iceoryx2's first termination check, so its SIGTERM handler
/// was not installed and the parent-death SIGTERM killed them with their
/// nodes left behind (2 of 3 runs failed before the handler was installed
/// at node creation).
#[test]
fn yielding_stages_exit_by_themselves_when_the_orchestrator_is_killed() {
    let _lock = quad_e2e::serial::exclusive();
    orchestrator_killed("orch-kill-yield", &["--wait", "yield"]);
}

/// Whether process `pid` has a handler for `sig` (`SigCgt` in /proc/PID/status).
fn catches(pid: u32, sig: i32) -> bool {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("SigCgt:"))
        .and_then(|m| u64::from_str_radix(m.trim(), 16).ok())
        .is_some_and(|mask| mask & (1u64 << (sig - 1)) != 0)
}

fn orchestrator_killed(tag: &str, extra: &[&str]) {
    let (mut l, run_id, _out) = start_long(tag, extra);
    let stages = l.stages();
    assert_eq!(stages.len(), 3, "{stages:?}");
    for p in &stages {
        assert!(
            catches(p.pid, libc::SIGTERM),
            "{} does not catch SIGTERM: the parent-death signal would kill it with its node left behind",
            p.name
        );
    }
    let t0 = Instant::now();
    assert!(signal(l.pid(), libc::SIGKILL));
    let _ = l
        .wait_exit(Duration::from_secs(5))
        .expect("killed orchestrator reaped");
    let ok = wait_for(Duration::from_secs(5), || {
        stages.iter().all(|p| !alive(p.pid))
    });
    let took = t0.elapsed();
    let last = stages
        .iter()
        .filter(|p| alive(p.pid))
        .map(|p| p.name.clone())
        .collect::<Vec<_>>();
    assert!(
        ok.is_some(),
        "orphaned stages still run 5 s after the orchestrator was killed: {last:?}"
    );
    eprintln!(
        "[faults] SIGKILL orchestrator: last stage exited after {:.1} ms",
        took.as_secs_f64() * 1e3
    );
    assert!(took < EXIT_WITHIN, "orphaned stages took {took:?} to exit");
    // The last stage to go removes what the dead orchestrator left.
    assert_gone(&run_id);
}

fn interrupted_by(sig: i32) {
    let (mut l, run_id, _out) = start_long(&format!("sig{sig}"), &[]);
    let t0 = Instant::now();
    assert!(signal(l.pid(), sig));
    let st = l
        .wait_exit(Duration::from_secs(5))
        .expect("the orchestrator stops after a signal");
    eprintln!(
        "[faults] signal {sig} to the orchestrator: exited {st:?} after {:.1} ms",
        t0.elapsed().as_secs_f64() * 1e3
    );
    assert!(
        t0.elapsed() < Duration::from_secs(2),
        "graceful stop took {:?}",
        t0.elapsed()
    );
    assert_eq!(
        st.code(),
        Some(128 + sig),
        "exit 128 + signal, as a sweep (and not killed by the signal): {st:?} {}",
        l.stderr()
    );
    let err = error_line(&l.stderr());
    assert!(err.contains("interrupted"), "{err}");
    let rows = assert_continuous(&l.out.join("trajectory.csv"));
    assert!(rows > 0);
    assert_incomplete_report(&l.out, rows);
    assert_gone(&run_id);
}

#[test]
fn sigint_stops_the_orchestrator_gracefully() {
    let _lock = quad_e2e::serial::exclusive();
    interrupted_by(libc::SIGINT);
}

#[test]
fn sigterm_stops_the_orchestrator_gracefully() {
    let _lock = quad_e2e::serial::exclusive();
    interrupted_by(libc::SIGTERM);
}

// ---------------------------------------------------------------------------
// 3. A stage hangs.

#[test]
fn a_stopped_estimator_misses_the_tick_deadline() {
    let _lock = quad_e2e::serial::exclusive();
    let (mut l, run_id, _out) = start_long("hang", &["--tick-timeout-ms", "100"]);
    let victim = l.stage("estimator");
    let t0 = Instant::now();
    assert!(signal(victim.pid, libc::SIGSTOP));
    let st = l.wait_exit(Duration::from_secs(10));
    // Whatever happened, do not leave a stopped process behind.
    signal(victim.pid, libc::SIGCONT);
    let st = st.expect("the orchestrator gives up on a hung stage");
    let took = t0.elapsed();
    eprintln!(
        "[faults] SIGSTOP estimator: orchestrator exited {st:?} after {:.1} ms",
        took.as_secs_f64() * 1e3
    );
    assert_eq!(st.code(), Some(1), "{}", l.stderr());
    assert!(
        took < Duration::from_millis(1100),
        "deadline 100 ms, exit took {took:?}"
    );
    let err = error_line(&l.stderr());
    assert!(
        err.contains("stage estimator") && err.contains("100 ms"),
        "error names the hung estimator and the deadline: {err}"
    );
    let rows = assert_continuous(&l.out.join("trajectory.csv"));
    assert_eq!(tick_in(&err), rows);
    assert!(
        wait_for(Duration::from_secs(1), || !alive(victim.pid)).is_some(),
        "the stopped estimator is still there"
    );
    assert_gone(&run_id);
}

// ---------------------------------------------------------------------------
// 4. Restart policy.

fn restarted_after_kill(stage: &str) {
    let args = ["--scenario", "B", "--seed", "11"];
    let out = out_dir(&format!("restart-{stage}"));
    let mut launch_args = args.to_vec();
    launch_args.extend_from_slice(&["--on-stage-failure", "restart"]);
    let mut l = Launched::start("launch", &out, &patient(&launch_args), &[]);
    l.wait_stages(3, LIMIT);
    l.wait_flying(LIMIT);
    std::thread::sleep(Duration::from_millis(200));
    let victim = l.stage(stage);
    assert!(
        l.try_wait().is_none(),
        "the flight ended before the kill: {}",
        l.stderr()
    );
    assert!(signal(victim.pid, libc::SIGKILL));
    let st = l.wait_exit(LIMIT).expect("restarted run finishes");
    assert_eq!(
        st.code(),
        Some(0),
        "the run survives a killed {stage}: {}",
        l.stderr()
    );
    let rows = assert_continuous(&out.join("trajectory.csv"));
    assert_eq!(rows, 60_000, "every tick exactly once");
    let rep = read_json(&out.join("latency.json"));
    assert_eq!(rep["complete"], true);
    let restarts = rep["restarts"].as_array().expect("restarts");
    assert_eq!(restarts.len(), 1, "one restart: {restarts:?}");
    let reason = restarts[0]["reason"].as_str().expect("reason");
    assert!(reason.contains(&format!("stage {stage}")), "{reason}");
    let at = restarts[0]["tick"].as_u64().expect("tick");
    assert!(at > 0 && at < rows, "restart mid-flight at tick {at}");
    eprintln!("[faults] {stage} killed, restarted at tick {at}");
    // The resume snapshots are exact: the same flight as sim, byte for byte.
    let sim = out_dir(&format!("restart-{stage}-sim"));
    run_ok("sim", &sim, &args);
    assert_same_trajectory(&sim, &out);
    let run_id = rep["run_id"].as_str().expect("run id").to_string();
    assert_gone(&run_id);
}

#[test]
fn restart_policy_survives_a_killed_estimator_exactly() {
    let _lock = quad_e2e::serial::shared();
    restarted_after_kill("estimator");
}

#[test]
fn restart_policy_survives_a_killed_plant_exactly() {
    let _lock = quad_e2e::serial::shared();
    restarted_after_kill("plant");
}

// ---------------------------------------------------------------------------
// 5. Hot swap.

fn hot_swap_equals_sim(
    to: &str,
    extra: &[&str],
) -> (
    Launched,
    Vec<(quad_e2e::StageProc, Instant, Instant)>,
    Instant,
) {
    let args = [
        "--scenario",
        "B",
        "--duration",
        "4",
        "--swap-controller-at",
        "2",
        "--to",
        to,
    ];
    let out = out_dir(&format!("swap-{to}"));
    let mut launch_args = args.to_vec();
    launch_args.extend_from_slice(extra);
    let mut l = Launched::start("launch", &out, &patient(&launch_args), &[]);
    // Watch the run's processes while it flies: when each stage pid was first and last seen.
    let mut seen: Vec<(quad_e2e::StageProc, Instant, Instant)> = Vec::new();
    let start = Instant::now();
    let end = loop {
        for p in l.stages() {
            let now = Instant::now();
            match seen.iter_mut().find(|(q, _, _)| q.pid == p.pid) {
                Some(e) => e.2 = now,
                None => seen.push((p, now, now)),
            }
        }
        if l.try_wait().is_some() {
            break Instant::now();
        }
        assert!(start.elapsed() < LIMIT, "swap run did not finish");
        std::thread::sleep(Duration::from_millis(2));
    };
    assert_eq!(
        l.try_wait().and_then(|s| s.code()),
        Some(0),
        "{}",
        l.stderr()
    );
    assert_eq!(assert_continuous(&out.join("trajectory.csv")), 4000);
    let rep = read_json(&out.join("latency.json"));
    assert_eq!(rep["complete"], true);
    for k in ["lost_samples", "duplicate_samples", "out_of_order_samples"] {
        assert_eq!(rep[k].as_u64(), Some(0), "{k}: {rep}");
    }
    let sim = out_dir(&format!("swap-{to}-sim"));
    run_ok("sim", &sim, &args);
    assert_same_trajectory(&sim, &out);
    let run_id = rep["run_id"].as_str().expect("run id").to_string();
    assert_gone(&run_id);
    (l, seen, end)
}

#[test]
fn hot_swap_to_pid_equals_sim_and_retires_the_old_controller() {
    let _lock = quad_e2e::serial::exclusive();
    // Lockstep, exactly as documented.
    hot_swap_equals_sim("pid", &[]);
    // In real time (4 s) the processes can be watched: the old controller goes at the swap.
    let (_l, seen, end) = hot_swap_equals_sim("pid", &["--rate", "1000"]);
    let names: Vec<&str> = seen.iter().map(|(p, _, _)| p.name.as_str()).collect();
    assert_eq!(
        names.iter().filter(|n| **n == "plant").count(),
        1,
        "one plant for the whole run: {names:?}"
    );
    assert_eq!(
        names.iter().filter(|n| **n == "estimator").count(),
        1,
        "one estimator: {names:?}"
    );
    let ctls: Vec<_> = seen
        .iter()
        .filter(|(p, _, _)| p.name == "controller")
        .collect();
    assert_eq!(
        ctls.len(),
        2,
        "the old and the new controller process: {seen:?}"
    );
    let (old, new) = (ctls[0], ctls[1]);
    assert!(new.1 > old.1, "the stand-by controller starts later");
    // The old one is gone about 2 s before the end of the flight; the new one flies to the end.
    let old_gone_before_end = end.duration_since(old.2);
    eprintln!(
        "[faults] hot swap: old controller last seen {:.0} ms before the end",
        old_gone_before_end.as_secs_f64() * 1e3
    );
    assert!(
        old_gone_before_end > Duration::from_millis(1500),
        "old controller lived until {old_gone_before_end:?} before the end"
    );
    assert!(
        end.duration_since(new.2) < Duration::from_millis(500),
        "the new controller flies to the end"
    );
    assert!(!alive(old.0.pid) && !alive(new.0.pid));
}

#[test]
fn hot_swap_nsmc_to_smc_equals_sim() {
    let _lock = quad_e2e::serial::shared();
    hot_swap_equals_sim("smc", &[]);
}

#[test]
fn hot_swap_to_an_external_controller_flies_on_without_a_missed_tick() {
    let _lock = quad_e2e::serial::shared();
    let pd = bin("pd-controller");
    let pd = pd.to_str().expect("utf8");
    let out = out_dir("swap-ext");
    let args = ["--scenario", "A", "--duration", "3", "--seed", "5"];
    let mut a = args.to_vec();
    a.extend_from_slice(&["--swap-controller-at", "1.5", "--to-cmd", pd]);
    run_ok("launch", &out, &a);
    assert_eq!(
        assert_continuous(&out.join("trajectory.csv")),
        3000,
        "no missed tick across the swap"
    );
    let rep = read_json(&out.join("latency.json"));
    for k in ["lost_samples", "duplicate_samples", "out_of_order_samples"] {
        assert_eq!(rep[k].as_u64(), Some(0), "{k}: {rep}");
    }
    // Before the swap it is the built-in NSMC's flight, bit for bit; after it, another law's.
    let sim = out_dir("swap-ext-sim");
    run_ok("sim", &sim, &args);
    let (x, y) = (
        std::fs::read_to_string(sim.join("trajectory.csv")).expect("sim"),
        std::fs::read_to_string(out.join("trajectory.csv")).expect("launch"),
    );
    let (xl, yl): (Vec<&str>, Vec<&str>) = (x.lines().collect(), y.lines().collect());
    assert_eq!(
        xl[..=1500],
        yl[..=1500],
        "header and ticks 0..1500 equal the unswapped flight"
    );
    assert_ne!(
        xl[1501..],
        yl[1501..],
        "from tick 1500 the external law flies"
    );
    // `sim` cannot run an external law: refused up front.
    let (code, err) = run("sim", &out_dir("swap-ext-refused"), &a);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("swap.to_cmd"), "{err}");
    assert_gone(rep["run_id"].as_str().expect("run id"));
}

// ---------------------------------------------------------------------------
// 6. Bad input, malformed samples, a diverging plant.

#[test]
fn bad_input_is_refused_in_one_line_with_exit_2_and_no_stage_started() {
    let _lock = quad_e2e::serial::shared();
    let fake = fake_stage_dir("fake-stages", None);
    let no_estimator = fake_stage_dir("fake-no-est", None);
    std::fs::remove_file(no_estimator.join("estimator")).expect("leave the estimator out");
    let empty = out_dir("empty-stage-dir");
    let under = out_dir("out-under-file");
    let file = under.join("a-file");
    std::fs::write(&file, "not a folder").expect("regular file");
    let unwritable = file.join("out");
    let (f, ne, e, uw) = (s(&fake), s(&no_estimator), s(&empty), s(&unwritable));

    // Positive control: with a valid config the fake stages are started and leave their markers.
    let ctl = out_dir("bad-control");
    let (code, err) = run(
        "launch",
        &ctl,
        &["--scenario", "A", "--duration", "0.1", "--stage-dir", f],
    );
    assert_ne!(code, Some(0), "fake stages cannot fly: {err}");
    assert!(
        wait_for(Duration::from_secs(2), || !markers(&fake).is_empty()).is_some(),
        "the markers prove a stage start"
    );
    for m in markers(&fake) {
        std::fs::remove_file(fake.join(m)).expect("remove marker");
    }

    let cases: &[(&str, &[&str], &[&str])] = &[
        ("unknown key", &["--set", "plant.bogus=1"], &["bogus"]),
        ("wrong type", &["--set", "seed=\"x\""], &["seed"]),
        (
            "zero mass",
            &["--set", "plant.params.mass_kg=0"],
            &["mass_kg"],
        ),
        (
            "negative mass",
            &["--set", "plant.params.mass_kg=-0.5"],
            &["mass_kg"],
        ),
        ("zero dt", &["--dt", "0"], &["dt_s"]),
        ("negative dt", &["--dt", "-0.001"], &["dt_s"]),
        ("NaN", &["--set", "plant.params.ix_kgm2=nan"], &["ix_kgm2"]),
        (
            "k >= 1",
            &["--set", "control.nsmc.phi.q=2.0"],
            &["phi", "q"],
        ),
        (
            "unknown controller",
            &["--controller", "lqr"],
            &["controller", "lqr"],
        ),
        ("unreachable rate", &["--rate", "1000000"], &["rate_hz"]),
        (
            "zero tick timeout",
            &["--tick-timeout-ms", "0"],
            &["tick_timeout_ms"],
        ),
        (
            "unknown failure policy",
            &["--on-stage-failure", "retry"],
            &["on_stage_failure"],
        ),
        (
            "missing controller cmd",
            &["--controller-cmd", "/nonexistent/ctl"],
            &["controller-cmd", "/nonexistent/ctl"],
        ),
        (
            "swap to unknown law",
            &["--swap-controller-at", "1", "--to", "lqr"],
            &["lqr"],
        ),
        (
            "unknown placement",
            &["--placement", "fastest"],
            &["placement", "fastest", "auto"],
        ),
        (
            "unknown event",
            &["--set", "pipeline.event=pipe"],
            &["pipeline.event", "pipe"],
        ),
        (
            "unknown cpu budget",
            &["--cpu-budget", "lazy"],
            &["cpu_budget", "lazy"],
        ),
        (
            "unknown placement in the config",
            &["--set", "pipeline.placement=fastest"],
            &["pipeline.placement", "fastest"],
        ),
    ];
    let mut failures = Vec::new();
    let mut check = |what: &str, args: Vec<&str>, names: &[&str], out: &Path, stage_dir: &Path| {
        let out_arg = if what.contains("unwritable") {
            unwritable.as_path()
        } else {
            out
        };
        let mut l = Launched::start_with_out("launch", out, out_arg, &args, &[]);
        let code = l.wait_exit(LIMIT).expect("refusal is immediate").code();
        let err = l.stderr();
        let lines: Vec<&str> = err.trim().lines().collect();
        if code != Some(2) {
            failures.push(format!("{what}: exit {code:?}, expected 2: {err}"));
        }
        if lines.len() != 1 || !lines[0].starts_with("error: ") {
            failures.push(format!("{what}: expected one `error:` line, got {lines:?}"));
        }
        for n in names {
            if !err.contains(n) {
                failures.push(format!("{what}: error does not name `{n}`: {err}"));
            }
        }
        if !markers(stage_dir).is_empty() {
            failures.push(format!(
                "{what}: a stage was started: {:?}",
                markers(stage_dir)
            ));
        }
        if out.join("trajectory.csv").exists() {
            failures.push(format!("{what}: something was flown"));
        }
        eprintln!("[faults] {what}: {}", err.trim());
    };
    for (what, extra, names) in cases {
        let out = out_dir("bad");
        let mut args = vec!["--scenario", "A", "--duration", "0.1", "--stage-dir", f];
        args.extend_from_slice(extra);
        check(what, args, names, &out, &fake);
    }
    let out = out_dir("bad");
    check(
        "empty stage dir",
        vec!["--scenario", "A", "--stage-dir", e],
        &["not found", "--stage-dir"],
        &out,
        &empty,
    );
    let out = out_dir("bad");
    check(
        "missing estimator binary",
        vec!["--scenario", "A", "--stage-dir", ne],
        &["estimator"],
        &out,
        &no_estimator,
    );
    let out = out_dir("bad");
    let args = vec!["--scenario", "A", "--stage-dir", f];
    check(
        "unwritable output folder",
        args,
        &["--out", uw],
        &out,
        &fake,
    );
    assert!(
        failures.is_empty(),
        "refusals not as required:\n{}",
        failures.join("\n")
    );
}

fn malformed(mode: &str, names: &[&str]) {
    let out = out_dir(&format!("malformed-{mode}"));
    let rogue = bin("rogue-controller");
    let cmd = rogue.to_str().expect("utf8").to_string();
    let mut l = Launched::start(
        "launch",
        &out,
        &patient(&["--scenario", "A", "--controller-cmd", &cmd]),
        &[("ROGUE_MODE", mode), ("ROGUE_AT", "50")],
    );
    l.wait_stages(3, LIMIT);
    l.wait_flying(LIMIT);
    let run_id = l.run_id.clone().expect("run id");
    let st = l.wait_exit(LIMIT).expect("finishes");
    let err = error_line(&l.stderr());
    eprintln!("[faults] ROGUE_MODE={mode}: {err}");
    assert_eq!(st.code(), Some(1), "{}", l.stderr());
    assert!(
        err.contains("malformed") && err.contains("controller"),
        "says malformed and names the controller: {err}"
    );
    for n in names {
        assert!(err.contains(n), "`{n}` in {err}");
    }
    assert_eq!(tick_in(&err), 50, "{err}");
    assert_eq!(
        assert_continuous(&out.join("trajectory.csv")),
        50,
        "the ticks before the bad sample are kept"
    );
    assert_gone(&run_id);
}

#[test]
fn a_non_finite_command_is_refused_as_malformed() {
    let _lock = quad_e2e::serial::shared();
    malformed("nan", &["non-finite"]);
}

#[test]
fn a_command_of_another_run_is_refused_as_malformed() {
    let _lock = quad_e2e::serial::shared();
    malformed("wrong_run", &["belongs to run"]);
}

#[test]
fn a_command_of_another_protocol_is_refused_as_malformed() {
    let _lock = quad_e2e::serial::shared();
    malformed("wrong_protocol", &["protocol"]);
}

#[test]
fn a_diverging_plant_says_when_and_keeps_the_rows_up_to_then() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("diverge");
    let (code, err) = run(
        "launch",
        &out,
        &[
            "--scenario",
            "A",
            "--set",
            "plant.params.paper_literal_jr=true",
        ],
    );
    let line = error_line(&err);
    eprintln!("[faults] diverging plant: {line}");
    assert_eq!(code, Some(1), "{err}");
    assert!(
        line.contains("diverged") && line.contains("t = ") && line.contains("tick "),
        "says when it diverged: {line}"
    );
    let rows = assert_continuous(&out.join("trajectory.csv"));
    assert!(
        rows > 0 && rows < 5000,
        "rows up to the divergence are kept: {rows}"
    );
    assert_eq!(tick_in(&line), rows, "{line}");
    assert_incomplete_report(&out, rows);
    // The same flight in one process diverges at the same tick and keeps the
    // same rows: the row of the last tick is complete (measured, estimated,
    // commanded); only the step to the next tick failed.
    let sim = out_dir("diverge-sim");
    let (code, sim_err) = run(
        "sim",
        &sim,
        &[
            "--scenario",
            "A",
            "--set",
            "plant.params.paper_literal_jr=true",
        ],
    );
    assert_eq!(code, Some(1));
    assert_eq!(
        tick_in(&error_line(&sim_err)),
        rows,
        "sim stops at the same tick: {sim_err}"
    );
    assert_same_trajectory(&sim, &out);
}

// ---------------------------------------------------------------------------
// 7. Isolation: concurrent runs (a run right after a crashed one: see item 1).

#[test]
fn two_runs_at_once_each_equal_their_own_sim() {
    let _lock = quad_e2e::serial::shared();
    let seeds = ["101", "202"];
    let outs: Vec<_> = seeds
        .iter()
        .map(|sd| out_dir(&format!("pair-{sd}")))
        .collect();
    let mut runs: Vec<Launched> = seeds
        .iter()
        .zip(&outs)
        .map(|(sd, o)| {
            Launched::start(
                "launch",
                o,
                &patient(&["--scenario", "B", "--duration", "5", "--seed", sd]),
                &[],
            )
        })
        .collect();
    for (r, sd) in runs.iter_mut().zip(seeds) {
        let st = r.wait_exit(LIMIT).expect("finishes");
        assert_eq!(st.code(), Some(0), "seed {sd}: {}", r.stderr());
    }
    let ids: Vec<String> = outs
        .iter()
        .map(|o| {
            read_json(&o.join("latency.json"))["run_id"]
                .as_str()
                .expect("id")
                .to_string()
        })
        .collect();
    assert_ne!(ids[0], ids[1], "distinct run ids");
    for (sd, o) in seeds.iter().zip(&outs) {
        let sim = out_dir(&format!("pair-{sd}-sim"));
        run_ok(
            "sim",
            &sim,
            &["--scenario", "B", "--duration", "5", "--seed", sd],
        );
        assert_same_trajectory(&sim, o);
        assert_eq!(assert_continuous(&o.join("trajectory.csv")), 5000);
    }
    assert!(
        std::fs::read(outs[0].join("trajectory.csv")).ok()
            != std::fs::read(outs[1].join("trajectory.csv")).ok()
    );
    for id in &ids {
        assert_gone(id);
    }
}
