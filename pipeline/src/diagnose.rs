//! Naming the stage to blame when a tick fails.

use std::time::{Duration, Instant};

use quad_wire::wire::{error_code, who, Header, MeasurementMsg};

use super::children::{describe, Children};
use super::error::PipelineError;
use super::ports::Ports;

/// Which stage is to blame when tick `k`'s command did not arrive in time.
pub(super) fn diagnose_timeout(
    ports: &Ports,
    children: &mut Children,
    k: u64,
    waited: Duration,
) -> PipelineError {
    // A killed process needs a moment to be reaped.
    let until = Instant::now() + Duration::from_millis(20);
    loop {
        if let Some((name, st)) = children.exited() {
            return PipelineError::Died {
                stage: name,
                tick: k,
                status: describe(&st),
            };
        }
        if Instant::now() >= until {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    // All alive: the first stage whose output for tick k is missing is hung.
    let newest = |tick: Option<u64>| tick.is_some_and(|t| t >= k);
    let mut last_meas = None;
    while let Ok(Some(m)) = ports.meas.try_recv() {
        last_meas = Some(m.header.tick);
    }
    let mut last_est = None;
    while let Ok(Some(e)) = ports.est.try_recv() {
        last_est = Some(e.header.tick);
    }
    let stage = if !newest(last_meas) {
        "plant"
    } else if !newest(last_est) {
        "estimator"
    } else {
        "controller"
    };
    PipelineError::Hung {
        stage,
        tick: k,
        waited_ms: waited.as_millis(),
    }
}

/// Turn a command flagged ERROR (or an early STOP) into an error naming its origin.
pub(super) fn chain_error(h: &Header, meas: Option<&MeasurementMsg>, k: u64) -> PipelineError {
    if h.is_stop() {
        return PipelineError::UnexpectedStop { tick: k };
    }
    let stage = who::name(h.origin);
    match h.error_code() {
        error_code::DIVERGED => PipelineError::Diverged {
            stage,
            tick: k,
            ended: meas.map(|m| (m.header.sim_time_s, m.header.tick)),
        },
        error_code::MALFORMED => PipelineError::Malformed {
            stage,
            tick: k,
            refused_by_stage: true,
            what: String::new(),
        },
        _ => PipelineError::StageFailed { stage, tick: k },
    }
}
