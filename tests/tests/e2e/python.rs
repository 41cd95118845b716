//! Controllers written in Python with the `quadpipe` SDK (python/quadpipe),
//! and outside readers of a running pipeline: the wire mirrors against
//! `orchestrator wire-schema`, the Python NSMC against the Rust one, a hot
//! swap to Python in flight, and a foreign reader that can neither attach to
//! the chain nor stop the run. (A killed Python controller: faults.rs.)

use std::path::PathBuf;
use std::time::Duration;

use quad_e2e::python::{python, run_script};
use quad_e2e::{
    assert_continuous, bin, leftovers, out_dir, read_json, run_processes, stdout, wait_for,
    workspace_root, Launched,
};

const LIMIT: Duration = Duration::from_secs(120);
/// A tick deadline a busy machine cannot miss (a Python process starts slowly).
const PATIENT: [&str; 2] = ["--tick-timeout-ms", "10000"];

fn example(name: &str) -> String {
    let script: PathBuf = workspace_root().join("python/examples").join(name);
    format!("{} {}", python().display(), script.display())
}

fn run_ok(sub: &str, out: &std::path::Path, args: &[&str]) -> Launched {
    let mut a = args.to_vec();
    if sub == "launch" {
        a.extend_from_slice(&PATIENT);
    }
    let mut l = Launched::start(sub, out, &a, &[]);
    let st = l.wait_exit(LIMIT).expect("run finishes");
    assert_eq!(st.code(), Some(0), "{sub} {a:?}: {}", l.stderr());
    l
}

