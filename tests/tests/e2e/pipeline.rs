//! `orchestrator launch`: real processes over iceoryx2. The strongest test
//! of the project: the pipeline computes exactly what the libraries compute.

use std::path::Path;
use std::time::Duration;

use quad_e2e::{bin, leftovers, orchestrator, out_dir, processes_mentioning, read_json, stderr};

const LIMIT: Duration = Duration::from_secs(180);

/// Run `orchestrator <cmd>`; `launch` gets a tick deadline a busy machine
/// cannot miss, so these tests run beside others (none of them is about timing).
fn run(cmd: &str, out: &Path, args: &[&str]) -> std::process::Output {
    let mut a = vec![cmd, "--out", out.to_str().expect("utf8")];
    a.extend_from_slice(args);
    if cmd == "launch" {
        a.extend_from_slice(&["--tick-timeout-ms", "10000"]);
    }
    let o = orchestrator(&a, LIMIT);
    assert!(o.status.success(), "{cmd} {args:?} failed: {}", stderr(&o));
    o
}

/// After a clean run: every sample accounted for, no stage left, nothing of the run in shared memory.
fn assert_clean_run(out: &Path, ticks: u64) -> serde_json::Value {
    let l = read_json(&out.join("latency.json"));
    assert_eq!(l["complete"], true, "{l}");
    assert_eq!(l["ticks_completed"].as_u64(), Some(ticks));
    for k in ["lost_samples", "duplicate_samples", "out_of_order_samples"] {
        assert_eq!(l[k].as_u64(), Some(0), "{k} must be 0: {l}");
    }
    for h in [
        "hop.orchestrator_to_plant",
        "compute.plant",
        "hop.plant_to_estimator",
        "hop.estimator_to_controller",
        "hop.controller_to_orchestrator",
        "tick.end_to_end",
    ] {
        assert_eq!(
            l["histograms"][h]["count"].as_u64(),
            Some(ticks),
            "{h} counts every tick"
        );
        assert!(
            l["histograms"][h]["p50_ns"].as_u64().is_some_and(|v| v > 0),
            "{h} has a median"
        );
    }
    let run_id = l["run_id"].as_str().expect("run id").to_string();
    let procs = processes_mentioning(&run_id);
    assert!(procs.is_empty(), "stage processes left: {procs:?}");
    let left = leftovers(&run_id);
    assert!(left.is_empty(), "iceoryx2 resources left behind: {left:?}");
    for f in [
        "latency.md",
        "latency.hlog",
        "metrics.json",
        "trajectory.csv",
    ] {
        assert!(
            std::fs::metadata(out.join(f))
                .map(|m| m.len() > 0)
                .unwrap_or(false),
            "{f} written"
        );
    }
    l
}

fn same_bytes(a: &Path, b: &Path) {
    let x = std::fs::read(a.join("trajectory.csv")).expect("csv a");
    let y = std::fs::read(b.join("trajectory.csv")).expect("csv b");
    assert!(!x.is_empty());
    if x != y {
        let first = x
            .split(|c| *c == b'\n')
            .zip(y.split(|c| *c == b'\n'))
            .position(|(p, q)| p != q);
        panic!(
            "trajectories differ (first differing line {first:?}): {} vs {}",
            a.display(),
            b.display()
        );
    }
}

#[test]
fn launch_equals_sim_bit_for_bit_for_every_controller() {
    let _lock = quad_e2e::serial::shared();
    for (ctl, scenario, dur) in [
        ("nsmc", "A", "2"),
        ("smc", "A", "2"),
        ("pid", "A", "2"),
        ("nsmc", "B", "3"),
    ] {
        let (s, l) = (
            out_dir(&format!("eq-sim-{ctl}")),
            out_dir(&format!("eq-launch-{ctl}")),
        );
        let args = [
            "--scenario",
            scenario,
            "--controller",
            ctl,
            "--seed",
            "42",
            "--duration",
            dur,
        ];
        run("sim", &s, &args);
        run("launch", &l, &args);
        same_bytes(&s, &l);
        let ticks = dur.parse::<u64>().expect("duration") * 1000;
        assert_clean_run(&l, ticks);
    }
}

#[test]
fn launch_with_other_observers_and_integrator_equals_sim() {
    let _lock = quad_e2e::serial::shared();
    let args = [
        "--scenario",
        "C",
        "--controller",
        "smc",
        "--observer",
        "gyro",
        "--integrator",
        "rk4",
        "--duration",
        "1.5",
        "--seed",
        "3",
    ];
    let (s, l) = (out_dir("eq2-sim"), out_dir("eq2-launch"));
    run("sim", &s, &args);
    run("launch", &l, &args);
    same_bytes(&s, &l);
}

