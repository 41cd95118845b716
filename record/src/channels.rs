//! The flight's channels ([`Topic`]) and their messages' bytes
//! ([`Encoder`]): what `flight.mcap` ([`crate::mcap`]) and the live view
//! (`live`) both publish, encoded by the same code so the file and
//! the live view hold the same messages.
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/pose` | `foxglove.PoseInFrame` | true pose in frame `world` (3-D panel) |
//! | `/tf` | `foxglove.FrameTransform` | `world` -> `body`, the same pose as a frame |
//! | `/reference_pose` | `foxglove.PoseInFrame` | reference position, level attitude |
//! | `/trajectory` | `foxglove.SceneUpdate` | the reference path as a 3-D line |
//! | `/state` | `quadpipe.v1.TrueState` | true state `x_k` (eq 3) |
//! | `/measurement` | `quadpipe.v1.Measurement` | what the plant measured |
//! | `/estimate` | `quadpipe.v1.Estimate` | the observer's estimate (eq 7, 8) |
//! | `/command` | `quadpipe.v1.Command` | `u_k`, `Omega` (eq 2), desired angles (eq 20), sliding variables |
//! | `/reference` | `quadpipe.v1.Reference` | position reference and its derivatives |
//! | `/timing` | `quadpipe.v1.TickTiming` | `launch` only: the tick's hop and compute times \[ns\] |
//!
//! The `foxglove.*` schemas are the SDK's own descriptors; the
//! `quadpipe.v1.*` ones are [`crate::proto`]'s explicit, versioned schema.
//! Every message is stamped with the simulated time `t_k` \[ns\].
//!
//! Orientation: the state's Euler angles are Z-Y-X (yaw `psi`, pitch
//! `theta`, roll `phi`), body to world with `z` up: the body's thrust axis in
//! the world is eq (4)'s `(ux, uy, cos phi cos theta)`, which is the third
//! column of `Rz(psi) Ry(theta) Rx(phi)`; the quaternion is
//! `q = qz(psi) qy(theta) qx(phi)` ([`quaternion_zyx`]).

use foxglove::schemas::{
    line_primitive, Color, FrameTransform, LinePrimitive, Point3, Pose, PoseInFrame, Quaternion,
    SceneEntity, SceneUpdate, Timestamp, Vector3,
};
use foxglove::{Encode, Schema};
use quad_common::idx;

use crate::proto::{self, MessageDef};
use quad_flight::Row;
use quad_latency::{Metric, TickLatencies};

/// Which streams a log has: `sim` has no tick timing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Streams {
    /// The flight's values only (`sim`).
    Flight,
    /// And the per-tick hop and compute times (`launch`).
    FlightAndTiming,
}

/// One channel of the flight (the table above), in the order the file declares them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// `/pose`: the true pose in frame `world`.
    Pose,
    /// `/tf`: `world` -> `body`.
    Tf,
    /// `/reference_pose`: the reference position, level attitude.
    ReferencePose,
    /// `/trajectory`: the reference path as a 3-D line.
    Trajectory,
    /// `/state`: the true state.
    State,
    /// `/measurement`: what the plant measured.
    Measurement,
    /// `/estimate`: the observer's estimate.
    Estimate,
    /// `/command`: the controller's command.
    Command,
    /// `/reference`: the position reference and its derivatives.
    Reference,
    /// `/timing`: the tick's hop and compute times (`launch` only).
    Timing,
}

impl Topic {
    /// Every topic, [`Topic::index`] order.
    pub const ALL: [Topic; 10] = [
        Topic::Pose,
        Topic::Tf,
        Topic::ReferencePose,
        Topic::Trajectory,
        Topic::State,
        Topic::Measurement,
        Topic::Estimate,
        Topic::Command,
        Topic::Reference,
        Topic::Timing,
    ];

    /// The topics of `streams`.
    pub fn of(streams: Streams) -> impl Iterator<Item = Topic> {
        Self::ALL
            .into_iter()
            .filter(move |t| *t != Topic::Timing || streams == Streams::FlightAndTiming)
    }

    /// The channels of the 3-D view (Foxglove's own types, values the
    /// `quadpipe.v1` channels hold too): decimated in `flight.mcap`.
    pub const SCENE: [Topic; 3] = [Topic::Pose, Topic::Tf, Topic::ReferencePose];

    /// Its place in [`Topic::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Its topic name (`/pose` ...).
    pub fn name(self) -> &'static str {
        match self {
            Topic::Pose => "/pose",
            Topic::Tf => "/tf",
            Topic::ReferencePose => "/reference_pose",
            Topic::Trajectory => "/trajectory",
            Topic::State => "/state",
            Topic::Measurement => "/measurement",
            Topic::Estimate => "/estimate",
            Topic::Command => "/command",
            Topic::Reference => "/reference",
            Topic::Timing => "/timing",
        }
    }

    /// Its protobuf schema: the SDK's own descriptor for `foxglove.*`,
    /// [`proto::descriptor_set`] (`descriptors`) for `quadpipe.v1.*`.
    pub fn schema(self, descriptors: &[u8]) -> Option<Schema> {
        let quad = |def: &MessageDef| {
            Some(Schema::new(
                def.full_name(),
                "protobuf",
                descriptors.to_vec(),
            ))
        };
        match self {
            Topic::Pose | Topic::ReferencePose => PoseInFrame::get_schema(),
            Topic::Tf => FrameTransform::get_schema(),
            Topic::Trajectory => SceneUpdate::get_schema(),
            Topic::State => quad(&proto::TRUE_STATE),
            Topic::Measurement => quad(&proto::MEASUREMENT),
            Topic::Estimate => quad(&proto::ESTIMATE),
            Topic::Command => quad(&proto::COMMAND),
            Topic::Reference => quad(&proto::REFERENCE),
            Topic::Timing => quad(&proto::TICK_TIMING),
        }
    }
}

