//! The latency report CI can gate on: a slow controller named as
//! the cause of its late ticks and `--require-realtime` exiting 3; a budget
//! that holds and one that is breached, with the JUnit file read back by
//! `junitparser` (PyPI).

use std::path::Path;
use std::time::Duration;

use quad_e2e::python::run_script;
use quad_e2e::{bin, orchestrator, out_dir, read_json, stderr, workspace_root};

const LIMIT: Duration = Duration::from_secs(120);

#[test]
fn a_5_ms_controller_at_1_khz_is_named_and_fails_require_realtime() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("slow-controller");
    let ctrl = bin("slow-controller");
    let o = orchestrator(
        &[
            "launch",
            "--scenario",
            "A",
            "--duration",
            "1.5",
            "--rate",
            "1000",
            "--tick-timeout-ms",
            "10000",
            "--controller-cmd",
            ctrl.to_str().expect("utf-8 path"),
            "--require-realtime",
            "--out",
            out.to_str().expect("utf-8 path"),
        ],
        LIMIT,
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("error: real time not held: "), "{err}");
    assert!(err.contains("stage_overrun compute.controller"), "{err}");
    let l = read_json(&out.join("latency.json"));
    let misses = l["deadline_misses"].as_u64().expect("misses");
    assert!(
        misses >= 1000,
        "a 5 ms controller at 1 kHz misses: {misses}"
    );
    let c = &l["late_ticks_by_cause"]["deadline_misses"];
    let ctrl_misses = c["stage_overrun"]["compute.controller"]
        .as_u64()
        .unwrap_or(0);
    assert!(
        ctrl_misses * 100 >= misses * 95,
        "{ctrl_misses} of {misses} misses are the controller's: {c}"
    );
    assert_eq!(l["realtime"]["held"], false);
    let md = std::fs::read_to_string(out.join("latency.md")).expect("latency.md");
    assert!(md.contains("| late ticks | stage_overrun | machine | pipeline_core | unexplained |"));
    assert!(md.contains("**real time not held: "));
    let _ = std::fs::remove_dir_all(out);
}

/// Read a JUnit file back with junitparser: `name<TAB>passed` per case.
const READ_JUNIT: &str = r#"
import sys
from junitparser import JUnitXml
for suite in JUnitXml.fromfile(sys.argv[1]):
    for case in suite:
        print(f"{case.name}\t{case.is_passed}")
"#;

