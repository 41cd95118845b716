//! The choice on synthetic figures (no measurement).

use super::*;

fn cand(placement: &str, wait: &str) -> Candidate {
    Candidate {
        placement: placement.parse().expect("placement"),
        wait: wait.parse().expect("wait"),
    }
}

fn fig(per_s: f64, p50_us: u64, p99_us: u64) -> Result<Figures, String> {
    Ok(Figures {
        per_s,
        p50_ns: p50_us * 1000,
        p90_ns: p50_us * 1000,
        p99_ns: p99_us * 1000,
        rounds: 1000,
    })
}

fn m(placement: &str, wait: &str, figures: Result<Figures, String>) -> Measured {
    Measured {
        candidate: cand(placement, wait),
        figures,
    }
}

/// Figures of a machine where alternate is the fastest in lockstep.
#[test]
fn lockstep_takes_the_highest_rate() {
    let ms = [
        m("one-core", "yield", fig(24_493.0, 38, 60)),
        m("alternate", "yield", fig(54_766.0, 17, 90)),
        m("orch-alone", "yield", fig(41_237.0, 20, 40)),
    ];
    assert_eq!(choose(Goal::Rate, &ms), Some(1));
    // The Intel VM's order: one-core first.
    let ms = [
        m("one-core", "yield", fig(59_400.0, 12, 30)),
        m("alternate", "yield", fig(40_000.0, 20, 40)),
    ];
    assert_eq!(choose(Goal::Rate, &ms), Some(0));
}

#[test]
fn a_rate_tie_goes_to_the_lower_tail_and_failures_are_skipped() {
    let ms = [
        m("one-core", "yield", fig(30_000.0, 30, 90)),
        m("alternate", "yield", Err("did not connect".into())),
        m("orch-alone", "yield", fig(30_000.0, 30, 50)),
    ];
    assert_eq!(choose(Goal::Rate, &ms), Some(2));
    let failed = [m("one-core", "yield", Err("x".into()))];
    assert_eq!(choose(Goal::Rate, &failed), None);
    assert_eq!(choose(Goal::Tail(CpuBudget::Busy), &[]), None);
}

#[test]
fn real_time_takes_the_lowest_tail_the_budget_allows() {
    let ms = [
        m("one-core", "block", fig(10_000.0, 60, 120)),
        m("one-core", "yield", fig(25_000.0, 38, 70)),
        m("alternate", "block", fig(17_000.0, 50, 100)),
        m("alternate", "yield", fig(55_000.0, 17, 150)),
    ];
    // Busy: any wait; the lowest p99 is one-core/yield (not the fastest rate).
    assert_eq!(choose(Goal::Tail(CpuBudget::Busy), &ms), Some(1));
    // Idle: only blocking shapes.
    assert_eq!(choose(Goal::Tail(CpuBudget::Idle), &ms), Some(2));
    // Idle but nothing blocks (the user asked for yield): among all.
    let polling = [
        m("one-core", "yield", fig(25_000.0, 38, 70)),
        m("alternate", "yield", fig(55_000.0, 17, 60)),
    ];
    assert_eq!(choose(Goal::Tail(CpuBudget::Idle), &polling), Some(1));
    // Tail tie: the lower median.
    let tie = [
        m("one-core", "block", fig(1.0, 50, 100)),
        m("alternate", "block", fig(1.0, 40, 100)),
    ];
    assert_eq!(choose(Goal::Tail(CpuBudget::Idle), &tie), Some(1));
}

/// Real-time candidates measured at the run's rate have some 40 rounds: their
/// p99 is one stall; the p90 decides.
#[test]
fn a_few_paced_rounds_are_judged_by_their_p90() {
    let few = |p50_us: u64, p90_us: u64, p99_us: u64| {
        Ok(Figures {
            per_s: 1e6 / p50_us as f64,
            p50_ns: p50_us * 1000,
            p90_ns: p90_us * 1000,
            p99_ns: p99_us * 1000,
            rounds: 40,
        })
    };
    let ms = [
        m("one-core", "block", few(42, 48, 50)),
        m("alternate", "block", few(22, 25, 95)),
    ];
    assert_eq!(choose(Goal::Tail(CpuBudget::Idle), &ms), Some(1));
    let many = |f: Result<Figures, String>| {
        f.map(|f| Figures {
            rounds: P99_ROUNDS,
            ..f
        })
    };
    let ms = [
        m("one-core", "block", many(few(42, 48, 50))),
        m("alternate", "block", many(few(22, 25, 95))),
    ];
    assert_eq!(
        choose(Goal::Tail(CpuBudget::Idle), &ms),
        Some(0),
        "enough rounds: the p99"
    );
}

#[test]
fn candidates_follow_the_cores_and_the_budget() {
    let yield_all = Wait::all(WaitStrategy::Yield);
    let block_all = Wait::all(WaitStrategy::Block);
    let one = candidates(Goal::Rate, 1, yield_all);
    assert_eq!(
        one,
        vec![cand("one-core", "yield"), cand("one-core", "block")]
    );
    let two = candidates(Goal::Rate, 2, yield_all);
    assert_eq!(
        two,
        vec![
            cand("one-core", "yield"),
            cand("one-core", "block"),
            cand("alternate", "yield"),
            cand("alternate", "block"),
            cand("orch-alone", "yield"),
            cand("orch-alone", "block"),
            cand("orch-alone", "spin,block,block,block")
        ]
    );
    // A wait the user chose is kept: no spin-and-block candidate.
    assert_eq!(candidates(Goal::Rate, 2, block_all).len(), 3);
    assert_eq!(
        candidates(Goal::Tail(CpuBudget::Idle), 8, block_all).len(),
        3
    );
    let busy = candidates(Goal::Tail(CpuBudget::Busy), 2, block_all);
    assert_eq!(busy.len(), 6);
    assert!(busy.contains(&cand("alternate", "yield")));
    assert!(busy.contains(&cand("alternate", "block")));
}

#[test]
fn the_cache_covers_the_candidates_or_is_not_used() {
    let shapes: Vec<cache::CachedShape> = [
        ("one-core", "yield", "futex", 24_000.0),
        ("alternate", "yield", "futex", 54_000.0),
        ("orch-alone", "yield", "socket", 41_000.0),
    ]
    .iter()
    .map(|(p, w, e, per_s)| cache::CachedShape {
        placement: p.to_string(),
        wait: w.to_string(),
        event: e.to_string(),
        figures: cache::CachedFigures {
            per_s: *per_s,
            p50_ns: 20_000,
            p99_ns: 40_000,
            rounds: 20_000,
        },
    })
    .collect();
    let cands = [cand("one-core", "yield"), cand("alternate", "yield")];
    let got = cache::covered(&shapes, &cands, WakeEvent::Futex).expect("covered");
    assert_eq!(choose(Goal::Rate, &got), Some(1));
    assert!(cache::covered(&shapes, &cands, WakeEvent::Socket).is_none());
    let with_orch = [cand("one-core", "yield"), cand("orch-alone", "yield")];
    assert!(cache::covered(&shapes, &with_orch, WakeEvent::Futex).is_none());
}
