//! `orchestrator`: fly the quadrotor in process (`sim`) or as a
//! multi-process pipeline (`launch`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use orchestrator::cli::FlightArgs;
use orchestrator::config::{self, FlightConfig};
use orchestrator::{flight, metrics, record};

#[derive(Parser)]
#[command(name = "orchestrator", version, about = "Run, measure and compare quadrotor flight controllers")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Fly in one process with the stage libraries (deterministic reference run).
    Sim {
        #[command(flatten)]
        flight: FlightArgs,
        /// Output folder for trajectory.csv and metrics.json.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
}

/// Exit code for refused input (config, options, output folder).
const EXIT_USAGE: u8 = 2;
/// Exit code for a flight that failed at run time (divergence, stage failure).
const EXIT_FAILED: u8 = 1;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Sim { flight, out } => sim(&flight, &out),
    }
}

/// Load and validate the config; on failure print one line and give exit code 2.
fn load_config(args: &FlightArgs) -> Result<FlightConfig, ExitCode> {
    let o = args.overrides().map_err(|e| usage(&e.to_string()))?;
    config::load(&o).map_err(|e| usage(&e.to_string()))
}

fn usage(msg: &str) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(EXIT_USAGE)
}

/// Make sure the output folder exists and is writable before anything runs.
fn prepare_out(out: &Path) -> Result<(), ExitCode> {
    std::fs::create_dir_all(out)
        .map_err(|e| usage(&format!("--out {}: cannot create folder: {e}", out.display())))?;
    let probe = out.join(".write-test");
    std::fs::write(&probe, b"").map_err(|e| usage(&format!("--out {}: folder is not writable: {e}", out.display())))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

fn sim(args: &FlightArgs, out: &Path) -> ExitCode {
    let cfg = match load_config(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if let Err(code) = prepare_out(out) {
        return code;
    }
    let started = std::time::Instant::now();
    let (rows, err) = flight::run(&cfg);
    let elapsed = started.elapsed();
    match write_results(out, &cfg, &rows, err.as_ref().map(|e| e.to_string())) {
        Ok(m) => {
            println!(
                "scenario {} controller {:?} observer {:?} seed {}: {} ticks in {:.3} s",
                cfg.scenario.name(),
                cfg.controller,
                cfg.observer_kind(),
                cfg.seed,
                rows.len(),
                elapsed.as_secs_f64()
            );
            println!("{}", metrics::table(&m));
            println!("wrote {}/trajectory.csv and {}/metrics.json", out.display(), out.display());
        }
        Err(e) => {
            eprintln!("error: writing results to {}: {e}", out.display());
            return ExitCode::from(EXIT_FAILED);
        }
    }
    if let Some(e) = err {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_FAILED);
    }
    ExitCode::SUCCESS
}

/// Write `trajectory.csv` and `metrics.json`; return the metrics.
fn write_results(
    out: &Path,
    cfg: &FlightConfig,
    rows: &[flight::Row],
    error: Option<String>,
) -> std::io::Result<metrics::Metrics> {
    record::write_trajectory(&out.join("trajectory.csv"), rows)?;
    let m = metrics::compute(rows, cfg.dt_s);
    let doc = serde_json::json!({
        "scenario": cfg.scenario.name(),
        "controller": cfg.controller,
        "observer": cfg.observer_kind(),
        "seed": cfg.seed,
        "dt_s": cfg.dt_s,
        "ticks_planned": cfg.ticks(),
        "ticks_completed": rows.len(),
        "completed": error.is_none(),
        "error": error,
        "metrics": m,
        "config": cfg,
    });
    let text = serde_json::to_string_pretty(&doc).map_err(std::io::Error::other)?;
    std::fs::write(out.join("metrics.json"), text)?;
    Ok(m)
}
