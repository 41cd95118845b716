//! The tick loop: send tick `k`, collect its measurement, estimate and
//! command, record the hops, keep the row; with the hot swap
//! ([`super::swap`]) and the restart policy ([`super::restart`]) as the
//! exceptions between two ticks.

use std::time::{Duration, Instant};

use quad_common::{mixing, tick_time};
use quad_wire::transport::{self, TransportError, WaitStrategy};
use quad_wire::wire::{
    self, flags, tick_kind, who, CommandMsg, EstimateMsg, Header, MeasurementMsg, RunLimits,
    TickMsg,
};

use super::children::{describe, rss_kb, Children, Memory};
use super::clock::Schedule;
use super::diagnose::{chain_error, diagnose_timeout};
use super::error::{PipelineError, StartError};
use super::ports::{take, Ports};
use super::spawner::{wait_connected, ControllerPlan, Last, Spawner};
use super::swap::SwapPlan;
use crate::outcome::Outcome;
use quad_flight::config::{FailurePolicy, FlightConfig};
use quad_flight::Row;
use quad_flight::RowSink;
use quad_latency::{Metric, Recorder, SequenceCheck};

/// The processes' resident memory is sampled after this many ticks (and at
/// the end). Not earlier: the first tenth of a second of a run still maps
/// pages once (the trajectory writer's 1 MiB buffer fills, code paths run for
/// the first time): 2 MB of the orchestrator's resident memory appeared
/// between tick 1000 and tick 20 000 and then stayed flat over a million
/// ticks, which is the growth the report is meant to show.
pub const MEMORY_SAMPLE_TICK: u64 = 20_000;
/// Progress and interruption are checked every this many ticks.
const CHECK_EVERY: u64 = 64;

/// The tick-sequence checks of the three streams the orchestrator reads.
pub(super) struct Sequences {
    meas: SequenceCheck,
    est: SequenceCheck,
    cmd: SequenceCheck,
}

impl Sequences {
    pub(super) fn starting_at(k: u64) -> Self {
        Sequences {
            meas: SequenceCheck::starting_at(k),
            est: SequenceCheck::starting_at(k),
            cmd: SequenceCheck::starting_at(k),
        }
    }
}

/// Make the orchestrator SCHED_FIFO / memory-locked as `p` asks (the
/// stages did so themselves at start), read back what every process got,
/// and warn in one line about whatever the machine refused.
fn take_rt_privileges(
    p: &quad_flight::config::PipelineConfig,
    children: &Children,
) -> Vec<crate::outcome::RtProcess> {
    let _ = quad_wire::rt::apply(p.rt_priority, p.mlock());
    let got: Vec<crate::outcome::RtProcess> = children
        .pids()
        .into_iter()
        .map(|(process, pid)| crate::outcome::RtProcess {
            process,
            state: quad_wire::rt::state_of(pid),
        })
        .collect();
    let no_fifo: Vec<&str> = got
        .iter()
        .filter(|r| p.rt_priority.is_some() && r.state.policy != "fifo")
        .map(|r| r.process)
        .collect();
    let no_lock: Vec<&str> = got
        .iter()
        .filter(|r| p.mlock() && r.state.locked_kb == 0)
        .map(|r| r.process)
        .collect();
    let mut refused = Vec::new();
    if let (false, Some(pr)) = (no_fifo.is_empty(), p.rt_priority) {
        refused.push(format!("SCHED_FIFO {pr} for {}", no_fifo.join(", ")));
    }
    if !no_lock.is_empty() {
        refused.push(format!("mlockall for {}", no_lock.join(", ")));
    }
    if !refused.is_empty() {
        eprintln!(
            "orchestrator: warning: real-time privileges refused by the machine: {} (running without)",
            refused.join("; ")
        );
    }
    got
}

/// The run's floor (`pipeline.floor_ms` of raw ping-pong, see
/// [`quad_measure::floor`]) from the orchestrator's pinned thread; a floor that
/// cannot be measured is a warning.
fn measure_floor(cfg: &FlightConfig) -> Option<quad_measure::floor::Floor> {
    let (p, event) = (&cfg.pipeline, cfg.wake_event().0);
    if p.floor_ms == 0 {
        return None;
    }
    let waits = p.wait.0;
    let budget = Duration::from_millis(p.floor_ms);
    let cores = p.placement.cores();
    match quad_measure::floor::measure(budget, waits[0], cores[1], waits[1], event) {
        Ok(f) => Some(f),
        Err(e) => {
            eprintln!("orchestrator: warning: no floor measured: {e}");
            None
        }
    }
}

/// The samples of one completed tick.
struct TickSamples {
    meas: MeasurementMsg,
    est: EstimateMsg,
    cmd: CommandMsg,
    /// When the orchestrator took the command [ns, CLOCK_MONOTONIC].
    recv_ns: u64,
}

