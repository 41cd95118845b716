//! `orchestrator compare`: one row per controller, valid overlay plots, refusals.

use std::path::Path;
use std::time::Duration;

use e2e_tests::{orchestrator, out_dir, stderr, stdout};

const LIMIT: Duration = Duration::from_secs(300);

/// A PNG file checked chunk by chunk: signature, IHDR first with a non-zero
/// size, IDAT present, IEND last, every chunk inside the file.
fn check_png(p: &Path) {
    let b = std::fs::read(p).unwrap_or_else(|e| panic!("read {}: {e}", p.display()));
    assert!(
        b.len() > 8 && &b[..8] == b"\x89PNG\r\n\x1a\n",
        "{} lacks the PNG signature",
        p.display()
    );
    let mut i = 8;
    let mut kinds = Vec::new();
    while i + 12 <= b.len() {
        let len = u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]) as usize;
        let kind = String::from_utf8_lossy(&b[i + 4..i + 8]).into_owned();
        assert!(
            i + 12 + len <= b.len(),
            "{}: chunk {kind} runs past the end",
            p.display()
        );
        if kind == "IHDR" {
            let w = u32::from_be_bytes([b[i + 8], b[i + 9], b[i + 10], b[i + 11]]);
            let h = u32::from_be_bytes([b[i + 12], b[i + 13], b[i + 14], b[i + 15]]);
            assert!(w > 0 && h > 0, "{}: {w}x{h}", p.display());
        }
        kinds.push(kind);
        i += 12 + len;
    }
    assert_eq!(
        kinds.first().map(String::as_str),
        Some("IHDR"),
        "{}: {kinds:?}",
        p.display()
    );
    assert_eq!(
        kinds.last().map(String::as_str),
        Some("IEND"),
        "{}: {kinds:?}",
        p.display()
    );
    assert!(
        kinds.iter().any(|k| k == "IDAT"),
        "{}: no image data",
        p.display()
    );
    assert_eq!(i, b.len(), "{}: trailing bytes", p.display());
}

#[test]
fn compare_scenario_a_has_one_row_per_controller_and_valid_plots() {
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
