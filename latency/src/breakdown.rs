//! Where a tick's time goes: the chain's hops, the stages'
//! computes and their own overheads, and (lockstep) the orchestrator's work
//! between two ticks, as medians. Per tick, the hops, computes and overheads
//! add up exactly to the end-to-end time (each stage's `publish_ns -
//! recv_ns` is its compute plus its overhead); the sum of the medians is
//! close to the median of the sums, not equal.

use serde::Serialize;

use super::{Metric, Recorder};

/// One part of a tick and its median \[us\].
#[derive(Debug, Clone, Serialize)]
pub struct Part {
    /// The part, as [`Metric::name`] names it.
    pub name: &'static str,
    /// Its median over the run \[us\].
    pub p50_us: f64,
}

/// The parts of a tick, in chain order, then the orchestrator's work
/// between ticks (lockstep only), with the end-to-end median.
#[derive(Debug, Clone, Serialize)]
pub struct Breakdown {
    /// Hops, computes and overheads in chain order.
    pub chain: Vec<Part>,
    /// Sum of the chain parts' medians \[us\].
    pub chain_sum_p50_us: f64,
    /// Median of the end-to-end time \[us\].
    pub end_to_end_p50_us: f64,
    /// Lockstep: median of the orchestrator's time from a command to the next tick \[us\].
    pub between_ticks_p50_us: Option<f64>,
}

/// The chain's parts, in order: the first ten of [`Metric::ALL`], which lists
/// them in the order a tick runs through them.
const CHAIN: [Metric; 10] = Metric::CHAIN;

impl Recorder {
    /// The breakdown of this run's ticks; `None` before the first tick.
    pub fn breakdown(&self) -> Option<Breakdown> {
        let p50 = |m: Metric| {
            let h = self.histogram(m);
            (!h.is_empty()).then(|| h.value_at_quantile(0.5) as f64 / 1000.0)
        };
        let end_to_end_p50_us = p50(Metric::EndToEnd)?;
        let chain: Vec<Part> = CHAIN
            .iter()
            .map(|m| Part {
                name: m.name(),
                p50_us: p50(*m).unwrap_or(0.0),
            })
            .collect();
        Some(Breakdown {
            chain_sum_p50_us: chain.iter().map(|p| p.p50_us).sum(),
            chain,
            end_to_end_p50_us,
            between_ticks_p50_us: p50(Metric::OrchestratorBetweenTicks),
        })
    }
}

impl Breakdown {
    /// Sum of the four hops' medians \[us\].
    pub fn hops_us(&self) -> f64 {
        self.sum(|n| n.starts_with("hop."))
    }
    /// Sum of the three computes' medians \[us\].
    pub fn computes_us(&self) -> f64 {
        self.sum(|n| n.starts_with("compute."))
    }
    /// Sum of the three stage overheads' medians \[us\].
    pub fn overheads_us(&self) -> f64 {
        self.sum(|n| n.starts_with("overhead."))
    }
    fn sum(&self, f: impl Fn(&str) -> bool) -> f64 {
        self.chain
            .iter()
            .filter(|p| f(p.name))
            .map(|p| p.p50_us)
            .sum()
    }

    /// The breakdown as a markdown section.
    pub fn markdown(&self) -> String {
        let mut s =
            String::from("\n### Where a tick goes (medians)\n\n| part | p50 [us] |\n|---|---:|\n");
        for p in &self.chain {
            s.push_str(&format!("| {} | {:.2} |\n", p.name, p.p50_us));
        }
        s.push_str(&format!(
            "| **sum of the chain's medians** (hops {:.2} + computes {:.2} + overheads {:.2}) | **{:.2}** |\n| tick.end_to_end | {:.2} |\n",
            self.hops_us(),
            self.computes_us(),
            self.overheads_us(),
            self.chain_sum_p50_us,
            self.end_to_end_p50_us
        ));
        if let Some(b) = self.between_ticks_p50_us {
            s.push_str(&format!(
                "| orchestrator.between_ticks (command to next tick) | {b:.2} |\n"
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_chain_adds_up_and_lockstep_has_the_orchestrators_share() {
        let mut r = Recorder::new(0);
        for (i, m) in CHAIN.iter().enumerate() {
            r.record(*m, 1000 * (i as u64 + 1));
        }
        r.record(Metric::EndToEnd, 55_000);
        r.record(Metric::OrchestratorBetweenTicks, 2_000);
        let b = r.breakdown().expect("a tick was recorded");
        assert_eq!(b.chain.len(), 10);
        assert!(
            (b.chain_sum_p50_us - 55.0).abs() < 0.1,
            "{}",
            b.chain_sum_p50_us
        );
        assert!((b.hops_us() - (1.0 + 4.0 + 7.0 + 10.0)).abs() < 0.05);
        assert!((b.computes_us() - (2.0 + 5.0 + 8.0)).abs() < 0.05);
        assert!((b.overheads_us() - (3.0 + 6.0 + 9.0)).abs() < 0.05);
        assert_eq!(b.between_ticks_p50_us.map(|v| v.round()), Some(2.0));
        assert!(Recorder::new(0).breakdown().is_none());
    }
}
