//! The `quadpipe.v1` protobuf messages of `flight.mcap`: an explicit,
//! versioned schema, written once here as a table from which the file
//! descriptor (the MCAP schema data), the encoder and the `.proto` text
//! (`docs/proto/quadpipe/v1/flight.proto`, checked by a test) all come.
//!
//! Every message is `uint64 tick = 1;` followed by its values, numbered from
//! 2 in the order of the table, all `double` or all `uint64`.
//!
//! **Versioning.** Within `quadpipe.v1` a field is only ever appended: its
//! number and type never change and a number is never reused. Renaming,
//! retyping or removing a field makes a new package, `quadpipe.v2`, with new
//! schema names, so a reader can tell old logs from new ones by the schema name.
//!
//! Encoding: proto3, implicit presence. A value equal to `+0.0` (or `0`) is
//! not written (it reads back as 0); `-0.0` is written, so every value reads
//! back with its bits.

use std::fmt::Write as _;

use prost::encoding::{encode_key, encode_varint, WireType};
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};

/// The protobuf package of the messages (its version is part of every schema name).
pub const PACKAGE: &str = "quadpipe.v1";
/// The `.proto` file the descriptor declares.
pub const FILE: &str = "quadpipe/v1/flight.proto";

/// The protobuf type of a message's values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    F64,
    U64,
}

/// One message type: `tick` and then `fields`.
#[derive(Debug)]
pub struct MessageDef {
    /// Name in [`PACKAGE`].
    pub name: &'static str,
    pub doc: &'static str,
    pub kind: Kind,
    /// Field names, numbered from 2.
    pub fields: &'static [&'static str],
}

impl MessageDef {
    /// `quadpipe.v1.<name>`: the MCAP schema name.
    pub fn full_name(&self) -> String {
        format!("{PACKAGE}.{}", self.name)
    }

    /// Encode `tick` and `values` (one per field, in order) into `buf`
    /// (cleared first). `values` of another length is a bug: the extra are
    /// dropped, the missing not written.
    pub fn encode_f64(&self, tick: u64, values: &[f64], buf: &mut Vec<u8>) {
        debug_assert_eq!((self.kind, values.len()), (Kind::F64, self.fields.len()));
        encode_tick(tick, buf);
        // Written in place into room made once (a key of at most 2 bytes,
        // field numbers below 2048, and 8), then cut to what was written.
        let values = &values[..values.len().min(self.fields.len())];
        let start = buf.len();
        buf.resize(start + values.len() * 10, 0);
        let out = &mut buf[start..];
        let mut at = 0;
        for (i, v) in values.iter().enumerate() {
            let bits = v.to_bits();
            if bits != 0 {
                at += fixed64_key(i as u32 + 2, &mut out[at..]);
                out[at..at + 8].copy_from_slice(&bits.to_le_bytes());
                at += 8;
            }
        }
        buf.truncate(start + at);
    }

    /// [`MessageDef::encode_f64`] for a message of `uint64` values.
    pub fn encode_u64(&self, tick: u64, values: &[u64], buf: &mut Vec<u8>) {
        debug_assert_eq!((self.kind, values.len()), (Kind::U64, self.fields.len()));
        encode_tick(tick, buf);
        for (i, &v) in values.iter().take(self.fields.len()).enumerate() {
            if v != 0 {
                encode_key(i as u32 + 2, WireType::Varint, buf);
                encode_varint(v, buf);
            }
        }
    }

    fn descriptor(&self) -> DescriptorProto {
        let field = |number: i32, name: &str, kind: Kind| FieldDescriptorProto {
            name: Some(name.to_string()),
            number: Some(number),
            label: Some(Label::Optional as i32),
            r#type: Some(match kind {
                Kind::F64 => Type::Double,
                Kind::U64 => Type::Uint64,
            } as i32),
            json_name: Some(name.to_string()),
            ..Default::default()
        };
        let mut fields = vec![field(1, "tick", Kind::U64)];
        for (i, name) in self.fields.iter().enumerate() {
            fields.push(field(i as i32 + 2, name, self.kind));
        }
        DescriptorProto {
            name: Some(self.name.to_string()),
            field: fields,
            ..Default::default()
        }
    }
}

/// The key of a 64-bit field (wire type 1) `number`, as
/// [`encode_key`] writes it, without its general varint loop: one byte
/// for fields 1-15, two up to 2047 (what the encoder's profile showed as
/// a third of its time).
/// The key of a `double` field `number` (`< 2048`) at the start of `out`
/// (at least 2 bytes); the bytes it took.
fn fixed64_key(number: u32, out: &mut [u8]) -> usize {
    debug_assert!(number < 2048);
    let key = (number << 3) | WireType::SixtyFourBit as u32;
    if key < 0x80 {
        out[0] = key as u8;
        1
    } else {
        out[0] = (key as u8) | 0x80;
        out[1] = (key >> 7) as u8;
        2
    }
}

