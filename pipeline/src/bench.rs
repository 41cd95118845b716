//! `orchestrator bench`: the lockstep tick time of the pipeline for several
//! placements and wait strategies, each next to a raw one-hop ping-pong over
//! the same transport with the same placement and wait strategy (the floor).
//! Prints a table and writes `bench.json` and `bench.md`. A benchmark, not a
//! test: it reports what it measures and asserts nothing.
//!
//! Beside the rows (issue 9 items 3 and 6): the machine-stall probe
//! ([`crate::probe`]) runs during each row on the cores its placement leaves
//! idle (none for placements using every core; its CPU is taken out of the
//! row's), and each row's tick is broken into hops, computes, stage
//! overheads and the orchestrator's share ([`quad_latency::breakdown`]).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use quad_wire::stage::{StageArgs, StageError};
use quad_wire::transport::{self, Node, TransportError, WaitStrategy};
use quad_wire::wire::{self, who, CommandMsg, Header, TickMsg};
use serde::Serialize;

use quad_flight::config::StallProbeWhen;
use quad_flight::config::{FlightConfig, Placement, Wait};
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
}

/// How long the raw ping-pong waits for pong to connect [s].
const CONNECT_S: u64 = 5;
/// How long pong waits for the next tick of ping [s].
const PING_SILENT_S: u64 = 5;

/// The placements and wait strategies measured by default.
pub fn default_matrix() -> Vec<(Placement, Wait)> {
    let p = |s: &str| s.parse::<Placement>().expect("preset placement");
    let w = |s: &str| s.parse::<Wait>().expect("valid wait");
    vec![
        (p("one-core"), w("block")),
        (p("one-core"), w("hybrid:5")),
        (p("one-core"), w("spin")),
        (p("one-core"), w("yield")),
        (p("orch-alone"), w("block")),
        (p("orch-alone"), w("spin,block,block,block")),
        (p("orch-alone"), w("yield")),
        (p("alternate"), w("block")),
        (p("alternate"), w("spin")),
        (p("alternate"), w("yield")),
        (p("unpinned"), w("block")),
        (p("unpinned"), w("yield")),
    ]
}

/// One row of the bench table.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    pub placement: String,
    pub wait: String,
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
}

/// The controller's share of a row (issue 10: what a Python controller costs).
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

/// What the stall probe saw during one bench row (issue 9 item 3).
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

/// Run the bench.
pub fn run(
    base: &FlightConfig,
    matrix: &[(Placement, Wait)],
    ticks: u64,
    budget: Duration,
    out: &Path,
    progress: &dyn Fn(u64),
) -> Result<Vec<BenchRow>, BenchError> {
    let cmds = crate::stage_commands(base)?;
    let me = std::env::current_exe().map_err(BenchError::CurrentExe)?;
    let mut rows = Vec::new();
    for (i, (placement, wait)) in matrix.iter().enumerate() {
        rows.push(bench_one(
            base, &cmds, &me, *placement, *wait, ticks, budget,
        )?);
        progress(i as u64 + 1);
    }
    transport::release_idle_domain();
    let write = |name: &str, text: String| {
        let path = out.join(name);
        std::fs::write(&path, text).map_err(|source| BenchError::Write { path, source })
    };
    let md = table(&rows);
    write(
        "bench.md",
        format!("{}\n\n{md}", quad_latency::cpu_description()),
    )?;
    write("bench.json", serde_json::to_string_pretty(&rows)?)?;
    Ok(rows)
}

/// One row of the bench: a lockstep run of `ticks` (or `budget`) with this
/// placement and wait, and the raw ping-pong of the same placement.
fn bench_one(
    base: &FlightConfig,
    cmds: &crate::StageCommands,
    me: &Path,
    placement: Placement,
    wait: Wait,
    ticks: u64,
    budget: Duration,
) -> Result<BenchRow, BenchError> {
    let cfg = row_config(base, placement, wait, ticks);
    let cpu0 = cpu_seconds();
    let started = Instant::now();
    let o = crate::launch(
        &cfg,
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
    let raw = raw_hop(
        me,
        placement.cores[0],
        placement.cores[1],
        wait.0[0],
        wait.0[1],
        ticks.min(20_000),
        budget,
    )?;
    let n = o.rows.len();
    Ok(BenchRow {
        placement: placement.to_string(),
        wait: wait.to_string(),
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
        controller: ControllerFigures::of(&cfg, &o.latency),
    })
}

/// The config of one bench row: `base` with this placement and wait, in
/// lockstep for `ticks`, the stall probe on unless turned off.
fn row_config(base: &FlightConfig, placement: Placement, wait: Wait, ticks: u64) -> FlightConfig {
    let mut cfg = base.clone();
    cfg.duration_s = ticks as f64 * cfg.dt_s;
    cfg.pipeline.placement = placement;
    cfg.pipeline.wait = wait;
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

/// The bench table in markdown.
pub fn table(rows: &[BenchRow]) -> String {
    let mut s = String::from(
        "| placement (o,p,e,c) | wait | ticks | ticks/s | tick p50 [us] | tick p99 [us] | hop p50 [us] | raw hop p50 [us] | hop/raw | CPU [cores] |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {}{} | {:.0} | {:.1} | {:.1} | {:.2} | {:.2} | {:.2} | {:.2} |\n",
            r.placement,
            r.wait,
            r.ticks,
            if r.failed.is_some() {
                " (failed)"
            } else if r.truncated {
                " (time budget)"
            } else {
                ""
            },
            r.ticks_per_s,
            r.tick_p50_us,
            r.tick_p99_us,
            r.hop_p50_us,
            r.raw_hop_p50_us,
            r.hop_over_raw,
            r.cpu_cores
        ));
    }
    s.push_str(&side_tables(rows));
    s
}

