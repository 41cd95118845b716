//! `orchestrator`: fly the quadrotor in process (`sim`) or as a
//! multi-process pipeline (`launch`).

use std::path::Path;
use std::process::ExitCode;

use clap::Parser;
use orchestrator::cli::{self, Cli, Cmd, FlightArgs, PipelineArgs};
use orchestrator::config::FlightConfig;
use orchestrator::metrics::Task;
use orchestrator::record::FlightRecord;
use orchestrator::{flight, metrics, pipeline, report, say};

/// Exit code for refused input (config, options, output folder).
const EXIT_USAGE: u8 = 2;
/// Exit code for a flight that failed at run time (divergence, stage failure).
const EXIT_FAILED: u8 = 1;

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        // --help, --version: clap prints them; a closed stdout is not an error.
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => return usage(&cli::one_line_error(&e)),
    };
    match cli.cmd {
        Cmd::Sim { flight, out } => sim(&flight, &out),
        Cmd::Launch {
            flight,
            pipeline,
            out,
        } => launch(&flight, &pipeline, &out),
        Cmd::Bench {
            flight,
            ticks,
            budget,
            only,
            out,
        } => bench(&flight, ticks, budget, &only, &out),
        Cmd::Pong { args } => match orchestrator::bench::pong(&args) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("pong: error: {e}");
                ExitCode::from(EXIT_FAILED)
            }
        },
        Cmd::CheckClean { run_id } => check_clean(&run_id),
        Cmd::Plot(a) => orchestrator::plot::cli(&a),
        Cmd::Compare(a) => orchestrator::compare::cli(&a),
    }
}

/// Load and validate the config; on failure print one line and give exit code 2.
fn load_config(args: &FlightArgs) -> Result<FlightConfig, ExitCode> {
    load_config_with(args, None)
}

fn load_config_with(
    args: &FlightArgs,
    pipe: Option<&PipelineArgs>,
) -> Result<FlightConfig, ExitCode> {
    cli::load_config(args, pipe).map_err(|e| usage(&e.to_string()))
}

/// Print a one-line refusal and give exit code 2.
fn usage(msg: &str) -> ExitCode {
    let msg = msg.strip_prefix("error: ").unwrap_or(msg);
    eprintln!("error: {msg}");
    ExitCode::from(EXIT_USAGE)
}

/// Make sure the output folder exists and is writable before anything runs.
fn prepare_out(out: &Path) -> Result<(), ExitCode> {
    std::fs::create_dir_all(out).map_err(|e| {
        usage(&format!(
            "--out {}: cannot create folder: {e}",
            out.display()
        ))
    })?;
    let probe = out.join(".write-test");
    std::fs::write(&probe, b"").map_err(|e| {
        usage(&format!(
            "--out {}: folder is not writable: {e}",
            out.display()
        ))
    })?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

fn sim(args: &FlightArgs, out: &Path) -> ExitCode {
    let cfg = match load_config(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if cfg.swap.as_ref().is_some_and(|s| s.to_cmd.is_some()) {
        return usage(
            "invalid config: `swap.to_cmd` only `launch` can swap to an external controller",
        );
    }
    if let Err(code) = prepare_out(out) {
        return code;
    }
    let mut record = match create_record(out, &cfg) {
        Ok(r) => r,
        Err(code) => return code,
    };
    let started = std::time::Instant::now();
    let err = flight::fly(&cfg, &mut record);
    let elapsed = started.elapsed();
    let fin = match report::write_flight(
        out,
        &cfg,
        &mut record,
        err.as_ref().map(|e| e.to_string()),
        "sim",
    ) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: writing results to {}: {e}", out.display());
            return ExitCode::from(EXIT_FAILED);
        }
    };
    if fin.ticks > 0 {
        say!(
            "scenario {} controller {:?} observer {:?} seed {}: {} ticks in {:.3} s",
            cfg.scenario.name(),
            cfg.controller,
            cfg.observer_kind(),
            cfg.seed,
            fin.ticks,
            elapsed.as_secs_f64()
        );
        say!("{}", metrics::table(&fin.metrics, Task::of(&cfg.reference)));
        say!(
            "wrote {}/trajectory.csv and {}/metrics.json",
            out.display(),
            out.display()
        );
        plots(out, &cfg, &fin.plot_rows, false);
    }
    if let Some(e) = err {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_FAILED);
    }
    ExitCode::SUCCESS
}

/// Open `out/trajectory.csv` for the rows as they are flown.
fn create_record(out: &Path, cfg: &FlightConfig) -> Result<FlightRecord, ExitCode> {
    let path = out.join("trajectory.csv");
    FlightRecord::create(&path, cfg.dt_s).map_err(|e| {
        eprintln!("error: creating {}: {e}", path.display());
        ExitCode::from(EXIT_FAILED)
    })
}

