//! An external controller process for the pipeline, written against the
//! stage protocol only (`quad_wire::stage`, `quad_wire::wire`): it does not
//! use the `controller` crate. A plain PD attitude and altitude hold (level
//! attitude, z = reference z), to show that any program that speaks the
//! protocol can be swapped in with `--controller-cmd`: implement
//! [`Step`] and hand it to [`stage::serve`], which does the rest (ports,
//! headers, STOP/ERROR, hot-swap routing).
//!
//! It reads the controller job (JSON on stdin) generically and uses only
//! `params` (mass, arm, inertias, gravity), `slot` and `takeover_tick` from it.
//!
//! For the fault tests it can misbehave on purpose: `PD_MISBEHAVE` selects
//! how its command of tick `PD_MISBEHAVE_AT` (default 10) is malformed:
//! `nan` (non-finite inputs), `wrong_run` (another run id in the header),
//! `wrong_protocol` (another protocol version in the header).

use std::process::ExitCode;

use quad_wire::stage::{self, Fault, Role, StageError, Step};
use quad_wire::wire::{self, stage as who, CommandMsg, EstimateMsg};

struct Pd {
    mass_kg: f64,
    gravity_mps2: f64,
    arm_m: f64,
    inertia_kgm2: [f64; 3],
    slot: u32,
    standby: bool,
    misbehave: Option<String>,
    misbehave_at: u64,
}

/// PD gains: angular acceleration [rad/s^2] per rad and per rad/s.
const KP: f64 = 25.0;
const KD: f64 = 10.0;
/// Vertical acceleration [m/s^2] per m and per m/s.
const KPZ: f64 = 4.0;
const KDZ: f64 = 4.0;

impl Step for Pd {
    type In = EstimateMsg;
    type Out = CommandMsg;
    const WHO: u32 = who::CONTROLLER;

    fn role(&self) -> Role {
        Role::Controller {
            slot: self.slot,
            standby: self.standby,
        }
    }

    fn step(&mut self, e: &EstimateMsg, out: &mut CommandMsg) -> Result<(), Fault> {
        for (j, i_axis) in self.inertia_kgm2.iter().enumerate() {
            // Angular acceleration [rad/s^2] to input: torque I alpha over the arm l.
            let alpha = -KP * e.angles[j] - KD * e.rates[j];
            out.u[j] = alpha * i_axis / self.arm_m;
        }
        let (m, g) = (self.mass_kg, self.gravity_mps2);
        let az = -KPZ * e.pos[2] - KDZ * e.vel[2];
        let tilt = (e.angles[0].cos() * e.angles[1].cos()).max(0.3);
        out.u[3] = (m * (g + az) / tilt).clamp(0.0, 3.0 * m * g);
        if e.header.tick == self.misbehave_at {
            match self.misbehave.as_deref() {
                None | Some("") => {}
                Some("nan") => out.u[0] = f64::NAN,
                Some("wrong_run") => out.header.run_id ^= 0x5a5a,
                Some("wrong_protocol") => out.header.protocol = wire::PROTOCOL_VERSION + 98,
                Some(other) => return Err(Fault::Quiet(format!("unknown PD_MISBEHAVE `{other}`"))),
            }
        }
        Ok(())
    }
}

fn num(v: &serde_json::Value, path: &[&str]) -> Result<f64, StageError> {
    let mut cur = v;
    for p in path {
        cur = cur
            .get(p)
            .ok_or_else(|| StageError::Job(format!("job has no `{}`", path.join("."))))?;
    }
    cur.as_f64()
        .ok_or_else(|| StageError::Job(format!("job `{}` is not a number", path.join("."))))
}

fn main() -> ExitCode {
    stage::serve("pd-controller", |_| {
        let job: serde_json::Value = stage::read_job()?;
        Ok(Pd {
            mass_kg: num(&job, &["params", "mass_kg"])?,
            gravity_mps2: num(&job, &["params", "gravity_mps2"])?,
            arm_m: num(&job, &["params", "arm_m"])?,
            inertia_kgm2: [
                num(&job, &["params", "ix_kgm2"])?,
                num(&job, &["params", "iy_kgm2"])?,
                num(&job, &["params", "iz_kgm2"])?,
            ],
            slot: job.get("slot").and_then(|v| v.as_u64()).unwrap_or(0) as u32,
            standby: job.get("takeover_tick").is_some_and(|v| !v.is_null()),
            misbehave: std::env::var("PD_MISBEHAVE").ok(),
            misbehave_at: std::env::var("PD_MISBEHAVE_AT")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(10),
        })
    })
}
