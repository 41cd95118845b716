//! The flight record: one [`Row`](quad_flight::Row) per tick, streamed to
//! `trajectory.csv` while the flight runs, with the metrics computed
//! incrementally and a bounded, decimated copy of the rows kept for the
//! plots. Memory is independent of the flight's length.
//!
//! Always built:
//!
//! * [`csv`]: the file format, its writer and a typed streaming reader;
//! * [`decimate`]: the bounded series of rows the figures are drawn from.
//!
//! With the `recorder` feature (default):
//!
//! * `sink`: `FlightRecord`, the one sink `sim` and `launch` both record
//!   through (so equal rows give byte-identical files): the tick thread hands
//!   each row to a recorder thread, which writes everything;
//! * `channels`: the flight's Foxglove channels, shared by the file and the live view;
//! * `mcap`: `flight.mcap`, every stream as protobuf in zstd chunks, for Foxglove;
//! * `mcap_file`: the small MCAP writer under it;
//! * `handoff`: the bounded queue between the record's threads;
//! * `proto`: the explicit, versioned `quadpipe.v1` protobuf schema;
//! * `outputs`: finishing a run's files (`metrics.json`).
//!
//! With the `live` feature (which brings a tokio runtime and a WebSocket
//! server):
//!
//! * `live`: the live view, the same channels served over Foxglove's WebSocket protocol.

#![warn(missing_docs)]

#[cfg(feature = "recorder")]
pub mod channels;
pub mod csv;
pub mod decimate;
#[cfg(feature = "recorder")]
mod handoff;
#[cfg(feature = "live")]
pub mod live;
#[cfg(feature = "recorder")]
pub mod mcap;
#[cfg(feature = "recorder")]
pub mod mcap_file;
#[cfg(feature = "recorder")]
pub mod outputs;
#[cfg(feature = "recorder")]
pub mod proto;
#[cfg(feature = "recorder")]
pub mod sink;

pub use csv::{format_row, header, read_rows, RowReader};
pub use decimate::Decimated;
#[cfg(feature = "recorder")]
pub use mcap::{McapLog, Streams};
#[cfg(feature = "recorder")]
pub use outputs::{write_flight, write_flight_rows};
pub use quad_flight::RowSink;
#[cfg(feature = "recorder")]
pub use sink::{reference_path, Finished, FlightRecord};
