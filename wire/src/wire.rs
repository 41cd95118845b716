//! Wire format of the shared-memory pipeline: the `#[repr(C)]` samples, the
//! service / node names and the protocol version. This is the only place
//! where these live; see `docs/iceoryx2.md`.
//!
//! # Versioning
//!
//! [`PROTOCOL_VERSION`] appears twice:
//!
//! * in every service name (`quadpipe/v1/<run_id hex>/<topic>`), so processes
//!   of different versions never share a service by accident, and
//! * in the iceoryx2 type identity of every payload (`#[type_name("quadpipe.v1.TickMsg")]`).
//!   iceoryx2 compares type name, size and alignment when a service is opened,
//!   so a process whose struct differs (other version, or an edited layout that
//!   forgot to bump the version) gets `PublishSubscribeOpenError::IncompatibleTypes`
//!   instead of reading garbage.
//!
//! When bumping the version: change [`PROTOCOL_VERSION`] **and** every
//! `type_name("quadpipe.vN.*")` below (the attribute needs a string literal, so it
//! cannot be derived from the constant; the test `type_names_carry_version` checks it).
//!
//! The structs are plain `Copy` data implementing iceoryx2's `ZeroCopySend`.
//! The two snapshot lengths ([`ESTIMATOR_STATE_LEN`], [`CONTROLLER_STATE_LEN`])
//! are defined in `quad-common`, so that the stage libraries can pack their
//! snapshots without depending on this crate.

use iceoryx2::prelude::ZeroCopySend;
pub use quad_common::{CONTROLLER_STATE_LEN, ESTIMATOR_STATE_LEN};

/// Version of the wire protocol (layout of the samples below and their meaning).
pub const PROTOCOL_VERSION: u32 = 1;

/// Root of every service and node name.
pub const NAMESPACE: &str = "quadpipe";

/// Who published a sample (`Header::stage`): the stage ids.
pub mod who {
    /// The orchestrator (ticks, its re-sent command after a restart).
    pub const ORCHESTRATOR: u32 = 0;
    /// The plant process.
    pub const PLANT: u32 = 1;
    /// The estimator process.
    pub const ESTIMATOR: u32 = 2;
    /// A controller process (built in or external).
    pub const CONTROLLER: u32 = 3;
    /// Stage name used in node names.
    pub fn name(stage: u32) -> &'static str {
        match stage {
            ORCHESTRATOR => "orchestrator",
            PLANT => "plant",
            ESTIMATOR => "estimator",
            CONTROLLER => "controller",
            _ => "other",
        }
    }
}

/// `TickMsg::kind` values.
pub mod tick_kind {
    /// Advance one step (`arg` is free for the orchestrator, e.g. `arg[0] = dt`).
    pub const STEP: u32 = 0;
    /// Orderly shutdown: finish, drop ports, exit.
    pub const STOP: u32 = 1;
}

/// Common header of every sample. 72 bytes, no padding.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("quadpipe.v1.Header")]
pub struct Header {
    /// [`PROTOCOL_VERSION`] of the writer.
    pub protocol: u32,
    /// Publishing stage, see [`who`].
    pub stage: u32,
    /// The run the sample belongs to (the services' run id).
    pub run_id: u64,
    /// Lockstep tick; gaps downstream are losses.
    pub tick: u64,
    /// Simulated time of the tick, `tick * dt` \[s\].
    pub sim_time_s: f64,
    /// CLOCK_MONOTONIC ns just before the sample was handed to iceoryx2
    /// (stamped by `transport::Outbox::send`). Comparable across processes.
    pub publish_ns: u64,
    /// CLOCK_MONOTONIC ns at which the stage took the input this sample
    /// answers (0 for the orchestrator's ticks). `recv_ns - upstream.publish_ns`
    /// is the hop latency.
    pub recv_ns: u64,
    /// Time the stage spent computing this sample \[ns\].
    pub compute_ns: u64,
    /// See [`flags`].
    pub flags: u32,
    /// With [`flags::ERROR`]: the stage where the error arose; its code in [`error_code`].
    pub origin: u32,
    /// Which controller slot is active for this tick (set by the
    /// orchestrator on the tick, forwarded by plant and estimator). A
    /// controller publishes only when it is the routed one (hot swap).
    pub route: u32,
    /// Explicit padding; write 0.
    pub reserved: u32,
}

/// `Header::flags` bits. Both travel down the chain: a stage that receives a
/// flagged sample forwards the flag in its own output and stops.
pub mod flags {
    /// Orderly end of the run.
    pub const STOP: u32 = 1;
    /// The run failed in stage `Header::origin`; the payload holds the last values.
    pub const ERROR: u32 = 2;
}

