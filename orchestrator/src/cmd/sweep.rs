//! `orchestrator sweep SPEC --out DIR`: the command-line side of
//! `quad_sweep`'s flying (its options, the progress, signals, what is
//! printed, the figures of `quad_plot::sweep`). `merge` writes its results
//! the same way ([`write_results`]).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use quad_sweep::parts::Parts;
use quad_sweep::row::RunRow;
use quad_sweep::spec::Spec;
use quad_sweep::{draw, run, shard, SweepError, SweepInfo};

use crate::error::CliError;
use crate::progress::Progress;
use crate::{say, signals};

/// `orchestrator sweep`.
#[derive(Debug, Clone, clap::Args)]
pub struct SweepArgs {
    /// The sweep spec (TOML; see sweeps/robustness.toml).
    pub spec: PathBuf,
    /// Output folder.
    #[arg(long, default_value = "sweep")]
    pub out: PathBuf,
    /// Fly only the runs with `index % N == I` (wins over the scheduler's variables).
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Number of shards, for schedulers whose index variable comes without a count
    /// (Kubernetes JOB_COMPLETION_INDEX, HQ_TASK_ID).
    #[arg(long, value_name = "N")]
    pub shards: Option<u64>,
    /// Override the spec's number of runs.
    #[arg(long)]
    pub runs: Option<u64>,
    /// Worker threads for in-process flights (default: one per core).
    #[arg(long, value_parser = worker_threads)]
    pub jobs: Option<usize>,
    /// Fly every run through the multi-process pipeline (one at a time).
    #[arg(long)]
    pub pipeline: bool,
    /// Skip the figures.
    #[arg(long)]
    pub no_plots: bool,
    /// Finish the sweep already in --out: fly only the runs not yet on disk
    /// (a fresh sweep when there is none).
    #[arg(long)]
    pub resume: bool,
    /// Write the finished runs to disk (DIR/parts/) at most this often [s].
    #[arg(long, value_name = "SECONDS", default_value = "5", value_parser = positive_seconds)]
    pub flush_every: f64,
    /// Without a terminal, print one progress line this often [s].
    #[arg(long, value_name = "SECONDS", default_value = "10", value_parser = positive_seconds)]
    pub progress_every: f64,
    /// An id for this sweep, written in sweep.json; `merge --sweep-id` takes only shards that carry it.
    #[arg(long, value_name = "ID")]
    pub sweep_id: Option<String>,
}

/// A number of seconds above zero (`--flush-every`, `--progress-every`).
pub(super) fn positive_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x > 0.0 && x.is_finite() => Ok(x),
        Ok(_) => Err("must be a number of seconds above 0".into()),
        Err(e) => Err(e.to_string()),
    }
}