/// Column `col` of every row of a trajectory.csv.
fn column(p: &std::path::Path, col: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(p).expect("trajectory.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let i = header.iter().position(|h| *h == col).expect("column");
    lines
        .map(|l| l.split(',').nth(i).expect("field").parse().expect("number"))
        .collect()
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn assert_gone(run_id: &str) {
    let clean = wait_for(Duration::from_secs(1), || {
        run_processes(run_id).is_empty() && leftovers(run_id).is_empty()
    });
    assert!(
        clean.is_some(),
        "run {run_id} left {:?} / {:?}",
        run_processes(run_id),
        leftovers(run_id)
    );
}

#[test]
fn python_mirrors_match_the_wire_schema() {
    let _lock = quad_e2e::serial::shared();
    let o = quad_e2e::orchestrator(&["wire-schema"], LIMIT);
    assert!(o.status.success(), "{}", quad_e2e::stderr(&o));
    let schema: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("JSON");
    let py = run_script(
        r#"
import json
from quadpipe import wire
out = {"protocol": wire.PROTOCOL_VERSION, "types": {}}
for name, cls in wire.TYPES.items():
    size, align, fields = wire.layout(cls)
    out["types"][name] = {"type_name": cls.type_name(), "size": size, "align": align,
                          "fields": [[n, o, s] for n, o, s in fields]}
out["consts"] = [wire.FLAG_STOP, wire.FLAG_ERROR, wire.ERROR_DIVERGED, wire.ERROR_MALFORMED,
                 wire.ERROR_INTERNAL, wire.TICK_STEP, wire.TICK_STOP, wire.PROTOCOL_EXIT_BASE,
                 wire.CONTROLLER, wire.MAX_OBSERVERS, wire.OBSERVER_BUFFER]
print(json.dumps(out))
"#,
        &[],
    );
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let mirror: serde_json::Value = serde_json::from_slice(&py.stdout).expect("JSON");
    assert_eq!(mirror["protocol"], schema["protocol"]);
    let types = schema["types"].as_array().expect("types");
    assert_eq!(
        types.len(),
        mirror["types"].as_object().expect("mirrored types").len(),
        "every Rust wire type has a Python mirror"
    );
    for t in types {
        let name = t["name"].as_str().expect("name");
        let m = &mirror["types"][name];
        assert!(m.is_object(), "no Python mirror of {name}");
        for k in ["type_name", "size", "align"] {
            assert_eq!(m[k], t[k], "{name}.{k}");
        }
        let rust: Vec<(String, u64, u64)> = t["fields"]
            .as_array()
            .expect("fields")
            .iter()
            .map(|f| {
                (
                    f["name"].as_str().expect("n").to_string(),
                    f["offset"].as_u64().expect("o"),
                    f["size"].as_u64().expect("s"),
                )
            })
            .collect();
        let py: Vec<(String, u64, u64)> = m["fields"]
            .as_array()
            .expect("fields")
            .iter()
            .map(|f| {
                (
                    f[0].as_str().expect("n").to_string(),
                    f[1].as_u64().expect("o"),
                    f[2].as_u64().expect("s"),
                )
            })
            .collect();
        assert_eq!(py, rust, "{name}: fields (name, offset, size)");
    }
    let pairs = |k: &str| -> Vec<u64> {
        schema[k]
            .as_array()
            .expect("pairs")
            .iter()
            .map(|p| p[1].as_u64().expect("value"))
            .collect()
    };
    let mut want = pairs("flags");
    want.extend(pairs("error_codes"));
    want.extend(pairs("tick_kinds"));
    want.push(schema["protocol_exit_base"].as_u64().expect("base"));
    want.push(3); // stage id of the controller
    want.push(schema["max_observers"].as_u64().expect("observers"));
    want.push(schema["observer_buffer"].as_u64().expect("buffer"));
    let got: Vec<u64> = mirror["consts"]
        .as_array()
        .expect("consts")
        .iter()
        .map(|v| v.as_u64().expect("u64"))
        .collect();
    assert_eq!(got, want, "protocol constants");
}

/// `python/examples/nsmc.py` flies scenario A byte for byte like the Rust
/// NSMC (`sim`): the same trajectory.csv.
#[test]
fn python_nsmc_flies_scenario_a_like_the_rust_nsmc() {
    let _lock = quad_e2e::serial::shared();
    let args = ["--scenario", "A", "--seed", "3"];
    let sim = out_dir("py-nsmc-sim");
    run_ok("sim", &sim, &args);
    let out = out_dir("py-nsmc");
    let cmd = example("nsmc.py");
    let mut a = args.to_vec();
    a.extend_from_slice(&["--controller-cmd", &cmd]);
    run_ok("launch", &out, &a);
    let (s, l) = (sim.join("trajectory.csv"), out.join("trajectory.csv"));
    assert_eq!(assert_continuous(&l), 5000);
    let mut worst = 0.0_f64;
    for col in ["phi", "theta", "psi", "phidot", "thetadot", "psidot"] {
        worst = worst.max(max_diff(&column(&s, col), &column(&l, col)));
    }
    let thrust = max_diff(&column(&s, "u4"), &column(&l, "u4"));
    // The same IEEE-754 operations in the same order: the same bits.
    assert!(
        std::fs::read(&s).expect("sim") == std::fs::read(&l).expect("launch"),
        "trajectory.csv of the Python NSMC differs from the Rust NSMC's: \
         max |angle or rate difference| {worst:e} rad, thrust {thrust:e} N"
    );
    let rep = read_json(&out.join("latency.json"));
    assert_eq!(rep["lost_samples"].as_u64(), Some(0), "{rep}");
    assert_gone(rep["run_id"].as_str().expect("run id"));
}

#[test]
fn hot_swap_to_the_python_pd_flies_like_the_rust_pd() {
    let _lock = quad_e2e::serial::shared();
    let args = ["--scenario", "A", "--duration", "3", "--seed", "5"];
    let swap_to = |tag: &str, to: &str| {
        let out = out_dir(tag);
        let mut a = args.to_vec();
        a.extend_from_slice(&["--swap-controller-at", "1.5", "--to-cmd", to]);
        run_ok("launch", &out, &a);
        out
    };
    let py = swap_to("py-swap", &example("pd.py"));
    let rust_pd = bin("pd-controller");
    let rust = swap_to("py-swap-rust", rust_pd.to_str().expect("utf8"));
    let (p, r) = (py.join("trajectory.csv"), rust.join("trajectory.csv"));
    assert_eq!(
        assert_continuous(&p),
        3000,
        "no missed tick across the swap"
    );
    let rep = read_json(&py.join("latency.json"));
    for k in ["lost_samples", "duplicate_samples", "out_of_order_samples"] {
        assert_eq!(rep[k].as_u64(), Some(0), "{k}: {rep}");
    }
    let mut worst = 0.0_f64;
    for col in ["phi", "theta", "z", "u1", "u4"] {
        worst = worst.max(max_diff(&column(&p, col), &column(&r, col)));
    }
    eprintln!("[python] swap to pd.py vs swap to pd-controller: max difference {worst:e}");
    assert!(worst <= 1e-9, "Python PD strays {worst:e} from the Rust PD");
    // And the swap did change the law: after 1.5 s it is not the NSMC's flight.
    let sim = out_dir("py-swap-sim");
    run_ok("sim", &sim, &args);
    let (a, b) = (column(&sim.join("trajectory.csv"), "u1"), column(&p, "u1"));
    assert_eq!(a[..1500], b[..1500], "the NSMC flies until the swap");
    assert_ne!(a[1500..], b[1500..], "the Python PD flies after it");
    assert_gone(rep["run_id"].as_str().expect("run id"));
}

/// Python: refused on the chain's `command` service; then an observer of
/// `telemetry` that reads 50 samples and dies without cleaning up.
const FOREIGN_READER: &str = r#"
import os, sys, time
import iceoryx2 as iox
from quadpipe import wire
run = int(sys.argv[1], 16)
iox.set_log_level_from_env_or(iox.LogLevel.Fatal)
node = iox.NodeBuilder.new().create(iox.ServiceType.Ipc)
try:
    svc = node.service_builder(iox.ServiceName.new(wire.service_name(run, "command"))) \
        .publish_subscribe(wire.CommandMsg).open()
    sub = svc.subscriber_builder().create()
    print("ATTACHED to command", flush=True)
except Exception as e:
    print("REFUSED command:", type(e).__name__, e, flush=True)
svc = node.service_builder(iox.ServiceName.new(wire.service_name(run, "telemetry"))) \
    .publish_subscribe(wire.TelemetryMsg).open()
sub = svc.subscriber_builder().create()
ticks = []
deadline = time.monotonic() + 20
while len(ticks) < 50 and time.monotonic() < deadline:
    s = sub.receive()
    if s is None:
        time.sleep(0.0005)
        continue
    ticks.append(s.payload().contents.header.tick)
print("READ", len(ticks), ticks[0] if ticks else -1, ticks[-1] if ticks else -1, flush=True)
os._exit(0)  # dies with its ports still attached
"#;

#[test]
fn a_foreign_reader_is_refused_and_an_observer_cannot_stop_the_run() {
    let _lock = quad_e2e::serial::shared();
    // Real time, 4 s: long enough for the reader to start and read.
    let args = ["--scenario", "B", "--duration", "4", "--seed", "4"];
    let out = out_dir("py-foreign");
    let mut a = args.to_vec();
    a.extend_from_slice(&["--rate", "1000"]);
    a.extend_from_slice(&PATIENT);
    let mut l = Launched::start("launch", &out, &a, &[]);
    l.wait_stages(3, Duration::from_secs(20));
    l.wait_flying(Duration::from_secs(20));
    let run_id = l.run_id.clone().expect("run id");
    let reader = run_script(FOREIGN_READER, &[&run_id]);
    let said = String::from_utf8_lossy(&reader.stdout).to_string();
    eprintln!(
        "[python] foreign reader: {said}{}",
        String::from_utf8_lossy(&reader.stderr)
    );
    assert!(said.contains("REFUSED command"), "{said}");
    assert!(!said.contains("ATTACHED"), "{said}");
    let read: Vec<i64> = said
        .lines()
        .find_map(|l| l.strip_prefix("READ "))
        .expect("READ line")
        .split(' ')
        .map(|v| v.parse().expect("number"))
        .collect();
    assert_eq!(read[0], 50, "the observer got 50 telemetry samples: {said}");
    assert_eq!(
        read[2] - read[1],
        49,
        "50 consecutive ticks (it kept up): {said}"
    );
    let st = l.wait_exit(LIMIT).expect("the run ends");
    assert_eq!(st.code(), Some(0), "the run flies on: {}", l.stderr());
    assert_eq!(assert_continuous(&out.join("trajectory.csv")), 4000);
    let rep = read_json(&out.join("latency.json"));
    assert_eq!(rep["lost_samples"].as_u64(), Some(0), "{rep}");
    let sim = out_dir("py-foreign-sim");
    run_ok("sim", &sim, &args);
    quad_e2e::assert_same_trajectory(&sim, &out);
    assert_gone(&run_id);
}

#[test]
fn the_latency_log_reads_back_with_the_pypi_hdrhistogram_reader() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("py-hlog");
    run_ok("launch", &out, &["--scenario", "B", "--duration", "3"]);
    let rep = read_json(&out.join("latency.json"));
    let log = out.join("latency.hlog");
    let py = run_script(
        r#"
import json, sys
from hdrh.histogram import HdrHistogram
from hdrh.log import HistogramLogReader
reader = HistogramLogReader(sys.argv[1], HdrHistogram(1, 60_000_000_000, 2))
merged = {}
while True:
    h = reader.get_next_interval_histogram()
    if h is None:
        break
    tag = h.get_tag()
    if tag not in merged:
        merged[tag] = HdrHistogram(1, 60_000_000_000, 2)
    merged[tag].add(h)
print(json.dumps({t: [h.get_total_count(), h.get_value_at_percentile(50)] for t, h in merged.items()}))
"#,
        &[log.to_str().expect("utf8")],
    );
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let got: serde_json::Value = serde_json::from_slice(&py.stdout).expect("JSON");
    let hists = rep["histograms"].as_object().expect("histograms");
    assert!(got.as_object().is_some_and(|g| g.len() >= 10), "{got}");
    for (tag, v) in got.as_object().expect("tags") {
        let want = &hists[tag];
        assert_eq!(v[0].as_u64(), want["count"].as_u64(), "{tag}: count");
        // The log's intervals have 2 significant digits, the report's totals 3.
        let (p50, want_p50) = (
            v[1].as_f64().expect("p50"),
            want["p50_ns"].as_f64().expect("p50"),
        );
        assert!(
            (p50 - want_p50).abs() <= 0.02 * want_p50 + 1.0,
            "{tag}: p50 {p50} in the log against {want_p50} in latency.json"
        );
    }
}

/// A controller program in the run's output folder: `body` after the imports
/// of the SDK and of `python/examples/pd.py`; its command is
/// `<python> <script> <args>`.
fn controller_script(out: &std::path::Path, body: &str, args: &str) -> String {
    let examples = workspace_root().join("python/examples");
    let script = out.join("mine.py");
    let text = format!(
        "import sys\nsys.path.insert(0, {:?})\nfrom pd import Pd\nfrom quadpipe import run, user_args\n{body}",
        examples.display().to_string()
    );
    std::fs::write(&script, text).expect("write the controller script");
    format!("{} {} {args}", python().display(), script.display())
}

/// `--controller-cmd "python mine.py --kp 30"` must not be refused with
/// "unknown argument `--kp`"; the user's arguments reach the user's program.
#[test]
fn a_python_controllers_own_arguments_reach_it() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("py-user-args");
    let body = r#"
import argparse
parser = argparse.ArgumentParser()
parser.add_argument("--kp", type=float, required=True)
opts = parser.parse_args(user_args())  # exits 2 on anything but --kp

class Mine(Pd):
    def __init__(self, job):
        super().__init__(job)
        sys.stderr.write(f"USER ARGS {self.args} ARGV {sys.argv[1:]} KP {opts.kp}\n")

if __name__ == "__main__":
    run(Mine)
"#;
    let cmd = controller_script(&out, body, "--kp 30");
    let l = run_ok(
        "launch",
        &out,
        &[
            "--scenario",
            "A",
            "--duration",
            "0.2",
            "--controller-cmd",
            &cmd,
        ],
    );
    let err = l.stderr();
    assert!(
        err.contains("USER ARGS ['--kp', '30'] ARGV ['--kp', '30'] KP 30.0"),
        "{err}"
    );
    let rep = read_json(&out.join("latency.json"));
    assert_gone(rep["run_id"].as_str().expect("run id"));
}

