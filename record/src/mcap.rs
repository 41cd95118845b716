//! `flight.mcap`: the flight as an MCAP log that Foxglove (and every MCAP
//! reader) opens with no setup. One channel per stream, one JSON message
//! per tick on each, stamped with the simulated time `t_k` [ns] as log and
//! publish time; every channel has a JSON Schema (schema encoding
//! `jsonschema`), derived from the message types below with `schemars`.
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/pose` | `foxglove.PoseInFrame` | true pose in frame `world` (3-D panel) |
//! | `/tf` | `foxglove.FrameTransform` | `world` -> `body`, the same pose as a frame |
//! | `/reference_pose` | `foxglove.PoseInFrame` | reference position, level attitude |
//! | `/state` | `quadpipe.TrueState` | true state `x_k` (eq 3) |
//! | `/measurement` | `quadpipe.Measurement` | what the plant measured |
//! | `/estimate` | `quadpipe.Estimate` | the observer's estimate (eq 7, 8) |
//! | `/command` | `quadpipe.Command` | `u_k`, `Omega` (eq 2), desired angles (eq 20), sliding variables |
//! | `/reference` | `quadpipe.Reference` | position reference and its derivatives |
//! | `/timing` | `quadpipe.TickTiming` | `launch` only: the tick's hop and compute times [ns] |
//!
//! Every channel but `/timing` holds values of the deterministic flight, so
//! `sim` and `launch` write the same messages on them.
//!
//! Orientation: the state's Euler angles are Z-Y-X (yaw `psi`, pitch
//! `theta`, roll `phi`), body to world with `z` up: the body's thrust axis in
//! the world is eq (4)'s `(ux, uy, cos phi cos theta)`, which is the third
//! column of `Rz(psi) Ry(theta) Rx(phi)`; the quaternion is
//! `q = qz(psi) qy(theta) qx(phi)` ([`quaternion_zyx`]).
//!
//! Crate features: `mcap` with `default-features = false`, so no
//! compression. Its default features build zstd and lz4 from C sources
//! (`zstd-sys`, `lz4-sys`; the `lz4` feature of mcap 0.26 is the C binding,
//! not a pure-Rust codec): a C toolchain and a slower build for every user,
//! and compressing costs time on the recording thread between ticks. The
//! file is uncompressed (about 2.6 kB per tick); `mcap compress` or
//! Foxglove's own tools compress it afterwards when it is to be kept.
//!
//! Memory: chunks of 8 MiB are written straight to the file as they fill
//! (the writer seeks back to patch each chunk's header); what stays in
//! memory is one chunk's message index and one index entry per chunk
//! ([`CHUNK_BYTES`]: about 0.25 MB per million ticks, 3.1 GB of log).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use mcap::{WriteOptions, Writer};
use quad_common::idx;
use schemars::JsonSchema;
use serde::Serialize;

use quad_flight::Row;
use quad_latency::{Metric, TickLatencies};

/// Target size of one chunk [bytes]. The writer keeps the open chunk's
/// message index (16 B per message) and, for the summary written at the end,
/// one index entry per finished chunk (~0.6 kB with its allocations).
/// Measured, orchestrator of `launch --scenario B --duration 1000` (3.1 GB of
/// log): RSS 15.4 MB at tick 1000, 16.3 MB once the first chunk is through,
/// 16.9 MB after a million ticks (without the log: 15.2 and 15.7 MB). With
/// 1 MiB chunks it grew 1.9 MB over the same flight. Foxglove and the MCAP
/// readers load one chunk at a time, so 8 MiB is no burden to them.
const CHUNK_BYTES: u64 = 8 << 20;

/// Which streams a log has: `sim` has no tick timing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Streams {
    /// The flight's values only (`sim`).
    Flight,
    /// And the per-tick hop and compute times (`launch`).
    FlightAndTiming,
}

/// `foxglove.Time`: seconds and nanoseconds.
#[derive(Serialize, JsonSchema)]
#[schemars(title = "time")]
struct Time {
    sec: u32,
    nsec: u32,
}

/// `foxglove.Vector3` [m].
#[derive(Serialize, JsonSchema)]
#[schemars(title = "foxglove.Vector3")]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

/// `foxglove.Quaternion` (unit, `w` the scalar part).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
#[schemars(title = "foxglove.Quaternion")]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

/// `foxglove.Pose`: position and orientation.
#[derive(Serialize, JsonSchema)]
#[schemars(title = "foxglove.Pose")]
struct Pose {
    position: Vector3,
    orientation: Quaternion,
}

/// A timestamped pose in a named frame (Foxglove's well-known `foxglove.PoseInFrame`).
#[derive(Serialize, JsonSchema)]
#[schemars(title = "foxglove.PoseInFrame")]
struct PoseInFrame {
    timestamp: Time,
    frame_id: &'static str,
    pose: Pose,
}

/// The pose of a child frame in its parent (Foxglove's well-known `foxglove.FrameTransform`).
#[derive(Serialize, JsonSchema)]
#[schemars(title = "foxglove.FrameTransform")]
struct FrameTransform {
    timestamp: Time,
    parent_frame_id: &'static str,
    child_frame_id: &'static str,
    translation: Vector3,
    rotation: Quaternion,
}

/// True state `x_k` of eq (3): Euler angles Z-Y-X [rad], rates [rad/s], position [m], velocity [m/s].
#[derive(Serialize, JsonSchema)]
#[schemars(title = "quadpipe.TrueState")]
struct TrueState {
    tick: u64,
    phi_rad: f64,
    phidot_rad_s: f64,
    theta_rad: f64,
    thetadot_rad_s: f64,
    psi_rad: f64,
    psidot_rad_s: f64,
    z_m: f64,
    zdot_m_s: f64,
    x_m: f64,
    xdot_m_s: f64,
    y_m: f64,
    ydot_m_s: f64,
}

/// What the plant measured (docs/decisions.md §2, N2): noisy angles, gyro rates, position, velocity.
#[derive(Serialize, JsonSchema)]
#[schemars(title = "quadpipe.Measurement")]
struct MeasurementMsg {
    tick: u64,
    phi_rad: f64,
    theta_rad: f64,
    psi_rad: f64,
    gyro_phidot_rad_s: f64,
    gyro_thetadot_rad_s: f64,
    gyro_psidot_rad_s: f64,
    x_m: f64,
    y_m: f64,
    z_m: f64,
    xdot_m_s: f64,
    ydot_m_s: f64,
    zdot_m_s: f64,
}

/// The observer's estimate (eq 7, 8): angles, rates, the law's angle derivative `v1`, the model's acceleration correction, position, velocity.
#[derive(Serialize, JsonSchema)]
#[schemars(title = "quadpipe.Estimate")]
struct EstimateMsg {
    tick: u64,
    phi_rad: f64,
    theta_rad: f64,
    psi_rad: f64,
    phidot_rad_s: f64,
    thetadot_rad_s: f64,
    psidot_rad_s: f64,
    angle_dot_phi_rad_s: f64,
    angle_dot_theta_rad_s: f64,
    angle_dot_psi_rad_s: f64,
    accel_corr_phi_rad_s2: f64,
    accel_corr_theta_rad_s2: f64,
    accel_corr_psi_rad_s2: f64,
    x_m: f64,
    y_m: f64,
    z_m: f64,
    xdot_m_s: f64,
    ydot_m_s: f64,
    zdot_m_s: f64,
}

/// The command `u_k` [N] (u3: yaw input, torque `l u3`, docs/decisions.md P5), the residual rotor speed `Omega` (eq 2) [rad/s], the desired angles of eq (20) [rad] and the sliding variables per channel (0 for PID).
#[derive(Serialize, JsonSchema)]
#[schemars(title = "quadpipe.Command")]
struct CommandMsg {
    tick: u64,
    #[serde(rename = "u1_N")]
    u1_n: f64,
    #[serde(rename = "u2_N")]
    u2_n: f64,
    #[serde(rename = "u3_N")]
    u3_n: f64,
    #[serde(rename = "u4_N")]
    u4_n: f64,
    omega_rad_s: f64,
    phi_d_rad: f64,
    theta_d_rad: f64,
    psi_d_rad: f64,
    s_phi: f64,
    s_theta: f64,
    s_psi: f64,
    s_z: f64,
    s_x: f64,
    s_y: f64,
}

/// The position reference at `t_k`: position [m], velocity [m/s], acceleration [m/s^2].
#[derive(Serialize, JsonSchema)]
#[schemars(title = "quadpipe.Reference")]
struct ReferenceMsg {
    tick: u64,
    x_m: f64,
    y_m: f64,
    z_m: f64,
    xdot_m_s: f64,
    ydot_m_s: f64,
    zdot_m_s: f64,
    xddot_m_s2: f64,
    yddot_m_s2: f64,
    zddot_m_s2: f64,
}

/// One tick of `launch` on the wall clock [ns, CLOCK_MONOTONIC differences]: each hop (receiver's recv stamp minus sender's publish stamp), each stage's compute time, tick sent to command received, and in real time the start jitter (tick sent minus its deadline; absent in lockstep). Values are clamped to 1 ns .. 60 s as in the latency histograms; 0 means not measured (never for a completed tick).
#[derive(Serialize, JsonSchema)]
#[schemars(title = "quadpipe.TickTiming")]
struct TickTiming {
    tick: u64,
    hop_orchestrator_to_plant_ns: u64,
    compute_plant_ns: u64,
    hop_plant_to_estimator_ns: u64,
    compute_estimator_ns: u64,
    hop_estimator_to_controller_ns: u64,
    compute_controller_ns: u64,
    hop_controller_to_orchestrator_ns: u64,
    end_to_end_ns: u64,
    // Declared as a plain integer that may be missing (not `["integer", "null"]`,
    // which not every JSON Schema reader of the field takes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(with = "u64")]
    start_jitter_ns: Option<u64>,
}

/// Unit quaternion of the Z-Y-X Euler angles `(phi, theta, psi)` [rad]:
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

/// Simulated time `t` [s] as MCAP nanoseconds (rounded; `t >= 0`).
fn nanos(t_s: f64) -> u64 {
    (t_s * 1e9).round() as u64
}

fn time(t_ns: u64) -> Time {
    Time {
        sec: (t_ns / 1_000_000_000) as u32,
        nsec: (t_ns % 1_000_000_000) as u32,
    }
}

/// The JSON Schema of `T`, every subschema inlined (Foxglove resolves no `$ref`).
fn schema_of<T: JsonSchema>() -> Vec<u8> {
    let g = schemars::generate::SchemaSettings::draft2020_12()
        .with(|s| s.inline_subschemas = true)
        .into_generator();
    // A schema is a JSON value: serialising it cannot fail.
    serde_json::to_vec(&g.into_root_schema_for::<T>()).unwrap_or_default()
}

/// Channel ids of the log, in the order they are added.
struct Channels {
    pose: u16,
    tf: u16,
    reference_pose: u16,
    state: u16,
    meas: u16,
    est: u16,
    cmd: u16,
    reference: u16,
    timing: Option<u16>,
}

/// Add a `jsonschema` schema of `T` and a `json` channel on `topic` using it.
fn channel<T: JsonSchema>(
    w: &mut Writer<BufWriter<File>>,
    topic: &str,
    name: &str,
) -> mcap::McapResult<u16> {
    let schema = w.add_schema(name, "jsonschema", &schema_of::<T>())?;
    w.add_channel(schema, topic, "json", &BTreeMap::new())
}

impl Channels {
    fn add(w: &mut Writer<BufWriter<File>>, streams: Streams) -> mcap::McapResult<Self> {
        Ok(Channels {
            pose: channel::<PoseInFrame>(w, "/pose", "foxglove.PoseInFrame")?,
            tf: channel::<FrameTransform>(w, "/tf", "foxglove.FrameTransform")?,
            reference_pose: channel::<PoseInFrame>(w, "/reference_pose", "foxglove.PoseInFrame")?,
            state: channel::<TrueState>(w, "/state", "quadpipe.TrueState")?,
            meas: channel::<MeasurementMsg>(w, "/measurement", "quadpipe.Measurement")?,
            est: channel::<EstimateMsg>(w, "/estimate", "quadpipe.Estimate")?,
            cmd: channel::<CommandMsg>(w, "/command", "quadpipe.Command")?,
            reference: channel::<ReferenceMsg>(w, "/reference", "quadpipe.Reference")?,
            timing: match streams {
                Streams::Flight => None,
                Streams::FlightAndTiming => {
                    Some(channel::<TickTiming>(w, "/timing", "quadpipe.TickTiming")?)
                }
            },
        })
    }
}

/// `flight.mcap`, written while the flight runs.
pub struct McapLog {
    /// `None` once finished.
    writer: Option<Writer<BufWriter<File>>>,
    path: PathBuf,
    ch: Channels,
    /// One message's JSON, reused.
    buf: Vec<u8>,
    /// The first write error; later messages are not written, [`McapLog::finish`] reports it.
    error: Option<mcap::McapError>,
}

impl McapLog {
    /// Create `path` and declare its channels.
    pub fn create(path: &Path, streams: Streams) -> io::Result<Self> {
        let f = File::create(path)?;
        let opts = WriteOptions::new()
            .compression(None)
            .chunk_size(Some(CHUNK_BYTES))
            .profile("")
            .library(concat!("quadpipe ", env!("CARGO_PKG_VERSION")));
        let mut writer = opts
            .create(BufWriter::with_capacity(1 << 16, f))
            .map_err(io::Error::other)?;
        let ch = Channels::add(&mut writer, streams).map_err(io::Error::other)?;
        Ok(McapLog {
            writer: Some(writer),
            path: path.to_path_buf(),
            ch,
            buf: Vec::with_capacity(1024),
            error: None,
        })
    }

    /// Write `msg` on `channel` at `t_ns` (log and publish time).
    fn put<T: Serialize>(&mut self, channel: u16, tick: u64, t_ns: u64, msg: &T) {
        let (Some(w), None) = (&mut self.writer, &self.error) else {
            return;
        };
        self.buf.clear();
        // Serialising plain numbers into a Vec cannot fail (a non-finite value becomes `null`).
        let _ = serde_json::to_writer(&mut self.buf, msg);
        let header = MessageHeader {
            channel_id: channel,
            sequence: tick as u32,
            log_time: t_ns,
            publish_time: t_ns,
        };
        if let Err(e) = w.write_to_known_channel(&header, &self.buf) {
            self.error = Some(e);
        }
    }

    /// Write the messages of one tick's row on every flight channel.
    pub fn push(&mut self, r: &Row) {
        let t = nanos(r.t_s);
        let x = &r.truth;
        let q = quaternion_zyx(x[idx::PHI], x[idx::THETA], x[idx::PSI]);
        let at = || Vector3 {
            x: x[idx::X],
            y: x[idx::Y],
            z: x[idx::Z],
        };
        let pose = PoseInFrame {
            timestamp: time(t),
            frame_id: "world",
            pose: Pose {
                position: at(),
                orientation: q,
            },
        };
        self.put(self.ch.pose, r.tick, t, &pose);
        let tf = FrameTransform {
            timestamp: time(t),
            parent_frame_id: "world",
            child_frame_id: "body",
            translation: at(),
            rotation: q,
        };
        self.put(self.ch.tf, r.tick, t, &tf);
        let [rx, ry, rz] = r.reference.pos;
        let reference_pose = PoseInFrame {
            timestamp: time(t),
            frame_id: "world",
            pose: Pose {
                position: Vector3 {
                    x: rx,
                    y: ry,
                    z: rz,
                },
                orientation: quaternion_zyx(0.0, 0.0, 0.0),
            },
        };
        self.put(self.ch.reference_pose, r.tick, t, &reference_pose);
        self.put(self.ch.state, r.tick, t, &true_state(r));
        self.put(self.ch.meas, r.tick, t, &measurement(r));
        self.put(self.ch.est, r.tick, t, &estimate(r));
        self.put(self.ch.cmd, r.tick, t, &command(r));
        self.put(self.ch.reference, r.tick, t, &reference(r));
    }

    /// Write tick `tick`'s hop and compute times (`launch`); a log without
    /// the timing channel ignores them.
    pub fn push_latencies(&mut self, tick: u64, t_s: f64, l: &TickLatencies) {
        let Some(channel) = self.ch.timing else {
            return;
        };
        let ns = |m| l.get(m).unwrap_or(0);
        let msg = TickTiming {
            tick,
            hop_orchestrator_to_plant_ns: ns(Metric::HopOrchestratorToPlant),
            compute_plant_ns: ns(Metric::ComputePlant),
            hop_plant_to_estimator_ns: ns(Metric::HopPlantToEstimator),
            compute_estimator_ns: ns(Metric::ComputeEstimator),
            hop_estimator_to_controller_ns: ns(Metric::HopEstimatorToController),
            compute_controller_ns: ns(Metric::ComputeController),
            hop_controller_to_orchestrator_ns: ns(Metric::HopControllerToOrchestrator),
            end_to_end_ns: ns(Metric::EndToEnd),
            start_jitter_ns: l.get(Metric::StartJitter),
        };
        self.put(channel, tick, nanos(t_s), &msg);
    }

    /// Close the last chunk, write the summary (indexes, statistics) and
    /// flush; later messages are ignored. A flight that failed still gets a
    /// complete file of the ticks it flew.
    pub fn finish(&mut self) -> io::Result<()> {
        let path = self.path.display();
        let err = |e: &dyn std::fmt::Display| io::Error::other(format!("writing {path}: {e}"));
        let Some(mut w) = self.writer.take() else {
            return Ok(());
        };
        if let Some(e) = self.error.take() {
            return Err(err(&e));
        }
        w.finish().map_err(|e| err(&e))?;
        w.into_inner().flush().map_err(|e| err(&e))
    }
}

fn true_state(r: &Row) -> TrueState {
    let x = &r.truth;
    TrueState {
        tick: r.tick,
        phi_rad: x[idx::PHI],
        phidot_rad_s: x[idx::PHIDOT],
        theta_rad: x[idx::THETA],
        thetadot_rad_s: x[idx::THETADOT],
        psi_rad: x[idx::PSI],
        psidot_rad_s: x[idx::PSIDOT],
        z_m: x[idx::Z],
        zdot_m_s: x[idx::ZDOT],
        x_m: x[idx::X],
        xdot_m_s: x[idx::XDOT],
        y_m: x[idx::Y],
        ydot_m_s: x[idx::YDOT],
    }
}

fn measurement(r: &Row) -> MeasurementMsg {
    let m = &r.meas;
    MeasurementMsg {
        tick: r.tick,
        phi_rad: m.angles[0],
        theta_rad: m.angles[1],
        psi_rad: m.angles[2],
        gyro_phidot_rad_s: m.gyro[0],
        gyro_thetadot_rad_s: m.gyro[1],
        gyro_psidot_rad_s: m.gyro[2],
        x_m: m.pos[0],
        y_m: m.pos[1],
        z_m: m.pos[2],
        xdot_m_s: m.vel[0],
        ydot_m_s: m.vel[1],
        zdot_m_s: m.vel[2],
    }
}

fn estimate(r: &Row) -> EstimateMsg {
    let e = &r.est;
    EstimateMsg {
        tick: r.tick,
        phi_rad: e.angles[0],
        theta_rad: e.angles[1],
        psi_rad: e.angles[2],
        phidot_rad_s: e.rates[0],
        thetadot_rad_s: e.rates[1],
        psidot_rad_s: e.rates[2],
        angle_dot_phi_rad_s: e.angle_dot[0],
        angle_dot_theta_rad_s: e.angle_dot[1],
        angle_dot_psi_rad_s: e.angle_dot[2],
        accel_corr_phi_rad_s2: e.accel_corr[0],
        accel_corr_theta_rad_s2: e.accel_corr[1],
        accel_corr_psi_rad_s2: e.accel_corr[2],
        x_m: e.pos[0],
        y_m: e.pos[1],
        z_m: e.pos[2],
        xdot_m_s: e.vel[0],
        ydot_m_s: e.vel[1],
        zdot_m_s: e.vel[2],
    }
}

fn command(r: &Row) -> CommandMsg {
    let c = &r.cmd;
    CommandMsg {
        tick: r.tick,
        u1_n: c.u[0],
        u2_n: c.u[1],
        u3_n: c.u[2],
        u4_n: c.u[3],
        omega_rad_s: r.omega,
        phi_d_rad: c.angle_ref[0],
        theta_d_rad: c.angle_ref[1],
        psi_d_rad: c.angle_ref[2],
        s_phi: c.sliding[0],
        s_theta: c.sliding[1],
        s_psi: c.sliding[2],
        s_z: c.sliding[3],
        s_x: c.sliding[4],
        s_y: c.sliding[5],
    }
}

fn reference(r: &Row) -> ReferenceMsg {
    let p = &r.reference;
    ReferenceMsg {
        tick: r.tick,
        x_m: p.pos[0],
        y_m: p.pos[1],
        z_m: p.pos[2],
        xdot_m_s: p.vel[0],
        ydot_m_s: p.vel[1],
        zdot_m_s: p.vel[2],
        xddot_m_s2: p.acc[0],
        yddot_m_s2: p.acc[1],
        zddot_m_s2: p.acc[2],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn every_schema_names_exactly_the_fields_its_messages_have() {
        let row = Row::zeroed();
        let check = |schema: Vec<u8>, msg: serde_json::Value| {
            let s: serde_json::Value = serde_json::from_slice(&schema).expect("schema json");
            let mut props: Vec<&String> = s["properties"]
                .as_object()
                .expect("properties")
                .keys()
                .collect();
            let mut keys: Vec<&String> = msg.as_object().expect("object").keys().collect();
            props.sort();
            keys.sort();
            assert_eq!(props, keys, "schema {}", s["title"]);
        };
        let v = |m: Result<serde_json::Value, _>| m.expect("to json");
        use serde_json::to_value;
        check(schema_of::<TrueState>(), v(to_value(true_state(&row))));
        check(
            schema_of::<MeasurementMsg>(),
            v(to_value(measurement(&row))),
        );
        check(schema_of::<EstimateMsg>(), v(to_value(estimate(&row))));
        check(schema_of::<CommandMsg>(), v(to_value(command(&row))));
        check(schema_of::<ReferenceMsg>(), v(to_value(reference(&row))));
        let timing: serde_json::Value =
            serde_json::from_slice(&schema_of::<TickTiming>()).expect("json");
        let required = timing["required"].as_array().expect("required");
        assert!(!required.contains(&"start_jitter_ns".into()), "{timing}");
        assert!(required.contains(&"end_to_end_ns".into()), "{timing}");
        for schema in [
            schema_of::<PoseInFrame>(),
            schema_of::<FrameTransform>(),
            schema_of::<TickTiming>(),
            schema_of::<CommandMsg>(),
        ] {
            let text = String::from_utf8(schema).expect("utf8");
            assert!(
                !text.contains("\"type\":[") && !text.contains("$ref"),
                "one plain type per field, nothing to resolve: {text}"
            );
        }
        let s: serde_json::Value =
            serde_json::from_slice(&schema_of::<PoseInFrame>()).expect("json");
        assert_eq!(s["title"], "foxglove.PoseInFrame");
        assert_eq!(
            s["properties"]["pose"]["properties"]["orientation"]["title"], "foxglove.Quaternion",
            "nested types are inlined, with their Foxglove names: {s}"
        );
    }
}
