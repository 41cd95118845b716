//! Whether a real-time run held real time: more than
//! `max_miss_rate` of its ticks missing their deadline is a result, stated
//! in one line that names the breakdown of the misses and their main cause.

use serde::Serialize;

use crate::cause::CauseCounts;
use crate::{Metric, TickLatencies};

/// The verdict of a real-time run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    /// Ticks flown.
    pub ticks: u64,
    /// Ticks that missed their deadline.
    pub deadline_misses: u64,
    /// `deadline_misses / ticks` (0 without ticks).
    pub miss_rate: f64,
    /// The largest miss rate that still holds real time (`pipeline.max_miss_rate`).
    pub max_miss_rate: f64,
    /// Whether `miss_rate` stayed within `max_miss_rate`.
    pub held: bool,
    /// When not held: `real time not held: ...`.
    pub line: Option<String>,
}

/// `ns` in the unit that reads best: `850 ns`, `12.3 us`, `5.30 ms`.
pub fn human_ns(ns: u64) -> String {
    match ns {
        0..1_000 => format!("{ns} ns"),
        1_000..1_000_000 => format!("{:.1} us", ns as f64 / 1e3),
        1_000_000..1_000_000_000 => format!("{:.2} ms", ns as f64 / 1e6),
        _ => format!("{:.2} s", ns as f64 / 1e9),
    }
}

/// Judge a run of `ticks` with `misses` deadline misses, whose misses have
/// the causes `causes`; `medians` and `period_ns` explain a stage overrun.
pub fn verdict(
    ticks: u64,
    misses: u64,
    max_miss_rate: f64,
    causes: &CauseCounts,
    medians: &TickLatencies,
    period_ns: u64,
) -> Verdict {
    let miss_rate = if ticks == 0 {
        0.0
    } else {
        misses as f64 / ticks as f64
    };
    let held = miss_rate <= max_miss_rate;
    let line = (!held).then(|| {
        let main = match causes.main() {
            Some((name, n)) => format!("{name} {n}: {}", explain(&name, medians, period_ns)),
            None => "no cause kept".to_string(),
        };
        let rest: Vec<String> = causes
            .stage_overrun
            .iter()
            .map(|(m, n)| format!("stage_overrun {m} {n}"))
            .chain([
                format!("machine {}", causes.machine),
                format!("pipeline_core {}", causes.pipeline_core),
                format!("unexplained {}", causes.unexplained),
            ])
            .filter(|s| !main.starts_with(&format!("{s}:")))
            .collect();
        format!(
            "real time not held: {misses} of {ticks} deadlines missed, {:.1} % > {:.1} % allowed ({main}; {})",
            miss_rate * 100.0,
            max_miss_rate * 100.0,
            rest.join(", ")
        )
    });
    Verdict {
        ticks,
        deadline_misses: misses,
        miss_rate,
        max_miss_rate,
        held,
        line,
    }
}

/// Why the main cause `name` (as [`CauseCounts::main`] names it) makes ticks late.
fn explain(name: &str, medians: &TickLatencies, period_ns: u64) -> String {
    let period = human_ns(period_ns);
    if let Some(part) = name.strip_prefix("stage_overrun ") {
        let p50 = Metric::ALL
            .iter()
            .find(|m| m.name() == part)
            .and_then(|m| medians.get(*m));
        return match p50 {
            Some(v) if v > period_ns => format!("{part} p50 {} > period {period}", human_ns(v)),
            Some(v) => format!(
                "{part} p50 {}, its spikes overrun the period {period}",
                human_ns(v)
            ),
            None => format!("period {period}"),
        };
    }
    match name {
        "machine" => "stalls seen by the probe as long as the lateness".into(),
        "pipeline_core" => "gaps of the orchestrator's own core as long as the lateness".into(),
        _ => "no one part and no stall as long as the lateness".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_within_the_miss_rate_holds_and_says_nothing() {
        let c = CauseCounts {
            machine: 10,
            ..Default::default()
        };
        let v = verdict(1000, 10, 0.01, &c, &TickLatencies::default(), 1_000_000);
        assert!(v.held);
        assert_eq!(v.line, None);
        let v = verdict(1000, 11, 0.01, &c, &TickLatencies::default(), 1_000_000);
        assert!(!v.held);
        assert!(v.line.expect("line").contains("(machine 10: stalls"));
    }

    #[test]
    fn the_line_names_the_main_cause_and_the_breakdown() {
        let mut c = CauseCounts {
            unexplained: 3,
            ..Default::default()
        };
        c.stage_overrun.insert("compute.controller", 1990);
        c.stage_overrun.insert("hop.plant_to_estimator", 7);
        let mut m = TickLatencies::default();
        m.set(Metric::ComputeController, 5_300_000);
        let v = verdict(2000, 2000, 0.01, &c, &m, 1_000_000);
        assert_eq!(
            v.line.as_deref(),
            Some("real time not held: 2000 of 2000 deadlines missed, 100.0 % > 1.0 % allowed (stage_overrun compute.controller 1990: compute.controller p50 5.30 ms > period 1.00 ms; stage_overrun hop.plant_to_estimator 7, machine 0, pipeline_core 0, unexplained 3)")
        );
        assert_eq!(v.miss_rate, 1.0);
    }

    #[test]
    fn durations_read_in_their_unit() {
        assert_eq!(human_ns(850), "850 ns");
        assert_eq!(human_ns(12_340), "12.3 us");
        assert_eq!(human_ns(5_300_000), "5.30 ms");
        assert_eq!(human_ns(9_400_000_000), "9.40 s");
    }
}
