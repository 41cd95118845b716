//! The flight record: one [`Row`](quad_flight::Row) per tick, streamed to
//! `trajectory.csv` while the flight runs, with the metrics computed
//! incrementally and a bounded, decimated copy of the rows kept for the
//! plots. Memory is independent of the flight's length.
//!
//! * [`csv`]: the file format, its writer and a typed streaming reader;
//! * [`sink`]: [`FlightRecord`], the one sink `sim` and `launch` both record
//!   through (so equal rows give byte-identical files): the tick thread hands
//!   each row to a recorder thread, which writes everything;
//! * [`decimate`]: the bounded series of rows the figures are drawn from;
//! * [`channels`]: the flight's Foxglove channels, shared by the file and the live view;
//! * [`mcap`]: `flight.mcap`, every stream as protobuf in zstd chunks, for Foxglove;
//! * [`mcap_file`]: the small MCAP writer under it;
//! * `handoff`: the bounded queue between the record's threads;
//! * [`live`]: the live view, the same channels served over Foxglove's WebSocket protocol;
//! * [`proto`]: the explicit, versioned `quadpipe.v1` protobuf schema;
//! * [`outputs`]: finishing a run's files (`metrics.json`).

pub mod channels;
pub mod csv;
pub mod decimate;
mod handoff;
pub mod live;
pub mod mcap;
pub mod mcap_file;
pub mod outputs;
pub mod proto;
pub mod sink;

pub use csv::{format_row, header, read_rows, RowReader};
pub use decimate::Decimated;
pub use mcap::{McapLog, Streams};
pub use outputs::{write_flight, write_flight_rows};
pub use quad_flight::RowSink;
pub use sink::{reference_path, Finished, FlightRecord};
