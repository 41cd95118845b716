//! `orchestrator launch`: the flight as a multi-process pipeline.
//!
//! The orchestrator creates its ports, spawns the three stage processes
//! (handing each its validated job on stdin), waits until every port of the
//! chain is connected, pins itself, and ticks:
//!
//! ```text
//!   orchestrator --tick k--> plant --measurement k--> estimator --estimate k--> controller
//!        ^                    ^                          ^                          |
//!        +--------------------+------- command k --------+--------------------------+
//! ```
//!
//! The plant integrates command `k` when tick `k + 1` arrives; the
//! estimator propagates with it before correcting with measurement `k + 1`.
//! The orchestrator records every tick's truth, estimate and command (the
//! same rows as `sim`) and the hop and compute latencies.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use controller::job::ControllerJob;
use estimator::job::EstimatorJob;
use plant::job::PlantJob;
use quad_common::stage::StageArgs;
use quad_common::transport::{self, Inbox, Node, TransportError, WaitStrategy};
use quad_common::wire::{
    self, error_code, flags, stage as who, tick_kind, CommandMsg, EstimateMsg, Header,
    MeasurementMsg, TickMsg,
};
use quad_common::{mixing, tick_time};

use crate::config::FlightConfig;
use crate::flight::Row;
use crate::latency::{Metric, Recorder, SequenceCheck};
use crate::record::{FlightRecord, RowSink};

/// The processes of a pipeline, in the order of [`crate::config::Placement`].
pub const PROCESSES: [&str; 4] = ["orchestrator", "plant", "estimator", "controller"];

/// The programs to start for the three stages.
#[derive(Debug, Clone)]
pub struct StageCommands {
    pub plant: PathBuf,
    pub estimator: PathBuf,
    /// Program and arguments of the controller process.
    pub controller: (PathBuf, Vec<String>),
    /// Hot swap to an external controller: its program and arguments.
    pub swap_to: Option<(PathBuf, Vec<String>)>,
}

/// Find the stage binaries (and the external controller, if any). Refused
/// before anything starts when one is missing.
pub fn stage_commands(cfg: &FlightConfig) -> Result<StageCommands, String> {
    let dir = match &cfg.pipeline.stage_dir {
        Some(d) => d.clone(),
        None => std::env::current_exe()
            .map_err(|e| format!("cannot locate the orchestrator executable: {e}"))?
            .parent()
            .map(Path::to_path_buf)
            .ok_or("the orchestrator executable has no folder")?,
    };
    let find = |name: &str| -> Result<PathBuf, String> {
        let p = dir.join(name);
        if is_executable(&p) {
            Ok(p)
        } else {
            Err(format!(
                "stage binary `{}` not found or not executable (build it with `cargo build --release --workspace`, or set --stage-dir)",
                p.display()
            ))
        }
    };
    let external = |c: &str, what: &str| -> Result<(PathBuf, Vec<String>), String> {
        let mut parts = c.split_whitespace().map(String::from);
        let prog = parts.next().ok_or_else(|| format!("{what} is empty"))?;
        let p = PathBuf::from(&prog);
        let p = if p.components().count() > 1 {
            p
        } else {
            which(&prog).unwrap_or(p)
        };
        if !is_executable(&p) {
            return Err(format!(
                "{what}: `{}` not found or not executable",
                p.display()
            ));
        }
        Ok((p, parts.collect()))
    };
    let controller = match &cfg.pipeline.controller_cmd {
        Some(c) => external(c, "--controller-cmd")?,
        None => (find("controller")?, Vec::new()),
    };
    let swap_to = match cfg.swap.as_ref().and_then(|s| s.to_cmd.as_deref()) {
        Some(c) => Some(external(c, "--to-cmd")?),
        None => None,
    };
    Ok(StageCommands {
        plant: find("plant")?,
        estimator: find("estimator")?,
        controller,
        swap_to,
    })
}

fn is_executable(p: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p)
        .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        .unwrap_or(false)
}

fn which(prog: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(prog))
            .find(|p| is_executable(p))
    })
}

/// Refuse a placement that names a core this machine does not have.
pub fn check_placement(cfg: &FlightConfig) -> Result<(), String> {
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }.max(0) as usize;
    if let Some(c) = cfg.pipeline.placement.max_core() {
        if c >= n {
            return Err(format!("invalid config: `pipeline.placement` uses core {c}, but this machine has {n} cores (0..{})", n.saturating_sub(1)));
        }
    }
    Ok(())
}

