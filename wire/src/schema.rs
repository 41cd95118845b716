//! The wire described as data (`orchestrator wire-schema`): every sample
//! type's iceoryx2 type name, size, alignment and field offsets, the service
//! and node names, and the protocol's constants. Programs in other languages
//! (the Python SDK in `python/quadpipe/`) mirror the `#[repr(C)]` types of
//! [`crate::wire`]; their tests compare the mirrors with this document, so a
//! layout change here that forgets a mirror fails a test instead of reading
//! garbage.

use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;

use crate::stage::PROTOCOL_EXIT_BASE;
use crate::transport::{SUBSCRIBER_BUFFER, WATCHER_BUFFER};
use crate::wire::{
    self, error_code, flags, tick_kind, who, CommandMsg, EstimateMsg, Header, MeasurementMsg,
    TelemetryMsg, TickMsg, Topic, WireMsg, MAX_OBSERVERS, OBSERVER_BUFFER, PROTOCOL_VERSION,
};

/// One field of a sample: `count` values of `scalar` at `offset` \[bytes\].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Field {
    /// The field's Rust name.
    pub name: &'static str,
    /// Offset from the start of the sample \[bytes\].
    pub offset: usize,
    /// `u32`, `u64`, `f64`, or the type name of a nested struct (`Header`).
    pub scalar: &'static str,
    /// 1 for a scalar, the length for an array.
    pub count: usize,
    /// Size of the whole field \[bytes\].
    pub size: usize,
}

/// One `#[repr(C)]` sample type.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TypeSchema {
    /// Rust name (`EstimateMsg`).
    pub name: &'static str,
    /// iceoryx2 type name, compared when a service is opened (`quadpipe.v1.EstimateMsg`).
    pub type_name: String,
    /// `size_of` \[bytes\].
    pub size: usize,
    /// `align_of` \[bytes\].
    pub align: usize,
    /// Topic this type travels on (`None` for the header).
    pub topic: Option<&'static str>,
    /// Its fields, in memory order.
    pub fields: Vec<Field>,
}

