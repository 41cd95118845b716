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
//!
//! * [`spawner`]: finding the stage programs and spawning each with its job;
//! * [`children`]: the stage processes, always reaped;
//! * [`ports`]: the orchestrator's own ports;
//! * [`tick`]: the tick loop (lockstep, or paced by [`clock`] in real time);
//! * [`swap`] and [`restart`]: hot swap and the restart policy, between two ticks;
//! * [`diagnose`]: naming the stage to blame; [`error`]: why a run ended;
//! * [`probe`]: the machine-stall probe threads (their analysis is `quad_latency::stall`);
//! * [`shape`]: settling `placement = "auto"` and the wake-up event before the first tick;
//! * [`floor`]: the run's raw hop, measured before the first tick (relative latency budgets);
//! * [`report`]: the latency report (`latency.json`, `latency.md`, `latency.hlog`);
//! * [`bench`]: `orchestrator bench`, the tick time of each placement and wait strategy.

pub mod bench;
mod children;
mod clock;
mod diagnose;
pub mod error;
pub mod floor;
mod outcome;
mod ports;
pub mod probe;
pub mod report;
mod restart;
pub mod shape;
mod spawner;
mod swap;
pub mod telemetry;
mod tick;

use std::time::Duration;

use quad_wire::transport;
use quad_wire::wire;

pub use children::Memory;
pub use error::{PipelineError, SetupError, StartError};
pub use outcome::{Outcome, Restart, RtProcess, PROCESSES};
pub use spawner::{check_placement, stage_commands, StageCommands};
pub use tick::MEMORY_SAMPLE_TICK;

use crate::probe::StallProbe;
use children::Children;
use quad_flight::config::{FlightConfig, StallProbeWhen};
use quad_latency::stall::CoreGaps;
use quad_latency::Recorder;
use quad_record::FlightRecord;
use spawner::Spawner;
use tick::TickLoop;

/// Run the flight as a pipeline, recording into `rows`. Never leaves a stage process behind.
/// `progress(ticks_done)` is called every 64 ticks; returning `false` stops
/// the run early (it then ends with [`PipelineError::Aborted`]).
/// With `pipeline.placement = "auto"` the shape is settled first (at most
/// [`shape::AUTO_BUDGET`] of measurement, see [`shape`]); [`Outcome::settled`] says how.
pub fn launch(
    cfg: &FlightConfig,
    cmds: &StageCommands,
    rows: FlightRecord,
    progress: &mut dyn FnMut(u64) -> bool,
) -> Outcome {
    let run_id = transport::unique_run_id();
    // Resources of crashed earlier runs must not block this one.
    transport::cleanup_dead_nodes();
    let (settled_cfg, settled) = shape::settle(cfg);
    let cfg = &settled_cfg;
    let mut children = Children::new();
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
        rt: Vec::new(),
        stalls: None,
        core_gaps: CoreGaps::default(),
        floor: None,
        settled,
    };
    let mask = quad_wire::host::affinity();
    let sched = quad_wire::rt::Saved::now();
    let probe = start_stall_probe(cfg);
    let spawner = Spawner { cfg, cmds, run_id };
    let result = TickLoop::start(cfg, spawner, &mut children, &mut out)
        .and_then(|mut flight| flight.fly(progress));
    out.stalls = probe.map(StallProbe::stop);
    quad_wire::host::set_affinity(&mask);
    sched.restore();
    if let Err(e) = result {
        out.error_noticed_ns.get_or_insert_with(wire::monotonic_ns);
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
    out.exits = children.take_exits();
    // Killed stages leave their iceoryx2 resources behind; remove them, and
    // iceoryx2's global segment once nothing uses the machine's domain.
    transport::cleanup_dead_nodes();
    transport::release_idle_domain();
    out
}

/// The machine-stall probe of a run, if `pipeline.stall_probe` asks for one
/// (`auto`: real-time runs) and there is a core to probe (default: the cores
/// the placement leaves idle). A probe that cannot start is a warning, not a failure.
fn start_stall_probe(cfg: &FlightConfig) -> Option<StallProbe> {
    let p = &cfg.pipeline;
    let wanted = match p.stall_probe {
        StallProbeWhen::Auto => p.rate_hz.is_some(),
        StallProbeWhen::On => true,
        StallProbeWhen::Off => false,
    };
    if !wanted {
        return None;
    }
    let cores = p
        .stall_probe_cores
        .clone()
        .unwrap_or_else(|| crate::probe::idle_cores(&p.placement.cores()));
    if cores.is_empty() {
        eprintln!("orchestrator: no stall probe: the placement leaves no core idle (set pipeline.stall_probe_cores to probe a pipeline core; it then competes with the stages)");
        return None;
    }
    match StallProbe::start(&cores, p.stall_threshold_us * 1000) {
        Ok(probe) => Some(probe),
        Err(e) => {
            eprintln!("orchestrator: no stall probe: cannot start its threads: {e}");
            None
        }
    }
}