#[test]
fn real_time_run_keeps_the_rate_and_reports_jitter() {
    let _lock = quad_e2e::serial::shared();
    let l = out_dir("rt");
    run(
        "launch",
        &l,
        &["--scenario", "A", "--duration", "1", "--rate", "1000"],
    );
    let rep = assert_clean_run(&l, 1000);
    assert_eq!(rep["mode"], "realtime");
    let j = &rep["histograms"]["tick.start_jitter"];
    assert_eq!(j["count"].as_u64(), Some(1000), "jitter recorded per tick");
    let wall = rep["loop_wall_s"].as_f64().expect("wall");
    assert!(
        wall > 0.95,
        "1000 ticks at 1 kHz take about 1 s, not {wall} s"
    );
    assert!(
        rep["deadline_misses"].as_u64().is_some(),
        "deadline misses counted"
    );
    // The same flight as lockstep and as sim: the clock does not change the result.
    let s = out_dir("rt-sim");
    run("sim", &s, &["--scenario", "A", "--duration", "1"]);
    same_bytes(&s, &l);
}

#[test]
fn an_external_controller_binary_can_be_swapped_in() {
    let _lock = quad_e2e::serial::shared();
    let l = out_dir("ext");
    let pd = bin("pd-controller");
    let cmd = pd.to_str().expect("utf8").to_string();
    run("launch", &l, &["--scenario", "A", "--controller-cmd", &cmd]);
    let j = assert_clean_run(&l, 5000);
    // An outside stage may be Python: auto keeps iceoryx2's default event.
    assert_eq!(j["event"], "socket", "{j}");
    assert!(
        j["event_reason"]
            .as_str()
            .is_some_and(|r| r.contains("outside stage")),
        "{j}"
    );
    let m = read_json(&l.join("metrics.json"));
    let phi = m["metrics"]["phi"]["final_error"].as_f64().expect("phi");
    let theta = m["metrics"]["theta"]["final_error"]
        .as_f64()
        .expect("theta");
    assert!(
        phi < 0.02 && theta < 0.02,
        "the PD controller levels the vehicle from 17 deg: {phi} {theta}"
    );
    // It is really another law: the trajectory differs from the built-in NSMC's.
    let s = out_dir("ext-sim");
    run("sim", &s, &["--scenario", "A"]);
    assert_ne!(
        std::fs::read(s.join("trajectory.csv")).ok(),
        std::fs::read(l.join("trajectory.csv")).ok()
    );
}

/// `--controller-cmd "pd-controller --kp 30"`: the template controller gets
/// its own arguments (the stage options appended by the orchestrator kept
/// apart), and they change its flight; the default gain given explicitly
/// flies the default flight, byte for byte.
#[test]
fn a_rust_controller_takes_its_own_arguments() {
    let _lock = quad_e2e::serial::shared();
    let pd = bin("pd-controller");
    let pd = pd.to_str().expect("utf8");
    let fly = |tag: &str, cmd: &str| {
        let out = out_dir(tag);
        run(
            "launch",
            &out,
            &[
                "--scenario",
                "A",
                "--duration",
                "1",
                "--controller-cmd",
                cmd,
            ],
        );
        assert_clean_run(&out, 1000);
        let csv = std::fs::read(out.join("trajectory.csv")).expect("trajectory");
        (out, csv)
    };
    let (_d, default) = fly("args-default", pd);
    let (_e, explicit) = fly("args-kp25", &format!("{pd} --kp 25"));
    let (_f, stiffer) = fly("args-kp30", &format!("{pd} --kp 30 --kd 10"));
    assert!(default == explicit, "--kp 25 is the default gain");
    assert!(default != stiffer, "--kp 30 flies another flight");
}

#[test]
fn latency_markdown_is_a_readable_table() {
    let _lock = quad_e2e::serial::shared();
    let l = out_dir("md");
    run("launch", &l, &["--scenario", "A", "--duration", "0.5"]);
    let md = std::fs::read_to_string(l.join("latency.md")).expect("md");
    assert!(md.contains("| tick.end_to_end |"), "{md}");
    assert!(md.contains("placement"), "{md}");
    let hlog = std::fs::read_to_string(l.join("latency.hlog")).expect("hlog");
    assert!(
        hlog.contains("Tag=tick.end_to_end"),
        "interval log carries tagged intervals"
    );
}

