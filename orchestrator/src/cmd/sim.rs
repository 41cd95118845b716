//! `orchestrator sim`: the flight in one process, the reference run.

use std::path::Path;

use quad_flight::config::FlightConfig;
use quad_flight::metrics::{self, Task};
use quad_latency::HotSwap;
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
            "{}: {} ticks in {:.3} s",
            super::run_header(&cfg),
            fin.ticks,
            elapsed.as_secs_f64()
        );
        if let Some(h) = hot_swap(&cfg, fin.ticks) {
            say!("{h}");
        }
        say!("{}", metrics::table(&fin.metrics, Task::of(&cfg.reference)));
        let mcap = if cfg.record.mcap {
            format!(", {}/flight.mcap", out.display())
        } else {
            String::new()
        };
        say!(
            "wrote {}/trajectory.csv{mcap} and {}/metrics.json",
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

/// The flight's hot swap, if it has one: in one process every tick gets
/// its command, so none is missed.
fn hot_swap(cfg: &FlightConfig, ticks_flown: u64) -> Option<HotSwap> {
    let sw = cfg.swap.as_ref()?;
    let (from, to) = (cfg.controller_label(), sw.to_label());
    Some(HotSwap::new(
        sw.tick(cfg.dt_s),
        sw.at_s,
        from,
        to,
        ticks_flown,
    ))
}