/// `print()` in a controller reaches the orchestrator's stderr while the run flies, and
/// the report on stdout stays the orchestrator's alone; the run is labelled
/// by the controller's command, not by the built-in law it replaced.
#[test]
fn a_python_controllers_prints_reach_stderr_and_the_run_is_labelled_by_its_command() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("py-prints");
    let body = r#"
class Mine(Pd):
    def step(self, est, ref):
        if est.tick == 50:
            print(f"USER PRINT at tick {est.tick}")
        return super().step(est, ref)

if __name__ == "__main__":
    run(Mine)
"#;
    let cmd = controller_script(&out, body, "");
    let l = run_ok(
        "launch",
        &out,
        &[
            "--scenario",
            "A",
            "--duration",
            "0.2",
            "--controller-cmd",
            &cmd,
        ],
    );
    let (err, stdout) = (l.stderr(), l.stdout());
    assert!(err.contains("USER PRINT at tick 50"), "stderr: {err}");
    assert!(!stdout.contains("USER PRINT"), "stdout: {stdout}");
    assert!(
        stdout.contains(&format!("controller {cmd} observer")),
        "stdout: {stdout}"
    );
    let rep = read_json(&out.join("latency.json"));
    assert_eq!(rep["controller"].as_str(), Some(cmd.as_str()));
    let m = read_json(&out.join("metrics.json"));
    assert_eq!(m["controller"].as_str(), Some(cmd.as_str()));
    assert_gone(rep["run_id"].as_str().expect("run id"));
}