/// Every shape a run may fly (every placement preset, blocking
/// and yielding, both wake-up events) flies the same ticks as `sim`, loses
/// no sample and leaves nothing behind.
#[test]
fn every_placement_wait_and_event_equals_sim() {
    let _lock = quad_e2e::serial::shared();
    let args = ["--scenario", "A", "--seed", "7", "--duration", "0.5"];
    let s = out_dir("shape-sim");
    run("sim", &s, &args);
    for placement in ["one-core", "alternate", "orch-alone", "unpinned"] {
        for wait in ["yield", "block"] {
            for event in ["futex", "socket"] {
                let l = out_dir(&format!("shape-{placement}-{wait}-{event}"));
                let mut a = args.to_vec();
                let ev = format!("pipeline.event={event}");
                a.extend_from_slice(&["--placement", placement, "--wait", wait, "--set", &ev]);
                run("launch", &l, &a);
                same_bytes(&s, &l);
                let j = assert_clean_run(&l, 500);
                assert_eq!(j["placement_name"], placement, "{j}");
                assert_eq!(j["wait_strategy"], wait, "{j}");
                assert_eq!(j["event"], event, "{j}");
                assert_eq!(j["event_reason"], "pipeline.event", "{j}");
                assert_eq!(j["placement_auto"], serde_json::Value::Null, "fixed: {j}");
            }
        }
    }
}

/// The shape `auto` chose (from its candidates' figures) is the one the run
/// flew, `latency.md` says so, and the run still equals `sim`; in lockstep
/// and in real time with either CPU budget.
#[test]
fn auto_states_its_choice_flies_it_and_equals_sim() {
    let _lock = quad_e2e::serial::shared();
    let args = ["--scenario", "A", "--seed", "7", "--duration", "0.5"];
    let s = out_dir("auto-sim");
    run("sim", &s, &args);
    let modes: [(&str, &[&str], &str); 3] = [
        ("lockstep", &[], "(auto, lockstep: the highest tick rate"),
        (
            "rt-idle",
            &["--rate", "1000"],
            "(auto, real time: the lowest tail (p99, or p90 of under 500 rounds) with cpu budget idle",
        ),
        (
            "rt-busy",
            &["--rate", "1000", "--cpu-budget", "busy"],
            "(auto, real time: the lowest tail (p99, or p90 of under 500 rounds) with cpu budget busy",
        ),
    ];
    for (tag, extra, goal) in modes {
        let l = out_dir(&format!("auto-{tag}"));
        let mut a = args.to_vec();
        a.extend_from_slice(extra);
        run("launch", &l, &a);
        same_bytes(&s, &l);
        let j = assert_clean_run(&l, 500);
        assert_eq!(j["placement_setting"], "auto", "{j}");
        assert_eq!(j["event"], "futex", "every stage is ours: {j}");
        let auto = &j["placement_auto"];
        let cands = auto["candidates"].as_array().expect("candidates");
        assert!(cands.len() >= 3, "two cores or more: {auto}");
        let chosen = auto["chosen"].as_u64().expect("a choice") as usize;
        let c = &cands[chosen]["candidate"];
        assert_eq!(c["placement"], j["placement_name"], "flew the choice: {j}");
        let flown = j["wait_strategy"].as_str().expect("wait");
        assert_eq!(c["wait"], flown, "flew the choice: {j}");
        if tag == "rt-idle" {
            // The real-time default: `ahead`, its lead and period settled
            // before the candidates were measured with it.
            assert!(
                flown.starts_with("ahead:") && flown.ends_with("@1000000ns"),
                "{j}"
            );
            let lead = j["ahead"]["lead_us"].as_u64().expect("the lead");
            assert!(
                (20..=250).contains(&lead),
                "between its floor and a quarter period: {j}"
            );
            let md = std::fs::read_to_string(l.join("latency.md")).expect("latency.md");
            assert!(md.contains("`ahead` waits: awake"), "{md}");
        }
        if tag == "lockstep" {
            assert_eq!(j["ahead"], serde_json::Value::Null, "{j}");
        }
        let md = std::fs::read_to_string(l.join("latency.md")).expect("latency.md");
        assert!(md.contains(goal), "{md}");
        assert!(md.contains("| chosen |"), "{md}");
        assert!(md.contains("wake-up event: futex (auto"), "{md}");
    }
}
