//! `flight.mcap`, read back with the PyPI `mcap` reader and its protobuf
//! decoder (`mcap_read.py` beside this file): channels, schemas, message
//! counts, log times, values against `trajectory.csv`, and the same flight
//! messages from `sim` and `launch`.

use std::path::Path;
use std::time::Duration;

use quad_e2e::{orchestrator, out_dir, python, read_json, stderr};

const LIMIT: Duration = Duration::from_secs(180);

/// The reader script: prints one JSON report of the run folders it is given.
const READER: &str = include_str!("mcap_read.py");

/// Every flight channel and its schema (both modes).
const FLIGHT_CHANNELS: [(&str, &str); 8] = [
    ("/pose", "foxglove.PoseInFrame"),
    ("/tf", "foxglove.FrameTransform"),
    ("/reference_pose", "foxglove.PoseInFrame"),
    ("/state", "quadpipe.v1.TrueState"),
    ("/measurement", "quadpipe.v1.Measurement"),
    ("/estimate", "quadpipe.v1.Estimate"),
    ("/command", "quadpipe.v1.Command"),
    ("/reference", "quadpipe.v1.Reference"),
];

fn fly(cmd: &str, out: &Path, args: &[&str]) {
    let mut a = vec![cmd, "--out", out.to_str().expect("utf8")];
    a.extend_from_slice(args);
    if cmd == "launch" {
        a.extend_from_slice(&["--tick-timeout-ms", "10000"]);
    }
    let o = orchestrator(&a, LIMIT);
    assert!(o.status.success(), "{cmd} {args:?} failed: {}", stderr(&o));
}