/// Why a pipeline run ended early.
#[derive(Debug, Clone, PartialEq)]
pub enum PipelineError {
    /// The pipeline could not be set up (ports, processes, connection).
    Start(String),
    /// A stage failed or missed its deadline at `tick`.
    Stage {
        stage: &'static str,
        tick: u64,
        what: String,
    },
    /// SIGINT or SIGTERM: stopped on request.
    Interrupted { tick: u64 },
    /// Stopped by the caller (e.g. a bench's time budget).
    Aborted { tick: u64 },
    /// The orchestrator's own transport failed.
    Transport(String),
}

impl std::fmt::Display for PipelineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PipelineError::Start(s) => write!(f, "pipeline did not start: {s}"),
            PipelineError::Stage { stage, tick, what } => {
                write!(f, "stage {stage} failed at tick {tick}: {what}")
            }
            PipelineError::Interrupted { tick } => {
                write!(f, "interrupted by signal at tick {tick}")
            }
            PipelineError::Aborted { tick } => write!(f, "stopped by the caller at tick {tick}"),
            PipelineError::Transport(s) => write!(f, "orchestrator transport: {s}"),
        }
    }
}

impl From<TransportError> for PipelineError {
    fn from(e: TransportError) -> Self {
        PipelineError::Transport(e.to_string())
    }
}

/// Everything a pipeline run produced.
pub struct Outcome {
    pub run_id: u64,
    /// The flight record: every completed tick's row, streamed to disk.
    pub rows: FlightRecord,
    pub latency: Recorder,
    pub error: Option<PipelineError>,
    /// Wall time of the tick loop [s].
    pub loop_s: f64,
    /// CLOCK_MONOTONIC [ns] at which the run's failure was noticed
    /// (comparable with other processes' clocks: tests measure detection with it).
    pub error_noticed_ns: Option<u64>,
    /// When the tick loop started (for `loop_s` when a run ends early).
    loop_start: Option<Instant>,
    /// How each stage process ended.
    pub exits: Vec<(&'static str, Option<ExitStatus>)>,
    /// Restarts of the stage processes (`on_stage_failure = restart`).
    pub restarts: Vec<Restart>,
    /// Resident memory [kB] of each process after the first 1000 ticks and at the end.
    pub memory: Vec<Memory>,
}

/// Resident set size of one process at the start and at the end of the run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Memory {
    pub process: &'static str,
    pub rss_kb_start: u64,
    pub rss_kb_end: u64,
}

/// VmRSS of a process [kB] from /proc.
fn rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