fn encode_tick(tick: u64, buf: &mut Vec<u8>) {
    buf.clear();
    if tick != 0 {
        encode_key(1, WireType::Varint, buf);
        encode_varint(tick, buf);
    }
}

/// True state `x_k` of eq (3).
pub const TRUE_STATE: MessageDef = MessageDef {
    name: "TrueState",
    doc: "True state x_k of eq (3): Euler angles Z-Y-X [rad], rates [rad/s], position [m], velocity [m/s].",
    kind: Kind::F64,
    fields: &[
        "phi_rad", "phidot_rad_s", "theta_rad", "thetadot_rad_s", "psi_rad", "psidot_rad_s",
        "z_m", "zdot_m_s", "x_m", "xdot_m_s", "y_m", "ydot_m_s",
    ],
};

/// What the plant measured.
pub const MEASUREMENT: MessageDef = MessageDef {
    name: "Measurement",
    doc: "What the plant measured (docs/decisions.md N2): noisy angles [rad], gyro rates [rad/s], position [m], velocity [m/s].",
    kind: Kind::F64,
    fields: &[
        "phi_rad", "theta_rad", "psi_rad", "gyro_phidot_rad_s", "gyro_thetadot_rad_s",
        "gyro_psidot_rad_s", "x_m", "y_m", "z_m", "xdot_m_s", "ydot_m_s", "zdot_m_s",
    ],
};

/// The observer's estimate (eq 7, 8).
pub const ESTIMATE: MessageDef = MessageDef {
    name: "Estimate",
    doc: "The observer's estimate (eq 7, 8): angles [rad], rates [rad/s], the law's angle derivative v1 [rad/s], the model's acceleration correction [rad/s^2], position [m], velocity [m/s].",
    kind: Kind::F64,
    fields: &[
        "phi_rad", "theta_rad", "psi_rad", "phidot_rad_s", "thetadot_rad_s", "psidot_rad_s",
        "angle_dot_phi_rad_s", "angle_dot_theta_rad_s", "angle_dot_psi_rad_s",
        "accel_corr_phi_rad_s2", "accel_corr_theta_rad_s2", "accel_corr_psi_rad_s2",
        "x_m", "y_m", "z_m", "xdot_m_s", "ydot_m_s", "zdot_m_s",
    ],
};

/// The command `u_k` and what the law computed on the way.
pub const COMMAND: MessageDef = MessageDef {
    name: "Command",
    doc: "The command u_k [N] (u3: yaw input, torque l u3, docs/decisions.md P5), the residual rotor speed Omega (eq 2) [rad/s], the desired angles of eq (20) [rad] and the sliding variables per channel (0 for PID).",
    kind: Kind::F64,
    fields: &[
        "u1_N", "u2_N", "u3_N", "u4_N", "omega_rad_s", "phi_d_rad", "theta_d_rad", "psi_d_rad",
        "s_phi", "s_theta", "s_psi", "s_z", "s_x", "s_y",
    ],
};

/// The position reference at `t_k`.
pub const REFERENCE: MessageDef = MessageDef {
    name: "Reference",
    doc: "The position reference at t_k: position [m], velocity [m/s], acceleration [m/s^2].",
    kind: Kind::F64,
    fields: &[
        "x_m",
        "y_m",
        "z_m",
        "xdot_m_s",
        "ydot_m_s",
        "zdot_m_s",
        "xddot_m_s2",
        "yddot_m_s2",
        "zddot_m_s2",
    ],
};

/// One tick of `launch` on the wall clock.
pub const TICK_TIMING: MessageDef = MessageDef {
    name: "TickTiming",
    doc: "One tick of launch on the wall clock [ns, CLOCK_MONOTONIC differences]: each hop (receiver's recv stamp minus sender's publish stamp), each stage's compute time, tick sent to command received, and in real time the start jitter (tick sent minus its deadline). Values are clamped to 1 ns .. 60 s as in the latency histograms, so 0 means not measured (start_jitter_ns in lockstep).",
    kind: Kind::U64,
    fields: &[
        "hop_orchestrator_to_plant_ns", "compute_plant_ns", "hop_plant_to_estimator_ns",
        "compute_estimator_ns", "hop_estimator_to_controller_ns", "compute_controller_ns",
        "hop_controller_to_orchestrator_ns", "end_to_end_ns", "start_jitter_ns",
    ],
};

/// Every message of the package, in the order of the `.proto` file.
pub const ALL: [&MessageDef; 6] = [
    &TRUE_STATE,
    &MEASUREMENT,
    &ESTIMATE,
    &COMMAND,
    &REFERENCE,
    &TICK_TIMING,
];

