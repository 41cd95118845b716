//! The exact tier: `orchestrator cost` under callgrind gives the same compute
//! counts for the same build (a gate with one run a side), and
//! `compare-cost` catches a plant that does 2 % more work a tick.

use std::process::Command;
use std::time::Duration;

use quad_e2e::{bin, out_dir, read_json, run_with_limit, stdout};

const LIMIT: Duration = Duration::from_secs(300);

fn valgrind_runs() -> bool {
    Command::new("valgrind")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// `orchestrator cost` into `out`, with `extra` loop iterations a plant tick.
fn cost(out: &std::path::Path, extra: Option<u32>) {
    let mut c = Command::new(bin("orchestrator"));
    c.args(["cost", "--duration", "0.5", "--out"]).arg(out);
    if let Some(n) = extra {
        c.env("QUADPIPE_TEST_PLANT_EXTRA_WORK", n.to_string());
    }
    let o = run_with_limit(c, LIMIT);
    assert!(
        o.status.success(),
        "{}\n{}",
        stdout(&o),
        quad_e2e::stderr(&o)
    );
}

fn per_tick(dir: &std::path::Path, line: &str) -> f64 {
    let r = read_json(&dir.join("cost.json"));
    r["lines"]
        .as_array()
        .expect("lines")
        .iter()
        .find(|l| l["name"] == line)
        .and_then(|l| l["per_tick"].as_f64())
        .unwrap_or_else(|| panic!("no line {line}"))
}

#[test]
fn cost_is_exact_across_runs_and_catches_two_percent_more_plant_work() {
    if !valgrind_runs() {
        eprintln!("skipped: valgrind is not installed (apt-get install valgrind)");
        return;
    }
    let _lock = quad_e2e::serial::shared();
    let (a, b, slow) = (out_dir("cost-a"), out_dir("cost-b"), out_dir("cost-slow"));
    cost(&a, None);
    cost(&b, None);
    // 15 iterations of a black-boxed loop: some 2 % of the plant's compute.
    cost(&slow, Some(15));
    for line in ["compute.plant", "compute.estimator", "compute.controller"] {
        let (x, y) = (per_tick(&a, line), per_tick(&b, line));
        assert!(
            (y / x - 1.0).abs() < 0.001,
            "{line}: {x} and {y} instructions a tick for the same build"
        );
    }
    let grew = per_tick(&slow, "compute.plant") / per_tick(&a, "compute.plant");
    assert!((1.01..1.05).contains(&grew), "the extra work is x{grew}");
    let junit = a.join("cost.xml");
    let same = quad_e2e::orchestrator(
        &[
            "compare-cost",
            a.to_str().expect("utf-8"),
            b.to_str().expect("utf-8"),
            "--fail-on-regression",
            "0.1",
        ],
        LIMIT,
    );
    assert!(same.status.success(), "A/A: {}", stdout(&same));
    let caught = quad_e2e::orchestrator(
        &[
            "compare-cost",
            a.to_str().expect("utf-8"),
            slow.to_str().expect("utf-8"),
            "--fail-on-regression",
            "1",
            "--junit",
            junit.to_str().expect("utf-8"),
        ],
        LIMIT,
    );
    assert_eq!(caught.status.code(), Some(1), "{}", stdout(&caught));
    assert!(
        stdout(&caught).contains("slower: compute.plant"),
        "{}",
        stdout(&caught)
    );
    let xml = std::fs::read_to_string(&junit).expect("the JUnit file");
    assert_eq!(xml.matches("<failure").count(), 1, "{xml}");
    // Another flight is not compared with this one.
    let other = out_dir("cost-other");
    let mut c = Command::new(bin("orchestrator"));
    c.args(["cost", "--duration", "0.3", "--scenario", "A", "--out"])
        .arg(&*other);
    assert!(run_with_limit(c, LIMIT).status.success());
    let refused = quad_e2e::orchestrator(
        &[
            "compare-cost",
            a.to_str().expect("utf-8"),
            other.to_str().expect("utf-8"),
        ],
        LIMIT,
    );
    assert_eq!(
        refused.status.code(),
        Some(2),
        "{}",
        quad_e2e::stderr(&refused)
    );
    assert!(quad_e2e::stderr(&refused).contains("different runs"));
}
