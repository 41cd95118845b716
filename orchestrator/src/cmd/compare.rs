//! Controller comparison: every controller (nsmc + smo, smc + fd,
//! smc + gyro, pid + gyro) flown on the same scenario with the same seed,
//! so with the same disturbance and noise realisation; in process by
//! default, or through the multi-process pipeline with `--pipeline`.
//!
//! Writes `DIR/<scenario>/<controller>-<observer>/{trajectory.csv,metrics.json}`
//! (and in pipeline mode the latency report), the overlay figures
//! `DIR/<scenario>/*.png|svg` and the table `DIR/compare.md`.

use quad_flight::config::{self, parse_set, FlightConfig, Named, Overrides, Scenario};
use quad_flight::metrics::Metrics;
use quad_flight::{self as flight, Row};
use quad_latency::Metric;
use quad_pipeline as pipeline;
use quad_plot::{self as plot, figures, Run, PALETTE};
use quad_record::{self as report, FlightRecord};

use crate::error::CliError;
use crate::say;
use std::path::{Path, PathBuf};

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
    /// The record's bounded, decimated rows (for the overlay figures).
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

/// Parse `--scenario`.
pub fn scenarios(s: &str) -> Result<Vec<Scenario>, CliError> {
    if s.eq_ignore_ascii_case("all") {
        return Ok(Scenario::ALL.to_vec());
    }
    s.parse::<Scenario>()
        .map(|s| vec![s])
        .map_err(|e| CliError::Usage(format!("--scenario: {e}, or all")))
}

/// The config of one run: the scenario, `--set` for every run, then this
/// run's controller and observer (typed values, not text), which win.
pub fn run_config(
    a: &CompareArgs,
    s: Scenario,
    controller: &str,
    observer: &str,
) -> Result<FlightConfig, CliError> {
    let mut named = Named::default();
    named.set_opt("seed", a.seed.as_ref())?;
    named.set_opt("duration_s", a.duration.as_ref())?;
    let sets = a
        .sets
        .iter()
        .map(|s| parse_set(s))
        .collect::<Result<Vec<_>, _>>()?;
    let mut cfg = config::load_with(
        &Overrides {
            scenario: Some(s),
            config_file: None,
            sets,
        },
        &named,
    )?;
    // The compared pair is the point of the run: it overrides `--set`.
    cfg.controller = serde_plain(controller)?;
    cfg.observer = Some(serde_plain(observer)?);
    cfg.validate().map_err(config::LoadError::from)?;
    Ok(cfg)
}

/// A kind from its config spelling (`"nsmc"`, `"smo"`, ...).
fn serde_plain<T: serde::de::DeserializeOwned>(name: &str) -> Result<T, CliError> {
    T::deserialize(serde::de::value::StrDeserializer::<serde::de::value::Error>::new(name))
        .map_err(|e| CliError::Usage(format!("compare: `{name}`: {e}")))
}

/// `orchestrator compare ...`.
pub fn cli(a: &CompareArgs) -> Result<(), CliError> {
    let scen = scenarios(&a.scenario)?;
    // Build and check every config before anything flies.
    let mut plan = Vec::new();
    for &s in &scen {
        for (c, o) in RUNS {
            plan.push((s, c, o, run_config(a, s, c, o)?));
        }
    }
    let cmds = if a.pipeline {
        let cfg = &plan[0].3;
        pipeline::check_placement(cfg)?;
        Some(pipeline::stage_commands(cfg)?)
    } else {
        None
    };
    std::fs::create_dir_all(&a.out).map_err(|source| CliError::Output {
        path: a.out.clone(),
        what: "cannot create folder",
        source,
    })?;
    plot::ensure_font().map_err(|e| CliError::Usage(e.to_string()))?;

    let results = fly_all(&a.out, &plan, cmds.as_ref())?;
    let md = table(&results, a.pipeline);
    let md_path = a.out.join("compare.md");
    std::fs::write(&md_path, &md).map_err(CliError::write(&md_path))?;
    say!("{md}");
    let mut files = vec![md_path];
    for &s in &scen {
        let runs: Vec<&RunResult> = results.iter().filter(|r| r.scenario == s).collect();
        let mut f = overlay_plots(&a.out.join(s.name()), s, &runs).map_err(|source| {
            CliError::ScenarioPlots {
                scenario: s.name(),
                source,
            }
        })?;
        files.append(&mut f);
    }
    for r in &results {
        say!("wrote {}/{{trajectory.csv,metrics.json}}", r.dir.display());
        if let Some(e) = &r.error {
            eprintln!("warning: scenario {} {}: {e}", r.scenario.name(), r.name());
        }
    }
    for f in &files {
        say!("wrote {}", f.display());
    }
    Ok(())
}

/// One planned run: scenario, controller, observer, config.
type Planned = (Scenario, &'static str, &'static str, FlightConfig);