/// Error codes of an [`flags::ERROR`] sample, kept in bits 8..16 of
/// `Header::flags` (see [`Header::error_code`]).
pub mod error_code {
    /// The plant diverged (non-finite or out-of-bounds state).
    pub const DIVERGED: u32 = 1;
    /// A stage received a malformed sample (non-finite values, wrong run id or protocol).
    pub const MALFORMED: u32 = 2;
    /// Any other stage failure.
    pub const INTERNAL: u32 = 3;
}

impl Header {
    /// Header with the current protocol version; times and flags zero.
    pub fn new(stage: u32, run_id: u64, tick: u64, sim_time_s: f64) -> Self {
        Self {
            protocol: PROTOCOL_VERSION,
            stage,
            run_id,
            tick,
            sim_time_s,
            publish_ns: 0,
            recv_ns: 0,
            compute_ns: 0,
            flags: 0,
            origin: 0,
            route: 0,
            reserved: 0,
        }
    }

    /// Whether the sample is flagged [`flags::STOP`].
    pub fn is_stop(&self) -> bool {
        self.flags & flags::STOP != 0
    }

    /// Whether the sample is flagged [`flags::ERROR`].
    pub fn is_error(&self) -> bool {
        self.flags & flags::ERROR != 0
    }

    /// Error code of an [`flags::ERROR`] sample (see [`error_code`]).
    pub fn error_code(&self) -> u32 {
        (self.flags >> 8) & 0xff
    }

    /// Mark this header as carrying an error of `code` that arose in `origin`.
    pub fn set_error(&mut self, origin: u32, code: u32) {
        self.flags = (self.flags & 0xff) | flags::ERROR | ((code & 0xff) << 8);
        self.origin = origin;
    }

    /// Copy the STOP / ERROR flags (and origin) of an upstream header.
    pub fn forward_flags(&mut self, up: &Header) {
        self.flags = up.flags;
        self.origin = up.origin;
    }

    /// A header for the answer to `up` by `stage`: same run, tick, time and route.
    pub fn answering(up: &Header, stage: u32) -> Self {
        let mut h = Header::new(stage, up.run_id, up.tick, up.sim_time_s);
        h.route = up.route;
        h
    }

    /// Refuse a sample of another run or protocol version.
    pub fn check(&self, run_id: u64) -> Result<(), HeaderError> {
        if self.protocol != PROTOCOL_VERSION {
            return Err(HeaderError::Protocol {
                tick: self.tick,
                theirs: self.protocol,
            });
        }
        if self.run_id != run_id {
            return Err(HeaderError::Run {
                tick: self.tick,
                theirs: self.run_id,
                ours: run_id,
            });
        }
        Ok(())
    }
}

/// Why [`Header::check`] refused a sample.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HeaderError {
    /// The sample speaks another protocol version.
    #[error("sample of tick {tick} speaks protocol v{theirs}, this process v{PROTOCOL_VERSION}")]
    Protocol {
        /// The sample's tick.
        tick: u64,
        /// The sample's `Header::protocol`.
        theirs: u32,
    },
    /// The sample belongs to another run.
    #[error("sample of tick {tick} belongs to run {theirs:016x}, not {ours:016x}")]
    Run {
        /// The sample's tick.
        tick: u64,
        /// The sample's `Header::run_id`.
        theirs: u64,
        /// This process's run.
        ours: u64,
    },
}

/// Orchestrator -> stages: advance or stop.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("quadpipe.v1.TickMsg")]
pub struct TickMsg {
    /// The header (stage [`who::ORCHESTRATOR`]).
    pub header: Header,
    /// See [`tick_kind`].
    pub kind: u32,
    /// Explicit padding (keeps the sample free of uninitialised bytes); write 0.
    pub reserved: u32,
    /// Free for the orchestrator; the stages do not read it.
    pub arg: [f64; 4],
}

