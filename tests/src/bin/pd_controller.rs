//! An external controller process for the pipeline, written against the
//! stage protocol only (`quad_common::stage`, `quad_common::wire`): it does
//! not use the `controller` crate. A plain PD attitude and altitude hold
//! (level attitude, z = reference z), to show that any program that speaks
//! the protocol can be swapped in with `--controller-cmd`.
//!
//! It reads the controller job (JSON on stdin) generically and uses only
//! `params` (mass, arm, inertias, gravity) from it.
//!
//! For the fault tests it can misbehave on purpose: `PD_MISBEHAVE` selects
//! how its command of tick `PD_MISBEHAVE_AT` (default 10) is malformed:
//! `nan` (non-finite inputs), `wrong_run` (another run id in the header),
//! `wrong_protocol` (another protocol version in the header).

use std::process::ExitCode;

use quad_common::stage::{self, Stage, StageError};
use quad_common::wire::{self, stage as who, CommandMsg, EstimateMsg, Header};

fn main() -> ExitCode {
    stage::main("pd-controller", run)
}

fn num(v: &serde_json::Value, path: &[&str]) -> Result<f64, StageError> {
    let mut cur = v;
    for p in path {
        cur = cur
            .get(p)
            .ok_or_else(|| StageError::Other(format!("job has no `{}`", path.join("."))))?;
    }
    cur.as_f64()
        .ok_or_else(|| StageError::Other(format!("job `{}` is not a number", path.join("."))))
}

fn run(st: &Stage) -> Result<(), StageError> {
    let job: serde_json::Value = stage::read_job().map_err(StageError::Other)?;
    let m = num(&job, &["params", "mass_kg"])?;
    let g = num(&job, &["params", "gravity_mps2"])?;
    let l = num(&job, &["params", "arm_m"])?;
    let inertia = [
        num(&job, &["params", "ix_kgm2"])?,
        num(&job, &["params", "iy_kgm2"])?,
        num(&job, &["params", "iz_kgm2"])?,
    ];
    // PD gains: angular acceleration [rad/s^2] per rad and per rad/s; vertical per m and m/s.
    let (kp, kd) = (25.0, 10.0);
    let (kpz, kdz) = (4.0, 4.0);
    // Hot swap (stage protocol): a stand-by (job `takeover_tick` set) watches
    // the commands and estimates with deep queues, publishes nothing until the
    // orchestrator routes a tick to its `slot`, and an active controller whose
    // route moves away exits.
    let slot = job.get("slot").and_then(|v| v.as_u64()).unwrap_or(0) as u32;
    let standby = job.get("takeover_tick").is_some_and(|v| !v.is_null());
    let watch = if standby {
        Some(st.node.inbox_polled_watcher::<CommandMsg>()?)
    } else {
        None
    };
    let out = st.outbox::<CommandMsg>()?;
    let est_in = if standby {
        st.node.inbox_watcher::<EstimateMsg>()?
    } else {
        st.node.inbox::<EstimateMsg>()?
    };
    let mut active = !standby;
    let misbehave = std::env::var("PD_MISBEHAVE").ok();
    let misbehave_at: u64 = std::env::var("PD_MISBEHAVE_AT")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10);
    loop {
        let e = st.recv(&est_in)?;
        let recv_ns = wire::monotonic_ns();
        if let Some(w) = &watch {
            while w.try_recv()?.is_some() {}
        }
        if e.header.route != slot {
            if active || e.header.is_stop() || e.header.is_error() {
                return Ok(());
            }
            continue;
        }
        active = true;
        let mut msg = CommandMsg {
            header: Header::answering(&e.header, who::CONTROLLER),
            ..Default::default()
        };
        msg.header.recv_ns = recv_ns;
        if e.header.is_stop() || e.header.is_error() {
            msg.header.forward_flags(&e.header);
            out.send(msg)?;
            return Ok(());
        }
        for (j, i_axis) in inertia.iter().enumerate() {
            // Angular acceleration [rad/s^2] to input: torque I alpha over the arm l.
            let alpha = -kp * e.angles[j] - kd * e.rates[j];
            msg.u[j] = alpha * i_axis / l;
        }
        let az = -kpz * e.pos[2] - kdz * e.vel[2];
        let tilt = (e.angles[0].cos() * e.angles[1].cos()).max(0.3);
        msg.u[3] = (m * (g + az) / tilt).clamp(0.0, 3.0 * m * g);
        msg.header.compute_ns = stage::since(recv_ns);
        if e.header.tick == misbehave_at {
            match misbehave.as_deref() {
                None | Some("") => {}
                Some("nan") => msg.u[0] = f64::NAN,
                Some("wrong_run") => msg.header.run_id ^= 0x5a5a,
                Some("wrong_protocol") => msg.header.protocol = wire::PROTOCOL_VERSION + 98,
                Some(other) => {
                    return Err(StageError::Other(format!("unknown PD_MISBEHAVE `{other}`")))
                }
            }
        }
        out.send(msg)?;
    }
}