/// Run the reader on `dirs`; its JSON report.
fn read_back(dirs: &[&Path]) -> serde_json::Value {
    let args: Vec<&str> = dirs.iter().map(|d| d.to_str().expect("utf8")).collect();
    let o = python::run_script(READER, &args);
    assert!(
        o.status.success(),
        "the mcap reader failed on {dirs:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("the reader prints JSON")
}

/// The 3-D view's channels, written on every 10th tick (100 Hz of
/// simulated time at dt = 1 ms; `quad_record::mcap::SCENE_RATE_HZ`).
const SCENE: [&str; 3] = ["/pose", "/tf", "/reference_pose"];
const SCENE_EVERY: u64 = 10;

/// One run's report: the channels `want`, one message per tick on each
/// (per 10th tick on [`SCENE`]'s), and the reference path once; protobuf in zstd chunks, log times
/// `0 .. (ticks - 1) dt`, every compared value equal to trajectory.csv's.
fn assert_run(r: &serde_json::Value, want: &[(&str, &str)], ticks: u64, dt_ns: u64) {
    assert_eq!(r["problem_count"], 0, "problems: {}", r["problems"]);
    assert_eq!(r["csv_rows"].as_u64(), Some(ticks));
    let counts = r["counts"].as_object().expect("counts");
    assert_eq!(counts.len(), want.len() + 1, "channels: {counts:?}");
    assert_eq!(r["counts"]["/trajectory"].as_u64(), Some(1), "{counts:?}");
    assert_eq!(r["schemas"]["/trajectory"], "foxglove.SceneUpdate");
    assert!(r["trajectory_points"].as_u64().is_some_and(|n| n > 2));
    let of = |topic: &str| {
        if SCENE.contains(&topic) {
            ticks.div_ceil(SCENE_EVERY)
        } else {
            ticks
        }
    };
    for (topic, schema) in want {
        assert_eq!(
            r["counts"][topic].as_u64(),
            Some(of(topic)),
            "{topic}: {counts:?}"
        );
        assert_eq!(r["schemas"][topic], *schema, "schema of {topic}");
    }
    assert_eq!(r["schema_encodings"], serde_json::json!(["protobuf"]));
    assert_eq!(r["message_encodings"], serde_json::json!(["protobuf"]));
    assert_eq!(r["compressions"], serde_json::json!(["zstd"]));
    // The target: at most 800 bytes per tick, summary and path included.
    let per_tick = r["bytes"].as_u64().expect("bytes") as f64 / ticks as f64;
    assert!(per_tick <= 800.0, "{per_tick:.0} bytes per tick");
    assert_eq!(r["start_ns"].as_u64(), Some(0));
    assert_eq!(r["end_ns"].as_u64(), Some((ticks - 1) * dt_ns));
    // ~0.8 kB per tick before compression in 256 KiB chunks: more than one
    // chunk, so the file is chunked as it is written.
    assert!(
        r["chunks"].as_u64().is_some_and(|c| c > 1),
        "{}",
        r["chunks"]
    );
    for topic in [
        "/pose",
        "/tf",
        "/state",
        "/estimate",
        "/command",
        "/reference",
    ] {
        assert!(
            r["compared"][topic]
                .as_u64()
                .is_some_and(|n| n >= of(topic)),
            "{topic}: every message compared with trajectory.csv: {}",
            r["compared"]
        );
    }
}

#[test]
fn flight_mcap_reads_back_with_the_mcap_reader_and_agrees_with_the_trajectory() {
    let _lock = quad_e2e::serial::shared();
    let (s, l) = (out_dir("mcap-sim"), out_dir("mcap-launch"));
    let args = ["--scenario", "A", "--seed", "7", "--duration", "4"];
    fly("sim", &s, &args);
    fly("launch", &l, &args);
    let m = read_json(&s.join("metrics.json"));
    let ticks = m["ticks_completed"].as_u64().expect("ticks");
    assert_eq!(ticks, 4000);
    let dt_ns = (m["dt_s"].as_f64().expect("dt") * 1e9).round() as u64;
    let report = read_back(&[&s, &l]);
    let runs = report["runs"].as_array().expect("runs");
    assert_run(&runs[0], &FLIGHT_CHANNELS, ticks, dt_ns);
    let mut with_timing = FLIGHT_CHANNELS.to_vec();
    with_timing.push(("/timing", "quadpipe.v1.TickTiming"));
    assert_run(&runs[1], &with_timing, ticks, dt_ns);
    assert_eq!(
        runs[1]["timing_with_start_jitter"], 0,
        "lockstep has no deadlines"
    );
    assert_eq!(
        report["same_flight_messages"], true,
        "sim and launch must write the same messages on every channel but /timing"
    );
}

#[test]
fn no_mcap_writes_no_flight_log_and_the_same_trajectory() {
    let _lock = quad_e2e::serial::shared();
    let (with, without) = (out_dir("mcap-on"), out_dir("mcap-off"));
    let args = ["--scenario", "C", "--duration", "0.3"];
    fly("sim", &with, &args);
    fly("sim", &without, &[&args[..], &["--no-mcap"]].concat());
    assert!(with.join("flight.mcap").exists());
    assert!(!without.join("flight.mcap").exists(), "--no-mcap wrote one");
    let csv = |d: &Path| std::fs::read(d.join("trajectory.csv")).expect("csv");
    assert_eq!(csv(&with), csv(&without));
    let m = read_json(&without.join("metrics.json"));
    assert_eq!(m["config"]["record"]["mcap"], false, "{}", m["config"]);
}

#[test]
fn a_real_time_launch_logs_every_ticks_start_jitter() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("mcap-rt");
    fly(
        "launch",
        &out,
        &["--scenario", "A", "--duration", "0.4", "--rate", "1000"],
    );
    let report = read_back(&[&out]);
    let r = &report["runs"][0];
    assert_eq!(r["problem_count"], 0, "problems: {}", r["problems"]);
    assert_eq!(r["counts"]["/timing"].as_u64(), Some(400));
    assert_eq!(r["timing_with_start_jitter"].as_u64(), Some(400));
}