/// An exception in `step` is the controller's: its traceback, then its
/// type and message at its tick, then the orchestrator's line naming the
/// stage and the tick (and no "internal error").
#[test]
fn an_exception_in_a_python_step_shows_its_traceback() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("py-raises");
    let body = r#"
class Mine(Pd):
    def step(self, est, ref):
        if est.tick == 100:
            self.broken(est.tick)
        return super().step(est, ref)

    def broken(self, tick):
        return {}["gain"]

if __name__ == "__main__":
    run(Mine)
"#;
    let cmd = controller_script(&out, body, "");
    let mut a = vec![
        "--scenario",
        "A",
        "--duration",
        "0.5",
        "--controller-cmd",
        &cmd,
    ];
    a.extend_from_slice(&PATIENT);
    let mut l = Launched::start("launch", &out, &a, &[]);
    let st = l.wait_exit(LIMIT).expect("the run ends");
    let err = l.stderr();
    assert!(!st.success(), "{err}");
    let traceback = err.find("Traceback (most recent call last):");
    let named = err.find("error: the controller's step raised KeyError at tick 100: 'gain'");
    let orchestrator = err.find(
        "stage controller failed at tick 100: the controller reported its own error \
         (its message above says what)",
    );
    assert!(err.contains("in broken"), "{err}");
    assert!(!err.contains("internal error"), "{err}");
    assert!(
        traceback.is_some() && named.is_some() && orchestrator.is_some(),
        "{err}"
    );
    assert!(
        traceback < named && named < orchestrator,
        "in this order: {err}"
    );
    let rep = read_json(&out.join("latency.json"));
    assert_gone(rep["run_id"].as_str().expect("run id"));
}