/// Unit quaternion of the Z-Y-X Euler angles `(phi, theta, psi)` \[rad\]:
/// `qz(psi) qy(theta) qx(phi)`, the rotation body -> world of eq (4).
pub fn quaternion_zyx(phi: f64, theta: f64, psi: f64) -> Quaternion {
    let (sr, cr) = (0.5 * phi).sin_cos();
    let (sp, cp) = (0.5 * theta).sin_cos();
    let (sy, cy) = (0.5 * psi).sin_cos();
    Quaternion {
        w: cr * cp * cy + sr * sp * sy,
        x: sr * cp * cy - cr * sp * sy,
        y: cr * sp * cy + sr * cp * sy,
        z: cr * cp * sy - sr * sp * cy,
    }
}

/// Ticks kept by a view of `rate_hz` over ticks of `dt_s`: every
/// `stride`-th (the 3-D channels of `flight.mcap`, the live view).
pub fn stride(rate_hz: f64, dt_s: f64) -> u64 {
    (1.0 / (rate_hz * dt_s)).round().max(1.0) as u64
}

/// Simulated time `t` [s] as MCAP nanoseconds (rounded; `t >= 0`).
pub(crate) fn nanos(t_s: f64) -> u64 {
    (t_s * 1e9).round() as u64
}

fn stamp(t_ns: u64) -> Option<Timestamp> {
    Some(Timestamp::new(
        (t_ns / 1_000_000_000) as u32,
        (t_ns % 1_000_000_000) as u32,
    ))
}

fn vector(p: [f64; 3]) -> Option<Vector3> {
    Some(Vector3 {
        x: p[0],
        y: p[1],
        z: p[2],
    })
}

/// Encodes a tick's messages, allocation-free: the `foxglove.*` messages
/// are kept (their frame names allocated once) and only their numbers set;
/// every message is encoded into one reused buffer and handed on at once.
pub struct Encoder {
    pose: PoseInFrame,
    tf: FrameTransform,
    reference_pose: PoseInFrame,
    /// One message's bytes, reused.
    buf: Vec<u8>,
}

/// Where [`Encoder::row_into`] writes a tick's messages: `fill` writes a
/// message's bytes at the start of the slice it is given (at least
/// `max_len` long) and returns how many it wrote. `flight.mcap` gives it
/// room in its open chunk, so a message is encoded in place, never copied.
pub trait MessageOut {
    /// Write the message of `topic`, at most `max_len` bytes, with `fill`.
    fn put(&mut self, topic: Topic, max_len: usize, fill: impl FnOnce(&mut [u8]) -> usize);

