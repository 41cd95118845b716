//! What the orchestrator hands an estimator process (JSON on its stdin).

use quad_common::QuadParams;
use serde::{Deserialize, Serialize};

use crate::{EstimatorConfig, EstimatorKind, EstimatorState};

/// The estimator process's validated configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorJob {
    /// The estimator to run.
    pub kind: EstimatorKind,
    /// Control period \[s\].
    pub dt_s: f64,
    /// The model the SMO's prediction uses (docs/decisions.md §2).
    pub params: QuadParams,
    /// The estimators' gains.
    pub estimator: EstimatorConfig,
    /// Resume from this state (restart): the state after the correction of
    /// the last completed tick, which is then propagated with that tick's command.
    #[serde(default)]
    pub resume: Option<EstimatorState>,
}

/// The estimator state as it travels in `EstimateMsg::state`.
pub fn state_to_wire(s: &EstimatorState) -> [f64; quad_common::ESTIMATOR_STATE_LEN] {
    let mut w = [0.0; quad_common::ESTIMATOR_STATE_LEN];
    w[0] = if s.initialized { 1.0 } else { 0.0 };
    for (i, a) in [s.angles, s.rates, s.w, s.z_a, s.z_b, s.z_c]
        .iter()
        .enumerate()
    {
        w[1 + 3 * i..4 + 3 * i].copy_from_slice(a);
    }
    w
}

/// Inverse of [`state_to_wire`].
pub fn state_from_wire(w: &[f64; quad_common::ESTIMATOR_STATE_LEN]) -> EstimatorState {
    let a = |i: usize| [w[1 + 3 * i], w[2 + 3 * i], w[3 + 3 * i]];
    EstimatorState {
        initialized: w[0] != 0.0,
        angles: a(0),
        rates: a(1),
        w: a(2),
        z_a: a(3),
        z_b: a(4),
        z_c: a(5),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_round_trips() {
        let s = EstimatorState {
            initialized: true,
            angles: [1.0, 2.0, 3.0],
            rates: [4.0, 5.0, 6.0],
            w: [7.0, 8.0, 9.0],
            z_a: [0.1, 0.2, 0.3],
            z_b: [0.4, 0.5, 0.6],
            z_c: [0.7, 0.8, 0.9],
        };
        assert_eq!(state_from_wire(&state_to_wire(&s)), s);
    }
}