/// `--jobs N`: a number of worker threads, at least one.
fn worker_threads(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1 (worker threads)".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

/// `orchestrator sweep SPEC --out DIR`: fly the shard's runs (those not
/// on disk yet with `--resume`), writing them to `DIR/parts/` as they end;
/// stopped by SIGINT/SIGTERM, it writes what is done and exits 130/143.
pub fn sweep(a: &SweepArgs) -> Result<(), CliError> {
    let (spec, spec_toml) = quad_sweep::read_spec(&a.spec, a.runs)?;
    let env: HashMap<String, String> = std::env::vars().collect();
    let sh = shard::resolve(a.shard.as_deref(), a.shards, &env).map_err(SweepError::from)?;
    eprintln!(
        "sweep: shard {}/{} from {}",
        sh.index,
        sh.count,
        sh.source.describe()
    );
    let plan = run::Plan::new(spec)?;
    let cmds = if a.pipeline {
        let cfg = plan
            .config(0, 0, &draw::draw(&plan.spec, 0))
            .map_err(|e| CliError::Usage(e.to_string()))?;
        quad_pipeline::check_placement(&cfg)?;
        Some(quad_pipeline::stage_commands(&cfg)?)
    } else {
        None
    };
    let dir = quad_sweep::shard_dir(&a.out, sh);
    std::fs::create_dir_all(&dir).map_err(|source| CliError::Output {
        path: dir.clone(),
        what: "cannot create folder",
        source,
    })?;
    let plots = !a.no_plots && sh.count == 1;
    if plots {
        quad_plot::ensure_font().map_err(|e| CliError::Usage(e.to_string()))?;
    }
    let info = SweepInfo {
        spec_hash: plan.spec.hash(),
        version: quad_sweep::table::tool_version(),
        shard_index: sh.index,
        shard_count: sh.count,
        spec_toml,
        sweep_id: a.sweep_id.clone(),
    };
    let every = Duration::from_secs_f64(a.flush_every);
    let (mut parts, done) =
        Parts::open(&dir, &plan.spec, &info, a.resume, every).map_err(SweepError::from)?;
    let todo: Vec<u64> = run::shard_runs(&plan, sh)
        .into_iter()
        .filter(|r| !done.contains(r))
        .collect();
    if !done.is_empty() {
        eprintln!(
            "sweep: --resume: {} runs on disk in {}, {} to fly",
            done.len(),
            dir.display(),
            todo.len()
        );
    }
    let mode = match &cmds {
        Some(c) => run::Mode::Pipeline(c),
        None => run::Mode::InProcess { threads: a.jobs },
    };
    // A pipeline sweep runs iceoryx2 nodes, whose handler would replace ours.
    let caught = if a.pipeline {
        signals::catch_stop_over_iceoryx2()
    } else {
        signals::catch_stop()
    };
    caught.map_err(|e| CliError::Failed(format!("catching SIGINT/SIGTERM: {e}")))?;
    fly_todo(&plan, &todo, &mode, &mut parts, done.len() as u64, a)?;
    if let Some(sig) = signals::caught() {
        parts.flush().map_err(SweepError::from)?;
        return Err(CliError::Interrupted {
            signal: sig,
            msg: format!(
                "stopped by signal {sig}: the finished runs are in {}; `sweep ... --resume` flies the rest",
                dir.join(quad_sweep::parts::PARTS).display()
            ),
        });
    }
    let rows = parts.rows().map_err(SweepError::from)?;
    write_results(&dir, &plan.spec, &info, &rows, plots)?;
    parts.remove().map_err(SweepError::from)?;
    Ok(())
}

/// Fly `todo` into `parts` with the progress bar (`before` runs were on
/// disk already), then print the throughput.
fn fly_todo(
    plan: &run::Plan,
    todo: &[u64],
    mode: &run::Mode<'_>,
    parts: &mut Parts,
    before: u64,
    a: &SweepArgs,
) -> Result<(), CliError> {
    let per_run = run::flights_per_run(plan);
    let shard_total = (todo.len() as u64 + before) * per_run;
    let bar = Progress::with_rate(
        shard_total,
        "sweep",
        Duration::from_secs_f64(a.progress_every),
    );
    let mut flown = before * per_run;
    bar.set(flown);
    let started = std::time::Instant::now();
    run::fly_each(plan, todo, mode, &signals::STOP, &mut |rows| {
        flown += rows.len() as u64;
        bar.set(flown);
        parts.push(rows).map_err(SweepError::from)
    })?;
    bar.finish();
    let secs = started.elapsed().as_secs_f64();
    let n = flown - before * per_run;
    let threads = match mode {
        run::Mode::InProcess { threads } => threads.unwrap_or_else(rayon::current_num_threads),
        run::Mode::Pipeline(_) => 1,
    };
    say!(
        "{n} flights in {secs:.2} s: {:.1} flights/s ({threads} worker threads, {})",
        n as f64 / secs.max(1e-9),
        if a.pipeline {
            "pipeline"
        } else {
            "in process, metrics only"
        }
    );
    Ok(())
}

/// Write the tables (and for a whole sweep `summary.md`, printed), then the figures if `plots`.
pub(super) fn write_results(
    dir: &Path,
    spec: &Spec,
    info: &SweepInfo,
    rows: &[RunRow],
    plots: bool,
) -> Result<(), CliError> {
    let w = quad_sweep::write_tables(dir, spec, info, rows)?;
    say!(
        "wrote {} ({} rows) and {}",
        w.parquet.display(),
        rows.len(),
        w.info.display()
    );
    let Some((mdp, md)) = w.summary else {
        return Ok(());
    };
    say!("{md}");
    say!("wrote {}", mdp.display());
    if plots {
        let files = quad_plot::sweep::write(&dir.join("plots"), spec, rows)?;
        say!(
            "wrote {} plots to {}",
            files.len(),
            dir.join("plots").display()
        );
    }
    Ok(())
}
