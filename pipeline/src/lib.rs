//! Running a flight as processes: `orchestrator launch`, the flight as a
//! multi-process pipeline over iceoryx2.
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
//! * `spawner`: finding the stage programs and spawning each with its job
//!   ([`stage_commands`]);
//! * `children`: the stage processes, always reaped;
//! * `ports`: the orchestrator's own ports;
//! * `tick`: the tick loop (lockstep, or paced by `clock` in real time);
//! * `swap` and `restart`: hot swap and the restart policy, between two ticks;
//! * `diagnose`: naming the stage to blame; [`error`]: why a run ended;
//! * [`report`]: the latency report (`latency.json`, `latency.md`, `latency.hlog`);
//! * [`telemetry`]: what the orchestrator publishes for a live view.
//!
//! What a run measures of the machine is `quad_measure`'s: before the first
//! tick [`launch`] settles the shape there (`placement = "auto"`, the
//! wake-up event, an `ahead` lead: `quad_measure::shape`, handed this
//! crate's clock) and measures the floor (`quad_measure::floor`); while it
//! flies, the stall probe runs (`quad_measure::probe`).

#![warn(missing_docs)]

mod children;
mod clock;
mod diagnose;
pub mod error;
mod outcome;
mod ports;
pub mod report;
mod restart;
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

use children::Children;
use quad_flight::config::FlightConfig;
use quad_latency::stall::CoreGaps;
use quad_latency::Recorder;
use quad_measure::probe::StallProbe;
use quad_measure::RunClock;
use quad_record::FlightRecord;
use spawner::Spawner;
use tick::TickLoop;

/// Run the flight as a pipeline, recording into `rows`. Never leaves a stage process behind.
/// `progress(ticks_done)` is called every 64 ticks; returning `false` stops
/// the run early (it then ends with [`PipelineError::Aborted`]).
/// With `pipeline.placement = "auto"` the shape is settled first (at most
/// [`quad_measure::shape::AUTO_BUDGET`] of measurement, see
/// [`quad_measure::shape`]); [`Outcome::settled`] says how.
pub fn launch(
    cfg: &FlightConfig,
    cmds: &StageCommands,
    rows: FlightRecord,
    progress: &mut dyn FnMut(u64) -> bool,
) -> Outcome {
    let run_id = transport::unique_run_id();
    // Resources of crashed earlier runs must not block this one.
    transport::cleanup_dead_nodes();
    let (settled_cfg, settled) = quad_measure::shape::settle(cfg, RUN_CLOCK);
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
    let probe = StallProbe::for_run(cfg);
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

/// The clock a run waits with (`clock`), for the shape calibration of a
/// real-time run: its rounds are paced, and an `ahead` lead settled, as
/// the run will wait.
const RUN_CLOCK: RunClock = RunClock {
    sleep_until: |deadline_ns, spin_ns| {
        // The calibration's own waits are not the run's stalls: no gaps kept.
        clock::sleep_until(deadline_ns, spin_ns, &mut CoreGaps::default())
    },
    timer_overshoots: clock::timer_overshoots,
};