/// A command that is not 4 numbers (the string "1234", which Python would
/// read digit by digit) is refused at its tick: the run fails there, and no
/// row of the trajectory flies `u = [1, 2, 3, 4]`.
#[test]
fn a_python_command_that_is_a_string_is_refused_at_its_tick() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("py-string-command");
    let body = r#"
class Mine(Pd):
    def step(self, est, ref):
        if est.tick == 100:
            return "1234"
        return super().step(est, ref)

if __name__ == "__main__":
    run(Mine)
"#;
    let cmd = controller_script(&out, body, "");
    let mut a = vec![
        "--scenario",
        "A",
        "--duration",
        "0.5",
        "--controller-cmd",
        &cmd,
    ];
    a.extend_from_slice(&PATIENT);
    let mut l = Launched::start("launch", &out, &a, &[]);
    let st = l.wait_exit(LIMIT).expect("the run ends");
    let err = l.stderr();
    assert!(!st.success(), "{err}");
    assert!(
        err.contains(
            "error: the controller's command of tick 100 is refused: `u` is a list, a tuple \
             or a numpy array of numbers, got str '1234'"
        ),
        "{err}"
    );
    assert!(
        err.contains("stage controller failed at tick 100: "),
        "{err}"
    );
    let u1 = column(&out.join("trajectory.csv"), "u1");
    assert!(
        !u1.is_empty() && u1.len() <= 100,
        "{} rows: ticks 0-99 flew",
        u1.len()
    );
    assert!(u1.iter().all(|&x| x != 1.0), "u1 = 1 flew");
    let rep = read_json(&out.join("latency.json"));
    assert_gone(rep["run_id"].as_str().expect("run id"));
}

