//! `orchestrator launch`: the flight as a multi-process pipeline, measured.

use std::path::Path;

use quad_flight::metrics::{self, Task};
use quad_pipeline as pipeline;
use quad_record::Streams;

use super::{create_record, plots, prepare_out};
use crate::cli::{self, FlightArgs, PipelineArgs};
use crate::error::CliError;
use crate::live_view::{self, LiveViewArgs};
use crate::{say, signals};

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
    signals::catch_stop_over_iceoryx2()
        .map_err(|e| CliError::Failed(format!("catching SIGINT/SIGTERM: {e}")))?;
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
    let header = super::run_header(&cfg);
    let swap = quad_pipeline::report::hot_swap(&cfg, &outcome);
    if fin.ticks > 0 {
        say!(
            "pipeline run {:016x}: {header}: {} ticks",
            outcome.run_id,
            fin.ticks
        );
        if let Some(h) = &swap {
            say!("{h}");
        }
        say!("{}", metrics::table(&fin.metrics, Task::of(&cfg.reference)));
        say!("{md}");
        say!(
            "wrote trajectory.csv, metrics.json, {}latency.json, latency.md, latency.hlog to {}",
            if cfg.record.mcap { "flight.mcap, " } else { "" },
            out.display()
        );
        plots(out, &cfg, &fin.plot_rows, true);
    }
    crate::job_summary::append(&format!(
        "Pipeline run `{:016x}` ({header}), results in `{}`\n\n{md}",
        outcome.run_id,
        out.display()
    ));
    if let Some(e) = outcome.error {
        return Err(match (&e, signals::caught()) {
            (pipeline::PipelineError::Interrupted { .. }, Some(signal)) => CliError::Interrupted {
                signal,
                msg: e.to_string(),
            },
            _ => e.into(),
        });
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
