//! A controller that takes too long: a PD hover law that sleeps
//! `SLOW_CONTROLLER_US` (default 5000) microseconds in every step, for the
//! tests of the late-tick causes (issue 16: a 5 ms controller at 1 kHz
//! must be reported as `stage_overrun compute.controller`).

use std::process::ExitCode;
use std::time::Duration;

use quad_wire::stage::{self, Fault, Role, StageError, Step};
use quad_wire::wire::{who, CommandMsg, EstimateMsg};

struct Slow {
    mass_kg: f64,
    gravity_mps2: f64,
    sleep: Duration,
}

impl Step for Slow {
    type In = EstimateMsg;
    type Out = CommandMsg;
    const WHO: u32 = who::CONTROLLER;

    fn role(&self) -> Role {
        Role::Controller {
            slot: 0,
            standby: false,
        }
    }

    fn step(&mut self, e: &EstimateMsg, out: &mut CommandMsg) -> Result<(), Fault> {
        std::thread::sleep(self.sleep);
        // Damp the attitude, hold the altitude: enough to stay up for a few seconds.
        for j in 0..3 {
            out.u[j] = 0.05 * (-4.0 * e.angles[j] - 1.0 * e.rates[j]);
        }
        let (m, g) = (self.mass_kg, self.gravity_mps2);
        let az = -4.0 * e.pos[2] - 4.0 * e.vel[2];
        out.u[3] = (m * (g + az)).clamp(0.0, 3.0 * m * g);
        Ok(())
    }
}

fn num(v: &serde_json::Value, key: &str) -> Result<f64, StageError> {
    v.get("params")
        .and_then(|p| p.get(key))
        .and_then(|x| x.as_f64())
        .ok_or_else(|| StageError::Job(format!("job has no number `params.{key}`")))
}

fn main() -> ExitCode {
    stage::serve("slow-controller", |_| {
        let job: serde_json::Value = stage::read_job()?;
        let us = std::env::var("SLOW_CONTROLLER_US")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(5000);
        Ok(Slow {
            mass_kg: num(&job, "mass_kg")?,
            gravity_mps2: num(&job, "gravity_mps2")?,
            sleep: Duration::from_micros(us),
        })
    })
}