/// The stall probe's figures and the tick breakdown beside the rows (issue 9 items 3 and 6).
fn side_tables(rows: &[BenchRow]) -> String {
    let mut s = String::from(
        "\nMachine stalls during each row (probe on the cores the placement leaves idle; gaps over the threshold):\n\n| placement | wait | probed cores | stalls/s | > 100 us | max [us] |\n|---|---|---|---:|---:|---:|\n",
    );
    for r in rows {
        match &r.stalls {
            Some(x) => s.push_str(&format!(
                "| {} | {} | {} | {:.0} | {} | {:.0} |\n",
                r.placement, r.wait, x.cores, x.per_s, x.over_100us, x.max_us
            )),
            None => s.push_str(&format!(
                "| {} | {} | not probed (off, or no idle core) | - | - | - |\n",
                r.placement, r.wait
            )),
        }
    }
    s.push_str("\nWhere a tick goes (medians [us]; hops + computes + stage overheads = the chain; the orchestrator's share is from a command to the next tick; cycle = 1 / ticks per second):\n\n| placement | wait | 4 hops | 3 computes | 3 overheads | chain (sum) | end to end | orchestrator | cycle |\n|---|---|---:|---:|---:|---:|---:|---:|---:|\n");
    for r in rows {
        if let Some(b) = &r.breakdown {
            s.push_str(&format!(
                "| {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |\n",
                r.placement,
                r.wait,
                b.hops_us(),
                b.computes_us(),
                b.overheads_us(),
                b.chain_sum_p50_us,
                b.end_to_end_p50_us,
                b.between_ticks_p50_us.unwrap_or(0.0),
                1e6 / r.ticks_per_s.max(1e-9)
            ));
        }
    }
    s.push_str("\nThe controller stage (p50 / p99 [us]):\n\n| placement | wait | controller | compute | hop estimator -> controller | hop controller -> orchestrator |\n|---|---|---|---:|---:|---:|\n");
    for r in rows {
        let c = &r.controller;
        s.push_str(&format!(
            "| {} | {} | {} | {:.2} / {:.2} | {:.2} / {:.2} | {:.2} / {:.2} |\n",
            r.placement,
            r.wait,
            c.program,
            c.compute_p50_us,
            c.compute_p99_us,
            c.hop_in_p50_us,
            c.hop_in_p99_us,
            c.hop_out_p50_us,
            c.hop_out_p99_us
        ));
    }
    s
}

/// Median one-way hop [us] of a ping-pong between this process (on
/// `ping_core`, waiting with `ping_wait`) and a `pong` child (on `pong_core`).
fn raw_hop(
    me: &Path,
    ping_core: Option<usize>,
    pong_core: Option<usize>,
    ping_wait: WaitStrategy,
    pong_wait: WaitStrategy,
    n: u64,
    budget: Duration,
) -> Result<f64, BenchError> {
    let run_id = transport::unique_run_id();
    let node = Node::new(run_id, "ping")?;
    let _services = node.create_services(&quad_wire::wire::RunLimits::default())?;
    let mut out = node.outbox::<TickMsg>()?;
    out.set_notify(pong_wait.needs_notify());
    let inbox = node.inbox::<CommandMsg>()?;
    let args = StageArgs {
        run_id,
        wait: pong_wait,
        core: pong_core,
        notify: ping_wait.needs_notify(),
        rt_priority: None,
        mlock: false,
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
    let node = Node::new(a.run_id, "pong")?;
    let inbox = node.inbox::<TickMsg>()?;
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