/// Plant -> estimator (and logger): sensor sample plus truth.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("quadpipe.v1.MeasurementMsg")]
pub struct MeasurementMsg {
    /// The header (stage [`who::PLANT`]).
    pub header: Header,
    /// Full plant state in `quad_common::State` order (eq 3; rad, rad/s, m, m/s).
    pub truth: [f64; 12],
    /// Measured angles `(phi, theta, psi)` \[rad\].
    pub angles: [f64; 3],
    /// Measured gyro rates \[rad/s\].
    pub gyro: [f64; 3],
    /// Measured position `(x, y, z)` \[m\].
    pub pos: [f64; 3],
    /// Measured velocity \[m/s\].
    pub vel: [f64; 3],
    /// Room for the disturbance of the tick, `(phi, theta, psi, z, x, y)`
    /// \[rad/s^2, m/s^2\]; the plant process leaves it 0.
    pub disturbance: [f64; 6],
    /// Room for the residual rotor speed `Omega` \[rad/s\]; the plant process leaves it 0.
    pub omega: f64,
    /// Resume snapshot: the noise streams' word positions after this
    /// measurement (disturbance lo, hi, measurement lo, hi). With `truth`
    /// and the tick this is everything a restarted plant needs.
    pub noise_pos: [u64; 4],
}

/// Estimator -> controller.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("quadpipe.v1.EstimateMsg")]
pub struct EstimateMsg {
    /// The header (stage [`who::ESTIMATOR`]).
    pub header: Header,
    /// [`quad_common::Estimate::angles`] \[rad\].
    pub angles: [f64; 3],
    /// [`quad_common::Estimate::rates`] \[rad/s\].
    pub rates: [f64; 3],
    /// [`quad_common::Estimate::angle_dot`] \[rad/s\].
    pub angle_dot: [f64; 3],
    /// [`quad_common::Estimate::accel_corr`] \[rad/s^2\].
    pub accel_corr: [f64; 3],
    /// [`quad_common::Estimate::pos`] \[m\].
    pub pos: [f64; 3],
    /// [`quad_common::Estimate::vel`] \[m/s\].
    pub vel: [f64; 3],
    /// Resume snapshot: the estimator's state after this correction
    /// (`quad_estimator::job::state_to_wire`).
    pub state: [f64; ESTIMATOR_STATE_LEN],
}

/// Controller -> plant.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("quadpipe.v1.CommandMsg")]
pub struct CommandMsg {
    /// The header (stage [`who::CONTROLLER`]).
    pub header: Header,
    /// [`quad_common::Command::u`]: `[u1, u2, u3, u4]` of eq (2) \[N\].
    pub u: [f64; 4],
    /// [`quad_common::Command::sliding`]: the sliding variables (0 for PID).
    pub sliding: [f64; 6],
    /// [`quad_common::Command::angle_ref`]: the desired angles of eq (20) \[rad\].
    pub angle_ref: [f64; 3],
    /// Resume snapshot: the controller's state after this step
    /// (`controller::job::state_to_wire`).
    pub state: [f64; CONTROLLER_STATE_LEN],
}

/// Orchestrator -> observers (a live view, a logger, a tap): the whole row
/// of a completed tick, on a lossy service of its own (`telemetry`). A slow
/// or dead observer loses the oldest samples of its own queue; it can never
/// hold up or stop the run (the pipeline's own services admit exactly the
/// run's stages, see [`RunLimits`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("quadpipe.v1.TelemetryMsg")]
pub struct TelemetryMsg {
    /// The header (stage [`who::ORCHESTRATOR`]).
    pub header: Header,
    /// True state `x_k`, `quad_common::State` order (eq 3).
    pub truth: [f64; 12],
    /// Measured angles \[rad\].
    pub meas_angles: [f64; 3],
    /// Measured body rates \[rad/s\].
    pub meas_gyro: [f64; 3],
    /// Measured position \[m\].
    pub meas_pos: [f64; 3],
    /// Measured velocity \[m/s\].
    pub meas_vel: [f64; 3],
    /// Estimated angles \[rad\].
    pub est_angles: [f64; 3],
    /// Estimated body rates \[rad/s\].
    pub est_rates: [f64; 3],
    /// Estimated position \[m\].
    pub est_pos: [f64; 3],
    /// Estimated velocity \[m/s\].
    pub est_vel: [f64; 3],
    /// Command `u_k` (eq 2) \[N\].
    pub u: [f64; 4],
    /// Its residual rotor speed `Omega` \[rad/s\] (eq 2).
    pub omega: f64,
    /// Desired phi, theta, psi \[rad\] (eq 20).
    pub angle_ref: [f64; 3],
    /// Reference position \[m\].
    pub ref_pos: [f64; 3],
    /// Reference velocity \[m/s\].
    pub ref_vel: [f64; 3],
    /// Reference acceleration \[m/s^2\].
    pub ref_acc: [f64; 3],
}

// Conversions between the wire samples and the in-process values of `types`.

