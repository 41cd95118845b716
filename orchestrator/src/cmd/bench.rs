//! `orchestrator bench` (and the hidden `pong`, the far side of its raw
//! ping-pong): the lockstep tick time of each placement and wait strategy.

use std::path::Path;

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
    let mut matrix = quad_pipeline::bench::default_matrix();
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
    let bar = crate::progress::Progress::new(matrix.len() as u64, "bench");
    let rows = quad_pipeline::bench::run(
        &cfg,
        &matrix,
        ticks,
        std::time::Duration::from_secs_f64(budget),
        out,
        &|done| bar.set(done),
    )?;
    bar.finish();
    say!("{}\n", quad_latency::cpu_description());
    say!("{}", quad_pipeline::bench::table(&rows));
    say!(
        "wrote {}/bench.md and {}/bench.json",
        out.display(),
        out.display()
    );
    Ok(())
}
