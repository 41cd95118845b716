//! A controller that takes too long: a PD hover law that sleeps
//! `SLOW_CONTROLLER_US` (default 5000) microseconds in every step, for the
//! tests of the late-tick causes (issue 16: a 5 ms controller at 1 kHz
//! must be reported as `stage_overrun compute.controller`).

use std::time::Duration;

use quad_wire::controller::{self, Command, Estimate, Law, QuadParams, Reference};
use quad_wire::Fault;

struct Slow {
    params: QuadParams,
    sleep: Duration,
}

impl Law for Slow {
    fn step(&mut self, e: &Estimate, _reference: &Reference) -> Result<Command, Fault> {
        std::thread::sleep(self.sleep);
        let mut u = [0.0; 4];
        // Damp the attitude, hold the altitude: enough to stay up for a few seconds.
        for (j, uj) in u.iter_mut().take(3).enumerate() {
            *uj = 0.05 * (-4.0 * e.angles[j] - 1.0 * e.rates[j]);
        }
        let (m, g) = (self.params.mass_kg, self.params.gravity_mps2);
        let az = -4.0 * e.pos[2] - 4.0 * e.vel[2];
        u[3] = (m * (g + az)).clamp(0.0, 3.0 * m * g);
        Ok(Command {
            u,
            ..Command::default()
        })
    }
}

fn main() -> std::process::ExitCode {
    let us = std::env::var("SLOW_CONTROLLER_US")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5000);
    controller::serve("slow-controller", |job| {
        Ok(Slow {
            params: job.params,
            sleep: Duration::from_micros(us),
        })
    })
}
