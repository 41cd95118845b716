//! A user's controller for `--controller-cmd`, on `quad_wire::controller`
//! alone (not the `controller` crate): a PD attitude and altitude hold
//! (level attitude, z = 0), the Rust twin of `python/examples/pd.py`.

use quad_wire::controller::{self, Command, Estimate, Law, QuadParams, Reference};
use quad_wire::Fault;

/// Angular acceleration [rad/s^2] per rad and per rad/s.
const KP: f64 = 25.0;
const KD: f64 = 10.0;
/// Vertical acceleration [m/s^2] per m and per m/s.
const KPZ: f64 = 4.0;
const KDZ: f64 = 4.0;

struct Pd(QuadParams);

impl Law for Pd {
    fn step(&mut self, e: &Estimate, _reference: &Reference) -> Result<Command, Fault> {
        let p = &self.0;
        let mut u = [0.0; 4];
        for (j, i_axis) in [p.ix_kgm2, p.iy_kgm2, p.iz_kgm2].iter().enumerate() {
            // Angular acceleration [rad/s^2] to input: torque I alpha over the arm l.
            let alpha = -KP * e.angles[j] - KD * e.rates[j];
            u[j] = alpha * i_axis / p.arm_m;
        }
        let (m, g) = (p.mass_kg, p.gravity_mps2);
        let az = -KPZ * e.pos[2] - KDZ * e.vel[2];
        let tilt = (e.angles[0].cos() * e.angles[1].cos()).max(0.3);
        u[3] = (m * (g + az) / tilt).clamp(0.0, 3.0 * m * g);
        Ok(Command {
            u,
            ..Command::default()
        })
    }
}

fn main() -> std::process::ExitCode {
    controller::serve("pd-controller", |job| Ok(Pd(job.params)))
}
