//! What the orchestrator hands a plant process (JSON on its stdin).

use serde::{Deserialize, Serialize};

use crate::{PlantConfig, PlantSnapshot};

/// The plant process's validated configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantJob {
    /// Seed of the disturbance and measurement-noise streams.
    pub seed: u64,
    /// Control period \[s\].
    pub dt_s: f64,
    /// The plant's model, initial state, integrator, disturbance and noise.
    pub plant: PlantConfig,
    /// Resume from this snapshot instead of the initial state (restart).
    #[serde(default)]
    pub resume: Option<PlantSnapshot>,
}

/// The noise positions as they travel in `MeasurementMsg::noise_pos`.
pub fn noise_to_wire(n: &crate::NoiseSnapshot) -> [u64; 4] {
    let d = n.disturbance_word_pos;
    let m = n.measurement_word_pos;
    [d as u64, (d >> 64) as u64, m as u64, (m >> 64) as u64]
}

/// Inverse of [`noise_to_wire`].
pub fn noise_from_wire(w: &[u64; 4]) -> crate::NoiseSnapshot {
    crate::NoiseSnapshot {
        disturbance_word_pos: w[0] as u128 | (w[1] as u128) << 64,
        measurement_word_pos: w[2] as u128 | (w[3] as u128) << 64,
    }
}

/// The snapshot a restarted plant resumes from, rebuilt from the
/// measurement of the last completed tick `tick` (`truth` is `x_tick`).
pub fn snapshot_from_wire(
    truth: &[f64; 12],
    noise_pos: &[u64; 4],
    tick: u64,
    dt_s: f64,
) -> PlantSnapshot {
    PlantSnapshot {
        state: *truth,
        time_s: quad_common::tick_time(tick, dt_s),
        ticks: tick,
        noise: noise_from_wire(noise_pos),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_positions_round_trip() {
        let n = crate::NoiseSnapshot {
            disturbance_word_pos: (7u128 << 64) | 5,
            measurement_word_pos: u128::MAX - 3,
        };
        assert_eq!(noise_from_wire(&noise_to_wire(&n)), n);
    }
}
