//! What the orchestrator hands a controller process (JSON on its stdin).
//! An external controller receives the same document.

use quad_common::QuadParams;
use serde::{Deserialize, Serialize};

use crate::reference::Trajectory;
use crate::{ControllerConfig, ControllerKind, ControllerState};

/// The controller process's validated configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerJob {
    /// The control law to run.
    pub kind: ControllerKind,
    /// Control period \[s\].
    pub dt_s: f64,
    /// The model the laws use.
    pub params: QuadParams,
    /// The laws' gains and limits.
    pub control: ControllerConfig,
    /// Position reference, evaluated at `tick * dt_s`.
    pub reference: Trajectory,
    /// Resume from this state (restart or hot swap).
    #[serde(default)]
    pub resume: Option<ControllerState>,
    /// Hot swap: the controller slot this process serves (see `Header::route`).
    #[serde(default)]
    pub slot: u32,
    /// Hot swap: start as the stand-by controller that takes over at this
    /// tick (it tracks the active controller's commands until then).
    #[serde(default)]
    pub takeover_tick: Option<u64>,
}

/// The controller state as it travels in `CommandMsg::state`.
pub fn state_to_wire(s: &ControllerState) -> [f64; quad_common::CONTROLLER_STATE_LEN] {
    let mut w = [0.0; quad_common::CONTROLLER_STATE_LEN];
    w[0..4].copy_from_slice(&s.prev_u);
    w[4] = s.prev_omega;
    w[5..8].copy_from_slice(&s.vel_int);
    w[8..11].copy_from_slice(&s.rate_int);
    w
}

/// Inverse of [`state_to_wire`].
pub fn state_from_wire(w: &[f64; quad_common::CONTROLLER_STATE_LEN]) -> ControllerState {
    ControllerState {
        prev_u: [w[0], w[1], w[2], w[3]],
        prev_omega: w[4],
        vel_int: [w[5], w[6], w[7]],
        rate_int: [w[8], w[9], w[10]],
    }
}

/// What a controller of another law takes over from the one it replaces
/// (hot swap): the previous tick's command and its `Omega` (C4), which every
/// law needs; its own integrators start at zero.
pub fn handover(from: &ControllerState) -> ControllerState {
    ControllerState {
        prev_u: from.prev_u,
        prev_omega: from.prev_omega,
        ..ControllerState::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_round_trips() {
        let s = ControllerState {
            prev_u: [1.0, 2.0, 3.0, 4.0],
            prev_omega: 5.0,
            vel_int: [6.0, 7.0, 8.0],
            rate_int: [9.0, 10.0, 11.0],
        };
        assert_eq!(state_from_wire(&state_to_wire(&s)), s);
        let h = handover(&s);
        assert_eq!(h.prev_u, s.prev_u);
        assert_eq!(h.vel_int, [0.0; 3]);
    }
}
