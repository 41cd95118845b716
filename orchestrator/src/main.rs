//! `orchestrator`: fly the quadrotor in process (`sim`) or as a
//! multi-process pipeline (`launch`). This file only dispatches the
//! subcommands and is the one place where an error becomes an exit code
//! ([`CliError::exit_code`]: 2 for refused input, 1 for a failed run).

use std::path::Path;
use std::process::ExitCode;

use clap::Parser;
use orchestrator::cli::{self, Cli, Cmd, FlightArgs, PipelineArgs};
use orchestrator::config::FlightConfig;
use orchestrator::error::{CliError, EXIT_USAGE};
use orchestrator::metrics::Task;
use orchestrator::record::{FlightRecord, Streams};
use orchestrator::{flight, metrics, pipeline, report, say};

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        // --help, --version: clap prints them; a closed stdout is not an error.
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            print_error(&cli::one_line_error(&e));
            return ExitCode::from(EXIT_USAGE);
        }
    };
    let result = match cli.cmd {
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
            controller_cmd,
            out,
        } => bench(&flight, ticks, budget, &only, controller_cmd, &out),
        Cmd::Pong { args } => {
            orchestrator::bench::pong(&args).map_err(|e| CliError::Failed(format!("pong: {e}")))
        }
        Cmd::CheckClean { run_id, orphans } => check_clean(run_id.as_deref(), orphans),
        Cmd::Plot(a) => orchestrator::plot::cli(&a),
        Cmd::Compare(a) => orchestrator::compare::cli(&a),
        Cmd::WireSchema => wire_schema(),
        Cmd::Sweep(a) => orchestrator::sweep::cli(&a),
        Cmd::Merge(a) => orchestrator::sweep::merge_cli(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            print_error(&e.to_string());
            ExitCode::from(e.exit_code())
        }
    }
}

/// One line on stderr, `error: ` once.
fn print_error(msg: &str) {
    let msg = msg.strip_prefix("error: ").unwrap_or(msg);
    eprintln!("error: {msg}");
}

