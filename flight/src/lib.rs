//! The flight, as a library: the configuration (parsed and validated once,
//! here, at the edge: [`config`]), the in-process flight loop that steps the
//! very same stage libraries the processes run ([`flight`]), the row recorded
//! per tick ([`Row`]) and the metrics computed from the rows ([`metrics`]).
//!
//! No command line, no transport, no plotting: `sim`, `launch`, the sweep
//! and the plots all build on this crate.

#![warn(missing_docs)]

pub mod config;
pub mod flight;
pub mod metrics;

pub use flight::{fly, run, Flight, FlightError, Row, RowSink};
