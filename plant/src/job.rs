//! What the orchestrator hands a plant process (JSON on its stdin).

use serde::{Deserialize, Serialize};

use crate::{PlantConfig, PlantSnapshot};

/// The plant process's validated configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantJob {
    /// Seed of the disturbance and measurement-noise streams.
    pub seed: u64,
    /// Control period [s].
    pub dt_s: f64,
    pub plant: PlantConfig,
    /// Resume from this snapshot instead of the initial state (restart).
    #[serde(default)]
    pub resume: Option<PlantSnapshot>,
}
