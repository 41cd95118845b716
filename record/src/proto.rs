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
    /// `double` fields.
    F64,
    /// `uint64` fields.
    U64,
}

/// One message type: `tick` and then `fields`.
#[derive(Debug)]
pub struct MessageDef {
    /// Name in [`PACKAGE`].
    pub name: &'static str,
    /// Its comment in the `.proto` file.
    pub doc: &'static str,
    /// The type of its fields.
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
        buf.clear();
        buf.resize(f64_message_len(values.len()), 0);
        let n = self.encode_f64_into(tick, values, buf);
        buf.truncate(n);
    }

    /// [`MessageDef::encode_f64`] in place: the message at the start of
    /// `out` (at least [`f64_message_len`] of the values long, or the
    /// encoding stops short), and the bytes it took. This is how
    /// `flight.mcap` writes a message straight into its open chunk. Inlined,
    /// so that at a call with an array the loop unrolls with its keys
    /// known.
    #[inline(always)]
    pub fn encode_f64_into(&self, tick: u64, values: &[f64], out: &mut [u8]) -> usize {
        debug_assert_eq!((self.kind, values.len()), (Kind::F64, self.fields.len()));
        let values = &values[..values.len().min(self.fields.len()).min(MAX_VALUES)];
        if out.len() < f64_message_len(values.len()) {
            return 0;
        }
        let mut at = tick_into(tick, out);
        let base = out.as_mut_ptr();
        for (i, v) in values.iter().enumerate() {
            let bits = v.to_bits();
            let (key, key_len) = f64_key(i);
            // SAFETY: `out` holds at least `11 + 10 n` bytes (checked
            // above); the tick took at most 11 and each value before this
            // one at most 10 (a key of at most 2 bytes, field numbers below
            // 2048 by `MAX_VALUES`, and 8), so the 2 + 8 bytes written from
            // `at` here (the key's 2, of which the value overwrites the
            // second when the key has one) are inside `out`.
            unsafe {
                base.add(at).cast::<[u8; 2]>().write_unaligned(key);
                base.add(at + key_len)
                    .cast::<[u8; 8]>()
                    .write_unaligned(bits.to_le_bytes());
            }
            // Written always, kept unless `+0.0` (proto3 leaves it out):
            // no branch on the value.
            at += (key_len + 8) * usize::from(bits != 0);
        }
        debug_assert!(at <= f64_message_len(values.len()));
        at
    }

    /// [`MessageDef::encode_f64`] for a message of `uint64` values.
    pub fn encode_u64(&self, tick: u64, values: &[u64], buf: &mut Vec<u8>) {
        debug_assert_eq!((self.kind, values.len()), (Kind::U64, self.fields.len()));
        buf.clear();
        buf.resize(TICK_ROOM, 0);
        let n = tick_into(tick, buf);
        buf.truncate(n);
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

/// Values a message may have at most: their field numbers (from 2) stay
/// below 2048, so each key takes at most 2 bytes.
const MAX_VALUES: usize = 2046;

/// The most bytes `tick` takes as field 1: a key and a varint of at most 10 bytes.
const TICK_ROOM: usize = 11;

/// The most bytes a message of `n` doubles takes: `tick` (`TICK_ROOM`),
/// then per value a key of at most 2 bytes (field numbers below 2048) and 8.
pub const fn f64_message_len(n: usize) -> usize {
    TICK_ROOM + 10 * n
}

/// The key of the `i`-th value (field `i + 2`, wire type 64-bit) as
/// protobuf's varint, in two bytes, and how many of them it takes.
#[inline(always)]
fn f64_key(i: usize) -> ([u8; 2], usize) {
    let key = ((i as u32 + 2) << 3) | WireType::SixtyFourBit as u32;
    if key < 0x80 {
        ([key as u8, 0], 1)
    } else {
        ([(key as u8) | 0x80, (key >> 7) as u8], 2)
    }
}

/// `tick` as field 1 (a varint) at the start of `out` (at least [`TICK_ROOM`] bytes;
/// nothing for 0, as proto3 leaves it out); the bytes it took.
fn tick_into(tick: u64, out: &mut [u8]) -> usize {
    if tick == 0 {
        return 0;
    }
    out[0] = (1 << 3) | WireType::Varint as u8;
    let (mut v, mut at) = (tick, 1);
    while v >= 0x80 {
        out[at] = (v as u8) | 0x80;
        v >>= 7;
        at += 1;
    }
    out[at] = v as u8;
    at + 1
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

    /// `tick` as prost writes field 1 (the reference of [`tick_into`]).
    fn encode_tick(tick: u64, buf: &mut Vec<u8>) {
        buf.clear();
        if tick != 0 {
            encode_key(1, WireType::Varint, buf);
            encode_varint(tick, buf);
        }
    }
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

    /// Every message, with its values zero, positive, negative and `-0.0`
    /// in turn, encodes to the bytes prost's own key and double encoders give.
    #[test]
    fn every_message_encodes_as_prost_does() {
        for def in ALL.iter().filter(|d| d.kind == Kind::F64) {
            let values: Vec<f64> = (0..def.fields.len())
                .map(|i| [0.0, 1.5 + i as f64, -2.0e-9, -0.0][i % 4])
                .collect();
            for tick in [0, 9, 300_000] {
                let mut ours = Vec::new();
                def.encode_f64(tick, &values, &mut ours);
                let mut theirs = Vec::new();
                encode_tick(tick, &mut theirs);
                for (i, v) in values.iter().enumerate() {
                    if v.to_bits() != 0 {
                        encode_key(i as u32 + 2, WireType::SixtyFourBit, &mut theirs);
                        theirs.extend_from_slice(&v.to_le_bytes());
                    }
                }
                assert_eq!(ours, theirs, "{} at tick {tick}", def.name);
            }
        }
        assert!(ALL.iter().all(|m| m.fields.len() <= MAX_VALUES));
    }

    #[test]
    fn the_tick_in_place_is_prosts_varint_and_a_short_slice_gets_nothing() {
        for tick in [
            0,
            1,
            127,
            128,
            300,
            16_383,
            16_384,
            u32::MAX as u64,
            u64::MAX,
        ] {
            let mut ours = [0u8; 11];
            let n = tick_into(tick, &mut ours);
            let mut theirs = Vec::new();
            encode_tick(tick, &mut theirs);
            assert_eq!(&ours[..n], &theirs[..], "tick {tick}");
        }
        let values = [1.5; 12];
        let mut short = [0u8; f64_message_len(12) - 1];
        assert_eq!(TRUE_STATE.encode_f64_into(u64::MAX, &values, &mut short), 0);
        let mut room = [0u8; f64_message_len(12)];
        let n = TRUE_STATE.encode_f64_into(u64::MAX, &values, &mut room);
        assert_eq!(n, 11 + 12 * 9, "the longest tick and twelve one-byte keys");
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