/// The stage processes; dropping this kills and reaps whatever still runs,
/// so no stage outlives the orchestrator's run, whatever happens.
struct Children {
    procs: Vec<(&'static str, Child)>,
    exits: Vec<(&'static str, Option<ExitStatus>)>,
    /// Processes expected to exit by themselves (a swapped-out controller).
    retiring: Vec<(&'static str, Child)>,
}

impl Children {
    fn spawn(
        &mut self,
        name: &'static str,
        prog: &Path,
        extra: &[String],
        args: &StageArgs,
        job: &str,
    ) -> Result<(), String> {
        let mut c = Command::new(prog);
        c.args(extra)
            .args(args.to_args())
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit());
        let mut child = c
            .spawn()
            .map_err(|e| format!("cannot start {name} ({}): {e}", prog.display()))?;
        let mut stdin = child
            .stdin
            .take()
            .ok_or_else(|| format!("{name}: no stdin"))?;
        let r = stdin.write_all(job.as_bytes());
        drop(stdin);
        self.procs.push((name, child));
        r.map_err(|e| format!("cannot hand {name} its job: {e}"))
    }

    /// Rename the process `from` to `to` (the stand-by controller becomes the controller).
    fn rename(&mut self, from: &str, to: &'static str) {
        for (name, _) in &mut self.procs {
            if *name == from {
                *name = to;
            }
        }
    }

    /// `(name, pid)` of the running stages, the orchestrator first.
    fn pids(&self) -> Vec<(&'static str, u32)> {
        let mut v = vec![("orchestrator", std::process::id())];
        v.extend(self.procs.iter().map(|(n, c)| (*n, c.id())));
        v
    }

    /// Expect the process `name` to exit by itself from now on.
    fn retire(&mut self, name: &str) {
        if let Some(i) = self.procs.iter().position(|(n, _)| *n == name) {
            let p = self.procs.remove(i);
            self.retiring.push(p);
        }
    }

    /// The first stage that has exited, with its status.
    fn exited(&mut self) -> Option<(&'static str, ExitStatus)> {
        for (name, c) in &mut self.procs {
            if let Ok(Some(st)) = c.try_wait() {
                return Some((name, st));
            }
        }
        None
    }

    /// Wait up to `grace` for every stage to exit; then SIGTERM, then SIGKILL.
    fn stop(&mut self, grace: Duration) {
        let until = Instant::now() + grace;
        self.reap_until(until);
        for (_, c) in &self.procs {
            // SAFETY: kill(2) on our own child's pid.
            unsafe {
                libc::kill(c.id() as i32, libc::SIGTERM);
                // A stopped stage (SIGSTOP, a debugger) handles SIGTERM only once continued.
                libc::kill(c.id() as i32, libc::SIGCONT);
            }
        }
        self.reap_until(Instant::now() + Duration::from_millis(500));
        for (_, c) in &mut self.procs {
            let _ = c.kill();
        }
        self.reap_until(Instant::now() + Duration::from_secs(5));
    }

    fn reap_until(&mut self, until: Instant) {
        self.procs.append(&mut self.retiring);
        while !self.procs.is_empty() {
            let mut i = 0;
            while i < self.procs.len() {
                match self.procs[i].1.try_wait() {
                    Ok(Some(st)) => {
                        let (name, _) = self.procs.remove(i);
                        self.exits.push((name, Some(st)));
                    }
                    Ok(None) => i += 1,
                    Err(_) => {
                        let (name, _) = self.procs.remove(i);
                        self.exits.push((name, None));
                    }
                }
            }
            if self.procs.is_empty() || Instant::now() >= until {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        for (_, c) in self.procs.iter_mut().chain(self.retiring.iter_mut()) {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn describe(st: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (st.code(), st.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(9)) => "was killed (SIGKILL)".into(),
        (None, Some(s)) => format!("was killed by signal {s}"),
        _ => "ended".into(),
    }
}

/// The orchestrator's ports.
struct Ports {
    ticks: transport::Outbox<TickMsg>,
    meas: Inbox<MeasurementMsg>,
    est: Inbox<EstimateMsg>,
    cmd: Inbox<CommandMsg>,
    node: Node,
}

impl Ports {
    fn open(run_id: u64) -> Result<Self, TransportError> {
        let node = Node::new(run_id, "orchestrator")?;
        Ok(Ports {
            ticks: node.outbox()?,
            meas: node.inbox_polled()?,
            est: node.inbox_polled()?,
            cmd: node.inbox()?,
            node,
        })
    }

    /// Which part of the chain is not connected yet (`None`: all are).
    /// `cmd_subs` is 3 (plant, estimator, orchestrator), or 4 while a
    /// stand-by controller watches the commands (hot swap).
    fn missing(&self, cmd_subs: usize) -> Option<&'static str> {
        if self.ticks.subscribers() < 1 || self.meas.publishers() < 1 {
            return Some("plant");
        }
        if self.meas.subscribers() < 2 || self.est.publishers() < 1 {
            return Some("estimator");
        }
        let controllers = cmd_subs - 2;
        if self.est.subscribers() < controllers + 1 || self.cmd.publishers() < controllers {
            return Some(if controllers > 1 {
                "the stand-by controller"
            } else {
                "controller"
            });
        }
        if self.cmd.subscribers() < cmd_subs {
            return Some("plant or estimator (command subscription)");
        }
        None
    }

    fn interrupted(&self) -> bool {
        self.node.raw().wait(Duration::ZERO).is_err()
    }
}

/// Sleep until CLOCK_MONOTONIC reaches `deadline_ns`: a timer sleep to
/// `deadline_ns - spin_ns`, then a busy wait for the rest.
fn sleep_until(deadline_ns: u64, spin_ns: u64) {
    let wake = deadline_ns.saturating_sub(spin_ns);
    if wire::monotonic_ns() < wake {
        let ts = libc::timespec {
            tv_sec: (wake / 1_000_000_000) as libc::time_t,
            tv_nsec: (wake % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: valid timespec; absolute sleep on CLOCK_MONOTONIC; EINTR just ends the sleep early.
        unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            );
        }
    }
    while wire::monotonic_ns() < deadline_ns {
        std::hint::spin_loop();
    }
}

/// Take the sample of `tick` from `inbox`, counting what the sequence check
/// finds; waits up to `patience` (it is normally already queued).
fn take<T: wire::WireMsg + iceoryx2::prelude::ZeroCopySend>(
    inbox: &Inbox<T>,
    tick: u64,
    seq: &mut SequenceCheck,
    rec: &mut Recorder,
    patience: Duration,
) -> Result<Option<T>, TransportError> {
    let until = Instant::now() + patience;
    loop {
        match inbox.recv(WaitStrategy::Spin, Some(until))? {
            None => return Ok(None),
            Some(v) => {
                let h = v.header();
                let t = h.tick;
                // STOP/ERROR samples carry the tick they were issued at; do not count them.
                if h.flags == 0 {
                    rec.count(seq.observe(t));
                }
                if t == tick || h.flags != 0 {
                    return Ok(Some(v));
                }
            }
        }
    }
}

/// Run the flight as a pipeline, recording into `rows`. Never leaves a stage process behind.
/// `progress(ticks_done)` is called every 64 ticks; returning `false` stops
/// the run early (it then ends with [`PipelineError::Aborted`]).
pub fn launch(
    cfg: &FlightConfig,
    cmds: &StageCommands,
    rows: FlightRecord,
    progress: &mut dyn FnMut(u64) -> bool,
) -> Outcome {
    let run_id = transport::unique_run_id();
    // Resources of crashed earlier runs must not block this one.
    transport::cleanup_dead_nodes();
    let mut children = Children {
        procs: Vec::new(),
        exits: Vec::new(),
        retiring: Vec::new(),
    };
    let mut out = Outcome {
        run_id,
        rows,
        latency: Recorder::new(wire::monotonic_ns()),
        error: None,
        loop_s: 0.0,
        loop_start: None,
        error_noticed_ns: None,
        exits: Vec::new(),
        restarts: Vec::new(),
        memory: Vec::new(),
    };
    let mask = quad_common::stage::affinity();
    let result = run(cfg, cmds, run_id, &mut children, &mut out, progress);
    quad_common::stage::set_affinity(&mask);
    if let Err(e) = result {
        out.error_noticed_ns = Some(wire::monotonic_ns());
        out.error = Some(e);
        match out.loop_start {
            Some(t) if out.loop_s == 0.0 => out.loop_s = t.elapsed().as_secs_f64(),
            _ => {}
        }
    }
    // Orderly: the stages got STOP and exit by themselves; after a failure they get SIGTERM / SIGKILL.
    let grace = if out.error.is_none() {
        Duration::from_secs(2)
    } else {
        Duration::from_millis(20)
    };
    children.stop(grace);
    out.exits = std::mem::take(&mut children.exits);
    // Killed stages leave their iceoryx2 resources behind; remove them, and
    // iceoryx2's global segment once nothing uses the machine's domain.
    transport::cleanup_dead_nodes();
    transport::release_idle_domain();
    out
}

/// What the orchestrator keeps of the last completed tick: everything a
/// restarted chain needs to resume exactly there.
#[derive(Clone, Copy)]
struct Last {
    meas: MeasurementMsg,
    est: EstimateMsg,
    cmd: CommandMsg,
}

/// The controller process currently flying, and the one waiting to take over.
#[derive(Clone, Copy)]
struct ControllerPlan {
    kind: controller::ControllerKind,
    slot: u32,
    /// Run the hot-swap target program (`StageCommands::swap_to`) instead of the controller.
    external: bool,
}

/// Spawns stage processes with their jobs.
struct Spawner<'a> {
    cfg: &'a FlightConfig,
    cmds: &'a StageCommands,
    run_id: u64,
}

impl Spawner<'_> {
    fn args(&self, i: usize) -> StageArgs {
        let p = &self.cfg.pipeline;
        let waits = p.wait.0;
        // Stage i's output is received by stage i + 1 (the controller's by the
        // orchestrator): it must notify unless that receiver spins.
        StageArgs {
            run_id: self.run_id,
            wait: waits[i],
            core: p.placement.cores[i],
            notify: !matches!(waits[(i + 1) % 4], WaitStrategy::Spin),
        }
    }

    fn json<T: serde::Serialize>(v: &T) -> Result<String, PipelineError> {
        serde_json::to_string(v)
            .map_err(|e| PipelineError::Start(format!("cannot encode a job: {e}")))
    }

    fn plant(&self, children: &mut Children, last: Option<&Last>) -> Result<(), PipelineError> {
        let c = self.cfg;
        let resume = last.map(|l| {
            plant::job::snapshot_from_wire(
                &l.meas.truth,
                &l.meas.noise_pos,
                l.meas.header.tick,
                c.dt_s,
            )
        });
        let job = Self::json(&PlantJob {
            seed: c.seed,
            dt_s: c.dt_s,
            plant: c.plant,
            resume,
        })?;
        children
            .spawn("plant", &self.cmds.plant, &[], &self.args(1), &job)
            .map_err(PipelineError::Start)
    }

    fn estimator(&self, children: &mut Children, last: Option<&Last>) -> Result<(), PipelineError> {
        let c = self.cfg;
        let resume = last.map(|l| estimator::job::state_from_wire(&l.est.state));
        let job = Self::json(&EstimatorJob {
            kind: c.observer_kind(),
            dt_s: c.dt_s,
            params: c.plant.params,
            estimator: c.estimator,
            resume,
        })?;
        children
            .spawn("estimator", &self.cmds.estimator, &[], &self.args(2), &job)
            .map_err(PipelineError::Start)
    }

    fn controller(
        &self,
        children: &mut Children,
        plan: ControllerPlan,
        last: Option<&Last>,
        takeover_tick: Option<u64>,
    ) -> Result<(), PipelineError> {
        let c = self.cfg;
        let resume = last.map(|l| controller::job::state_from_wire(&l.cmd.state));
        let job = Self::json(&ControllerJob {
            kind: plan.kind,
            dt_s: c.dt_s,
            params: c.plant.params,
            control: c.control,
            reference: c.reference.clone(),
            resume,
            slot: plan.slot,
            takeover_tick,
        })?;
        let name = if takeover_tick.is_some() {
            "controller (stand-by)"
        } else {
            "controller"
        };
        let (prog, extra) = match (&self.cmds.swap_to, plan.external) {
            (Some((p, a)), true) => (p, a),
            _ => (&self.cmds.controller.0, &self.cmds.controller.1),
        };
        children
            .spawn(name, prog, extra, &self.args(3), &job)
            .map_err(PipelineError::Start)
    }
}

/// Wait until `missing()` reports every port connected.
fn wait_connected(
    ports: &Ports,
    children: &mut Children,
    timeout: Duration,
    missing: &dyn Fn(&Ports) -> Option<&'static str>,
) -> Result<(), PipelineError> {
    let until = Instant::now() + timeout;
    while let Some(m) = missing(ports) {
        if let Some((name, st)) = children.exited() {
            return Err(PipelineError::Start(format!(
                "{name} {} during start-up",
                describe(&st)
            )));
        }
        if Instant::now() >= until {
            return Err(PipelineError::Start(format!(
                "{m} did not connect within {} ms",
                timeout.as_millis()
            )));
        }
        if ports.interrupted() {
            return Err(PipelineError::Interrupted { tick: 0 });
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}

/// A failure a restart can cure: the process died or hung (not a
/// deterministic error such as a diverging plant, which would recur).
fn restartable(e: &PipelineError) -> bool {
    matches!(e, PipelineError::Stage { what, .. } if what.starts_with("the process") || what.starts_with("no output"))
}

/// One restart, for the latency report.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Restart {
    pub tick: u64,
    pub reason: String,
}

fn run(
    cfg: &FlightConfig,
    cmds: &StageCommands,
    run_id: u64,
    children: &mut Children,
    out: &mut Outcome,
    progress: &mut dyn FnMut(u64) -> bool,
) -> Result<(), PipelineError> {
    let p = &cfg.pipeline;
    let waits = p.wait.0;
    let wait = waits[0];
    let mut ports = Ports::open(run_id).map_err(|e| PipelineError::Start(e.to_string()))?;
    ports
        .ticks
        .set_notify(!matches!(waits[1], WaitStrategy::Spin));
    let params = cfg.plant.params;
    let spawner = Spawner { cfg, cmds, run_id };
    let mut plan = ControllerPlan {
        kind: cfg.controller,
        slot: 0,
        external: false,
    };
    let swap_tick = cfg.swap.as_ref().map(|s| s.tick(cfg.dt_s));
    // After the swap: the built-in law switched to, or the external program.
    let swapped = ControllerPlan {
        kind: cfg
            .swap
            .as_ref()
            .and_then(|w| w.to)
            .unwrap_or(cfg.controller),
        slot: 1,
        external: cfg.swap.as_ref().is_some_and(|w| w.to_cmd.is_some()),
    };
    // The stand-by controller starts this many ticks before it takes over (0.2 s).
    let swap_lead = ((0.2 / cfg.dt_s).round() as u64).max(1);
    let mut standby_started = false;

    spawner.plant(children, None)?;
    spawner.estimator(children, None)?;
    spawner.controller(children, plan, None, None)?;
    let connect_timeout = Duration::from_millis(p.connect_timeout_ms);
    wait_connected(&ports, children, connect_timeout, &|p: &Ports| p.missing(3))?;
    if let Some(c) = p.placement.cores[0] {
        quad_common::stage::pin_to_core(c).map_err(PipelineError::Start)?;
    }
    eprintln!(
        "orchestrator: run {run_id:016x}: stages connected, flying {} ticks",
        cfg.ticks()
    );

    let n = cfg.ticks();
    let tick_timeout = Duration::from_millis(p.tick_timeout_ms);
    let first_timeout = tick_timeout.max(Duration::from_secs(2));
    let period_ns = p.rate_hz.map(|r| (1e9 / r).round() as u64);
    if period_ns.is_some() {
        // SAFETY: prctl with PR_SET_TIMERSLACK; 1 ns slack for precise absolute sleeps.
        unsafe {
            libc::prctl(libc::PR_SET_TIMERSLACK, 1);
        }
    }
    // Real time: sleep until shortly before each deadline, then spin to it.
    // The chain is idle then (the previous tick is done), so the spin costs
    // no stage any time even when it shares the orchestrator's core.
    let spin_ns = p.rt_spin_us * 1000;
    let (mut seq_m, mut seq_e, mut seq_c) = (
        SequenceCheck::starting_at(0),
        SequenceCheck::starting_at(0),
        SequenceCheck::starting_at(0),
    );
    let mut start_ns = wire::monotonic_ns() + period_ns.unwrap_or(0);
    out.latency = Recorder::new(start_ns);
    let loop_start = Instant::now();
    out.loop_start = Some(loop_start);
    let mut last: Option<Last> = None;
    // After a (re)start the first tick may take longer (page faults, lazy connections).
    let mut fresh = true;
    // After a restart: the orchestrator's extra publisher of the last command (see below).
    let mut _resend: Option<transport::Outbox<CommandMsg>> = None;
    let mut k: u64 = 0;
    while k < n {
        // Hot swap: start the stand-by controller ahead of its tick, make sure it is connected at it.
        if let Some(s) = swap_tick {
            if !standby_started && k + swap_lead >= s {
                // The command service admits two publishers: the active and the stand-by controller.
                _resend = None;
                spawner.controller(children, swapped, None, Some(s))?;
                standby_started = true;
                if period_ns.is_some() {
                    // Real time: no tick until the stand-by has opened all its ports. It
                    // subscribes to the estimates first; estimates queued while it still
                    // opens the rest overflowed its buffer and failed the estimator (seen
                    // at 1 kHz on a loaded machine). Lockstep reaches tick s - 1 (and
                    // waits there) before the stand-by is even up.
                    wait_connected(&ports, children, connect_timeout, &|p: &Ports| p.missing(4))?;
                }
            }
            if k + 1 == s && plan.slot == 0 {
                // Connected before tick s - 1 is sent, so that it sees the command of s - 1.
                wait_connected(&ports, children, connect_timeout, &|p: &Ports| p.missing(4))?;
            }
            if k == s && plan.slot == 0 {
                plan = swapped;
                // From this tick the old controller sees another route and exits by itself.
                children.retire("controller");
                children.rename("controller (stand-by)", "controller");
            }
        }
        let rec = &mut out.latency;
        let deadline_ns = period_ns.map(|per| start_ns + k * per);
        if let Some(d) = deadline_ns {
            sleep_until(d, spin_ns);
        }
        let t_s = tick_time(k, cfg.dt_s);
        let mut tick = TickMsg {
            header: Header::new(who::ORCHESTRATOR, run_id, k, t_s),
            kind: tick_kind::STEP,
            ..Default::default()
        };
        tick.header.route = plan.slot;
        let sent = ports.ticks.send(tick)?;
        if let Some(d) = deadline_ns {
            rec.record(Metric::StartJitter, sent.publish_ns.saturating_sub(d));
        }
        let timeout = if fresh { first_timeout } else { tick_timeout };
        let step = await_tick(
            &ports, children, wait, k, timeout, &mut seq_c, &mut seq_m, &mut seq_e, rec,
        );
        let (meas, est, cmd, recv_ns) = match step {
            Ok(v) => v,
            Err(e)
                if p.on_stage_failure == crate::config::FailurePolicy::Restart
                    && restartable(&e) =>
            {
                if out.restarts.len() as u32 >= p.max_restarts {
                    return Err(PipelineError::Stage {
                        stage: "pipeline",
                        tick: k,
                        what: format!(
                            "gave up after {} restarts; last failure: {e}",
                            out.restarts.len()
                        ),
                    });
                }
                eprintln!("orchestrator: {e}; restarting the stages from tick {k}");
                out.restarts.push(Restart {
                    tick: k,
                    reason: e.to_string(),
                });
                children.stop(Duration::ZERO);
                transport::cleanup_dead_nodes();
                // Anything the old chain left in our queues is stale.
                while let Ok(Some(_)) = ports.meas.try_recv() {}
                while let Ok(Some(_)) = ports.est.try_recv() {}
                while let Ok(Some(_)) = ports.cmd.try_recv() {}
                spawner.plant(children, last.as_ref())?;
                spawner.estimator(children, last.as_ref())?;
                spawner.controller(children, plan, last.as_ref(), None)?;
                if swap_tick.is_some_and(|s| k < s) {
                    standby_started = false;
                }
                wait_connected(&ports, children, connect_timeout, &|p: &Ports| p.missing(3))?;
                if let Some(l) = &last {
                    // The restarted plant and estimator resume at tick k - 1 and need its
                    // command to step to tick k, but it was published before they
                    // subscribed (history 0): hand it to them again. The publisher stays
                    // open until tick k is through, so the sample cannot vanish with it.
                    _resend = None; // a previous restart's, if that one failed at once
                    let o = ports.node.outbox::<CommandMsg>()?;
                    o.send(l.cmd)?;
                    _resend = Some(o);
                    // Our own copy of it is not a new command.
                    while let Ok(Some(_)) = ports.cmd.try_recv() {}
                }
                seq_m = SequenceCheck::starting_at(k);
                seq_e = SequenceCheck::starting_at(k);
                seq_c = SequenceCheck::starting_at(k);
                fresh = true;
                if let Some(per) = period_ns {
                    // Real time resumes on a fresh schedule from this tick.
                    start_ns = wire::monotonic_ns() + per - k * per;
                }
                continue;
            }
            Err(e) => return Err(e),
        };
        fresh = false;
        _resend = None;
        rec.record(
            Metric::HopOrchestratorToPlant,
            meas.header.recv_ns.saturating_sub(sent.publish_ns),
        );
        rec.record(Metric::ComputePlant, meas.header.compute_ns);
        rec.record(
            Metric::HopPlantToEstimator,
            est.header.recv_ns.saturating_sub(meas.header.publish_ns),
        );
        rec.record(Metric::ComputeEstimator, est.header.compute_ns);
        rec.record(
            Metric::HopEstimatorToController,
            cmd.header.recv_ns.saturating_sub(est.header.publish_ns),
        );
        rec.record(Metric::ComputeController, cmd.header.compute_ns);
        rec.record(
            Metric::HopControllerToOrchestrator,
            recv_ns.saturating_sub(cmd.header.publish_ns),
        );
        rec.record(Metric::EndToEnd, recv_ns.saturating_sub(sent.publish_ns));
        if let (Some(d), Some(per)) = (deadline_ns, period_ns) {
            if recv_ns > d + per {
                rec.deadline_misses += 1;
            }
        }
        let c = cmd.command();
        out.rows.push(Row {
            tick: k,
            t_s,
            truth: meas.truth_state(),
            meas: meas.measurement(),
            est: est.estimate(),
            cmd: c,
            omega: mixing::residual_omega(c.u, &params),
            reference: cfg.reference.eval(t_s),
        });
        last = Some(Last { meas, est, cmd });
        rec.tick(recv_ns);
        k += 1;
        if k == 1000.min(n) {
            out.memory = children
                .pids()
                .into_iter()
                .map(|(process, pid)| Memory {
                    process,
                    rss_kb_start: rss_kb(pid),
                    rss_kb_end: 0,
                })
                .collect();
        }
        if k.is_multiple_of(64) {
            let stop = if !progress(k) {
                Some(PipelineError::Aborted { tick: k })
            } else if ports.interrupted() {
                Some(PipelineError::Interrupted { tick: k })
            } else {
                None
            };
            if let Some(e) = stop {
                out.loop_s = loop_start.elapsed().as_secs_f64();
                out.latency.finish(wire::monotonic_ns());
                let _ = stop_chain(&ports, run_id, k, cfg.dt_s, plan.slot);
                return Err(e);
            }
        }
    }
    out.loop_s = loop_start.elapsed().as_secs_f64();
    out.latency.finish(wire::monotonic_ns());
    for (process, pid) in children.pids() {
        if let Some(m) = out.memory.iter_mut().find(|m| m.process == process) {
            m.rss_kb_end = rss_kb(pid);
        }
    }
    let _ = progress(n);
    stop_chain(&ports, run_id, n, cfg.dt_s, plan.slot)
}

/// Wait for the command of tick `k` and take its measurement and estimate.
#[allow(clippy::too_many_arguments)]
fn await_tick(
    ports: &Ports,
    children: &mut Children,
    wait: WaitStrategy,
    k: u64,
    timeout: Duration,
    seq_c: &mut SequenceCheck,
    seq_m: &mut SequenceCheck,
    seq_e: &mut SequenceCheck,
    rec: &mut Recorder,
) -> Result<(MeasurementMsg, EstimateMsg, CommandMsg, u64), PipelineError> {
    let limit = Instant::now() + timeout;
    // Waits are sliced so that a dead stage is noticed within a slice, not at the deadline.
    let slice = Duration::from_millis(10);
    let cmd = loop {
        let now = Instant::now();
        match ports.cmd.recv(wait, Some((now + slice).min(limit))) {
            Ok(Some(c)) => {
                if c.header.flags != 0 {
                    break c;
                }
                rec.count(seq_c.observe(c.header.tick));
                if c.header.tick == k {
                    break c;
                }
            }
            Ok(None) => {
                if let Some((name, st)) = children.exited() {
                    return Err(PipelineError::Stage {
                        stage: name,
                        tick: k,
                        what: format!("the process {}", describe(&st)),
                    });
                }
                if Instant::now() >= limit {
                    return Err(diagnose_timeout(ports, children, k, timeout));
                }
            }
            Err(TransportError::Terminated { .. }) => {
                return Err(PipelineError::Interrupted { tick: k })
            }
            Err(e) => return Err(e.into()),
        }
    };
    let recv_ns = wire::monotonic_ns();
    let patience = Duration::from_millis(50);
    let meas = take(&ports.meas, k, seq_m, rec, patience)?;
    let est = take(&ports.est, k, seq_e, rec, patience)?;
    if cmd.header.is_error() || cmd.header.is_stop() {
        return Err(chain_error(&cmd.header, meas.as_ref(), k));
    }
    let (Some(meas), Some(est)) = (meas, est) else {
        return Err(PipelineError::Stage {
            stage: "orchestrator",
            tick: k,
            what: "command arrived without its measurement or estimate".into(),
        });
    };
    let run_id = ports.node.run_id();
    for h in [&meas.header, &est.header, &cmd.header] {
        if let Err(e) = h.check(run_id) {
            return Err(PipelineError::Stage {
                stage: who::name(h.stage),
                tick: k,
                what: format!("malformed sample: {e}"),
            });
        }
    }
    if !cmd.is_finite() {
        return Err(PipelineError::Stage {
            stage: "controller",
            tick: k,
            what: "malformed sample: non-finite command".into(),
        });
    }
    Ok((meas, est, cmd, recv_ns))
}

/// Send STOP down the chain and wait until it comes back as a command.
fn stop_chain(
    ports: &Ports,
    run_id: u64,
    k: u64,
    dt_s: f64,
    route: u32,
) -> Result<(), PipelineError> {
    let mut h = Header::new(who::ORCHESTRATOR, run_id, k, tick_time(k, dt_s));
    h.flags = flags::STOP;
    h.route = route;
    ports.ticks.send(TickMsg {
        header: h,
        kind: tick_kind::STOP,
        ..Default::default()
    })?;
    let until = Instant::now() + Duration::from_secs(2);
    loop {
        match ports.cmd.recv(WaitStrategy::Block, Some(until))? {
            Some(c) if c.header.is_stop() => return Ok(()),
            Some(_) => continue,
            None => {
                return Err(PipelineError::Stage {
                    stage: "pipeline",
                    tick: k,
                    what: "STOP did not come back within 2 s".into(),
                })
            }
        }
    }
}

/// Which stage is to blame when tick `k`'s command did not arrive in time.
fn diagnose_timeout(
    ports: &Ports,
    children: &mut Children,
    k: u64,
    waited: Duration,
) -> PipelineError {
    // A killed process needs a moment to be reaped.
    let until = Instant::now() + Duration::from_millis(20);
    loop {
        if let Some((name, st)) = children.exited() {
            return PipelineError::Stage {
                stage: name,
                tick: k,
                what: format!("the process {}", describe(&st)),
            };
        }
        if Instant::now() >= until {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    // All alive: the first stage whose output for tick k is missing is hung.
    let newest = |tick: Option<u64>| tick.is_some_and(|t| t >= k);
    let mut last_meas = None;
    while let Ok(Some(m)) = ports.meas.try_recv() {
        last_meas = Some(m.header.tick);
    }
    let mut last_est = None;
    while let Ok(Some(e)) = ports.est.try_recv() {
        last_est = Some(e.header.tick);
    }
    let stage = if !newest(last_meas) {
        "plant"
    } else if !newest(last_est) {
        "estimator"
    } else {
        "controller"
    };
    PipelineError::Stage {
        stage,
        tick: k,
        what: format!(
            "no output for tick {k} within {} ms (hung?)",
            waited.as_millis()
        ),
    }
}

/// Turn a command flagged ERROR (or an early STOP) into an error naming its origin.
fn chain_error(h: &Header, meas: Option<&MeasurementMsg>, k: u64) -> PipelineError {
    if h.is_stop() {
        return PipelineError::Stage {
            stage: "pipeline",
            tick: k,
            what: "unexpected STOP".into(),
        };
    }
    let stage = who::name(h.origin);
    let what = match h.error_code() {
        error_code::DIVERGED => {
            match meas {
                Some(m) => format!(
                    "the plant diverged in the tick ending at t = {:.4} s (tick {}); see its message above",
                    m.header.sim_time_s, m.header.tick
                ),
                None => "the plant diverged".into(),
            }
        }
        error_code::MALFORMED => "refused a malformed sample; see its message above".into(),
        _ => "failed; see its message above".into(),
    };
    PipelineError::Stage {
        stage,
        tick: k,
        what,
    }
}
