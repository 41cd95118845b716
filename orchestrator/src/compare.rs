//! Controller comparison: every controller (nsmc + smo, smc + fd,
//! smc + gyro, pid + gyro) flown on the same scenario with the same seed,
//! so with the same disturbance and noise realisation; in process by
//! default, or through the multi-process pipeline with `--pipeline`.
//!
//! Writes `DIR/<scenario>/<controller>-<observer>/{trajectory.csv,metrics.json}`
//! (and in pipeline mode the latency report), the overlay figures
//! `DIR/<scenario>/*.png|svg` and the table `DIR/compare.md`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use plotters::prelude::SeriesLabelPosition;
use quad_common::idx;

use crate::cli::fmt_f64;
use crate::config::{self, parse_set, FlightConfig, Overrides, Scenario};
use crate::flight::{self, Row};
use crate::latency::Metric;
use crate::metrics::Metrics;
use crate::plot::{self, Panel, Series, PALETTE, REF_COLOR};
use crate::{pipeline, report};

/// `orchestrator compare`.
#[derive(Debug, Clone, clap::Args)]
pub struct CompareArgs {
    /// Scenario to fly: A, B, C or all.
    #[arg(long, default_value = "all")]
    pub scenario: String,
    /// Seed of the disturbance and noise generators (the same for every controller).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Flight duration [s] (default: the scenario's).
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Fly through the multi-process pipeline (lockstep unless `--set pipeline.rate_hz=..`).
    #[arg(long)]
    pub pipeline: bool,
    /// Output folder.
    #[arg(long, default_value = "compare")]
    pub out: PathBuf,
    /// Override any config value for every run: `--set plant.noise.enabled=false` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

/// The controller / observer pairs compared, in table order.
pub const RUNS: [(&str, &str); 4] = [
    ("nsmc", "smo"),
    ("smc", "fd"),
    ("smc", "gyro"),
    ("pid", "gyro"),
];

/// One flown run.
pub struct RunResult {
    pub scenario: Scenario,
    pub controller: &'static str,
    pub observer: &'static str,
    pub seed: u64,
    pub dir: PathBuf,
    pub rows: Vec<Row>,
    pub metrics: Metrics,
    pub error: Option<String>,
    /// Pipeline mode: end-to-end tick latency p50 [ns].
    pub e2e_p50_ns: Option<u64>,
}

impl RunResult {
    pub fn name(&self) -> String {
        format!("{}-{}", self.controller, self.observer)
    }
    fn legend(&self) -> String {
        format!("{} + {}", self.controller, self.observer)
    }
}

fn usage(msg: &str) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(2)
}

/// Parse `--scenario`.
pub fn scenarios(s: &str) -> Result<Vec<Scenario>, String> {
    if s.eq_ignore_ascii_case("all") {
        return Ok(Scenario::ALL.to_vec());
    }
    s.parse::<Scenario>()
        .map(|s| vec![s])
        .map_err(|e| format!("--scenario: {e}, or all"))
}

/// The config of one run.
pub fn run_config(
    a: &CompareArgs,
    s: Scenario,
    controller: &str,
    observer: &str,
) -> Result<FlightConfig, String> {
    let mut sets = Vec::new();
    if let Some(seed) = a.seed {
        sets.push(("seed".to_string(), seed.to_string()));
    }
    if let Some(d) = a.duration {
        sets.push(("duration_s".to_string(), fmt_f64(d)));
    }
    for s in &a.sets {
        sets.push(parse_set(s).map_err(|e| e.to_string())?);
    }
    sets.push(("controller".into(), format!("\"{controller}\"")));
    sets.push(("observer".into(), format!("\"{observer}\"")));
    config::load(&Overrides {
        scenario: Some(s),
        config_file: None,
        sets,
    })
    .map_err(|e| e.to_string())
}

