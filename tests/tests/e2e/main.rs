//! The end-to-end tests: one test binary, one module per topic area.
//!
//! Every test takes a lock of [`quad_e2e::serial`] before it starts any
//! process and holds it to its end: [`quad_e2e::serial::shared`] for most
//! of them, which run side by side (threads under `cargo test`, processes
//! under `cargo nextest`), and [`quad_e2e::serial::exclusive`] for the few
//! that assert how fast the product reacts (a killed stage noticed within
//! 100 ms, a hung one at its deadline, a graceful stop within 2 s), which
//! run alone. `.config/nextest.toml` names the same exclusive tests, so
//! nextest does not start other crates' tests beside them either.
//!
//! Tests that are not about timing give `launch` a generous tick deadline
//! (`--tick-timeout-ms`), so a busy machine slows them but does not fail them.

mod cli;
mod compare;
mod cost;
mod faults;
mod latency_report;
mod mcap;
mod pipeline;
mod python;
mod run_reports;
mod soak;
mod stage_shell;
mod sweep;
mod sweep_resume;