/// Everything the loop carries from one tick to the next.
pub(super) struct TickLoop<'a> {
    pub(super) cfg: &'a FlightConfig,
    pub(super) ports: Ports,
    pub(super) children: &'a mut Children,
    pub(super) out: &'a mut Outcome,
    pub(super) spawner: Spawner<'a>,
    /// The orchestrator's own wait strategy.
    wait: WaitStrategy,
    /// The controller flying now.
    pub(super) plan: ControllerPlan,
    pub(super) swap: Option<SwapPlan>,
    pub(super) seq: Sequences,
    /// The last completed tick's samples (what a restarted chain resumes from).
    pub(super) last: Option<Last>,
    /// After a restart: the orchestrator's extra publisher of the last
    /// command, kept open until the next tick is through (see `restart`).
    pub(super) resend: Option<transport::Outbox<CommandMsg>>,
    /// After a (re)start the first tick may take longer (page faults, lazy connections).
    pub(super) fresh: bool,
    /// Real time: the deadlines; lockstep: `None`.
    pub(super) schedule: Option<Schedule>,
    pub(super) connect_timeout: Duration,
    tick_timeout: Duration,
    /// Real time: a tick leaving later than this after its deadline is a late start [ns].
    late_start_ns: u64,
}

impl<'a> TickLoop<'a> {
    /// Open the ports, start the three stages and wait until the chain is
    /// connected; then pin the orchestrator.
    pub(super) fn start(
        cfg: &'a FlightConfig,
        spawner: Spawner<'a>,
        children: &'a mut Children,
        out: &'a mut Outcome,
    ) -> Result<Self, PipelineError> {
        let p = &cfg.pipeline;
        let waits = p.wait.0;
        let limits = RunLimits {
            controllers: 1 + usize::from(cfg.swap.is_some()),
            orchestrator_commands: p.on_stage_failure == FailurePolicy::Restart,
        };
        let mut ports =
            Ports::open(spawner.run_id, &limits, cfg.wake_event().0).map_err(StartError::Ports)?;
        ports.ticks.set_notify(waits[1].needs_notify());
        let plan = ControllerPlan {
            kind: cfg.controller,
            slot: 0,
            external: false,
        };
        spawner.plant(children, None)?;
        spawner.estimator(children, None)?;
        spawner.controller(children, plan, None, None)?;
        let connect_timeout = Duration::from_millis(p.connect_timeout_ms);
        wait_connected(&ports, children, connect_timeout, &|p: &Ports| p.missing(3))?;
        // The recorder starts unpinned and SCHED_OTHER, before the orchestrator
        // pins itself and turns real-time: on the first idle core, if any.
        let idle = quad_measure::probe::idle_cores(&p.placement.cores())
            .first()
            .copied();
        if let Err(e) = out.rows.start(idle) {
            eprintln!("orchestrator: cannot start the recorder thread: {e}");
        }
        if let Some(c) = p.placement.cores()[0] {
            quad_wire::host::pin_to_core(c).map_err(StartError::Pin)?;
        }
        if p.rt_priority.is_some() || p.mlock() {
            out.rt = take_rt_privileges(p, children);
        }
        out.floor = measure_floor(cfg);
        eprintln!(
            "orchestrator: run {:016x}: stages connected, flying {} ticks",
            spawner.run_id,
            cfg.ticks()
        );
        Ok(TickLoop {
            cfg,
            ports,
            children,
            out,
            spawner,
            wait: waits[0],
            plan,
            swap: SwapPlan::new(cfg),
            seq: Sequences::starting_at(0),
            last: None,
            resend: None,
            fresh: true,
            schedule: p
                .rate_hz
                .map(|r| Schedule::new(r, p.rt_clock, p.stall_threshold_us * 1000)),
            connect_timeout,
            tick_timeout: Duration::from_millis(p.tick_timeout_ms),
            late_start_ns: p.late_start_us * 1000,
        })
    }