#[test]
fn check_latency_holds_a_budget_and_names_the_breach_of_another() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("check-latency");
    let run = out.join("run");
    let o = orchestrator(
        &[
            "launch",
            "--scenario",
            "A",
            "--duration",
            "0.5",
            "--tick-timeout-ms",
            "10000",
            "--out",
            run.to_str().expect("utf-8 path"),
        ],
        LIMIT,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let l = read_json(&run.join("latency.json"));
    let floor = l["floor"]["raw_hop_p50_ns"].as_u64().expect("a floor");
    let e2e = l["histograms"]["tick.end_to_end"]["p50_ns"]
        .as_u64()
        .expect("e2e");
    assert!(
        floor > 0 && e2e > floor,
        "floor {floor} ns, end to end {e2e} ns"
    );
    // Limits from the run's own figures: 2x above holds, 2x below is breached.
    let held = e2e as f64 * 2.0 / floor as f64;
    let breached = e2e as f64 / 2.0 / 1000.0;
    let budget = out.join("budget.toml");
    std::fs::write(
        &budget,
        format!(
            "[[budget]]\nhistogram = \"tick.end_to_end\"\npercentile = \"p50\"\nmax_floor = {held}\n\n\
             [[budget]]\nhistogram = \"tick.end_to_end\"\npercentile = \"p50\"\nmax_us = {breached}\n"
        ),
    )
    .expect("budget");
    let junit = out.join("budget.xml");
    let summary = out.join("summary.md");
    let check = |relative_only: bool| {
        let mut c = std::process::Command::new(bin("orchestrator"));
        c.args(["check-latency", run.to_str().expect("utf-8")])
            .args(["--budget", budget.to_str().expect("utf-8")])
            .args(["--junit", junit.to_str().expect("utf-8")])
            .env("GITHUB_STEP_SUMMARY", &summary);
        if relative_only {
            c.arg("--relative-only");
        }
        quad_e2e::run_with_limit(c, LIMIT)
    };
    let all = check(false);
    assert_eq!(all.status.code(), Some(1), "{}", stderr(&all));
    assert!(
        stderr(&all).contains("1 of 2 latency budget lines breached: tick.end_to_end p50 = "),
        "{}",
        stderr(&all)
    );
    let cases = run_script(READ_JUNIT, &[junit.to_str().expect("utf-8")]);
    assert!(
        cases.status.success(),
        "{}",
        String::from_utf8_lossy(&cases.stderr)
    );
    let text = String::from_utf8_lossy(&cases.stdout).to_string();
    let got: Vec<(&str, &str)> = text.lines().filter_map(|l| l.split_once('\t')).collect();
    assert_eq!(got.len(), 2, "{text}");
    assert!(got[0].0.contains("x floor") && got[0].1 == "True", "{text}");
    assert!(got[1].0.ends_with(" us") && got[1].1 == "False", "{text}");
    let rel = check(true);
    assert_eq!(rel.status.code(), Some(0), "{}", stderr(&rel));
    let s = std::fs::read_to_string(&summary).expect("job summary");
    assert_eq!(s.matches("### Latency budget").count(), 2, "{s}");
    // Repeats: a copy of the run whose end-to-end median is 4 times as long
    // (a neighbour's burst) breaks the relative line alone, and holds beside
    // the real run, which the report says.
    let noisy = out.join("run-noisy");
    std::fs::create_dir_all(&noisy).expect("mkdir");
    let mut l2 = l.clone();
    l2["histograms"]["tick.end_to_end"]["p50_ns"] = (e2e * 4).into();
    std::fs::write(noisy.join("latency.json"), l2.to_string()).expect("write");
    let repeats = |dirs: &[&Path]| {
        let mut c = std::process::Command::new(bin("orchestrator"));
        c.arg("check-latency").args(dirs).arg("--relative-only");
        c.args(["--budget", budget.to_str().expect("utf-8")]);
        quad_e2e::run_with_limit(c, LIMIT)
    };
    let alone = repeats(&[&noisy]);
    assert_eq!(alone.status.code(), Some(1), "{}", stderr(&alone));
    let both = repeats(&[&noisy, &run]);
    assert_eq!(both.status.code(), Some(0), "{}", stderr(&both));
    let said = quad_e2e::stdout(&both);
    assert!(said.contains("held in 1 of 2 repeats"), "{said}");
    // A budget naming a histogram that does not exist is refused (exit 2).
    std::fs::write(
        &budget,
        "[[budget]]\nhistogram = \"tick.e2e\"\npercentile = \"p50\"\nmax_us = 1\n",
    )
    .expect("budget");
    let bad = check(false);
    assert_eq!(bad.status.code(), Some(2), "{}", stderr(&bad));
    // The shipped budget parses and its relative lines can be checked.
    let shipped = workspace_root().join("budgets/latency.toml");
    let o = orchestrator(
        &[
            "check-latency",
            run.to_str().expect("utf-8"),
            "--budget",
            shipped.to_str().expect("utf-8"),
            "--relative-only",
        ],
        LIMIT,
    );
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(out);
}

