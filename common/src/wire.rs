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
//! The structs exist without the `ipc` feature (plain `Copy` data); with `ipc`
//! they additionally implement iceoryx2's `ZeroCopySend`.

#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;

/// Version of the wire protocol (layout of the samples below and their meaning).
pub const PROTOCOL_VERSION: u32 = 1;

/// Root of every service and node name.
pub const NAMESPACE: &str = "quadpipe";

/// Who published a sample (`Header::stage`).
pub mod stage {
    pub const ORCHESTRATOR: u32 = 0;
    pub const PLANT: u32 = 1;
    pub const ESTIMATOR: u32 = 2;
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

/// Common header of every sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("quadpipe.v1.Header"))]
pub struct Header {
    /// [`PROTOCOL_VERSION`] of the writer.
    pub protocol: u32,
    /// Publishing stage, see [`stage`].
    pub stage: u32,
    pub run_id: u64,
    /// Lockstep tick; gaps downstream are losses.
    pub tick: u64,
    pub sim_time_s: f64,
    /// CLOCK_MONOTONIC ns just before the sample was handed to iceoryx2
    /// (stamped by `transport::Outbox::send`). Comparable across processes.
    pub publish_ns: u64,
    /// Time the stage spent computing this sample, ns.
    pub compute_ns: u64,
}

impl Header {
    /// Header with the current protocol version; `publish_ns`/`compute_ns` zero.
    pub fn new(stage: u32, run_id: u64, tick: u64, sim_time_s: f64) -> Self {
        Self {
            protocol: PROTOCOL_VERSION,
            stage,
            run_id,
            tick,
            sim_time_s,
            publish_ns: 0,
            compute_ns: 0,
        }
    }
}

/// Orchestrator -> stages: advance or stop.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("quadpipe.v1.TickMsg"))]
pub struct TickMsg {
    pub header: Header,
    /// See [`tick_kind`].
    pub kind: u32,
    /// Explicit padding (keeps the sample free of uninitialised bytes); write 0.
    pub reserved: u32,
    pub arg: [f64; 4],
}

/// Plant -> estimator (and logger): sensor sample plus truth.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("quadpipe.v1.MeasurementMsg"))]
pub struct MeasurementMsg {
    pub header: Header,
    /// Full plant state in `crate::State` order.
    pub truth: [f64; 12],
    pub angles: [f64; 3],
    pub gyro: [f64; 3],
    pub pos: [f64; 3],
    pub vel: [f64; 3],
    pub disturbance: [f64; 6],
    pub omega: f64,
}

/// Estimator -> controller.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("quadpipe.v1.EstimateMsg"))]
pub struct EstimateMsg {
    pub header: Header,
    pub angles: [f64; 3],
    pub rates: [f64; 3],
    pub angle_dot: [f64; 3],
    pub accel_corr: [f64; 3],
    pub pos: [f64; 3],
    pub vel: [f64; 3],
}

/// Controller -> plant.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("quadpipe.v1.CommandMsg"))]
pub struct CommandMsg {
    pub header: Header,
    pub u: [f64; 4],
    pub sliding: [f64; 6],
    pub angle_ref: [f64; 3],
}

/// The pub/sub topics of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    Tick,
    Measurement,
    Estimate,
    Command,
}

impl Topic {
    pub const ALL: [Topic; 4] = [Topic::Tick, Topic::Measurement, Topic::Estimate, Topic::Command];

    pub fn as_str(self) -> &'static str {
        match self {
            Topic::Tick => "tick",
            Topic::Measurement => "measurement",
            Topic::Estimate => "estimate",
            Topic::Command => "command",
        }
    }

    /// Publishers the service admits: 1, except `Command` (2, to hot-swap a controller).
    pub fn max_publishers(self) -> usize {
        match self {
            Topic::Command => 2,
            _ => 1,
        }
    }

    /// Subscribers the service admits.
    pub fn max_subscribers(self) -> usize {
        3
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
    const TOPIC: Topic;
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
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
wire_msg!(TickMsg, Topic::Tick);
wire_msg!(MeasurementMsg, Topic::Measurement);
wire_msg!(EstimateMsg, Topic::Estimate);
wire_msg!(CommandMsg, Topic::Command);

/// CLOCK_MONOTONIC in ns. Unlike `std::time::Instant`, the raw value is
/// meaningful across processes on one machine (same clock, same epoch).
#[cfg(feature = "ipc")]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: valid pointer to a timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        assert_eq!(service_name(0xdead_beef, Topic::Tick), "quadpipe/v1/00000000deadbeef/tick");
        assert_eq!(
            event_service_name(1, Topic::Command),
            "quadpipe/v1/0000000000000001/command/wake"
        );
        assert_eq!(node_name(1, "plant"), "quadpipe-v1-0000000000000001-plant");
    }

    #[test]
    fn layout_sizes() {
        assert_eq!(core::mem::size_of::<Header>(), 48);
        assert_eq!(core::mem::size_of::<TickMsg>(), 48 + 8 + 32);
        assert_eq!(core::mem::size_of::<MeasurementMsg>(), 48 + 8 * 31);
        assert_eq!(core::mem::size_of::<EstimateMsg>(), 48 + 8 * 18);
        assert_eq!(core::mem::size_of::<CommandMsg>(), 48 + 8 * 13);
    }

    #[cfg(feature = "ipc")]
    #[test]
    fn type_names_carry_version() {
        let v = format!("quadpipe.v{PROTOCOL_VERSION}.");
        unsafe {
            for n in [
                <Header as ZeroCopySend>::type_name(),
                <TickMsg as ZeroCopySend>::type_name(),
                <MeasurementMsg as ZeroCopySend>::type_name(),
                <EstimateMsg as ZeroCopySend>::type_name(),
                <CommandMsg as ZeroCopySend>::type_name(),
            ] {
                assert!(n.starts_with(&v), "{n} lacks {v}");
            }
        }
    }

    #[cfg(feature = "ipc")]
    #[test]
    fn monotonic_advances() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(a > 0 && b >= a);
    }
}
