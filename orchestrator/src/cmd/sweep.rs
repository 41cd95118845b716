//! `orchestrator sweep SPEC --out DIR`, `orchestrator merge DIR... --out DIR`
//! and `orchestrator sweep-status DIR`: the command-line side of
//! `quad_sweep` (its options, the progress, signals, what is printed, the
//! figures of `quad_plot::sweep`).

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
fn positive_seconds(s: &str) -> Result<f64, String> {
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

/// `orchestrator merge`.
#[derive(Debug, Clone, clap::Args)]
pub struct MergeArgs {
    /// Shard folders (each with sweep.json and runs.parquet), or folders holding `shard-*` folders.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "sweep")]
    pub out: PathBuf,
    /// Skip the figures.
    #[arg(long)]
    pub no_plots: bool,
    /// Merge only shards whose sweep.json carries this id (`sweep --sweep-id`).
    #[arg(long, value_name = "ID")]
    pub sweep_id: Option<String>,
    /// Merge only shards of this spec (its hash, with `--runs` as the shards were flown).
    #[arg(long, value_name = "SPEC")]
    pub spec: Option<PathBuf>,
    /// With --spec: the `--runs` the shards were flown with.
    #[arg(long, requires = "spec")]
    pub runs: Option<u64>,
    /// Wait at most this long for every shard to be done (`sweep-status`),
    /// then merge, or fail naming the shards not done.
    #[arg(long, value_name = "SECONDS", value_parser = positive_seconds)]
    pub wait: Option<f64>,
}

/// `orchestrator sweep-status`.
#[derive(Debug, Clone, clap::Args)]
pub struct StatusArgs {
    /// A sweep's --out folder (its shard-* folders).
    pub dir: PathBuf,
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
    signals::catch_stop().map_err(|e| CliError::Failed(format!("catching SIGINT/SIGTERM: {e}")))?;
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
fn write_results(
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

/// `orchestrator merge DIR... --out DIR`: checks the shards and what the
/// figures need (the font) before it writes anything.
pub fn merge(a: &MergeArgs) -> Result<(), CliError> {
    if let Some(secs) = a.wait {
        wait_done(&a.dirs, Duration::from_secs_f64(secs));
    }
    let m = quad_sweep::merge::merge(&a.dirs, a.sweep_id.as_deref()).map_err(SweepError::from)?;
    if let Some(path) = &a.spec {
        let (spec, _) = quad_sweep::read_spec(path, a.runs)?;
        if spec.hash() != m.info.spec_hash {
            return Err(CliError::Usage(format!(
                "merge: the shards' spec hash is {}, but {}'s is {}: shards of another spec; nothing written",
                m.info.spec_hash,
                path.display(),
                spec.hash()
            )));
        }
    }
    if !a.no_plots {
        quad_plot::ensure_font().map_err(|e| {
            CliError::Usage(format!("{e} (or merge with --no-plots); nothing written"))
        })?;
    }
    std::fs::create_dir_all(&a.out).map_err(|source| CliError::Output {
        path: a.out.clone(),
        what: "cannot create folder",
        source,
    })?;
    eprintln!("merge: {} shards, {} rows", m.shards, m.rows.len());
    write_results(&a.out, &m.spec, &m.info, &m.rows, !a.no_plots)
}

/// Wait until every folder of `dirs` is a sweep folder whose shards are
/// all done, or `limit` has passed (then `merge` names those not done).
/// Prints the shards not done every minute.
fn wait_done(dirs: &[PathBuf], limit: Duration) {
    const POLL: Duration = Duration::from_secs(2);
    const REPORT: Duration = Duration::from_secs(60);
    let start = std::time::Instant::now();
    let mut reported = start;
    loop {
        let pending: Vec<String> = dirs
            .iter()
            .filter_map(|d| match quad_sweep::status::status(d) {
                Ok(st) if st.complete() => None,
                Ok(st) => Some(format!("{}: not done: {}", d.display(), st.not_done())),
                Err(e) => Some(e.to_string()),
            })
            .collect();
        if pending.is_empty() || start.elapsed() >= limit {
            return;
        }
        if reported.elapsed() >= REPORT {
            reported = std::time::Instant::now();
            eprintln!(
                "merge: waiting ({:.0} of {:.0} s): {}",
                start.elapsed().as_secs_f64(),
                limit.as_secs_f64(),
                pending.join("; ")
            );
        }
        std::thread::sleep(POLL.min(limit.saturating_sub(start.elapsed())));
    }
}

/// `orchestrator sweep-status DIR`: one line per shard (done, partial with
/// its runs on disk, missing); exit 0 when every shard is done, 1 otherwise.
pub fn status(a: &StatusArgs) -> Result<(), CliError> {
    let st = quad_sweep::status::status(&a.dir).map_err(|e| CliError::Usage(e.to_string()))?;
    for l in st.lines() {
        say!("{l}");
    }
    if st.complete() {
        say!(
            "all {} shards done: `orchestrator merge {}` merges them",
            st.count,
            a.dir.display()
        );
        Ok(())
    } else {
        Err(CliError::Failed(format!(
            "{}: not done: {}",
            a.dir.display(),
            st.not_done()
        )))
    }
}
