//! `orchestrator compare`: one row per controller, valid overlay plots, refusals.

use std::path::Path;
use std::time::Duration;

use quad_e2e::{orchestrator, out_dir, stderr, stdout};

const LIMIT: Duration = Duration::from_secs(300);

/// A PNG file that decodes fully (the `image` crate) to a non-empty picture.
fn check_png(p: &Path) {
    let img = image::open(p).unwrap_or_else(|e| panic!("{} does not decode: {e}", p.display()));
    assert!(
        img.width() > 0 && img.height() > 0,
        "{}: {}x{}",
        p.display(),
        img.width(),
        img.height()
    );
}

#[test]
fn compare_scenario_a_has_one_row_per_controller_and_valid_plots() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("compare-a");
    let o = orchestrator(
        &[
            "compare",
            "--scenario",
            "A",
            "--out",
            out.to_str().expect("utf8"),
        ],
        LIMIT,
    );
    assert!(o.status.success(), "compare failed: {}", stderr(&o));
    let md = std::fs::read_to_string(out.join("compare.md")).expect("compare.md");
    let rows: Vec<&str> = md.lines().filter(|l| l.starts_with("| A |")).collect();
    assert_eq!(rows.len(), 4, "one row per controller:\n{md}");
    for (c, ob) in [
        ("nsmc", "smo"),
        ("smc", "fd"),
        ("smc", "gyro"),
        ("pid", "gyro"),
    ] {
        assert!(
            rows.iter()
                .any(|r| r.starts_with(&format!("| A | {c} | {ob} |"))),
            "row {c}/{ob} in\n{md}"
        );
        let d = out.join("A").join(format!("{c}-{ob}"));
        assert!(
            d.join("trajectory.csv").is_file() && d.join("metrics.json").is_file(),
            "{} has the run",
            d.display()
        );
    }
    assert!(stdout(&o).contains("| A | nsmc | smo |"), "table printed");
    assert!(
        md.contains("chattering u1+u2") && md.contains("chattering_u1_u2_per_s"),
        "chattering named for what it sums, as in metrics.json:\n{md}"
    );
    let m: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("A").join("nsmc-smo").join("metrics.json"))
            .expect("metrics.json"),
    )
    .expect("json");
    let c = &m["metrics"];
    let sum = c["chattering_per_s"][0].as_f64().expect("u1")
        + c["chattering_per_s"][1].as_f64().expect("u2");
    assert_eq!(c["chattering_u1_u2_per_s"].as_f64(), Some(sum));
    let written: Vec<String> = stdout(&o)
        .lines()
        .filter_map(|l| l.strip_prefix("wrote "))
        .filter(|f| f.ends_with(".png"))
        .map(String::from)
        .collect();
    assert!(
        written.iter().any(|f| f.ends_with("attitude.png")),
        "roll/pitch overlay written: {written:?}"
    );
    for f in &written {
        check_png(Path::new(f));
    }
}

#[test]
fn compare_refuses_bad_options_with_exit_code_2() {
    let _lock = quad_e2e::serial::shared();
    for args in [
        &["--scenario", "D"][..],
        &["--set", "plant.params.mass_kg=-1"][..],
        &["--duration", "-1"][..],
    ] {
        let out = out_dir("compare-bad");
        let mut a = vec!["compare", "--out", out.to_str().expect("utf8")];
        a.extend_from_slice(args);
        let o = orchestrator(&a, LIMIT);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let err = stderr(&o);
        assert_eq!(
            err.trim().lines().count(),
            1,
            "{args:?}: one-line message, got {err}"
        );
    }
}