/// The `FileDescriptorSet` of [`FILE`], encoded: the schema data of every
/// `quadpipe.v1` channel (the schema name picks the message).
pub fn descriptor_set() -> Vec<u8> {
    let file = FileDescriptorProto {
        name: Some(FILE.to_string()),
        package: Some(PACKAGE.to_string()),
        message_type: ALL.iter().map(|m| m.descriptor()).collect(),
        syntax: Some("proto3".to_string()),
        ..Default::default()
    };
    prost::Message::encode_to_vec(&FileDescriptorSet { file: vec![file] })
}

/// The `.proto` text of [`FILE`] (what `docs/proto/quadpipe/v1/flight.proto` holds).
pub fn proto_text() -> String {
    let mut s = String::new();
    s.push_str("// The quadpipe flight record, version 1: the messages of flight.mcap's\n");
    s.push_str("// /state, /measurement, /estimate, /command, /reference and /timing.\n");
    s.push_str("// Generated from record/src/proto.rs (a test checks this file against it).\n");
    s.push_str("// Fields are only appended; any other change is package quadpipe.v2.\n");
    let _ = write!(s, "syntax = \"proto3\";\n\npackage {PACKAGE};\n");
    for m in ALL {
        let ty = match m.kind {
            Kind::F64 => "double",
            Kind::U64 => "uint64",
        };
        let _ = write!(
            s,
            "\n// {}\nmessage {} {{\n  uint64 tick = 1;\n",
            m.doc, m.name
        );
        for (i, f) in m.fields.iter().enumerate() {
            let _ = writeln!(s, "  {ty} {f} = {};", i + 2);
        }
        s.push_str("}\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn the_committed_proto_file_is_the_table() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../docs/proto/quadpipe/v1/flight.proto"
        );
        // `QUADPIPE_BLESS=1 cargo test -p quad-record proto` rewrites it.
        if std::env::var_os("QUADPIPE_BLESS").is_some() {
            std::fs::write(path, proto_text()).expect("write the .proto file");
        }
        let committed = std::fs::read_to_string(path).unwrap_or_default();
        assert_eq!(
            committed,
            proto_text(),
            "docs/proto/quadpipe/v1/flight.proto differs from record/src/proto.rs"
        );
    }

    /// A message prost decodes with the same field numbers.
    #[derive(Clone, PartialEq, prost::Message)]
    struct Probe {
        #[prost(uint64, tag = "1")]
        tick: u64,
        #[prost(double, tag = "2")]
        a: f64,
        #[prost(double, tag = "3")]
        b: f64,
        #[prost(double, tag = "16")]
        o: f64,
    }

    #[test]
    fn values_read_back_with_their_bits_and_zeros_are_left_out() {
        let mut values = [0.0; 18];
        values[0] = 1.25;
        values[1] = -0.0;
        values[14] = f64::MIN_POSITIVE;
        let mut buf = Vec::new();
        ESTIMATE.encode_f64(7, &values, &mut buf);
        let p = Probe::decode(&buf[..]).expect("decodes");
        assert_eq!(p.tick, 7);
        assert_eq!(p.a.to_bits(), 1.25f64.to_bits());
        assert_eq!(p.b.to_bits(), (-0.0f64).to_bits());
        assert_eq!(p.o, f64::MIN_POSITIVE);
        // tick (2 B), three doubles (1 + 8, 1 + 8, 2 + 8): zeros cost nothing.
        assert_eq!(buf.len(), 2 + 9 + 9 + 10);
    }

    #[test]
    fn the_short_key_is_prosts() {
        for number in [1, 2, 15, 16, 19, 1000, 2047] {
            let mut ours = [0u8; 2];
            let n = fixed64_key(number, &mut ours);
            let mut theirs = Vec::new();
            encode_key(number, WireType::SixtyFourBit, &mut theirs);
            assert_eq!(&ours[..n], &theirs[..], "field {number}");
        }
        // Every message's field numbers are in the range of the short key.
        assert!(ALL.iter().all(|m| m.fields.len() + 1 < 2048));
    }

    #[test]
    fn the_descriptor_declares_every_message_with_numbered_fields() {
        let set = FileDescriptorSet::decode(&descriptor_set()[..]).expect("decodes");
        let file = &set.file[0];
        assert_eq!(file.package(), PACKAGE);
        assert_eq!(file.message_type.len(), ALL.len());
        for (d, m) in file.message_type.iter().zip(ALL) {
            assert_eq!(d.name(), m.name);
            assert_eq!(d.field.len(), m.fields.len() + 1);
            for (i, f) in d.field.iter().enumerate() {
                assert_eq!(f.number(), i as i32 + 1);
            }
        }
    }
}
