//! A controller for `orchestrator launch --controller-cmd`, on
//! `quad_wire::controller` alone: a PD attitude and altitude hold (level
//! attitude, z = 0), the Rust twin of `python/examples/pd.py`.
//!
//! It takes arguments of its own, `--kp` and `--kd` (the attitude gains),
//! beside the stage options the orchestrator appends:
//! `--controller-cmd "pd-controller --kp 30"`.

use quad_wire::controller::{self, Command, Estimate, Law, QuadParams, Reference};
use quad_wire::{Fault, StageError};

/// Vertical acceleration \[m/s^2\] per m of height error.
const KPZ_PER_S2: f64 = 4.0;
/// Vertical acceleration \[m/s^2\] per m/s of climb rate.
const KDZ_PER_S: f64 = 4.0;
/// The thrust is divided by `cos(phi) cos(theta)` to hold the height
/// while tilted, but never by less than this (near 73 deg of tilt).
const MIN_TILT_COS: f64 = 0.3;
/// Most total thrust asked for, in multiples of the weight `m g`.
const MAX_THRUST_PER_WEIGHT: f64 = 3.0;

/// The attitude gains, the same on the three axes.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gains {
    /// Angular acceleration \[rad/s^2\] per rad of angle (`--kp`).
    kp_per_s2: f64,
    /// Angular acceleration \[rad/s^2\] per rad/s of rate (`--kd`).
    kd_per_s: f64,
}

impl Default for Gains {
    fn default() -> Self {
        Gains {
            kp_per_s2: 25.0,
            kd_per_s: 10.0,
        }
    }
}

impl Gains {
    /// The gains of the controller's own arguments (`job.args`: those of
    /// `--controller-cmd` after the program): `--kp X` and `--kd X`, each
    /// a finite number of at least 0; the defaults for those left out.
    fn from_args(args: &[String]) -> Result<Self, String> {
        let mut g = Gains::default();
        let mut it = args.iter();
        while let Some(a) = it.next() {
            let gain = match a.as_str() {
                "--kp" => &mut g.kp_per_s2,
                "--kd" => &mut g.kd_per_s,
                other => {
                    return Err(format!(
                        "unknown argument `{other}` (this controller takes --kp and --kd)"
                    ))
                }
            };
            let v = it.next().ok_or_else(|| format!("{a} needs a value"))?;
            *gain = v.parse().map_err(|e| format!("{a} {v}: {e}"))?;
            if !(gain.is_finite() && *gain >= 0.0) {
                return Err(format!("{a} {v}: a gain is a finite number >= 0"));
            }
        }
        Ok(g)
    }
}

/// The law: PD on the three angles, PD on the height.
struct Pd {
    params: QuadParams,
    gains: Gains,
}

impl Law for Pd {
    fn step(&mut self, e: &Estimate, _reference: &Reference) -> Result<Command, Fault> {
        let (p, g) = (&self.params, self.gains);
        let mut u = [0.0; 4];
        for (j, i_kgm2) in [p.ix_kgm2, p.iy_kgm2, p.iz_kgm2].iter().enumerate() {
            let alpha_rad_s2 = -g.kp_per_s2 * e.angles[j] - g.kd_per_s * e.rates[j];
            // Eq (2): u1..u3 are the torques I alpha [N m] over the arm l [m].
            u[j] = alpha_rad_s2 * i_kgm2 / p.arm_m;
        }
        let (m, g_mps2) = (p.mass_kg, p.gravity_mps2);
        let az_mps2 = -KPZ_PER_S2 * e.pos[2] - KDZ_PER_S * e.vel[2];
        let tilt = (e.angles[0].cos() * e.angles[1].cos()).max(MIN_TILT_COS);
        // u4 is the total thrust [N].
        u[3] = (m * (g_mps2 + az_mps2) / tilt).clamp(0.0, MAX_THRUST_PER_WEIGHT * m * g_mps2);
        Ok(Command {
            u,
            ..Command::default()
        })
    }
}

fn main() -> std::process::ExitCode {
    controller::serve("pd-controller", |job| {
        let gains = Gains::from_args(&job.args).map_err(StageError::Args)?;
        Ok(Pd {
            params: job.params,
            gains,
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn the_gains_come_from_the_controllers_own_arguments() {
        assert_eq!(Gains::from_args(&[]), Ok(Gains::default()));
        let g = Gains::from_args(&args(&["--kp", "30"])).expect("gains");
        assert_eq!((g.kp_per_s2, g.kd_per_s), (30.0, 10.0));
        let g = Gains::from_args(&args(&["--kd", "4", "--kp", "9.5"])).expect("gains");
        assert_eq!((g.kp_per_s2, g.kd_per_s), (9.5, 4.0));
        for bad in [
            &["--ki", "1"][..],
            &["--kp"],
            &["--kp", "x"],
            &["--kd", "-1"],
        ] {
            assert!(Gains::from_args(&args(bad)).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn a_level_hover_at_zero_height_asks_for_the_weight_and_no_torque() {
        let params = QuadParams::default();
        let mut pd = Pd {
            params,
            gains: Gains::default(),
        };
        let c = pd
            .step(&Estimate::default(), &Reference::default())
            .expect("step");
        assert_eq!(c.u[..3], [0.0; 3]);
        assert_eq!(c.u[3], params.mass_kg * params.gravity_mps2);
        // A roll to the right is answered by a torque to the left, harder with a higher kp.
        let rolled = Estimate {
            angles: [0.1, 0.0, 0.0],
            ..Estimate::default()
        };
        let u1 = |kp_per_s2| {
            let gains = Gains {
                kp_per_s2,
                ..Gains::default()
            };
            Pd { params, gains }
                .step(&rolled, &Reference::default())
                .expect("step")
                .u[0]
        };
        assert!(u1(25.0) < 0.0 && u1(30.0) < u1(25.0));
    }
}