/// The whole document.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Schema {
    /// [`PROTOCOL_VERSION`].
    pub protocol: u32,
    /// Root of every service and node name ([`wire::NAMESPACE`]).
    pub namespace: &'static str,
    /// `quadpipe/v1/<run id, 16 hex digits>/<topic>`; the wake-up event of a
    /// service is `<service>/wake`.
    pub service_pattern: String,
    /// `quadpipe-v1-<run id, 16 hex digits>-<stage>`.
    pub node_pattern: String,
    /// Every sample type, the header first.
    pub types: Vec<TypeSchema>,
    /// `Header::stage` values.
    pub stages: Vec<(&'static str, u32)>,
    /// `Header::flags` bits.
    pub flags: Vec<(&'static str, u32)>,
    /// Error codes (bits 8..16 of `Header::flags`).
    pub error_codes: Vec<(&'static str, u32)>,
    /// `TickMsg::kind` values.
    pub tick_kinds: Vec<(&'static str, u32)>,
    /// A stage of protocol `V` refused exits with this plus `V`.
    pub protocol_exit_base: u8,
    /// Queue depth of a lockstep subscriber \[samples\].
    pub subscriber_buffer: usize,
    /// Queue depth of a watcher (a stand-by controller) \[samples\].
    pub watcher_buffer: usize,
    /// Observers the `telemetry` service admits (each one's queue's oldest
    /// sample overwritten when full).
    pub max_observers: usize,
    /// Queue depth of an observer \[samples\].
    pub observer_buffer: usize,
}

/// Describe a field of `$t` (its offset, scalar kind and element count).
macro_rules! field {
    ($t:ty, $f:ident, $scalar:expr, $count:expr) => {{
        let probe = <$t>::default();
        Field {
            name: stringify!($f),
            offset: core::mem::offset_of!($t, $f),
            scalar: $scalar,
            count: $count,
            size: core::mem::size_of_val(&probe.$f),
        }
    }};
}

fn type_schema<T: ZeroCopySend>(
    name: &'static str,
    topic: Option<Topic>,
    fields: Vec<Field>,
) -> TypeSchema {
    TypeSchema {
        name,
        type_name: wire::type_name_of::<T>(),
        size: core::mem::size_of::<T>(),
        align: core::mem::align_of::<T>(),
        topic: topic.map(Topic::as_str),
        fields,
    }
}

fn header_schema() -> TypeSchema {
    type_schema::<Header>(
        "Header",
        None,
        vec![
            field!(Header, protocol, "u32", 1),
            field!(Header, stage, "u32", 1),
            field!(Header, run_id, "u64", 1),
            field!(Header, tick, "u64", 1),
            field!(Header, sim_time_s, "f64", 1),
            field!(Header, publish_ns, "u64", 1),
            field!(Header, recv_ns, "u64", 1),
            field!(Header, compute_ns, "u64", 1),
            field!(Header, flags, "u32", 1),
            field!(Header, origin, "u32", 1),
            field!(Header, route, "u32", 1),
            field!(Header, reserved, "u32", 1),
        ],
    )
}

fn message_schemas() -> Vec<TypeSchema> {
    let e = wire::ESTIMATOR_STATE_LEN;
    let c = wire::CONTROLLER_STATE_LEN;
    vec![
        type_schema::<TickMsg>(
            "TickMsg",
            Some(TickMsg::TOPIC),
            vec![
                field!(TickMsg, header, "Header", 1),
                field!(TickMsg, kind, "u32", 1),
                field!(TickMsg, reserved, "u32", 1),
                field!(TickMsg, arg, "f64", 4),
            ],
        ),
        type_schema::<MeasurementMsg>(
            "MeasurementMsg",
            Some(MeasurementMsg::TOPIC),
            vec![
                field!(MeasurementMsg, header, "Header", 1),
                field!(MeasurementMsg, truth, "f64", 12),
                field!(MeasurementMsg, angles, "f64", 3),
                field!(MeasurementMsg, gyro, "f64", 3),
                field!(MeasurementMsg, pos, "f64", 3),
                field!(MeasurementMsg, vel, "f64", 3),
                field!(MeasurementMsg, disturbance, "f64", 6),
                field!(MeasurementMsg, omega, "f64", 1),
                field!(MeasurementMsg, noise_pos, "u64", 4),
            ],
        ),
        type_schema::<EstimateMsg>(
            "EstimateMsg",
            Some(EstimateMsg::TOPIC),
            vec![
                field!(EstimateMsg, header, "Header", 1),
                field!(EstimateMsg, angles, "f64", 3),
                field!(EstimateMsg, rates, "f64", 3),
                field!(EstimateMsg, angle_dot, "f64", 3),
                field!(EstimateMsg, accel_corr, "f64", 3),
                field!(EstimateMsg, pos, "f64", 3),
                field!(EstimateMsg, vel, "f64", 3),
                field!(EstimateMsg, state, "f64", e),
            ],
        ),
        type_schema::<CommandMsg>(
            "CommandMsg",
            Some(CommandMsg::TOPIC),
            vec![
                field!(CommandMsg, header, "Header", 1),
                field!(CommandMsg, u, "f64", 4),
                field!(CommandMsg, sliding, "f64", 6),
                field!(CommandMsg, angle_ref, "f64", 3),
                field!(CommandMsg, state, "f64", c),
            ],
        ),
        type_schema::<TelemetryMsg>(
            "TelemetryMsg",
            Some(TelemetryMsg::TOPIC),
            vec![
                field!(TelemetryMsg, header, "Header", 1),
                field!(TelemetryMsg, truth, "f64", 12),
                field!(TelemetryMsg, meas_angles, "f64", 3),
                field!(TelemetryMsg, meas_gyro, "f64", 3),
                field!(TelemetryMsg, meas_pos, "f64", 3),
                field!(TelemetryMsg, meas_vel, "f64", 3),
                field!(TelemetryMsg, est_angles, "f64", 3),
                field!(TelemetryMsg, est_rates, "f64", 3),
                field!(TelemetryMsg, est_pos, "f64", 3),
                field!(TelemetryMsg, est_vel, "f64", 3),
                field!(TelemetryMsg, u, "f64", 4),
                field!(TelemetryMsg, omega, "f64", 1),
                field!(TelemetryMsg, angle_ref, "f64", 3),
                field!(TelemetryMsg, ref_pos, "f64", 3),
                field!(TelemetryMsg, ref_vel, "f64", 3),
                field!(TelemetryMsg, ref_acc, "f64", 3),
            ],
        ),
    ]
}

/// The wire of this build.
pub fn schema() -> Schema {
    let mut types = vec![header_schema()];
    types.extend(message_schemas());
    Schema {
        protocol: PROTOCOL_VERSION,
        namespace: wire::NAMESPACE,
        service_pattern: format!(
            "{}/v{PROTOCOL_VERSION}/{{run_id:016x}}/{{topic}}",
            wire::NAMESPACE
        ),
        node_pattern: format!(
            "{}-v{PROTOCOL_VERSION}-{{run_id:016x}}-{{stage}}",
            wire::NAMESPACE
        ),
        types,
        stages: vec![
            ("orchestrator", who::ORCHESTRATOR),
            ("plant", who::PLANT),
            ("estimator", who::ESTIMATOR),
            ("controller", who::CONTROLLER),
        ],
        flags: vec![("stop", flags::STOP), ("error", flags::ERROR)],
        error_codes: vec![
            ("diverged", error_code::DIVERGED),
            ("malformed", error_code::MALFORMED),
            ("internal", error_code::INTERNAL),
        ],
        tick_kinds: vec![("step", tick_kind::STEP), ("stop", tick_kind::STOP)],
        protocol_exit_base: PROTOCOL_EXIT_BASE,
        subscriber_buffer: SUBSCRIBER_BUFFER,
        watcher_buffer: WATCHER_BUFFER,
        max_observers: MAX_OBSERVERS,
        observer_buffer: OBSERVER_BUFFER,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_tile_each_type_without_gaps() {
        let s = schema();
        for t in &s.types {
            let mut end = 0;
            for f in &t.fields {
                assert_eq!(
                    f.offset, end,
                    "{}.{} starts at {}",
                    t.name, f.name, f.offset
                );
                end = f.offset + f.size;
            }
            assert_eq!(
                end, t.size,
                "{}: fields end at {end}, type is {}",
                t.name, t.size
            );
            assert!(t
                .type_name
                .starts_with(&format!("quadpipe.v{PROTOCOL_VERSION}.")));
        }
    }

    #[test]
    fn scalar_sizes_match_counts() {
        for t in schema().types {
            for f in t.fields {
                let each = match f.scalar {
                    "u32" => 4,
                    "u64" | "f64" => 8,
                    "Header" => core::mem::size_of::<Header>(),
                    other => panic!("unknown scalar {other}"),
                };
                assert_eq!(f.size, each * f.count, "{}.{}", t.name, f.name);
            }
        }
    }
}