fn launch(args: &FlightArgs, pargs: &PipelineArgs, out: &Path) -> ExitCode {
    let cfg = match load_config_with(args, Some(pargs)) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let cmds = match pipeline::stage_commands(&cfg)
        .and_then(|c| pipeline::check_placement(&cfg).map(|_| c))
    {
        Ok(c) => c,
        Err(e) => return usage(&e.to_string()),
    };
    if let Err(code) = prepare_out(out) {
        return code;
    }
    let record = match create_record(out, &cfg) {
        Ok(r) => r,
        Err(code) => return code,
    };
    let started = std::time::SystemTime::now();
    let bar = orchestrator::progress_bar(cfg.ticks(), "launch");
    let mut outcome = pipeline::launch(&cfg, &cmds, record, &mut |k| {
        bar.set(k);
        true
    });
    bar.finish();
    let err = outcome.error.as_ref().map(|e| e.to_string());
    let fin = match report::write_flight(out, &cfg, &mut outcome.rows, err.clone(), "launch") {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: writing results to {}: {e}", out.display());
            return ExitCode::from(EXIT_FAILED);
        }
    };
    let md = match orchestrator::latency::report::write_latency(out, &cfg, &outcome, started) {
        Ok(md) => md,
        Err(e) => {
            eprintln!(
                "error: writing the latency report to {}: {e}",
                out.display()
            );
            return ExitCode::from(EXIT_FAILED);
        }
    };
    if fin.ticks > 0 {
        say!(
            "pipeline run {:016x}: scenario {} controller {:?} observer {:?} seed {}: {} ticks",
            outcome.run_id,
            cfg.scenario.name(),
            cfg.controller,
            cfg.observer_kind(),
            cfg.seed,
            fin.ticks
        );
        say!("{}", metrics::table(&fin.metrics, Task::of(&cfg.reference)));
        say!("{md}");
        say!(
            "wrote trajectory.csv, metrics.json, latency.json, latency.md, latency.hlog to {}",
            out.display()
        );
        plots(out, &cfg, &fin.plot_rows, true);
    }
    if let Some(e) = err {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_FAILED);
    }
    ExitCode::SUCCESS
}

fn bench(args: &FlightArgs, ticks: u64, budget: f64, only: &[String], out: &Path) -> ExitCode {
    let cfg = match load_config(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if ticks == 0 || !(budget > 0.0 && budget.is_finite()) {
        return usage("--ticks and --budget must be positive");
    }
    let mut matrix = orchestrator::bench::default_matrix();
    if !only.is_empty() {
        let mut m = Vec::new();
        for o in only {
            let Some((p, w)) = o.split_once('/') else {
                return usage(&format!("--only `{o}`: expected PLACEMENT/WAIT"));
            };
            match (p.parse(), w.parse()) {
                (Ok(p), Ok(w)) => m.push((p, w)),
                (Err(e), _) | (_, Err(e)) => return usage(&format!("--only `{o}`: {e}")),
            }
        }
        matrix = m;
    }
    let mut probe = cfg.clone();
    for (p, _) in &matrix {
        probe.pipeline.placement = *p;
        if let Err(e) = pipeline::check_placement(&probe) {
            return usage(&e.to_string());
        }
    }
    if let Err(code) = prepare_out(out) {
        return code;
    }
    match orchestrator::bench::run(
        &cfg,
        &matrix,
        ticks,
        std::time::Duration::from_secs_f64(budget),
        out,
    ) {
        Ok(rows) => {
            say!("{}\n", orchestrator::latency::cpu_description());
            say!("{}", orchestrator::bench::table(&rows));
            say!(
                "wrote {}/bench.md and {}/bench.json",
                out.display(),
                out.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_FAILED)
        }
    }
}

/// Draw the plots next to the results from the record's decimated rows; a
/// missing font only warns (the numbers are written already).
fn plots(out: &Path, cfg: &FlightConfig, rows: &[flight::Row], latency: bool) {
    let label = orchestrator::plot::run_label(cfg);
    let mut files = match orchestrator::plot::write_flight_plots(out, &label, rows) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("warning: no plots: {e}");
            return;
        }
    };
    if latency {
        match orchestrator::plot::write_latency_plots(out) {
            Ok(mut f) => files.append(&mut f),
            Err(e) => eprintln!("warning: no latency plots: {e}"),
        }
    }
    say!("wrote {} plots to {}", files.len(), out.display());
}

fn check_clean(run_id: &str) -> ExitCode {
    let Ok(id) = u64::from_str_radix(run_id, 16) else {
        return usage(&format!("`{run_id}` is not a run id (16 hex digits)"));
    };
    let mut found: Vec<String> = quad_wire::stage::processes_mentioning(run_id)
        .into_iter()
        .map(|(pid, cmd)| format!("process {pid}: {cmd}"))
        .collect();
    found.extend(quad_wire::transport::leftovers(id));
    if found.is_empty() {
        say!("run {run_id}: no process and no shared-memory resource left");
        ExitCode::SUCCESS
    } else {
        for f in &found {
            say!("left behind: {f}");
        }
        ExitCode::from(EXIT_FAILED)
    }
}