/// A Python controller that sleeps 5 ms in `step` at 1 kHz: its
/// late ticks are the controller's compute (`stage_overrun
/// compute.controller`), the run ends with `real time not held` and
/// `--require-realtime` makes that exit 3.
#[test]
fn a_slow_python_controller_is_named_as_the_cause_of_its_late_ticks() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("py-slow");
    let body = r#"
import time

class Slow(Pd):
    def step(self, est, ref):
        time.sleep(0.005)
        return super().step(est, ref)

if __name__ == "__main__":
    run(Slow)
"#;
    let cmd = controller_script(&out, body, "");
    let mut a = vec![
        "--scenario",
        "A",
        "--duration",
        "0.5",
        "--rate",
        "1000",
        "--require-realtime",
        "--controller-cmd",
        &cmd,
    ];
    a.extend_from_slice(&PATIENT);
    let mut l = Launched::start("launch", &out, &a, &[]);
    let st = l.wait_exit(LIMIT).expect("the run ends");
    let err = l.stderr();
    assert_eq!(st.code(), Some(3), "{err}");
    assert!(err.contains("error: real time not held: "), "{err}");
    assert!(err.contains("stage_overrun compute.controller"), "{err}");
    let rep = read_json(&out.join("latency.json"));
    let misses = rep["deadline_misses"].as_u64().expect("misses");
    assert!(misses >= 400, "a 5 ms controller at 1 kHz misses: {misses}");
    let c = &rep["late_ticks_by_cause"]["deadline_misses"];
    let by_it = c["stage_overrun"]["compute.controller"]
        .as_u64()
        .unwrap_or(0);
    assert!(by_it * 100 >= misses * 95, "{by_it} of {misses}: {c}");
    assert_gone(rep["run_id"].as_str().expect("run id"));
}
