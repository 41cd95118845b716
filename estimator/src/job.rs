//! What the orchestrator hands an estimator process (JSON on its stdin).

use quad_common::QuadParams;
use serde::{Deserialize, Serialize};

use crate::{EstimatorConfig, EstimatorKind, EstimatorState};

/// The estimator process's validated configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorJob {
    pub kind: EstimatorKind,
    /// Control period [s].
    pub dt_s: f64,
    /// The model the SMO's prediction uses (DECISIONS section 2).
    pub params: QuadParams,
    pub estimator: EstimatorConfig,
    /// Resume from this state (restart): the state after the correction of
    /// the last completed tick, which is then propagated with that tick's command.
    #[serde(default)]
    pub resume: Option<EstimatorState>,
}