/// `orchestrator compare ...`.
pub fn cli(a: &CompareArgs) -> ExitCode {
    let scen = match scenarios(&a.scenario) {
        Ok(s) => s,
        Err(e) => return usage(&e.to_string()),
    };
    // Build and check every config before anything flies.
    let mut plan = Vec::new();
    for &s in &scen {
        for (c, o) in RUNS {
            match run_config(a, s, c, o) {
                Ok(cfg) => plan.push((s, c, o, cfg)),
                Err(e) => return usage(&e.to_string()),
            }
        }
    }
    let cmds = if a.pipeline {
        let cfg = &plan[0].3;
        match pipeline::stage_commands(cfg).and_then(|c| pipeline::check_placement(cfg).map(|_| c))
        {
            Ok(c) => Some(c),
            Err(e) => return usage(&e.to_string()),
        }
    } else {
        None
    };
    if let Err(e) = std::fs::create_dir_all(&a.out) {
        return usage(&format!(
            "--out {}: cannot create folder: {e}",
            a.out.display()
        ));
    }
    if let Err(e) = plot::ensure_font() {
        return usage(&e);
    }

    let progress = crate::progress::Progress::new(plan.len() as u64, "compare");
    let mut results: Vec<RunResult> = Vec::new();
    for (i, (s, c, o, cfg)) in plan.iter().enumerate() {
        progress.set_label(&format!("compare {} {c}-{o}", s.name()));
        let dir = a.out.join(s.name()).join(format!("{c}-{o}"));
        if let Err(e) = std::fs::create_dir_all(&dir) {
            progress.finish();
            eprintln!("error: cannot create {}: {e}", dir.display());
            return ExitCode::from(1);
        }
        let r = match &cmds {
            None => {
                let (rows, err) = flight::run(cfg);
                let err = err.map(|e| e.to_string());
                report::write_flight(&dir, cfg, &rows, err.clone(), "sim")
                    .map(|m| (rows, m, err, None))
            }
            Some(cmds) => {
                let started = std::time::SystemTime::now();
                let outcome = pipeline::launch(cfg, cmds, &mut |_| true);
                let err = outcome.error.as_ref().map(|e| e.to_string());
                let h = outcome.latency.histogram(Metric::EndToEnd);
                let p50 = (!h.is_empty()).then(|| h.value_at_quantile(0.5));
                report::write_flight(&dir, cfg, &outcome.rows, err.clone(), "launch")
                    .and_then(|m| {
                        crate::latency::report::write_latency(&dir, cfg, &outcome, started)
                            .map(|_| m)
                    })
                    .map(|m| (outcome.rows, m, err, p50))
            }
        };
        let (rows, metrics, error, e2e_p50_ns) = match r {
            Ok(v) => v,
            Err(e) => {
                progress.finish();
                eprintln!("error: writing results to {}: {e}", dir.display());
                return ExitCode::from(1);
            }
        };
        results.push(RunResult {
            scenario: *s,
            controller: c,
            observer: o,
            seed: cfg.seed,
            dir,
            rows,
            metrics,
            error,
            e2e_p50_ns,
        });
        progress.set(i as u64 + 1);
    }
    progress.finish();

    let md = table(&results, a.pipeline);
    if let Err(e) = std::fs::write(a.out.join("compare.md"), &md) {
        eprintln!("error: writing {}: {e}", a.out.join("compare.md").display());
        return ExitCode::from(1);
    }
    println!("{md}");
    let mut files = vec![a.out.join("compare.md")];
    for &s in &scen {
        let runs: Vec<&RunResult> = results.iter().filter(|r| r.scenario == s).collect();
        match overlay_plots(&a.out.join(s.name()), s, &runs) {
            Ok(mut f) => files.append(&mut f),
            Err(e) => {
                eprintln!("error: plots of scenario {}: {e}", s.name());
                return ExitCode::from(1);
            }
        }
    }
    for r in &results {
        println!("wrote {}/{{trajectory.csv,metrics.json}}", r.dir.display());
        if let Some(e) = &r.error {
            eprintln!("warning: scenario {} {}: {e}", r.scenario.name(), r.name());
        }
    }
    for f in &files {
        println!("wrote {}", f.display());
    }
    ExitCode::SUCCESS
}

fn opt(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.3}"))
}

/// Euclidean norm of the x, y, z values of a metric; in scenario A (the
/// horizontal loop open, x and y left to drift) the z value alone.
fn pos_norm(s: Scenario, m: &Metrics, f: impl Fn(&crate::metrics::ChannelMetrics) -> f64) -> f64 {
    if s == Scenario::A {
        return f(&m.z).abs();
    }
    (f(&m.x).powi(2) + f(&m.y).powi(2) + f(&m.z).powi(2)).sqrt()
}

/// The comparison table (markdown).
pub fn table(results: &[RunResult], pipeline: bool) -> String {
    let mut s = String::from("## Controller comparison\n\n");
    s.push_str("Same seed (same disturbance and noise) for every controller of a scenario. Settling: 2 % band of the true angle around the desired one (`-`: never settled). Position errors: Euclidean norm over x, y, z of the per-axis RMS / final (last second) error; scenario A: z only (its horizontal loop is open, x and y drift). Chattering: total variation of u1 plus u2 per second.\n\n");
    s.push_str("| scenario | controller | observer | settling 2% φ [s] | settling 2% θ [s] | RMS position error [m] | final position error [m] | chattering u1+u2 [N/s] |");
    if pipeline {
        s.push_str(" end-to-end tick p50 [µs] |");
    }
    s.push_str(" status |\n|---|---|---|---:|---:|---:|---:|---:|");
    if pipeline {
        s.push_str("---:|");
    }
    s.push_str("---|\n");
    for r in results {
        let m = &r.metrics;
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.4} | {:.4} | {:.3} |",
            r.scenario.name(),
            r.controller,
            r.observer,
            opt(m.phi.settling_time_s),
            opt(m.theta.settling_time_s),
            pos_norm(r.scenario, m, |c| c.rms_error),
            pos_norm(r.scenario, m, |c| c.final_error),
            m.chattering_per_s[0] + m.chattering_per_s[1],
        ));
        if pipeline {
            s.push_str(&format!(
                " {} |",
                r.e2e_p50_ns
                    .map_or("-".into(), |v| format!("{:.2}", v as f64 / 1000.0))
            ));
        }
        let status = match &r.error {
            None => "ok".to_string(),
            Some(e) => format!("stopped: {}", e.replace('|', "/")),
        };
        s.push_str(&format!(" {status} |\n"));
    }
    s
}