    /// Fly every tick, then send STOP down the chain. `progress(k)` returning
    /// `false` stops the run with [`PipelineError::Aborted`].
    pub(super) fn fly(
        &mut self,
        progress: &mut dyn FnMut(u64) -> bool,
    ) -> Result<(), PipelineError> {
        let n = self.cfg.ticks();
        // Built before the first deadline is set: writing its buffers takes milliseconds.
        self.out.latency = Recorder::new(wire::monotonic_ns()).with_flight_ticks(n);
        let start_ns = wire::monotonic_ns() + self.schedule.as_ref().map_or(0, |s| s.period_ns);
        if let Some(s) = &mut self.schedule {
            s.start_at(start_ns);
        }
        self.out.latency.set_run_start(start_ns);
        let loop_start = Instant::now();
        self.out.loop_start = Some(loop_start);
        let mut k: u64 = 0;
        while k < n {
            self.swap_before_tick(k)?;
            let samples = match self.one_tick(k) {
                Ok(s) => s,
                Err(e) if self.restart_allowed(&e) => {
                    self.restart(k, e)?;
                    continue;
                }
                Err(e) => {
                    // Noticed now: what follows (stopping threads, the record) is not detection.
                    self.out.error_noticed_ns = Some(wire::monotonic_ns());
                    return Err(e);
                }
            };
            self.complete(k, samples);
            k += 1;
            if k == MEMORY_SAMPLE_TICK.min(n) {
                self.sample_memory();
            }
            if k.is_multiple_of(CHECK_EVERY) {
                let stop = if !progress(k) {
                    Some(PipelineError::Aborted { tick: k })
                } else if self.ports.interrupted() {
                    Some(PipelineError::Interrupted { tick: k })
                } else {
                    None
                };
                if let Some(e) = stop {
                    self.finish_loop(loop_start);
                    let _ = self.stop_chain(k);
                    return Err(e);
                }
            }
        }
        self.finish_loop(loop_start);
        for (process, pid) in self.children.pids() {
            if let Some(m) = self.out.memory.iter_mut().find(|m| m.process == process) {
                m.rss_kb_end = rss_kb(pid);
            }
        }
        let _ = progress(n);
        self.stop_chain(n)
    }

    fn finish_loop(&mut self, loop_start: Instant) {
        self.out.loop_s = loop_start.elapsed().as_secs_f64();
        self.out.latency.finish(wire::monotonic_ns());
        if let Some(s) = &mut self.schedule {
            self.out.core_gaps = std::mem::take(&mut s.gaps);
        }
    }

    /// Send tick `k` (at its deadline in real time) and collect its samples.
    fn one_tick(&mut self, k: u64) -> Result<TickSamples, PipelineError> {
        let deadline_ns = self.schedule.as_mut().map(|s| s.wait_for(k));
        let mut tick = TickMsg {
            header: Header::new(
                who::ORCHESTRATOR,
                self.spawner.run_id,
                k,
                tick_time(k, self.cfg.dt_s),
            ),
            kind: tick_kind::STEP,
            ..Default::default()
        };
        tick.header.route = self.plan.slot;
        let sent = self.ports.ticks.send(tick)?;
        match deadline_ns {
            Some(d) => self
                .out
                .latency
                .start(k, d, sent.publish_ns, self.late_start_ns),
            None => self.out.latency.next_tick_sent(sent.publish_ns),
        }
        let timeout = if self.fresh {
            self.tick_timeout.max(Duration::from_secs(2))
        } else {
            self.tick_timeout
        };
        let s = self.await_tick(k, timeout)?;
        self.record_hops(sent.publish_ns, &s);
        if let (Some(d), Some(sch)) = (deadline_ns, &self.schedule) {
            self.out.latency.through(k, d, s.recv_ns, sch.period_ns);
        }
        Ok(s)
    }

    /// Wait for the command of tick `k`, then take its measurement and
    /// estimate (normally queued already) and check all three.
    fn await_tick(&mut self, k: u64, timeout: Duration) -> Result<TickSamples, PipelineError> {
        let cmd = self.await_command(k, timeout)?;
        let recv_ns = wire::monotonic_ns();
        let patience = Duration::from_millis(50);
        let rec = &mut self.out.latency;
        let meas = take(&self.ports.meas, k, &mut self.seq.meas, rec, patience)?;
        let est = take(&self.ports.est, k, &mut self.seq.est, rec, patience)?;
        if cmd.header.is_error() || cmd.header.is_stop() {
            return Err(chain_error(&cmd.header, meas.as_ref(), k));
        }
        let (Some(meas), Some(est)) = (meas, est) else {
            return Err(PipelineError::Incomplete { tick: k });
        };
        let run_id = self.ports.node.run_id();
        for h in [&meas.header, &est.header, &cmd.header] {
            if let Err(e) = h.check(run_id) {
                return Err(PipelineError::Malformed {
                    stage: who::name(h.stage),
                    tick: k,
                    refused_by_stage: false,
                    what: e.to_string(),
                });
            }
        }
        if !cmd.is_finite() {
            return Err(PipelineError::Malformed {
                stage: "controller",
                tick: k,
                refused_by_stage: false,
                what: "non-finite command".into(),
            });
        }
        Ok(TickSamples {
            meas,
            est,
            cmd,
            recv_ns,
        })
    }

