//! Disturbance and measurement noise (docs/decisions.md N1, N2).
//!
//! Two independent ChaCha8 streams derived from one seed: stream 0 for the
//! disturbance, stream 1 for the measurement noise. Drawing one never shifts
//! the other, so every controller sees the same disturbance realisation for
//! a given seed, whatever it measures. Normal draws are
//! `std * rand_distr::StandardNormal`, in a fixed order.

use quad_common::{idx::*, validate, ConfigError, Measurement, State};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// ChaCha stream of the disturbance.
const DISTURBANCE_STREAM: u64 = 0;
/// ChaCha stream of the measurement noise.
const MEASUREMENT_STREAM: u64 = 1;

/// Noise settings (TOML section `noise`). Standard deviations of white
/// Gaussian noise, i.i.d. per tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// `false`: no disturbance, exact measurements, and no random draw at all.
    pub enabled: bool,
    /// Std of the acceleration disturbance, order `(phi, theta, psi, z, x, y)`:
    /// rad/s^2 on the angles, m/s^2 on z, x, y. Default `[1, 1, 1, 0.2, 0.2, 0.2]`.
    pub disturbance_std: [f64; 6],
    /// Std of the measured angles \[rad\] (default 2e-3).
    pub angle_std_rad: f64,
    /// Std of the gyro rates \[rad/s\] (default 2e-2).
    pub gyro_std_radps: f64,
    /// Std of the measured position \[m\] (default 2e-3).
    pub pos_std_m: f64,
    /// Std of the measured velocity \[m/s\] (default 5e-3).
    pub vel_std_mps: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            disturbance_std: [1.0, 1.0, 1.0, 0.2, 0.2, 0.2],
            angle_std_rad: 2e-3,
            gyro_std_radps: 2e-2,
            pos_std_m: 2e-3,
            vel_std_mps: 5e-3,
        }
    }
}

impl NoiseConfig {
    /// Every standard deviation must be finite and `>= 0`; names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (i, s) in self.disturbance_std.iter().enumerate() {
            validate::non_negative(&format!("disturbance_std[{i}]"), *s)?;
        }
        validate::non_negative("angle_std_rad", self.angle_std_rad)?;
        validate::non_negative("gyro_std_radps", self.gyro_std_radps)?;
        validate::non_negative("pos_std_m", self.pos_std_m)?;
        validate::non_negative("vel_std_mps", self.vel_std_mps)?;
        Ok(())
    }
}

/// Positions of the two RNG streams (ChaCha word positions), enough, with the
/// seed, to resume the noise exactly in a restarted process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct NoiseSnapshot {
    /// Word position of the disturbance stream.
    pub disturbance_word_pos: u128,
    /// Word position of the measurement-noise stream.
    pub measurement_word_pos: u128,
}

/// Fill `out` with standard normal draws from `rng`, in order
/// (`rand_distr::StandardNormal`, one after another: the values and the
/// stream position are those of `out.len()` calls of `rng.sample`).
///
/// The only call of the sampler in the crate, kept out of line, so that the
/// compiler inlines the ziggurat into this loop instead of calling it once
/// per draw (the 18 draws a tick). That needs the plant in one
/// codegen unit (`[profile.release.package.plant]` of the workspace).
#[inline(never)]
fn standard_normals(rng: &mut ChaCha8Rng, out: &mut [f64]) {
    for v in out {
        *v = rng.sample(StandardNormal);
    }
}

/// Seeded, deterministic noise source.
#[derive(Debug, Clone)]
pub struct Noise {
    cfg: NoiseConfig,
    dist_rng: ChaCha8Rng,
    meas_rng: ChaCha8Rng,
}

impl Noise {
    /// Two independent streams (0: disturbance, 1: measurement) of
    /// `ChaCha8Rng::seed_from_u64(seed)`.
    pub fn new(seed: u64, cfg: &NoiseConfig) -> Self {
        let mut dist_rng = ChaCha8Rng::seed_from_u64(seed);
        dist_rng.set_stream(DISTURBANCE_STREAM);
        let mut meas_rng = ChaCha8Rng::seed_from_u64(seed);
        meas_rng.set_stream(MEASUREMENT_STREAM);
        Self {
            cfg: *cfg,
            dist_rng,
            meas_rng,
        }
    }