/// Column of a run's rows.
fn colv(rows: &[Row], f: impl Fn(&Row) -> f64) -> Vec<f64> {
    rows.iter().map(f).collect()
}

/// The overlay figures of one scenario, into `dir`: A: `attitude` (roll and
/// pitch); B, C: `xy`, `position` (x, y, z); all: `u1`.
pub fn overlay_plots(dir: &Path, s: Scenario, runs: &[&RunResult]) -> Result<Vec<PathBuf>, String> {
    let mut files = Vec::new();
    let Some(first) = runs.iter().find(|r| !r.rows.is_empty()) else {
        return Ok(files);
    };
    let t_ref = colv(&first.rows, |r| r.t_s);
    let ts = "time t [s]";
    let title = |what: &str| {
        format!(
            "Scenario {}: {what}, every controller, seed {}",
            s.name(),
            first.seed
        )
    };
    let color = |i: usize| PALETTE[i % PALETTE.len()];
    if s == Scenario::A {
        let mut panels = Vec::new();
        for (k, sym, name) in [(idx::PHI, "φ", "roll"), (idx::THETA, "θ", "pitch")] {
            let mut series: Vec<Series> = runs
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    Series::line(
                        r.legend(),
                        &colv(&r.rows, |w| w.t_s),
                        &colv(&r.rows, |w| w.truth[k].to_degrees()),
                        color(i),
                    )
                })
                .collect();
            let a = if k == idx::PHI { 0 } else { 1 };
            series.push(Series::reference(
                "desired",
                &t_ref,
                &colv(&first.rows, |w| w.cmd.angle_ref[a].to_degrees()),
            ));
            panels.push(Panel::new(
                format!("{name} {sym}"),
                ts,
                format!("{name} {sym} [deg]"),
                series,
            ));
        }
        files.extend(plot::write_figure(
            dir,
            "attitude",
            &title("roll and pitch (Fig 5)"),
            &panels,
        )?);
    } else {
        let mut series = vec![Series::reference(
            "reference",
            &colv(&first.rows, |w| w.reference.pos[0]),
            &colv(&first.rows, |w| w.reference.pos[1]),
        )];
        series[0].color = REF_COLOR;
        for (i, r) in runs.iter().enumerate() {
            series.push(Series::line(
                r.legend(),
                &colv(&r.rows, |w| w.truth[idx::X]),
                &colv(&r.rows, |w| w.truth[idx::Y]),
                color(i),
            ));
        }
        let p = Panel::new("x-y path", "x [m]", "y [m]", series)
            .legend(SeriesLabelPosition::LowerRight)
            .x_margin(0.05);
        files.extend(plot::write_xy(dir, "xy", &title("x-y path (Fig 7)"), &p)?);
        let mut panels = Vec::new();
        for (c, k, a) in [("x", idx::X, 0), ("y", idx::Y, 1), ("z", idx::Z, 2)] {
            let mut series: Vec<Series> = runs
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    Series::line(
                        r.legend(),
                        &colv(&r.rows, |w| w.t_s),
                        &colv(&r.rows, |w| w.truth[k]),
                        color(i),
                    )
                })
                .collect();
            series.push(Series::reference(
                "reference",
                &t_ref,
                &colv(&first.rows, |w| w.reference.pos[a]),
            ));
            panels.push(
                Panel::new(c, ts, format!("{c} [m]"), series)
                    .legend(SeriesLabelPosition::LowerRight),
            );
        }
        files.extend(plot::write_figure(
            dir,
            "position",
            &title("position (Fig 8)"),
            &panels,
        )?);
    }
    // u1: the chattering ones drawn first so the smooth ones stay visible on top.
    let mut order: Vec<usize> = (0..runs.len()).collect();
    order.sort_by(|&i, &j| {
        runs[j].metrics.chattering_per_s[0].total_cmp(&runs[i].metrics.chattering_per_s[0])
    });
    let series: Vec<Series> = order
        .iter()
        .map(|&i| {
            let r = runs[i];
            Series::line(
                r.legend(),
                &colv(&r.rows, |w| w.t_s),
                &colv(&r.rows, |w| w.cmd.u[0]),
                color(i),
            )
        })
        .collect();
    let p = Panel::new("u1 (roll thrust)", ts, "u1 [N]", series);
    files.extend(plot::write_figure(
        dir,
        "u1",
        &title("control input u1"),
        std::slice::from_ref(&p),
    )?);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenario_option() {
        assert_eq!(scenarios("all").expect("all").len(), 3);
        assert_eq!(scenarios("b").expect("b"), vec![Scenario::B]);
        assert!(scenarios("D").is_err());
    }
}
