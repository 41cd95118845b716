//! `orchestrator`: fly the quadrotor in process (`sim`) or as a
//! multi-process pipeline (`launch`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use orchestrator::cli::FlightArgs;
use orchestrator::config::{self, FlightConfig};
use orchestrator::cli::PipelineArgs;
use orchestrator::{flight, metrics, pipeline, report};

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
    /// Fly as a multi-process pipeline (plant, estimator, controller over iceoryx2) and measure it.
    Launch {
        #[command(flatten)]
        flight: FlightArgs,
        #[command(flatten)]
        pipeline: PipelineArgs,
        /// Output folder for trajectory.csv, metrics.json and the latency report.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Draw the plots of a results folder written by sim or launch.
    Plot(orchestrator::plot::PlotArgs),
    /// Fly every controller on one scenario (or all) with the same noise and compare them.
    Compare(orchestrator::compare::CompareArgs),
}

/// Exit code for refused input (config, options, output folder).
const EXIT_USAGE: u8 = 2;
/// Exit code for a flight that failed at run time (divergence, stage failure).
const EXIT_FAILED: u8 = 1;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Sim { flight, out } => sim(&flight, &out),
        Cmd::Launch { flight, pipeline, out } => launch(&flight, &pipeline, &out),
        Cmd::Plot(a) => orchestrator::plot::cli(&a),
        Cmd::Compare(a) => orchestrator::compare::cli(&a),
    }
}

/// Load and validate the config; on failure print one line and give exit code 2.
fn load_config(args: &FlightArgs) -> Result<FlightConfig, ExitCode> {
    load_config_with(args, None)
}

fn load_config_with(args: &FlightArgs, pipe: Option<&PipelineArgs>) -> Result<FlightConfig, ExitCode> {
    let mut o = args.overrides().map_err(|e| usage(&e.to_string()))?;
    if let Some(p) = pipe {
        // Pipeline options come before the --set list so that --set still wins.
        let mut sets = p.sets();
        sets.append(&mut o.sets);
        o.sets = sets;
    }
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
    match report::write_flight(out, &cfg, &rows, err.as_ref().map(|e| e.to_string()), "sim") {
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

fn launch(args: &FlightArgs, pargs: &PipelineArgs, out: &Path) -> ExitCode {
    let cfg = match load_config_with(args, Some(pargs)) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let cmds = match pipeline::stage_commands(&cfg).and_then(|c| pipeline::check_placement(&cfg).map(|_| c)) {
        Ok(c) => c,
        Err(e) => return usage(&e),
    };
    if let Err(code) = prepare_out(out) {
        return code;
    }
    let started = std::time::SystemTime::now();
    let outcome = pipeline::launch(&cfg, &cmds, &mut |_| {});
    let err = outcome.error.as_ref().map(|e| e.to_string());
    let m = match report::write_flight(out, &cfg, &outcome.rows, err.clone(), "launch") {
        Ok(m) => m,
        Err(e) => {
            eprintln!("error: writing results to {}: {e}", out.display());
            return ExitCode::from(EXIT_FAILED);
        }
    };
    let md = match report::write_latency(out, &cfg, &outcome, started) {
        Ok(md) => md,
        Err(e) => {
            eprintln!("error: writing the latency report to {}: {e}", out.display());
            return ExitCode::from(EXIT_FAILED);
        }
    };
    println!(
        "pipeline run {:016x}: scenario {} controller {:?} observer {:?} seed {}: {} ticks",
        outcome.run_id,
        cfg.scenario.name(),
        cfg.controller,
        cfg.observer_kind(),
        cfg.seed,
        outcome.rows.len()
    );
    println!("{}", metrics::table(&m));
    println!("{md}");
    println!("wrote trajectory.csv, metrics.json, latency.json, latency.md, latency.hlog to {}", out.display());
    if let Some(e) = err {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_FAILED);
    }
    ExitCode::SUCCESS
}
