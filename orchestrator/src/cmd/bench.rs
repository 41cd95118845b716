//! `orchestrator bench` (and the hidden `pong`, the far side of its raw
//! ping-pong): the lockstep tick time of each placement and wait strategy.

use std::path::Path;

use quad_flight::config::{Placement, Wait, WakeEvent};
use quad_pipeline as pipeline;
use quad_pipeline::bench::BenchShape;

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
    let mut matrix = quad_pipeline::bench::default_matrix(events);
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
    let opts = quad_pipeline::bench::BenchOptions {
        save,
        default_launch: true,
    };
    let report = quad_pipeline::bench::run(
        &cfg,
        &matrix,
        (ticks, std::time::Duration::from_secs_f64(budget)),
        opts,
        out,
        &|done| bar.set(done),
    )?;
    bar.finish();
    say!("{}\n", quad_latency::cpu_description());
    say!("{}", quad_pipeline::bench::table(&report));
    say!(
        "wrote {}/bench.md and {}/bench.json",
        out.display(),
        out.display()
    );
    Ok(())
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