    /// A message already encoded.
    fn put_bytes(&mut self, topic: Topic, data: &[u8]) {
        self.put(topic, data.len(), |out| {
            out[..data.len()].copy_from_slice(data);
            data.len()
        });
    }
}

/// The [`MessageOut`] of a closure given each message's bytes (the live
/// view, the tests): a message is encoded on the stack, then handed on.
struct ToClosure<'a, F>(&'a mut F);

impl<F: FnMut(Topic, &[u8])> MessageOut for ToClosure<'_, F> {
    fn put(&mut self, topic: Topic, max_len: usize, fill: impl FnOnce(&mut [u8]) -> usize) {
        let mut small = [0u8; 256];
        if max_len <= small.len() {
            let n = fill(&mut small).min(max_len);
            (self.0)(topic, &small[..n]);
        } else {
            let mut big = vec![0u8; max_len];
            let n = fill(&mut big).min(max_len);
            (self.0)(topic, &big[..n]);
        }
    }

    fn put_bytes(&mut self, topic: Topic, data: &[u8]) {
        (self.0)(topic, data);
    }
}

impl Default for Encoder {
    fn default() -> Self {
        Self::new()
    }
}

/// Encode `m` into `buf` (cleared first) and hand it to `out` as `topic`.
fn emit<M: Encode>(buf: &mut Vec<u8>, topic: Topic, m: &M, out: &mut impl MessageOut) {
    buf.clear();
    // A Vec grows as needed: encoding into it cannot fail.
    let _ = m.encode(buf);
    out.put_bytes(topic, buf);
}

/// A `quadpipe.v1` message of `values` (`def`'s fields, in order) at `tick`, encoded in place.
fn quad<const N: usize>(
    out: &mut impl MessageOut,
    topic: Topic,
    def: &MessageDef,
    tick: u64,
    values: [f64; N],
) {
    out.put(topic, proto::f64_message_len(N), |b| {
        def.encode_f64_into(tick, &values, b)
    });
}

fn pose_in(frame: &str) -> PoseInFrame {
    PoseInFrame {
        timestamp: stamp(0),
        frame_id: frame.into(),
        pose: Some(Pose {
            position: vector([0.0; 3]),
            orientation: Some(quaternion_zyx(0.0, 0.0, 0.0)),
        }),
    }
}

impl Encoder {
    /// An encoder with its messages' frame names set.
    pub fn new() -> Self {
        Encoder {
            pose: pose_in("world"),
            tf: FrameTransform {
                timestamp: stamp(0),
                parent_frame_id: "world".into(),
                child_frame_id: "body".into(),
                translation: vector([0.0; 3]),
                rotation: Some(quaternion_zyx(0.0, 0.0, 0.0)),
            },
            reference_pose: pose_in("world"),
            buf: Vec::with_capacity(1024),
        }
    }

    /// `line` (the reference path, [`reference_line`]) encoded for `/trajectory`.
    pub fn path(&mut self, line: &SceneUpdate, out: &mut impl FnMut(Topic, &[u8])) {
        emit(&mut self.buf, Topic::Trajectory, line, &mut ToClosure(out));
    }

    /// Encode the messages of one tick's row, handing each to `out`, all
    /// at `t_k`: the five `quadpipe.v1` ones always, the three of the 3-D
    /// view ([`Topic::SCENE`]) only if `scene` (`flight.mcap` writes those
    /// at [`crate::mcap::SCENE_RATE_HZ`], the live view on every tick it serves).
    pub fn row(&mut self, r: &Row, scene: bool, out: &mut impl FnMut(Topic, &[u8])) {
        self.row_into(r, scene, &mut ToClosure(out));
    }

    /// [`Encoder::row`] into a [`MessageOut`].
    pub fn row_into(&mut self, r: &Row, scene: bool, out: &mut impl MessageOut) {
        if scene {
            self.scene(r, out);
        }
        let t = r.tick;
        quad(out, Topic::State, &proto::TRUE_STATE, t, true_state(r));
        quad(
            out,
            Topic::Measurement,
            &proto::MEASUREMENT,
            t,
            measurement(r),
        );
        quad(out, Topic::Estimate, &proto::ESTIMATE, t, estimate(r));
        quad(out, Topic::Command, &proto::COMMAND, t, command(r));
        quad(out, Topic::Reference, &proto::REFERENCE, t, reference(r));
    }