/// A lockstep flight of the slow controller with `spin_us` of added compute
/// per step (and no sleep), its results in `dir`.
fn fly_spinning(dir: &Path, spin_us: u32) {
    let mut c = std::process::Command::new(bin("orchestrator"));
    c.args(["launch", "--scenario", "A", "--duration", "3"])
        .args(["--tick-timeout-ms", "10000"])
        .arg("--controller-cmd")
        .arg(bin("slow-controller"))
        .arg("--out")
        .arg(dir)
        .env("SLOW_CONTROLLER_US", "0")
        .env("SLOW_CONTROLLER_SPIN_US", spin_us.to_string());
    let o = quad_e2e::run_with_limit(c, LIMIT);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

/// `compare-latency`, gating the chain and the controller's compute;
/// `chain_only`: show those two alone.
fn compare_latency(
    base: &str,
    new: &str,
    json: &Path,
    fail_pct: &str,
    chain_only: bool,
) -> std::process::Output {
    let mut a = vec![
        "compare-latency",
        base,
        new,
        "--fail-on-regression",
        fail_pct,
        "--json",
        json.to_str().expect("utf-8"),
        "--gate",
        "tick.end_to_end",
        "--gate",
        "compute.controller",
        // Lockstep `auto` may settle another shape on a loaded machine; the
        // refusal itself is tested in quad_latency::shape.
        "--allow-different-shape",
    ];
    if chain_only {
        a.extend([
            "--histogram",
            "tick.end_to_end",
            "--histogram",
            "compute.controller",
        ]);
    }
    orchestrator(&a, LIMIT)
}

/// The verdict of one histogram in a `compare-latency --json` file.
fn verdict(json: &Path, histogram: &str) -> String {
    let rows = read_json(json);
    let row = rows
        .as_array()
        .expect("an array of rows")
        .iter()
        .find(|r| r["histogram"] == histogram)
        .unwrap_or_else(|| panic!("no {histogram} in {rows}"));
    row["verdict"].as_str().expect("a verdict").to_string()
}

/// Four repeats a side, interleaved, on a machine of its own (the exclusive
/// lock): two runs of one build differ by up to 2x in single hops here, so
/// the same-build check judges the chain and the controller's compute.
#[test]
fn compare_latency_reads_the_same_build_as_same_and_50_us_of_compute_as_slower() {
    let _lock = quad_e2e::serial::exclusive();
    let out = out_dir("compare-latency");
    let run = |name: &str| out.join(name).to_str().expect("utf-8").to_string();
    const REPEATS: usize = 4;
    for i in 1..=REPEATS {
        fly_spinning(Path::new(&run(&format!("base{i}"))), 0);
        fly_spinning(Path::new(&run(&format!("again{i}"))), 0);
        fly_spinning(Path::new(&run(&format!("slowed{i}"))), 50);
    }
    let side = |k: &str| {
        (1..=REPEATS)
            .map(|i| run(&format!("{k}{i}")))
            .collect::<Vec<_>>()
            .join(",")
    };
    let (base, again, slowed) = (side("base"), side("again"), side("slowed"));

    let same_json = out.join("same.json");
    let same = compare_latency(&base, &again, &same_json, "50", true);
    let said = quad_e2e::stdout(&same);
    assert_eq!(same.status.code(), Some(0), "{said}\n{}", stderr(&same));
    assert!(said.contains("4 and 4 repeats"), "{said}");
    assert!(said.contains("no regression beyond 50 %"), "{said}");
    for h in ["tick.end_to_end", "compute.controller"] {
        let v = verdict(&same_json, h);
        assert!(v != "unknown" && v != "slower", "{h}: {v}\n{said}");
    }

    let slow_json = out.join("slowed.json");
    let slow = compare_latency(&base, &slowed, &slow_json, "20", false);
    assert_eq!(slow.status.code(), Some(1), "{}", quad_e2e::stdout(&slow));
    let err = stderr(&slow);
    assert!(
        err.contains("slower by more than 20 % beyond the noise"),
        "{err}"
    );
    assert!(err.contains("compute.controller p50 x"), "{err}");
    assert_eq!(verdict(&slow_json, "compute.controller"), "slower");
    let rows = read_json(&slow_json);
    let chain = rows
        .as_array()
        .expect("rows")
        .iter()
        .find(|r| r["histogram"] == "tick.end_to_end")
        .expect("the chain");
    let ratio = chain["ratio_p50"].as_f64().expect("a ratio");
    assert!(ratio > 1.2, "50 us more per tick: end to end x{ratio}");
}
