//! `orchestrator sim`: the flight in one process, the reference run.

use std::path::Path;

use quad_flight::metrics::{self, Task};
use quad_record::Streams;

use super::{create_record, plots, prepare_out};
use crate::cli::{self, FlightArgs};
use crate::error::CliError;
use crate::live_view::{self, LiveViewArgs};
use crate::say;

pub fn sim(args: &FlightArgs, live: &LiveViewArgs, out: &Path) -> Result<(), CliError> {
    let cfg = cli::load_config(args, None)?;
    if cfg.swap.as_ref().is_some_and(|s| s.to_cmd.is_some()) {
        return Err(CliError::Usage(
            "invalid config: `swap.to_cmd` only `launch` can swap to an external controller".into(),
        ));
    }
    prepare_out(out)?;
    let record = create_record(out, &cfg, Streams::Flight)?;
    let mut record = live_view::attach(record, live, &cfg, Streams::Flight)?;
    let started = std::time::Instant::now();
    let err = quad_flight::fly(&cfg, &mut record);
    let fin = quad_record::write_flight(
        out,
        &cfg,
        &mut record,
        err.as_ref().map(|e| e.to_string()),
        "sim",
    )
    .map_err(CliError::write(out))?;
    // The flight and its record: until the recorder has written the last row.
    let elapsed = started.elapsed();
    if fin.ticks > 0 {
        say!(
            "scenario {} controller {} observer {:?} seed {}: {} ticks in {:.3} s",
            cfg.scenario.name(),
            cfg.controller_label(),
            cfg.observer_kind(),
            cfg.seed,
            fin.ticks,
            elapsed.as_secs_f64()
        );
        say!("{}", metrics::table(&fin.metrics, Task::of(&cfg.reference)));
        say!(
            "wrote {}/trajectory.csv and {}/metrics.json",
            out.display(),
            out.display()
        );
        plots(out, &cfg, &fin.plot_rows, false);
    }
    match err {
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}
