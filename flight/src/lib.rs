//! The flight, as a library: the configuration (parsed and validated once,
//! here, at the edge: [`config`]), the in-process flight loop that steps the
//! very same stage libraries the processes run ([`flight`]), the row recorded
//! per tick ([`Row`]) and the metrics computed from the rows ([`metrics`]).
//!
//! No command line, no transport, no plotting: `sim`, `launch`, the sweep
//! and the plots all build on this crate.

pub mod config;
pub mod flight;
pub mod metrics;

pub use flight::{fly, run, Flight, FlightError, Row};

/// Anything a flight can record its rows into (the streaming flight record
/// of `quad-record`, a metrics-only sink in the sweep, a vector in tests).
pub trait RowSink {
    /// Record the next row (tick numbers increase by one).
    fn push(&mut self, r: Row);
}

/// Whole flights in memory: for tests and short flights only.
impl RowSink for Vec<Row> {
    fn push(&mut self, r: Row) {
        Vec::push(self, r);
    }
}
