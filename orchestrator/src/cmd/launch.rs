//! `orchestrator launch`: the flight as a multi-process pipeline, measured.

use std::path::Path;

use quad_flight::metrics::{self, Task};
use quad_pipeline as pipeline;
use quad_record::Streams;

use super::{create_record, plots, prepare_out};
use crate::cli::{self, FlightArgs, PipelineArgs};
use crate::error::CliError;
use crate::live_view::{self, LiveViewArgs};
use crate::say;

pub fn launch(
    args: &FlightArgs,
    live: &LiveViewArgs,
    pargs: &PipelineArgs,
    out: &Path,
    require_realtime: bool,
) -> Result<(), CliError> {
    let cfg = cli::load_config(args, Some(pargs))?;
    if require_realtime && cfg.pipeline.rate_hz.is_none() {
        return Err(CliError::Usage(
            "--require-realtime needs a real-time run (--rate HZ)".into(),
        ));
    }
    let cmds = pipeline::stage_commands(&cfg)?;
    pipeline::check_placement(&cfg)?;
    prepare_out(out)?;
    let record = create_record(out, &cfg, Streams::FlightAndTiming)?;
    let record = live_view::attach(record, live, &cfg, Streams::FlightAndTiming)?;
    let started = std::time::SystemTime::now();
    let bar = crate::progress::Progress::new(cfg.ticks(), "launch");
    let mut outcome = pipeline::launch(&cfg, &cmds, record, &mut |k| {
        bar.set(k);
        true
    });
    bar.finish();
    let err = outcome.error.as_ref().map(|e| e.to_string());
    let fin = quad_record::write_flight(out, &cfg, &mut outcome.rows, err, "launch")
        .map_err(CliError::write(out))?;
    let md = quad_pipeline::report::write_latency(out, &cfg, &outcome, started)
        .map_err(CliError::write(out.join("latency.json")))?;
    if fin.ticks > 0 {
        say!(
            "pipeline run {:016x}: scenario {} controller {} observer {:?} seed {}: {} ticks",
            outcome.run_id,
            cfg.scenario.name(),
            cfg.controller_label(),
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
    crate::job_summary::append(&md);
    if let Some(e) = outcome.error {
        return Err(e.into());
    }
    let judged = quad_pipeline::report::judge(&cfg, &outcome);
    match judged.verdict.and_then(|v| v.line) {
        Some(line) if require_realtime => Err(CliError::RealtimeNotHeld(line)),
        Some(line) => {
            eprintln!("orchestrator: {line}");
            Ok(())
        }
        None => Ok(()),
    }
}