    /// This tick's acceleration disturbance `[d_phi, d_theta, d_psi, d_z, d_x, d_y]`
    /// (rad/s^2, m/s^2), drawn in that order, added to the accelerations of
    /// eq (5) (docs/decisions.md N1). Zeros, with no draw, when disabled.
    pub fn disturbance(&mut self) -> [f64; 6] {
        let mut d = [0.0; 6];
        if self.cfg.enabled {
            let mut n = [0.0; 6];
            standard_normals(&mut self.dist_rng, &mut n);
            for ((di, s), n) in d.iter_mut().zip(self.cfg.disturbance_std.iter()).zip(n) {
                *di = s * n;
            }
        }
        d
    }

    /// A noisy measurement of `x`. Draw order: angles `(phi, theta, psi)`,
    /// gyro `(phidot, thetadot, psidot)`, position `(x, y, z)`, velocity
    /// `(xdot, ydot, zdot)` (docs/decisions.md N2). The exact truth, with no
    /// draw, when disabled.
    pub fn measure(&mut self, x: &State) -> Measurement {
        let mut m = Measurement {
            angles: [x[PHI], x[THETA], x[PSI]],
            gyro: [x[PHIDOT], x[THETADOT], x[PSIDOT]],
            pos: [x[X], x[Y], x[Z]],
            vel: [x[XDOT], x[YDOT], x[ZDOT]],
        };
        if self.cfg.enabled {
            let c = self.cfg;
            let mut n = [0.0; 12];
            standard_normals(&mut self.meas_rng, &mut n);
            for ((group, s), n) in [
                (&mut m.angles, c.angle_std_rad),
                (&mut m.gyro, c.gyro_std_radps),
                (&mut m.pos, c.pos_std_m),
                (&mut m.vel, c.vel_std_mps),
            ]
            .into_iter()
            .zip(n.chunks_exact(3))
            {
                for (v, n) in group.iter_mut().zip(n) {
                    *v += s * n;
                }
            }
        }
        m
    }

    /// Current positions of both streams.
    pub fn snapshot(&self) -> NoiseSnapshot {
        NoiseSnapshot {
            disturbance_word_pos: self.dist_rng.get_word_pos(),
            measurement_word_pos: self.meas_rng.get_word_pos(),
        }
    }