    /// The command of tick `k` (or a flagged one). Waits are sliced so that
    /// a dead stage is noticed within a slice (10 ms), not at the deadline.
    fn await_command(&mut self, k: u64, timeout: Duration) -> Result<CommandMsg, PipelineError> {
        let limit = Instant::now() + timeout;
        let slice = Duration::from_millis(10);
        loop {
            let now = Instant::now();
            match self
                .ports
                .cmd
                .recv(self.wait, Some((now + slice).min(limit)))
            {
                Ok(Some(c)) => {
                    if c.header.flags != 0 {
                        return Ok(c);
                    }
                    self.out.latency.count(self.seq.cmd.observe(c.header.tick));
                    if c.header.tick == k {
                        return Ok(c);
                    }
                }
                Ok(None) => {
                    if let Some((name, st)) = self.children.exited() {
                        return Err(PipelineError::Died {
                            stage: name,
                            tick: k,
                            status: describe(&st),
                        });
                    }
                    if Instant::now() >= limit {
                        return Err(diagnose_timeout(&self.ports, self.children, k, timeout));
                    }
                }
                Err(TransportError::Terminated { .. }) => {
                    return Err(PipelineError::Interrupted { tick: k })
                }
                Err(e) => return Err(e.into()),
            }
        }
    }

    /// Hops from the header stamps (`recv_ns - upstream publish_ns`), compute times, end to end.
    fn record_hops(&mut self, sent_ns: u64, s: &TickSamples) {
        let rec = &mut self.out.latency;
        let (m, e, c) = (&s.meas.header, &s.est.header, &s.cmd.header);
        rec.record(
            Metric::HopOrchestratorToPlant,
            m.recv_ns.saturating_sub(sent_ns),
        );
        rec.record(Metric::ComputePlant, m.compute_ns);
        // Each stage's own time besides computing: the
        // hops, computes and overheads of a tick add up to its end to end.
        for (h, o) in [
            (m, Metric::OverheadPlant),
            (e, Metric::OverheadEstimator),
            (c, Metric::OverheadController),
        ] {
            rec.record(o, h.publish_ns.saturating_sub(h.recv_ns + h.compute_ns));
        }
        rec.record(
            Metric::HopPlantToEstimator,
            e.recv_ns.saturating_sub(m.publish_ns),
        );
        rec.record(Metric::ComputeEstimator, e.compute_ns);
        rec.record(
            Metric::HopEstimatorToController,
            c.recv_ns.saturating_sub(e.publish_ns),
        );
        rec.record(Metric::ComputeController, c.compute_ns);
        rec.record(
            Metric::HopControllerToOrchestrator,
            s.recv_ns.saturating_sub(c.publish_ns),
        );
        rec.record(Metric::EndToEnd, s.recv_ns.saturating_sub(sent_ns));
    }

    /// Tick `k` is through: keep its row and what a restart would resume from.
    fn complete(&mut self, k: u64, s: TickSamples) {
        self.fresh = false;
        self.resend = None;
        let t_s = tick_time(k, self.cfg.dt_s);
        let c = s.cmd.command();
        let row = Row {
            tick: k,
            t_s,
            truth: s.meas.truth_state(),
            meas: s.meas.measurement(),
            est: s.est.estimate(),
            cmd: c,
            omega: mixing::residual_omega(c.u, &self.cfg.plant.params),
            reference: self.cfg.reference.eval(t_s),
        };
        self.ports.publish_telemetry(&row);
        self.out.rows.push(&row);
        self.last = Some(Last {
            meas: s.meas,
            est: s.est,
            cmd: s.cmd,
        });
        self.out
            .rows
            .push_latencies(k, self.out.latency.take_tick());
        self.out.latency.tick(s.recv_ns);
    }

    fn sample_memory(&mut self) {
        self.out.memory = self
            .children
            .pids()
            .into_iter()
            .map(|(process, pid)| Memory {
                process,
                rss_kb_start: rss_kb(pid),
                rss_kb_end: 0,
            })
            .collect();
    }

    /// Send STOP down the chain and wait until it comes back as a command.
    pub(super) fn stop_chain(&self, k: u64) -> Result<(), PipelineError> {
        let mut h = Header::new(
            who::ORCHESTRATOR,
            self.spawner.run_id,
            k,
            tick_time(k, self.cfg.dt_s),
        );
        h.flags = flags::STOP;
        h.route = self.plan.slot;
        self.ports.ticks.send(TickMsg {
            header: h,
            kind: tick_kind::STOP,
            ..Default::default()
        })?;
        let until = Instant::now() + Duration::from_secs(2);
        loop {
            match self.ports.cmd.recv(WaitStrategy::Block, Some(until))? {
                Some(c) if c.header.is_stop() => return Ok(()),
                Some(_) => continue,
                None => return Err(PipelineError::StopTimeout { tick: k }),
            }
        }
    }
}
