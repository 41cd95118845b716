//! `orchestrator`: fly the quadrotor in process (`sim`) or as a
//! multi-process pipeline (`launch`). This file only dispatches the
//! subcommands and is the one place where an error becomes an exit code
//! ([`CliError::exit_code`]: 2 for refused input, 1 for a failed run or a
//! breached latency budget, 3 for real time not held under `--require-realtime`, 128 + signal
//! for a command stopped by SIGINT or SIGTERM: 130, 143).

// The doc comments of clap's arguments are the help text, where `[s]` is
// a unit and `<us>` a placeholder, not a link or an HTML tag: rustdoc's
// checks of those do not apply.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

mod cli;
mod cmd;
mod error;
mod job_summary;
mod live_view;
mod progress;
#[cfg(test)]
mod reference;
mod say;
mod signals;

use std::process::ExitCode;

use clap::Parser;
use cli::{Cli, Cmd};
use error::{CliError, EXIT_USAGE};

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        // --help, --version: clap prints them; a closed stdout is not an error.
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            print_error(&cli::one_line_error(&e));
            return ExitCode::from(EXIT_USAGE);
        }
    };
    let result = match cli.cmd {
        Cmd::Sim { flight, live, out } => cmd::sim::sim(&flight, &live, &out),
        Cmd::Launch {
            flight,
            live,
            pipeline,
            out,
            require_realtime,
        } => cmd::launch::launch(&flight, &live, &pipeline, &out, require_realtime),
        Cmd::Bench {
            flight,
            ticks,
            budget,
            only,
            controller_cmd,
            save,
            out,
        } => cmd::bench::bench(&flight, ticks, budget, &only, controller_cmd, save, &out),
        Cmd::Pong { args } => quad_measure::bench::pong(&args).map_err(CliError::Pong),
        Cmd::CheckClean(a) => cmd::check_clean::check_clean(a.run_id.as_deref(), a.orphans),
        Cmd::CheckLatency(a) => cmd::check_latency::check_latency(&a),
        Cmd::CompareLatency(a) => cmd::compare_latency::compare_latency(&a),
        Cmd::Cost(a) => cmd::cost::cost(&a),
        Cmd::CompareCost(a) => cmd::compare_cost::compare_cost(&a),
        Cmd::Plot(a) => cmd::plot::cli(&a),
        Cmd::Compare(a) => cmd::compare::cli(&a),
        Cmd::WireSchema => cmd::wire_schema::wire_schema(),
        Cmd::Sweep(a) => cmd::sweep::sweep(&a),
        Cmd::Merge(a) => cmd::merge::merge(&a),
        Cmd::SweepStatus(a) => cmd::sweep_status::sweep_status(&a),
        Cmd::Live(a) => cmd::live::live(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            print_error(&e.to_string());
            ExitCode::from(e.exit_code())
        }
    }
}

/// One line on stderr, `error: ` once.
fn print_error(msg: &str) {
    let msg = msg.strip_prefix("error: ").unwrap_or(msg);
    eprintln!("error: {msg}");
}