impl MeasurementMsg {
    /// The sensor part, as the estimator library takes it.
    pub fn measurement(&self) -> quad_common::Measurement {
        quad_common::Measurement {
            angles: self.angles,
            gyro: self.gyro,
            pos: self.pos,
            vel: self.vel,
        }
    }

    /// Fill the payload from the truth and a measurement.
    pub fn set(&mut self, truth: &quad_common::State, m: &quad_common::Measurement) {
        self.truth.copy_from_slice(truth.as_slice());
        self.angles = m.angles;
        self.gyro = m.gyro;
        self.pos = m.pos;
        self.vel = m.vel;
    }

    /// The true state.
    pub fn truth_state(&self) -> quad_common::State {
        quad_common::State::from_column_slice(&self.truth)
    }

    /// All payload values finite.
    pub fn is_finite(&self) -> bool {
        quad_common::all_finite(&self.truth)
            && [self.angles, self.gyro, self.pos, self.vel]
                .iter()
                .all(|v| quad_common::all_finite(v))
    }
}

impl EstimateMsg {
    /// The estimate, as a controller takes it.
    pub fn estimate(&self) -> quad_common::Estimate {
        quad_common::Estimate {
            angles: self.angles,
            rates: self.rates,
            angle_dot: self.angle_dot,
            accel_corr: self.accel_corr,
            pos: self.pos,
            vel: self.vel,
        }
    }

    /// Fill the payload from an estimate.
    pub fn set(&mut self, e: &quad_common::Estimate) {
        self.angles = e.angles;
        self.rates = e.rates;
        self.angle_dot = e.angle_dot;
        self.accel_corr = e.accel_corr;
        self.pos = e.pos;
        self.vel = e.vel;
    }

    /// All payload values finite (the resume snapshot aside).
    pub fn is_finite(&self) -> bool {
        [
            self.angles,
            self.rates,
            self.angle_dot,
            self.accel_corr,
            self.pos,
            self.vel,
        ]
        .iter()
        .all(|v| quad_common::all_finite(v))
    }
}

impl CommandMsg {
    /// The command, as the plant and the estimator take it.
    pub fn command(&self) -> quad_common::Command {
        quad_common::Command {
            u: self.u,
            sliding: self.sliding,
            angle_ref: self.angle_ref,
        }
    }

    /// Fill the payload from a command.
    pub fn set(&mut self, c: &quad_common::Command) {
        self.u = c.u;
        self.sliding = c.sliding;
        self.angle_ref = c.angle_ref;
    }

    /// All payload values finite (the resume snapshot aside).
    pub fn is_finite(&self) -> bool {
        quad_common::all_finite(&self.u)
            && quad_common::all_finite(&self.sliding)
            && quad_common::all_finite(&self.angle_ref)
    }
}

/// The pub/sub topics of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// Orchestrator -> plant ([`TickMsg`]).
    Tick,
    /// Plant -> estimator and orchestrator ([`MeasurementMsg`]).
    Measurement,
    /// Estimator -> controller and orchestrator ([`EstimateMsg`]).
    Estimate,
    /// Controller -> plant, estimator and orchestrator ([`CommandMsg`]).
    Command,
    /// The observers' lossy copy of every completed tick ([`TelemetryMsg`]).
    Telemetry,
}

/// Observers the `telemetry` service admits at once.
pub const MAX_OBSERVERS: usize = 8;
/// Queue depth of an observer \[samples\]; older samples are overwritten.
pub const OBSERVER_BUFFER: usize = 256;

/// Who uses the run's services: the orchestrator creates each one with
/// exactly as many ports and nodes as the run's processes need, so that a
/// foreign process cannot attach to the lockstep chain (a reader that
/// stops reading would fill its queue and stop the run). Observers use
/// [`Topic::Telemetry`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunLimits {
    /// Controllers that can be attached at once: 1, or 2 in a run with a hot swap.
    pub controllers: usize,
    /// The orchestrator re-publishes the last command after a restart.
    pub orchestrator_commands: bool,
}

impl Default for RunLimits {
    fn default() -> Self {
        RunLimits {
            controllers: 1,
            orchestrator_commands: false,
        }
    }
}

impl Topic {
    /// Every topic, in chain order.
    pub const ALL: [Topic; 5] = [
        Topic::Tick,
        Topic::Measurement,
        Topic::Estimate,
        Topic::Command,
        Topic::Telemetry,
    ];