    /// Move both streams to the positions of `s` (a `Noise` built with the
    /// same seed then continues exactly as the one that was snapshot).
    pub fn restore(&mut self, s: &NoiseSnapshot) {
        self.dist_rng.set_word_pos(s.disturbance_word_pos);
        self.meas_rng.set_word_pos(s.measurement_word_pos);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(seed: u64, n: usize) -> Vec<f64> {
        let mut nz = Noise::new(seed, &NoiseConfig::default());
        let x = State::from_fn(|i, _| i as f64 * 0.1);
        let mut out = Vec::new();
        for _ in 0..n {
            out.extend(nz.disturbance());
            let m = nz.measure(&x);
            out.extend(m.angles.iter().chain(&m.gyro).chain(&m.pos).chain(&m.vel));
        }
        out
    }

    #[test]
    fn deterministic_per_seed() {
        let a = run(42, 50);
        let b = run(42, 50);
        assert_eq!(a, b, "same seed, same numbers");
        let c = run(43, 50);
        assert!(
            a.iter().zip(&c).all(|(p, q)| p != q),
            "different seed, different numbers"
        );
        // Pinned first draw of seed 42: changes here break run reproducibility.
        // (ChaCha8 stream 0 of seed_from_u64(42), StandardNormal, std 1.)
        let first = Noise::new(42, &NoiseConfig::default()).disturbance()[0];
        assert_eq!(first, 0.47798123835102174);
    }

    #[test]
    fn streams_are_independent() {
        // Measuring does not shift the disturbance sequence.
        let mut a = Noise::new(7, &NoiseConfig::default());
        let mut b = Noise::new(7, &NoiseConfig::default());
        let x = State::zeros();
        for _ in 0..10 {
            let _ = b.measure(&x);
        }
        for _ in 0..10 {
            assert_eq!(a.disturbance(), b.disturbance());
        }
        // And the two streams give different numbers.
        let mut c = Noise::new(
            7,
            &NoiseConfig {
                disturbance_std: [2e-3; 6],
                ..Default::default()
            },
        );
        let d = c.disturbance();
        let m = c.measure(&x);
        assert_ne!(d[0], m.angles[0]);
    }

    #[test]
    fn disabled_is_exact_truth_without_draws() {
        let cfg = NoiseConfig {
            enabled: false,
            ..Default::default()
        };
        let mut nz = Noise::new(1, &cfg);
        let x = State::from_fn(|i, _| 1.0 + i as f64);
        let before = nz.snapshot();
        assert_eq!(nz.disturbance(), [0.0; 6]);
        let m = nz.measure(&x);
        assert_eq!(m.angles, [x[PHI], x[THETA], x[PSI]]);
        assert_eq!(m.gyro, [x[PHIDOT], x[THETADOT], x[PSIDOT]]);
        assert_eq!(m.pos, [x[X], x[Y], x[Z]]);
        assert_eq!(m.vel, [x[XDOT], x[YDOT], x[ZDOT]]);
        assert_eq!(nz.snapshot(), before, "no rng draw when disabled");
    }

    fn std_of(v: &[f64]) -> (f64, f64) {
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
        (mean, var.sqrt())
    }

    #[test]
    fn standard_deviations_match_config() {
        let cfg = NoiseConfig {
            disturbance_std: [1.0, 0.5, 2.0, 0.2, 0.1, 0.3],
            ..Default::default()
        };
        let mut nz = Noise::new(2024, &cfg);
        const N: usize = 100_000;
        let mut d = vec![[0.0; 6]; N];
        let mut m = vec![[0.0; 12]; N];
        let x = State::zeros();
        for k in 0..N {
            d[k] = nz.disturbance();
            let z = nz.measure(&x);
            for j in 0..3 {
                m[k][j] = z.angles[j];
                m[k][3 + j] = z.gyro[j];
                m[k][6 + j] = z.pos[j];
                m[k][9 + j] = z.vel[j];
            }
        }
        for j in 0..6 {
            let col: Vec<f64> = d.iter().map(|r| r[j]).collect();
            let (mean, s) = std_of(&col);
            let want = cfg.disturbance_std[j];
            assert!(
                (s / want - 1.0).abs() < 0.02,
                "disturbance {j}: std {s} vs {want}"
            );
            assert!(mean.abs() < 0.02 * want, "disturbance {j}: mean {mean}");
        }
        let wants = [
            cfg.angle_std_rad,
            cfg.gyro_std_radps,
            cfg.pos_std_m,
            cfg.vel_std_mps,
        ];
        for j in 0..12 {
            let col: Vec<f64> = m.iter().map(|r| r[j]).collect();
            let (mean, s) = std_of(&col);
            let want = wants[j / 3];
            assert!(
                (s / want - 1.0).abs() < 0.02,
                "measurement {j}: std {s} vs {want}"
            );
            assert!(mean.abs() < 0.02 * want, "measurement {j}: mean {mean}");
        }
    }

    #[test]
    fn snapshot_restore_resumes_exactly() {
        let cfg = NoiseConfig::default();
        let x = State::zeros();
        let mut a = Noise::new(9, &cfg);
        for _ in 0..37 {
            a.disturbance();
            a.measure(&x);
        }
        let s = a.snapshot();
        let mut b = Noise::new(9, &cfg);
        b.restore(&s);
        for _ in 0..100 {
            assert_eq!(a.disturbance(), b.disturbance());
            assert_eq!(a.measure(&x), b.measure(&x));
        }
    }

    #[test]
    fn standard_normals_are_the_samplers_draws_in_order() {
        // The batch is one `rng.sample(StandardNormal)` after another: the
        // same values and the same stream position afterwards, across a
        // ChaCha block refill (64 words; 200 draws take at least 200 words).
        let mut a = ChaCha8Rng::seed_from_u64(5);
        a.set_stream(MEASUREMENT_STREAM);
        let mut b = a.clone();
        let mut batch = [0.0; 200];
        standard_normals(&mut a, &mut batch[..7]);
        standard_normals(&mut a, &mut batch[7..]);
        let one_by_one: Vec<f64> = (0..200).map(|_| b.sample(StandardNormal)).collect();
        assert_eq!(batch.to_vec(), one_by_one);
        assert_eq!(a.get_word_pos(), b.get_word_pos());
        assert!(a.get_word_pos() >= 200);
    }

    #[test]
    fn validation_names_the_field() {
        assert!(NoiseConfig::default().validate().is_ok());
        let mut c = NoiseConfig::default();
        c.disturbance_std[4] = -1.0;
        assert_eq!(c.validate().unwrap_err().field, "disturbance_std[4]");
        let c = NoiseConfig {
            vel_std_mps: f64::INFINITY,
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "vel_std_mps");
    }
}
