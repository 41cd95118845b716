//! The plots of a results folder: flight figures from typed rows read back
//! from trajectory.csv, latency figures from latency.hlog; every PNG decodes.

use quad_flight::config::{self, parse_set, Overrides, Scenario};
use quad_flight::flight;
use quad_plot as plot;
use quad_record as report;

#[test]
fn flight_plots_of_a_short_scenario_a_run_are_valid_pngs() {
    let o = Overrides {
        scenario: Some(Scenario::A),
        config_file: None,
        sets: ["duration_s=1.0"]
            .iter()
            .map(|s| parse_set(s).expect("set"))
            .collect(),
    };
    let cfg = config::load(&o).expect("valid test config");
    let (rows, err) = flight::run(&cfg);
    assert!(err.is_none(), "flight completes: {err:?}");
    let dir = std::env::temp_dir().join(format!("plots-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    report::write_flight_rows(&dir, &cfg, &rows, None, "sim").expect("write flight");

    // As `plot DIR` draws them: typed rows read back from trajectory.csv.
    let back = plot::read_dir_rows(&dir).expect("rows of trajectory.csv");
    assert_eq!(back.len(), rows.len(), "a 1 s flight keeps every row");
    let files =
        plot::write_flight_plots(&dir, &plot::run_label(&cfg), &back).expect("flight plots");
    let pngs: Vec<_> = files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "png"))
        .collect();
    for stem in [
        "fig5_attitude",
        "fig6_path3d",
        "fig7_xy",
        "fig8_position",
        "controls",
        "observer_error",
    ] {
        assert!(
            pngs.iter()
                .any(|p| p.file_stem().is_some_and(|s| s == stem)),
            "{stem}.png written: {files:?}"
        );
    }
    for f in &files {
        let bytes = std::fs::read(f).expect("read plot");
        assert!(!bytes.is_empty(), "{} is empty", f.display());
        if f.extension().is_some_and(|e| e == "png") {
            assert_eq!(
                &bytes[..8],
                b"\x89PNG\r\n\x1a\n",
                "{} has the PNG signature",
                f.display()
            );
            let img = image::open(f).expect("the PNG decodes");
            let (w, h) = (img.width(), img.height());
            assert!(w > 0 && h > 0, "{} is {w}x{h}", f.display());
        } else {
            let text = String::from_utf8(bytes).expect("svg is text");
            assert!(
                text.contains("<svg") && text.contains("</svg>"),
                "{} is an SVG document",
                f.display()
            );
        }
    }
    // No latency log in a sim folder: no latency plots, no error.
    assert!(plot::write_latency_plots(&dir)
        .expect("no log is fine")
        .is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn latency_plots_of_a_logged_run_decode_and_sum_every_interval() {
    use quad_latency::{Metric, Recorder};
    let dir = std::env::temp_dir().join(format!("latency-plots-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    // Three seconds of a 1 kHz run: jitter 1..=50 us, end-to-end 20 us.
    let t0 = 1_000_000_000u64;
    let mut rec = Recorder::new(t0);
    let n = 3000u64;
    for k in 0..n {
        rec.record(Metric::StartJitter, 1_000 * (1 + k % 50));
        rec.record(Metric::EndToEnd, 20_000);
        rec.tick(t0 + (k + 1) * 1_000_000);
    }
    rec.finish(t0 + (n + 1) * 1_000_000);
    rec.write_hlog(&dir.join("latency.hlog"), std::time::SystemTime::now())
        .expect("write hlog");

    let s = plot::summarize(&dir.join("latency.hlog")).expect("read hlog");
    let total = |tag: &str| {
        s.totals
            .iter()
            .find(|(t, _)| t == tag)
            .map(|(_, h)| h.len())
    };
    assert_eq!(
        total(Metric::StartJitter.name()),
        Some(n),
        "every sample read back"
    );
    assert_eq!(total(Metric::EndToEnd.name()), Some(n));
    assert!(
        s.start_jitter.len() >= 3,
        "one jitter point per interval: {:?}",
        s.start_jitter
    );
    assert!(s
        .start_jitter
        .iter()
        .all(|j| j.max_us >= 49.0 && j.max_us <= 51.0));

    let files = plot::write_latency_plots(&dir).expect("latency plots");
    for stem in ["latency_percentiles", "jitter_over_time"] {
        let png = dir.join(format!("{stem}.png"));
        assert!(files.contains(&png), "{stem}.png written: {files:?}");
        let img = image::open(&png).expect("the PNG decodes");
        assert!(img.width() > 0 && img.height() > 0);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn errors_name_the_file_and_keep_their_source() {
    let dir = std::env::temp_dir().join(format!("plot-errs-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let traj = dir.join("trajectory.csv");

    // No trajectory.csv: the I/O error, with the path.
    match plot::read_dir_rows(&dir) {
        Err(e @ plot::PlotError::Io { .. }) => {
            let io = std::error::Error::source(&e)
                .and_then(|s| s.downcast_ref::<std::io::Error>())
                .expect("keeps the io::Error");
            assert_eq!(io.kind(), std::io::ErrorKind::NotFound);
            assert!(e
                .to_string()
                .starts_with(&format!("reading {}: ", traj.display())));
        }
        other => panic!("expected an I/O error, got {other:?}"),
    }

    // A header and no row.
    let o = Overrides {
        scenario: Some(Scenario::A),
        config_file: None,
        sets: vec![parse_set("duration_s=0.1").expect("set")],
    };
    let cfg = config::load(&o).expect("valid test config");
    let (rows, _) = flight::run(&cfg);
    report::write_flight_rows(&dir, &cfg, &rows, None, "sim").expect("write flight");
    let text = std::fs::read_to_string(&traj).expect("trajectory.csv");
    let header = text.lines().next().expect("header line");
    std::fs::write(&traj, format!("{header}\n")).expect("truncate");
    let e = plot::read_dir_rows(&dir).expect_err("no rows");
    assert!(
        matches!(&e, plot::PlotError::NoRows(p) if *p == traj),
        "{e:?}"
    );
    assert_eq!(e.to_string(), format!("{} has no rows", traj.display()));

    // Flight figures of nothing.
    let e = plot::write_flight_plots(&dir, "", &[]).expect_err("no rows");
    assert!(matches!(e, plot::PlotError::Empty), "{e:?}");

    // A latency log that is not one: the byte where parsing stopped.
    let hlog = dir.join("latency.hlog");
    std::fs::write(&hlog, "this is not an interval log\n").expect("write");
    let e = plot::for_each_interval(&hlog, &mut |_| {}).expect_err("bad log");
    assert!(
        matches!(&e, quad_latency::hlog::HlogError::IntervalLog { path, .. } if *path == hlog),
        "{e:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