    /// The topic's part of the service name.
    pub fn as_str(self) -> &'static str {
        match self {
            Topic::Tick => "tick",
            Topic::Measurement => "measurement",
            Topic::Estimate => "estimate",
            Topic::Command => "command",
            Topic::Telemetry => "telemetry",
        }
    }

    /// Publishers the service admits: the controllers (and the
    /// orchestrator's re-sent command after a restart) on `command`, one elsewhere.
    pub fn max_publishers(self, l: &RunLimits) -> usize {
        match self {
            Topic::Command => l.controllers + usize::from(l.orchestrator_commands),
            _ => 1,
        }
    }

    /// Subscribers the service admits: `tick` the plant; `measurement` the
    /// estimator and the orchestrator; `estimate` the orchestrator and the
    /// controllers; `command` plant, estimator, orchestrator and a stand-by
    /// controller; `telemetry` [`MAX_OBSERVERS`].
    pub fn max_subscribers(self, l: &RunLimits) -> usize {
        match self {
            Topic::Tick => 1,
            Topic::Measurement => 2,
            Topic::Estimate => 1 + l.controllers,
            Topic::Command => 2 + l.controllers,
            Topic::Telemetry => MAX_OBSERVERS,
        }
    }

    /// Nodes (processes) the service admits: its publishers' and subscribers'.
    pub fn max_nodes(self, l: &RunLimits) -> usize {
        match self {
            Topic::Tick => 2,
            Topic::Measurement => 3,
            Topic::Estimate => 2 + l.controllers,
            Topic::Command => 3 + l.controllers,
            Topic::Telemetry => 1 + MAX_OBSERVERS,
        }
    }

    /// Observers' topic: lossy (a full queue overwrites its oldest sample).
    pub fn lossy(self) -> bool {
        self == Topic::Telemetry
    }
}

/// `quadpipe/v1/<run_id as 16 hex digits>` — prefix of every service of a run.
pub fn run_prefix(run_id: u64) -> String {
    format!("{NAMESPACE}/v{PROTOCOL_VERSION}/{run_id:016x}")
}

/// Publish-subscribe service name, e.g. `quadpipe/v1/00000000deadbeef/tick`.
pub fn service_name(run_id: u64, topic: Topic) -> String {
    format!("{}/{}", run_prefix(run_id), topic.as_str())
}

/// Event service used to wake a blocked receiver of `topic`,
/// e.g. `quadpipe/v1/00000000deadbeef/tick/wake`.
pub fn event_service_name(run_id: u64, topic: Topic) -> String {
    format!("{}/wake", service_name(run_id, topic))
}

/// iceoryx2 node name of a stage process: `quadpipe-v1-<run hex>-<stage>`
/// (visible in `Node::list`, used by `transport::leftovers`).
pub fn node_name(run_id: u64, stage_name: &str) -> String {
    format!("{}-{stage_name}", node_name_prefix(run_id))
}

/// Prefix of all node names of a run.
pub fn node_name_prefix(run_id: u64) -> String {
    format!("{NAMESPACE}-v{PROTOCOL_VERSION}-{run_id:016x}")
}

/// Sample types with a [`Header`] and a fixed topic.
pub trait WireMsg: Copy + core::fmt::Debug + 'static {
    /// The topic the type travels on.
    const TOPIC: Topic;
    /// The sample's header.
    fn header(&self) -> &Header;
    /// The sample's header, to write.
    fn header_mut(&mut self) -> &mut Header;
    /// Whether this sample ends the run in order (flag STOP; a tick also by its kind).
    fn is_stop(&self) -> bool {
        self.header().is_stop()
    }
}

macro_rules! wire_msg {
    ($t:ty, $topic:expr) => {
        impl WireMsg for $t {
            const TOPIC: Topic = $topic;
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
        }
    };
}
impl WireMsg for TickMsg {
    const TOPIC: Topic = Topic::Tick;
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn is_stop(&self) -> bool {
        self.header.is_stop() || self.kind == tick_kind::STOP
    }
}
wire_msg!(MeasurementMsg, Topic::Measurement);
wire_msg!(EstimateMsg, Topic::Estimate);
wire_msg!(CommandMsg, Topic::Command);
wire_msg!(TelemetryMsg, Topic::Telemetry);

/// The iceoryx2 type name of `P` (its `#[type_name]`), which iceoryx2
/// compares when a service is opened.
pub fn type_name_of<P: ZeroCopySend>() -> String {
    // SAFETY: `type_name` only returns the string of the `#[type_name]` attribute.
    unsafe { <P as ZeroCopySend>::type_name() }.to_string()
}

/// CLOCK_MONOTONIC in ns. Unlike `std::time::Instant`, the raw value is
/// meaningful across processes on one machine (same clock, same epoch).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer to a timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests;
