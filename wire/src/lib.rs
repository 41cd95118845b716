//! The pipeline's wire: what travels between the processes and how.
//!
//! * [`wire`]: the `#[repr(C)]` shared-memory samples, service and node
//!   names, and the protocol version (the only place where these live).
//! * [`transport`]: typed helpers over iceoryx2 (node, outbox, inbox, wait
//!   strategies), clean-up of dead nodes, and the leftovers check.
//! * [`stage`]: the process shell of a stage (arguments, parent watch,
//!   pinning, the job on stdin) and [`stage::serve`], the one serve loop
//!   every stage binary runs with its step (see [`stage::Step`]).
//! * [`controller`]: a user's controller in one screen: a [`controller::Law`]
//!   with one `step(estimate, reference)`, run by [`controller::serve`].
//! * [`host`]: pinning, affinity masks and process look-ups (the
//!   orchestrator's and the stages' helpers about the machine).
//! * [`schema`]: the wire described as data (`orchestrator wire-schema`), for other languages.
//! * [`rt`]: SCHED_FIFO and memory locking when the machine grants them.
//!
//! The stage libraries (`plant`, `estimator`, `controller`) do not depend on
//! this crate; only their binaries (cargo feature `stage`) and the
//! orchestrator do.

#![warn(missing_docs)]

pub mod controller;
pub mod host;
pub mod rt;
pub mod schema;
pub mod stage;
pub mod transport;
pub mod wire;

pub use stage::{serve, Fault, JobError, Role, StageArgs, StageError, Step};
pub use transport::{Inbox, Node, Outbox, TransportError, WaitStrategy};
