//! A controller that takes too long: a PD hover law that sleeps
//! `SLOW_CONTROLLER_US` (default 5000; 0: no sleep) microseconds in every
//! step, then computes (spins) for `SLOW_CONTROLLER_SPIN_US` (default 0),
//! for the tests of the late-tick causes (a 5 ms controller at
//! 1 kHz must be reported as `stage_overrun compute.controller`) and of
//! `compare-latency` (50 us of added compute must read `slower`).

use std::time::{Duration, Instant};

use quad_wire::controller::{self, Command, Estimate, Law, QuadParams, Reference};
use quad_wire::Fault;

struct Slow {
    params: QuadParams,
    sleep: Duration,
    spin: Duration,
}

impl Law for Slow {
    fn step(&mut self, e: &Estimate, _reference: &Reference) -> Result<Command, Fault> {
        if !self.sleep.is_zero() {
            std::thread::sleep(self.sleep);
        }
        let t0 = Instant::now();
        while t0.elapsed() < self.spin {
            std::hint::spin_loop();
        }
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
    let us = |name: &str, default: u64| {
        std::env::var(name)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let (sleep_us, spin_us) = (
        us("SLOW_CONTROLLER_US", 5000),
        us("SLOW_CONTROLLER_SPIN_US", 0),
    );
    controller::serve("slow-controller", |job| {
        Ok(Slow {
            params: job.params,
            sleep: Duration::from_micros(sleep_us),
            spin: Duration::from_micros(spin_us),
        })
    })
}
