//! Flight configuration, split by concern:
//!
//! * [`flight`]: [`FlightConfig`] (built from a catalog scenario of
//!   docs/decisions.md SC-A..SC-C, `quad_common::scenario`), [`SwapConfig`] and the
//!   checks across fields;
//! * [`pipeline`]: the options of `launch` ([`PipelineConfig`], [`Placement`],
//!   [`Wait`], [`FailurePolicy`]);
//! * [`shape`]: `pipeline.placement` (`auto` or cores), `pipeline.event`,
//!   `pipeline.cpu_budget`, as written before `launch` settles them;
//! * [`load`](mod@load): scenario defaults, a TOML file, the named command-line options
//!   ([`Named`]) and `--set key=value` overrides ([`Overrides`]), merged in that
//!   order, deserialised once into typed values and validated;
//! * [`keys`]: every key, as the serde definitions that refuse unknown
//!   ones know it, with its defaults and refusals (the reference's table);
//! * [`error`]: [`LoadError`]. Every refusal names the field by its dotted
//!   path; the binary turns it into exit code 2.
//!
//! Every type is re-exported here: `crate::config::X` is the path to use.

pub mod error;
pub mod flight;
pub mod keys;
pub mod load;
pub mod pipeline;
pub mod shape;

pub use error::LoadError;
pub use flight::{default_observer, law_name, FlightConfig, RecordConfig, SwapConfig};
pub use load::{load, load_with, parse_set, Named, Overrides};
pub use pipeline::{
    FailurePolicy, PipelineConfig, Placement, RtClock, StallProbeWhen, Wait, MAX_RATE_HZ,
};
pub use quad_common::scenario::Scenario;
pub use quad_common::wait::WakeEvent;
pub use shape::{CpuBudget, EventChoice, PlacementChoice};