    /// `/pose`, `/tf` and `/reference_pose` of row `r`.
    fn scene(&mut self, r: &Row, out: &mut impl MessageOut) {
        let t = stamp(nanos(r.t_s));
        let x = &r.truth;
        let q = Some(quaternion_zyx(x[idx::PHI], x[idx::THETA], x[idx::PSI]));
        let at = vector([x[idx::X], x[idx::Y], x[idx::Z]]);
        let m = &mut self.pose;
        m.timestamp = t;
        m.pose = Some(Pose {
            position: at,
            orientation: q,
        });
        emit(&mut self.buf, Topic::Pose, m, out);
        let m = &mut self.tf;
        (m.timestamp, m.translation, m.rotation) = (t, at, q);
        emit(&mut self.buf, Topic::Tf, m, out);
        let m = &mut self.reference_pose;
        m.timestamp = t;
        if let Some(p) = &mut m.pose {
            p.position = vector(r.reference.pos);
        }
        emit(&mut self.buf, Topic::ReferencePose, m, out);
    }

    /// Encode tick `tick`'s hop and compute times for `/timing` (`launch`).
    pub fn latencies(&mut self, tick: u64, l: &TickLatencies, out: &mut impl FnMut(Topic, &[u8])) {
        let ns = |m| l.get(m).unwrap_or(0);
        let values = [
            ns(Metric::HopOrchestratorToPlant),
            ns(Metric::ComputePlant),
            ns(Metric::HopPlantToEstimator),
            ns(Metric::ComputeEstimator),
            ns(Metric::HopEstimatorToController),
            ns(Metric::ComputeController),
            ns(Metric::HopControllerToOrchestrator),
            ns(Metric::EndToEnd),
            ns(Metric::StartJitter),
        ];
        proto::TICK_TIMING.encode_u64(tick, &values, &mut self.buf);
        out(Topic::Timing, &self.buf);
    }
}

/// The reference path as one `LINE_STRIP` entity in `world`, kept for the
/// whole log (no lifetime).
pub fn reference_line(path_m: &[[f64; 3]]) -> SceneUpdate {
    let line = LinePrimitive {
        r#type: line_primitive::Type::LineStrip as i32,
        pose: Some(Pose {
            position: vector([0.0; 3]),
            orientation: Some(quaternion_zyx(0.0, 0.0, 0.0)),
        }),
        thickness: 2.0,
        scale_invariant: true,
        points: path_m
            .iter()
            .map(|p| Point3 {
                x: p[0],
                y: p[1],
                z: p[2],
            })
            .collect(),
        color: Some(Color {
            r: 0.2,
            g: 0.6,
            b: 1.0,
            a: 1.0,
        }),
        ..Default::default()
    };
    SceneUpdate {
        entities: vec![SceneEntity {
            timestamp: stamp(0),
            frame_id: "world".into(),
            id: "reference_path".into(),
            lines: vec![line],
            ..Default::default()
        }],
        ..Default::default()
    }
}

/// `parts` one after the other (their lengths add up to `N`).
fn concat<const N: usize>(parts: &[&[f64]]) -> [f64; N] {
    let mut v = [0.0; N];
    let mut at = 0;
    for p in parts {
        v[at..at + p.len()].copy_from_slice(p);
        at += p.len();
    }
    debug_assert_eq!(at, N);
    v
}

fn true_state(r: &Row) -> [f64; 12] {
    let x = &r.truth;
    [
        idx::PHI,
        idx::PHIDOT,
        idx::THETA,
        idx::THETADOT,
        idx::PSI,
        idx::PSIDOT,
        idx::Z,
        idx::ZDOT,
        idx::X,
        idx::XDOT,
        idx::Y,
        idx::YDOT,
    ]
    .map(|i| x[i])
}

fn measurement(r: &Row) -> [f64; 12] {
    let m = &r.meas;
    concat(&[&m.angles, &m.gyro, &m.pos, &m.vel])
}

fn estimate(r: &Row) -> [f64; 18] {
    let e = &r.est;
    concat(&[
        &e.angles,
        &e.rates,
        &e.angle_dot,
        &e.accel_corr,
        &e.pos,
        &e.vel,
    ])
}

