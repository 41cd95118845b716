//! `orchestrator bench` (and the hidden `pong`, the far side of its raw
//! ping-pong): the lockstep tick time of each placement and wait strategy.

use std::path::Path;

use quad_flight::config::{FlightConfig, Placement, Wait, WakeEvent};
use quad_measure::bench::{self, BenchShape, Flown};
use quad_pipeline as pipeline;

use super::prepare_out;
use crate::cli::{self, FlightArgs};
use crate::error::CliError;
use crate::say;

pub fn bench(
    args: &FlightArgs,
    ticks: u64,
    budget: f64,
    only: &[String],
    controller_cmd: Option<String>,
    save: bool,
    out: &Path,
) -> Result<(), CliError> {
    let mut cfg = cli::load_config(args, None)?;
    if controller_cmd.is_some() {
        cfg.pipeline.controller_cmd = controller_cmd;
        cfg.validate()
            .map_err(quad_flight::config::LoadError::from)?;
    }
    if ticks == 0 || !(budget > 0.0 && budget.is_finite()) {
        return Err(CliError::Usage(
            "--ticks and --budget must be positive".into(),
        ));
    }
    let auto_event = cfg.wake_event().0;
    let events: &[WakeEvent] = match auto_event {
        WakeEvent::Futex => &WakeEvent::ALL,
        WakeEvent::Socket => &[WakeEvent::Socket],
    };
    let mut matrix = bench::default_matrix(events);
    if !only.is_empty() {
        matrix = only
            .iter()
            .map(|o| {
                let (placement, wait, event) = parse_bench_only(o).map_err(CliError::Usage)?;
                Ok(BenchShape {
                    placement,
                    wait,
                    event: event.unwrap_or(auto_event),
                })
            })
            .collect::<Result<_, CliError>>()?;
    }
    let mut probe = cfg.clone();
    for s in &matrix {
        probe.pipeline.placement = s.placement.into();
        pipeline::check_placement(&probe)?;
    }
    prepare_out(out)?;
    let bar = crate::progress::Progress::new(matrix.len() as u64 + 1, "bench");
    let opts = bench::BenchOptions {
        save,
        default_launch: true,
    };
    let mut launch = Launch {
        cmds: pipeline::stage_commands(&cfg).map_err(|e| bench::BenchError::Fly(Box::new(e)))?,
    };
    let report = bench::run(
        &cfg,
        &mut launch,
        &matrix,
        (ticks, std::time::Duration::from_secs_f64(budget)),
        opts,
        out,
        &|done| bar.set(done),
    )?;
    bar.finish();
    say!("{}\n", quad_latency::cpu_description());
    say!("{}", bench::table(&report));
    say!(
        "wrote {}/bench.md and {}/bench.json",
        out.display(),
        out.display()
    );
    Ok(())
}

/// The bench's flights: the pipeline's `launch`, recording no file.
struct Launch {
    cmds: pipeline::StageCommands,
}

impl bench::Fly for Launch {
    fn fly(&mut self, cfg: &FlightConfig, keep_going: &mut dyn FnMut(u64) -> bool) -> Flown {
        let rows = quad_record::FlightRecord::without_file(cfg.dt_s);
        let o = pipeline::launch(cfg, &self.cmds, rows, keep_going);
        let truncated = matches!(o.error, Some(pipeline::PipelineError::Aborted { .. }));
        Flown {
            ticks: o.rows.len(),
            loop_s: o.loop_s,
            failed: o.error.filter(|_| !truncated).map(|e| e.to_string()),
            truncated,
            latency: o.latency,
            stalls: o.stalls,
            settled: o.settled,
        }
    }
}

/// `bench --only PLACEMENT/WAIT[/EVENT]`, e.g. `one-core/block/futex`
/// (without EVENT: the event `auto` would pick for the run).
pub fn parse_bench_only(o: &str) -> Result<(Placement, Wait, Option<WakeEvent>), String> {
    let mut parts = o.split('/');
    let (Some(p), Some(w)) = (parts.next(), parts.next()) else {
        return Err(format!("--only `{o}`: expected PLACEMENT/WAIT[/EVENT]"));
    };
    let p = p.parse().map_err(|e| format!("--only `{o}`: {e}"))?;
    let w = w.parse().map_err(|e| format!("--only `{o}`: {e}"))?;
    let e = parts
        .next()
        .map(str::parse)
        .transpose()
        .map_err(|e| format!("--only `{o}`: {e}"))?;
    Ok((p, w, e))
}
