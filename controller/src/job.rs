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
    pub kind: ControllerKind,
    /// Control period [s].
    pub dt_s: f64,
    /// The model the laws use.
    pub params: QuadParams,
    pub control: ControllerConfig,
    /// Position reference, evaluated at `tick * dt_s`.
    pub reference: Trajectory,
    /// Resume from this state (restart or hot swap).
    #[serde(default)]
    pub resume: Option<ControllerState>,
}