fn command(r: &Row) -> [f64; 14] {
    let c = &r.cmd;
    concat(&[&c.u, &[r.omega], &c.angle_ref, &c.sliding])
}

fn reference(r: &Row) -> [f64; 9] {
    let p = &r.reference;
    concat(&[&p.pos, &p.vel, &p.acc])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stride_keeps_the_asked_rate_and_never_less_than_every_tick() {
        assert_eq!(stride(100.0, 1e-3), 10);
        assert_eq!(stride(100.0, 5e-3), 2);
        assert_eq!(stride(1000.0, 1e-3), 1);
        assert_eq!(stride(5000.0, 1e-3), 1);
        assert_eq!(stride(30.0, 1e-3), 33);
    }

    #[test]
    fn every_path_of_the_foxglove_layout_names_a_field_of_its_channel() {
        let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/foxglove/layout.json");
        let text = std::fs::read_to_string(file).expect("docs/foxglove/layout.json");
        let layout: serde_json::Value = serde_json::from_str(&text).expect("json");
        let quad = [
            ("/state", &proto::TRUE_STATE),
            ("/measurement", &proto::MEASUREMENT),
            ("/estimate", &proto::ESTIMATE),
            ("/command", &proto::COMMAND),
            ("/reference", &proto::REFERENCE),
            ("/timing", &proto::TICK_TIMING),
        ];
        let panels = layout["configById"].as_object().expect("panels");
        let mut paths = 0;
        for (id, panel) in panels {
            for p in panel["paths"].as_array().into_iter().flatten() {
                let v = p["value"].as_str().expect("a message path");
                let (topic, field) = v.split_once('.').expect("/topic.field");
                let (_, def) = quad
                    .iter()
                    .find(|(t, _)| *t == topic)
                    .unwrap_or_else(|| panic!("{id}: {topic} is no quadpipe.v1 channel"));
                assert!(
                    def.fields.contains(&field),
                    "{id}: {v}: {} has no {field}",
                    def.full_name()
                );
                paths += 1;
            }
        }
        assert!(paths >= 20, "{paths} plotted paths");
        let scene = panels["3D!quadpipe"]["topics"]
            .as_object()
            .expect("3D topics");
        for topic in scene.keys() {
            let known = ["/pose", "/tf", "/reference_pose", "/trajectory"];
            assert!(
                known.contains(&topic.as_str()),
                "3D panel: no channel {topic}"
            );
        }
    }

    /// Rotate `v` by the unit quaternion `q` (`q v q*`).
    fn rotate(q: Quaternion, v: [f64; 3]) -> [f64; 3] {
        let u = [q.x, q.y, q.z];
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let t = cross(u, v).map(|c| 2.0 * c);
        let ut = cross(u, t);
        [0, 1, 2].map(|i| v[i] + q.w * t[i] + ut[i])
    }

    #[test]
    fn the_pose_quaternion_turns_the_body_thrust_axis_into_eq_4s_direction() {
        for (phi, theta, psi) in [(0.3, -0.2, 1.1), (-0.7, 0.4, -2.5), (0.0, 0.0, 0.9)] {
            let q = quaternion_zyx(phi, theta, psi);
            let norm = (q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z).sqrt();
            assert!((norm - 1.0).abs() < 1e-12, "not a unit quaternion: {q:?}");
            let (sphi, cphi) = f64::sin_cos(phi);
            let (sth, cth) = f64::sin_cos(theta);
            let (spsi, cpsi) = f64::sin_cos(psi);
            // Eq (4): the thrust direction in the world.
            let ux = cphi * sth * cpsi + sphi * spsi;
            let uy = cphi * sth * spsi - sphi * cpsi;
            let got = rotate(q, [0.0, 0.0, 1.0]);
            for (g, want) in got.iter().zip([ux, uy, cphi * cth]) {
                assert!((g - want).abs() < 1e-12, "{got:?} against eq (4)");
            }
            // Yaw alone turns the body x axis by psi about z.
            let yaw = rotate(quaternion_zyx(0.0, 0.0, psi), [1.0, 0.0, 0.0]);
            assert!((yaw[0] - cpsi).abs() < 1e-12 && (yaw[1] - spsi).abs() < 1e-12);
        }
    }
}