/// Make sure the output folder exists and is writable before anything runs.
fn prepare_out(out: &Path) -> Result<(), CliError> {
    let refused = |what| {
        move |source| CliError::Output {
            path: out.to_path_buf(),
            what,
            source,
        }
    };
    std::fs::create_dir_all(out).map_err(refused("cannot create folder"))?;
    let probe = out.join(".write-test");
    std::fs::write(&probe, b"").map_err(refused("folder is not writable"))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

/// Open `out/trajectory.csv` (and `out/flight.mcap` unless `record.mcap`
/// is off) for the rows as they are flown.
fn create_record(
    out: &Path,
    cfg: &FlightConfig,
    streams: Streams,
) -> Result<FlightRecord, CliError> {
    let path = out.join("trajectory.csv");
    let record = FlightRecord::create(&path, cfg.dt_s).map_err(CliError::write(path))?;
    if !cfg.record.mcap {
        return Ok(record);
    }
    let path = out.join("flight.mcap");
    record
        .with_mcap(&path, streams)
        .map_err(CliError::write(path))
}

fn sim(args: &FlightArgs, out: &Path) -> Result<(), CliError> {
    let cfg = cli::load_config(args, None)?;
    if cfg.swap.as_ref().is_some_and(|s| s.to_cmd.is_some()) {
        return Err(CliError::Usage(
            "invalid config: `swap.to_cmd` only `launch` can swap to an external controller".into(),
        ));
    }
    prepare_out(out)?;
    let mut record = create_record(out, &cfg, Streams::Flight)?;
    let started = std::time::Instant::now();
    let err = flight::fly(&cfg, &mut record);
    let elapsed = started.elapsed();
    let fin = report::write_flight(
        out,
        &cfg,
        &mut record,
        err.as_ref().map(|e| e.to_string()),
        "sim",
    )
    .map_err(CliError::write(out))?;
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
    match err {
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}

fn launch(args: &FlightArgs, pargs: &PipelineArgs, out: &Path) -> Result<(), CliError> {
    let cfg = cli::load_config(args, Some(pargs))?;
    let cmds = pipeline::stage_commands(&cfg)?;
    pipeline::check_placement(&cfg)?;
    prepare_out(out)?;
    let record = create_record(out, &cfg, Streams::FlightAndTiming)?;
    let started = std::time::SystemTime::now();
    let bar = orchestrator::progress_bar(cfg.ticks(), "launch");
    let mut outcome = pipeline::launch(&cfg, &cmds, record, &mut |k| {
        bar.set(k);
        true
    });
    bar.finish();
    let err = outcome.error.as_ref().map(|e| e.to_string());
    let fin = report::write_flight(out, &cfg, &mut outcome.rows, err, "launch")
        .map_err(CliError::write(out))?;
    let md = orchestrator::latency::report::write_latency(out, &cfg, &outcome, started)
        .map_err(CliError::write(out.join("latency.json")))?;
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
    match outcome.error {
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}

fn bench(
    args: &FlightArgs,
    ticks: u64,
    budget: f64,
    only: &[String],
    controller_cmd: Option<String>,
    out: &Path,
) -> Result<(), CliError> {
    let mut cfg = cli::load_config(args, None)?;
    if controller_cmd.is_some() {
        cfg.pipeline.controller_cmd = controller_cmd;
        cfg.validate()
            .map_err(orchestrator::config::LoadError::from)?;
    }
    if ticks == 0 || !(budget > 0.0 && budget.is_finite()) {
        return Err(CliError::Usage(
            "--ticks and --budget must be positive".into(),
        ));
    }
    let mut matrix = orchestrator::bench::default_matrix();
    if !only.is_empty() {
        matrix = only
            .iter()
            .map(|o| cli::parse_bench_only(o).map_err(CliError::Usage))
            .collect::<Result<_, _>>()?;
    }
    let mut probe = cfg.clone();
    for (p, _) in &matrix {
        probe.pipeline.placement = *p;
        pipeline::check_placement(&probe)?;
    }
    prepare_out(out)?;
    let rows = orchestrator::bench::run(
        &cfg,
        &matrix,
        ticks,
        std::time::Duration::from_secs_f64(budget),
        out,
    )
    .map_err(CliError::Failed)?;
    say!("{}\n", orchestrator::latency::cpu_description());
    say!("{}", orchestrator::bench::table(&rows));
    say!(
        "wrote {}/bench.md and {}/bench.json",
        out.display(),
        out.display()
    );
    Ok(())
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

fn check_clean(run_id: Option<&str>, orphans: bool) -> Result<(), CliError> {
    if orphans {
        check_orphans()?;
    }
    run_id.map_or(Ok(()), check_run_clean)
}

/// `check-clean --orphans`: list and remove node files whose owner is dead.
fn check_orphans() -> Result<(), CliError> {
    use quad_wire::transport::{self, OrphanScope};
    for n in transport::orphan_nodes() {
        let name = n.name.as_deref().unwrap_or("(no name)");
        say!(
            "orphan: node {} {name} of dead pid {}: {} files",
            n.id,
            n.pid,
            n.files.len()
        );
    }
    // iceoryx2's own clean-up first (it also removes the ports of complete nodes).
    transport::cleanup_dead_nodes();
    let report = transport::remove_orphan_nodes(OrphanScope::All);
    for f in &report.failed {
        say!("not removed: {f}");
    }
    let left = transport::orphan_nodes();
    if left.is_empty() {
        say!("no orphan node left");
        return Ok(());
    }
    Err(CliError::Failed(format!(
        "{} orphan nodes left",
        left.len()
    )))
}

fn check_run_clean(run_id: &str) -> Result<(), CliError> {
    let id = u64::from_str_radix(run_id, 16)
        .map_err(|_| CliError::Usage(format!("`{run_id}` is not a run id (16 hex digits)")))?;
    let mut found: Vec<String> = quad_wire::host::processes_mentioning(run_id)
        .into_iter()
        .map(|(pid, cmd)| format!("process {pid}: {cmd}"))
        .collect();
    found.extend(quad_wire::transport::leftovers(id));
    if found.is_empty() {
        say!("run {run_id}: no process and no shared-memory resource left");
        return Ok(());
    }
    for f in &found {
        say!("left behind: {f}");
    }
    Err(CliError::Failed(format!(
        "run {run_id}: {} things left behind",
        found.len()
    )))
}

/// `wire-schema`: the wire as JSON on stdout (see `quad_wire::schema`).
fn wire_schema() -> Result<(), CliError> {
    let doc = serde_json::to_string_pretty(&quad_wire::schema::schema())
        .map_err(|e| CliError::Failed(format!("wire-schema: {e}")))?;
    say!("{doc}");
    Ok(())
}