/// Fly every planned run into `out/<scenario>/<controller>-<observer>/`.
fn fly_all(
    out: &Path,
    plan: &[Planned],
    cmds: Option<&pipeline::StageCommands>,
) -> Result<Vec<RunResult>, CliError> {
    let progress = crate::progress::Progress::new(plan.len() as u64, "compare");
    let mut results: Vec<RunResult> = Vec::new();
    for (i, (s, c, o, cfg)) in plan.iter().enumerate() {
        progress.set_label(&format!("compare {} {c}-{o}", s.name()));
        let dir = out.join(s.name()).join(format!("{c}-{o}"));
        let r = std::fs::create_dir_all(&dir)
            .and_then(|_| FlightRecord::create(&dir.join("trajectory.csv"), cfg.dt_s))
            .and_then(|record| fly_one(&dir, cfg, cmds, record));
        let (rows, metrics, error, e2e_p50_ns) = r.map_err(|e| {
            progress.finish();
            CliError::write(&dir)(e)
        })?;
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
    Ok(results)
}

/// Fly one run (in process, or through the pipeline with `cmds`) into
/// `record`; write its results. Returns the plot rows, metrics, error and
/// end-to-end p50.
type Flown = (Vec<Row>, Metrics, Option<String>, Option<u64>);

fn fly_one(
    dir: &Path,
    cfg: &FlightConfig,
    cmds: Option<&pipeline::StageCommands>,
    mut record: FlightRecord,
) -> std::io::Result<Flown> {
    match cmds {
        None => {
            let err = flight::fly(cfg, &mut record).map(|e| e.to_string());
            let fin = report::write_flight(dir, cfg, &mut record, err.clone(), "sim")?;
            Ok((fin.plot_rows, fin.metrics, err, None))
        }
        Some(cmds) => {
            let started = std::time::SystemTime::now();
            let mut outcome = pipeline::launch(cfg, cmds, record, &mut |_| true);
            let err = outcome.error.as_ref().map(|e| e.to_string());
            let h = outcome.latency.histogram(Metric::EndToEnd);
            let p50 = (!h.is_empty()).then(|| h.value_at_quantile(0.5));
            let fin = report::write_flight(dir, cfg, &mut outcome.rows, err.clone(), "launch")?;
            quad_pipeline::report::write_latency(dir, cfg, &outcome, started)?;
            Ok((fin.plot_rows, fin.metrics, err, p50))
        }
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.3}"))
}

/// Euclidean norm of the x, y, z values of a metric; in scenario A (the
/// horizontal loop open, x and y left to drift) the z value alone.
fn pos_norm(
    s: Scenario,
    m: &Metrics,
    f: impl Fn(&quad_flight::metrics::ChannelMetrics) -> f64,
) -> f64 {
    if s == Scenario::A {
        return f(&m.z).abs();
    }
    (f(&m.x).powi(2) + f(&m.y).powi(2) + f(&m.z).powi(2)).sqrt()
}

/// The comparison table (markdown).
pub fn table(results: &[RunResult], pipeline: bool) -> String {
    let mut s = String::from("## Controller comparison\n\n");
    s.push_str("Same seed (same disturbance and noise) for every controller of a scenario. Settling: 2 % band of the true angle around the desired one (`-`: never settled). Position errors: Euclidean norm over x, y, z of the per-axis RMS / final (last second) error; scenario A: z only (its horizontal loop is open, x and y drift). Chattering: total variation of u1 plus that of u2 per second (`chattering_u1_u2_per_s` of metrics.json).\n\n");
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
            m.chattering_u1_u2_per_s,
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

/// The overlay figures of one scenario, into `dir`, drawn by the same
/// figure functions as a single run's: A: `attitude` (Fig 5); B, C: `xy`
/// (Fig 7), `position` (Fig 8); all: `u1`.
pub fn overlay_plots(
    dir: &Path,
    s: Scenario,
    runs: &[&RunResult],
) -> Result<Vec<PathBuf>, plot::PlotError> {
    let mut files = Vec::new();
    let legends: Vec<String> = runs.iter().map(|r| r.legend()).collect();
    // Only runs with rows; the first such run gives the reference.
    let drawn_of: Vec<usize> = (0..runs.len())
        .filter(|&i| !runs[i].rows.is_empty())
        .collect();
    let drawn: Vec<Run> = runs
        .iter()
        .enumerate()
        .filter(|(_, r)| !r.rows.is_empty())
        .map(|(i, r)| Run {
            legend: &legends[i],
            rows: &r.rows,
            color: PALETTE[i % PALETTE.len()],
        })
        .collect();
    let Some(seed) = runs.iter().find(|r| !r.rows.is_empty()).map(|r| r.seed) else {
        return Ok(files);
    };
    let title = |what: &str| {
        format!(
            "Scenario {}: {what}, every controller, seed {seed}",
            s.name()
        )
    };
    if s == Scenario::A {
        files.extend(figures::fig5_attitude(
            dir,
            "attitude",
            &title("roll and pitch (Fig 5)"),
            &drawn,
        )?);
    } else {
        files.extend(figures::fig7_xy(
            dir,
            "xy",
            &title("x-y path (Fig 7)"),
            &drawn,
        )?);
        files.extend(figures::fig8_position(
            dir,
            "position",
            &title("position (Fig 8)"),
            &drawn,
        )?);
    }
    // u1: the chattering ones drawn first so the smooth ones stay visible on top.
    let mut order: Vec<usize> = (0..drawn.len()).collect();
    let chat = |i: usize| runs[drawn_of[i]].metrics.chattering_per_s[0];
    order.sort_by(|&i, &j| chat(j).total_cmp(&chat(i)));
    let order: Vec<Run> = order.iter().map(|&i| drawn[i]).collect();
    files.extend(figures::controls(
        dir,
        "u1",
        &title("control input u1"),
        &order,
        &[0],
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
