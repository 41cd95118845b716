//! `orchestrator bench`: the lockstep tick time of the pipeline for several
//! placements and wait strategies, each next to a raw one-hop ping-pong over
//! the same transport with the same placement and wait strategy (the floor).
//! Prints a table and writes `bench.json` and `bench.md`. A benchmark, not a
//! test: it reports what it measures and asserts nothing.
//!
//! Beside the rows: the machine-stall probe
//! ([`crate::probe`]) runs during each row on the cores its placement leaves
//! idle (none for placements using every core; its CPU is taken out of the
//! row's), and each row's tick is broken into hops, computes, stage
//! overheads and the orchestrator's share ([`quad_latency::breakdown`]).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use quad_wire::stage::{StageArgs, StageError};
use quad_wire::transport::{self, Node, TransportError, WakeEvent};
use quad_wire::wire::{self, who, CommandMsg, Header, TickMsg};
use serde::Serialize;

use quad_flight::config::StallProbeWhen;
use quad_flight::config::{EventChoice, FlightConfig, Placement, Wait};
use quad_latency::stall::Stalls;
use quad_latency::{Breakdown, Metric, Summary};

/// Why the bench (or its `pong` side) stopped. A failed pipeline run is
/// not one of them: it is reported in its row ([`BenchRow::failed`]).
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The stage programs could not be found or checked.
    #[error(transparent)]
    Setup(#[from] crate::SetupError),
    /// The pong process is this executable: its path is needed.
    #[error("cannot locate this executable (to start the pong process): {0}")]
    CurrentExe(#[source] std::io::Error),
    /// Writing `bench.md` or `bench.json`.
    #[error("writing {}: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("bench.json: {0}")]
    Json(#[from] serde_json::Error),
    /// The raw ping-pong's node, services or ports (the error names them).
    #[error("raw ping-pong: {0}")]
    Transport(#[from] TransportError),
    #[error("raw ping-pong: cannot start the pong process: {0}")]
    SpawnPong(#[source] std::io::Error),
    #[error("raw ping-pong: pong did not connect within {secs} s")]
    PongConnect { secs: u64 },
    #[error("raw ping-pong: pong did not answer tick {tick}")]
    PongSilent { tick: u64 },
    /// The pong side heard nothing for `secs` seconds.
    #[error("ping went silent for {secs} s")]
    PingSilent { secs: u64 },
    /// The pong side's command line.
    #[error(transparent)]
    Args(#[from] StageError),
    /// Pinning to a core (the message names the core).
    #[error("{0}")]
    Pin(String),
    #[error("raw ping-pong: histogram: {0}")]
    Histogram(#[from] hdrhistogram::CreationError),
    /// `--save`: the cache of `placement = "auto"`.
    #[error("bench --save: {0}")]
    Cache(#[from] crate::shape::cache::CacheError),
}

mod table;
pub use table::table;

/// How long the raw ping-pong waits for pong to connect [s].
const CONNECT_S: u64 = 5;
/// How long pong waits for the next tick of ping [s].
const PING_SILENT_S: u64 = 5;

/// One shape the bench measures: where the processes run, how they wait,
/// which event wakes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BenchShape {
    pub placement: Placement,
    pub wait: Wait,
    pub event: WakeEvent,
}

/// The shapes measured by default: every placement and wait strategy; the
/// ones that wake receivers (block, hybrid) with each event of `events`,
/// the polling ones (spin, yield: no wake-ups) with the last of `events`
/// (pass `[Socket]` alone when a stage is an outside program).
pub fn default_matrix(events: &[WakeEvent]) -> Vec<BenchShape> {
    let p = |s: &str| s.parse::<Placement>().expect("preset placement");
    let w = |s: &str| s.parse::<Wait>().expect("valid wait");
    let pairs = [
        ("one-core", "block"),
        ("one-core", "hybrid:5"),
        ("one-core", "spin"),
        ("one-core", "yield"),
        ("orch-alone", "block"),
        ("orch-alone", "spin,block,block,block"),
        ("orch-alone", "yield"),
        ("alternate", "block"),
        ("alternate", "spin"),
        ("alternate", "yield"),
        ("unpinned", "block"),
        ("unpinned", "yield"),
    ];
    let mut out = Vec::new();
    for (placement, wait) in pairs {
        let (placement, wait) = (p(placement), w(wait));
        let wakes = wait.0.iter().any(|s| s.needs_notify());
        let evs = match (wakes, events.last()) {
            (true, _) => events,
            (false, Some(last)) => std::slice::from_ref(last),
            (false, None) => &[],
        };
        out.extend(evs.iter().map(|&event| BenchShape {
            placement,
            wait,
            event,
        }));
    }
    out
}

/// One row of the bench table.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    pub placement: String,
    pub wait: String,
    /// The wake-up event (`socket`, `futex`).
    pub event: String,
    pub ticks: u64,
    /// The run hit its time budget before all ticks were done.
    pub truncated: bool,
    /// The run failed (e.g. a stage starved past the tick timeout: two
    /// spinners on one core); its figures cover the ticks done until then.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failed: Option<String>,
    pub ticks_per_s: f64,
    pub tick_p50_us: f64,
    pub tick_p99_us: f64,
    /// Median of the four hops' medians.
    pub hop_p50_us: f64,
    /// Raw one-hop ping-pong median, same placement and strategy.
    pub raw_hop_p50_us: f64,
    /// `hop_p50 / raw_hop_p50`.
    pub hop_over_raw: f64,
    /// CPU time of all processes over wall time, in cores (2.0 = both cores busy).
    pub cpu_cores: f64,
    pub lost_samples: u64,
    /// The machine-stall probe during this row (on the cores the placement leaves idle).
    pub stalls: Option<RowStalls>,
    /// Where the row's tick goes (medians of hops, computes, overheads, the orchestrator's share).
    pub breakdown: Option<Breakdown>,
    /// The controller stage alone: its compute and its two hops.
    pub controller: ControllerFigures,
    /// The shape `placement = "auto"` chose in this bench's default launch.
    pub auto_choice: bool,
}

/// The controller's share of a row (what a Python controller costs).
#[derive(Debug, Clone, Serialize)]
pub struct ControllerFigures {
    /// `built-in` or the `--controller-cmd` program.
    pub program: String,
    pub compute_p50_us: f64,
    pub compute_p99_us: f64,
    /// Estimator -> controller.
    pub hop_in_p50_us: f64,
    pub hop_in_p99_us: f64,
    /// Controller -> orchestrator (and plant, estimator).
    pub hop_out_p50_us: f64,
    pub hop_out_p99_us: f64,
}

/// What the stall probe saw during one bench row.
#[derive(Debug, Clone, Serialize)]
pub struct RowStalls {
    /// The probed cores, e.g. `1` (none: the placement leaves no core idle).
    pub cores: String,
    /// Gaps over the threshold per second of probing, all probed cores together.
    pub per_s: f64,
    /// Gaps over 100 us.
    pub over_100us: u64,
    /// Longest gap [us].
    pub max_us: f64,
}

impl RowStalls {
    fn of(s: &Stalls) -> Option<RowStalls> {
        let probed = s.cores.iter().filter(|c| c.refused.is_none());
        let secs: f64 = probed.clone().map(|c| c.probed_ns as f64 * 1e-9).sum();
        if secs <= 0.0 {
            return None;
        }
        let cores: Vec<String> = probed.clone().map(|c| c.core.to_string()).collect();
        Some(RowStalls {
            cores: cores.join(","),
            per_s: probed
                .clone()
                .map(|c| (c.gaps.len() as u64 + c.dropped) as f64)
                .sum::<f64>()
                / secs,
            over_100us: probed
                .clone()
                .map(|c| quad_latency::stall::bucket_counts(&c.hist)[3].1)
                .sum(),
            max_us: probed.map(|c| c.hist.max()).max().unwrap_or(0) as f64 / 1000.0,
        })
    }
}

fn cpu_seconds() -> f64 {
    let mut total = 0.0;
    for who in [libc::RUSAGE_SELF, libc::RUSAGE_CHILDREN] {
        // SAFETY: getrusage fills the struct we own.
        let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
        unsafe { libc::getrusage(who, &mut ru) };
        let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
        total += t(ru.ru_utime) + t(ru.ru_stime);
    }
    total
}

/// What `run` does besides the matrix.
#[derive(Debug, Clone, Copy, Default)]
pub struct BenchOptions {
    /// Write the matrix rows into the cache `placement = "auto"` reads (`shape::cache`).
    pub save: bool,
    /// Also run the default launch (`placement = "auto"`) as the last row.
    pub default_launch: bool,
}

/// What the bench found: the matrix rows, then the default launch's.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub rows: Vec<BenchRow>,
    /// The default launch (`placement = "auto"`): its row and what auto chose.
    pub default_launch: Option<DefaultLaunch>,
    /// Where `--save` wrote the rows.
    pub saved_to: Option<PathBuf>,
}

/// The default launch beside the best row.
#[derive(Debug, Clone, Serialize)]
pub struct DefaultLaunch {
    pub row: BenchRow,
    pub settled: crate::shape::Settled,
    /// Index of the matrix row of the highest ticks/s.
    pub best_row: Option<usize>,
    /// The default launch's ticks/s over the best row's.
    pub of_best: Option<f64>,
}

/// Run the bench.
pub fn run(
    base: &FlightConfig,
    matrix: &[BenchShape],
    (ticks, budget): (u64, Duration),
    opts: BenchOptions,
    out: &Path,
    progress: &dyn Fn(u64),
) -> Result<BenchReport, BenchError> {
    let cmds = crate::stage_commands(base)?;
    let me = std::env::current_exe().map_err(BenchError::CurrentExe)?;
    let mut rows = Vec::new();
    for (i, shape) in matrix.iter().enumerate() {
        let cfg = row_config(base, shape, ticks);
        rows.push(bench_one(&cfg, &cmds, &me, ticks, budget)?.0);
        progress(i as u64 + 1);
    }
    let saved_to = match opts.save {
        true => Some(crate::shape::cache::save(
            rows.iter().map(cached).collect(),
        )?),
        false => None,
    };
    let default_launch = match opts.default_launch {
        true => Some(default_row(base, &cmds, &me, &mut rows, (ticks, budget))?),
        false => None,
    };
    progress(matrix.len() as u64 + 1);
    transport::release_idle_domain();
    let report = BenchReport {
        rows,
        default_launch,
        saved_to,
    };
    let write = |name: &str, text: String| {
        let path = out.join(name);
        std::fs::write(&path, text).map_err(|source| BenchError::Write { path, source })
    };
    write(
        "bench.md",
        format!("{}\n\n{}", quad_latency::cpu_description(), table(&report)),
    )?;
    write("bench.json", serde_json::to_string_pretty(&report)?)?;
    Ok(report)
}

/// The default launch's row (the run's config as loaded, in lockstep for
/// `ticks`: `placement = "auto"` unless the config says otherwise), with
/// the matrix row it chose marked and the best row named.
fn default_row(
    base: &FlightConfig,
    cmds: &crate::StageCommands,
    me: &Path,
    rows: &mut [BenchRow],
    (ticks, budget): (u64, Duration),
) -> Result<DefaultLaunch, BenchError> {
    let mut cfg = base.clone();
    cfg.duration_s = ticks as f64 * cfg.dt_s;
    cfg.pipeline.rate_hz = None;
    let (mut row, settled) = bench_one(&cfg, cmds, me, ticks, budget)?;
    row.placement = format!("default: {}", cfg.pipeline.placement);
    let (p, w, e) = (
        settled.placement.to_string(),
        settled.wait.to_string(),
        settled.event.to_string(),
    );
    for r in rows.iter_mut() {
        r.auto_choice = r.placement == p && r.wait == w && r.event == e;
    }
    let best_row = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| r.failed.is_none())
        .max_by(|a, b| a.1.ticks_per_s.total_cmp(&b.1.ticks_per_s))
        .map(|(i, _)| i);
    let of_best = best_row.map(|i| row.ticks_per_s / rows[i].ticks_per_s.max(1e-9));
    row.placement = format!("{} -> {p}", row.placement);
    Ok(DefaultLaunch {
        row,
        settled,
        best_row,
        of_best,
    })
}

/// A matrix row as the cache keeps it.
fn cached(r: &BenchRow) -> crate::shape::cache::CachedShape {
    crate::shape::cache::CachedShape {
        placement: r.placement.clone(),
        wait: r.wait.clone(),
        event: r.event.clone(),
        figures: crate::shape::cache::CachedFigures {
            per_s: r.ticks_per_s,
            p50_ns: (r.tick_p50_us * 1e3) as u64,
            p99_ns: (r.tick_p99_us * 1e3) as u64,
            rounds: r.ticks,
        },
    }
}

/// One row of the bench: a lockstep run of `cfg` (`ticks`, or `budget`),
/// and the raw ping-pong of the shape it flew.
fn bench_one(
    cfg: &FlightConfig,
    cmds: &crate::StageCommands,
    me: &Path,
    ticks: u64,
    budget: Duration,
) -> Result<(BenchRow, crate::shape::Settled), BenchError> {
    let cpu0 = cpu_seconds();
    let started = Instant::now();
    let o = crate::launch(
        cfg,
        cmds,
        quad_record::FlightRecord::without_file(cfg.dt_s),
        &mut |_| started.elapsed() < budget,
    );
    let wall = started.elapsed().as_secs_f64();
    // The probe's own CPU is not the pipeline's.
    let probe_cpu_s: f64 = o
        .stalls
        .iter()
        .flat_map(|s| &s.cores)
        .map(|c| c.cpu_ns as f64 * 1e-9)
        .sum();
    let cpu = (cpu_seconds() - cpu0 - probe_cpu_s) / wall.max(1e-9);
    let truncated = matches!(o.error, Some(crate::PipelineError::Aborted { .. }));
    let failed = o
        .error
        .as_ref()
        .filter(|_| !truncated)
        .map(|e| e.to_string());
    let q = |m: Metric, at: f64| o.latency.histogram(m).value_at_quantile(at) as f64 / 1000.0;
    let med = |m: Metric| q(m, 0.5);
    let mut hops = Metric::HOPS.map(med);
    hops.sort_by(f64::total_cmp);
    let hop = 0.5 * (hops[1] + hops[2]);
    let e2e = Summary::of(o.latency.histogram(Metric::EndToEnd));
    let shape = BenchShape {
        placement: o.settled.placement,
        wait: o.settled.wait,
        event: o.settled.event,
    };
    let raw = raw_hop(me, &shape, ticks.min(20_000), budget)?;
    let n = o.rows.len();
    let row = BenchRow {
        placement: shape.placement.to_string(),
        wait: shape.wait.to_string(),
        event: shape.event.to_string(),
        ticks: n,
        truncated,
        failed,
        ticks_per_s: n as f64 / o.loop_s.max(1e-9),
        tick_p50_us: e2e.p50_ns as f64 / 1000.0,
        tick_p99_us: e2e.p99_ns as f64 / 1000.0,
        hop_p50_us: hop,
        raw_hop_p50_us: raw,
        hop_over_raw: hop / raw,
        cpu_cores: cpu,
        lost_samples: o.latency.lost_samples,
        stalls: o.stalls.as_ref().and_then(RowStalls::of),
        breakdown: o.latency.breakdown(),
        controller: ControllerFigures::of(cfg, &o.latency),
        auto_choice: false,
    };
    Ok((row, o.settled))
}

/// The config of one bench row: `base` with this placement and wait, in
/// lockstep for `ticks`, the stall probe on unless turned off.
fn row_config(base: &FlightConfig, shape: &BenchShape, ticks: u64) -> FlightConfig {
    let mut cfg = base.clone();
    cfg.duration_s = ticks as f64 * cfg.dt_s;
    cfg.pipeline.placement = shape.placement.into();
    cfg.pipeline.wait = shape.wait;
    cfg.pipeline.event = EventChoice::Fixed(shape.event);
    cfg.pipeline.rate_hz = None;
    if cfg.pipeline.stall_probe == StallProbeWhen::Auto {
        cfg.pipeline.stall_probe = StallProbeWhen::On;
    }
    cfg
}

impl ControllerFigures {
    /// The controller's figures of a row's run.
    fn of(cfg: &FlightConfig, latency: &quad_latency::Recorder) -> Self {
        let q = |m: Metric, at: f64| latency.histogram(m).value_at_quantile(at) as f64 / 1000.0;
        ControllerFigures {
            program: cfg
                .pipeline
                .controller_cmd
                .clone()
                .unwrap_or_else(|| "built-in".to_string()),
            compute_p50_us: q(Metric::ComputeController, 0.5),
            compute_p99_us: q(Metric::ComputeController, 0.99),
            hop_in_p50_us: q(Metric::HopEstimatorToController, 0.5),
            hop_in_p99_us: q(Metric::HopEstimatorToController, 0.99),
            hop_out_p50_us: q(Metric::HopControllerToOrchestrator, 0.5),
            hop_out_p99_us: q(Metric::HopControllerToOrchestrator, 0.99),
        }
    }
}

/// Median one-way hop [us] of a ping-pong between this process (on the
/// orchestrator's core, waiting as it does) and a `pong` child (on the
/// plant's core, waiting as it does), woken by the shape's event.
fn raw_hop(me: &Path, shape: &BenchShape, n: u64, budget: Duration) -> Result<f64, BenchError> {
    let [ping_core, pong_core, ..] = shape.placement.cores;
    let [ping_wait, pong_wait, ..] = shape.wait.0;
    let event = shape.event;
    let run_id = transport::unique_run_id();
    let node = Node::new(run_id, "ping", event)?;
    let _services = node.create_services(&quad_wire::wire::RunLimits::default())?;
    let mut out = node.outbox::<TickMsg>()?;
    out.set_notify(pong_wait.needs_notify());
    let inbox = node.inbox::<CommandMsg>().open()?;
    let args = StageArgs {
        run_id,
        wait: pong_wait,
        core: pong_core,
        notify: ping_wait.needs_notify(),
        rt_priority: None,
        mlock: false,
        event,
    };
    let mut child = Command::new(me)
        .arg("pong")
        .args(args.to_args())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .map_err(BenchError::SpawnPong)?;
    let mask = quad_wire::host::affinity();
    let result = (|| {
        let until = Instant::now() + Duration::from_secs(CONNECT_S);
        while inbox.publishers() < 1 || out.subscribers() < 1 {
            if Instant::now() > until {
                return Err(BenchError::PongConnect { secs: CONNECT_S });
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        if let Some(c) = ping_core {
            quad_wire::host::pin_to_core(c).map_err(|e| BenchError::Pin(e.to_string()))?;
        }
        let mut h = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)?;
        let started = Instant::now();
        for k in 0..n {
            let sent = out.send(TickMsg {
                header: Header::new(who::ORCHESTRATOR, run_id, k, 0.0),
                ..Default::default()
            })?;
            let r = inbox
                .recv(ping_wait, Some(Instant::now() + Duration::from_secs(2)))?
                .ok_or(BenchError::PongSilent { tick: k })?;
            let now = wire::monotonic_ns();
            h.saturating_record(r.header.recv_ns.saturating_sub(sent.publish_ns).max(1));
            h.saturating_record(now.saturating_sub(r.header.publish_ns).max(1));
            if k % 64 == 63 && started.elapsed() > budget {
                break;
            }
        }
        let mut stop = Header::new(who::ORCHESTRATOR, run_id, n, 0.0);
        stop.flags = wire::flags::STOP;
        let _ = out.send(TickMsg {
            header: stop,
            ..Default::default()
        });
        Ok(h.value_at_quantile(0.5) as f64 / 1000.0)
    })();
    let until = Instant::now() + Duration::from_secs(2);
    while child.try_wait().ok().flatten().is_none() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(2));
    }
    let _ = child.kill();
    let _ = child.wait();
    // Unpin again for the next pipeline run.
    quad_wire::host::set_affinity(&mask);
    result
}

/// The pong side of the raw ping-pong (`orchestrator pong`, hidden): echo
/// every tick as a command, stamping when it arrived.
pub fn pong(args: &[String]) -> Result<(), BenchError> {
    let a = StageArgs::parse(args.iter().cloned())?;
    if let Some(c) = a.core {
        quad_wire::host::pin_to_core(c).map_err(|e| BenchError::Pin(e.to_string()))?;
    }
    let node = Node::new(a.run_id, "pong", a.event)?;
    let inbox = node.inbox::<TickMsg>().open()?;
    let mut out = node.outbox::<CommandMsg>()?;
    out.set_notify(a.notify);
    let silent = Duration::from_secs(PING_SILENT_S);
    loop {
        let Some(t) = inbox.recv(a.wait, Some(Instant::now() + silent))? else {
            return Err(BenchError::PingSilent {
                secs: PING_SILENT_S,
            });
        };
        let recv_ns = wire::monotonic_ns();
        if t.header.is_stop() {
            return Ok(());
        }
        let mut h = Header::new(who::CONTROLLER, a.run_id, t.header.tick, 0.0);
        h.recv_ns = recv_ns;
        out.send(CommandMsg {
            header: h,
            ..Default::default()
        })?;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pong_refuses_its_command_line_with_the_stage_error() {
        let e = pong(&["--core".to_string()]).expect_err("--core without a value");
        assert!(matches!(e, BenchError::Args(StageError::Args(_))), "{e:?}");
        assert_eq!(e.to_string(), "--core needs a value");
    }
}
