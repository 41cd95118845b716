use super::*;

/// `k` intervals of `per` values around `center_ns` (a spread of +-20 %),
/// one interval in five a burst (1.5 times as long).
fn run(k: usize, per: u64, center_ns: u64, seed: u64) -> Intervals {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let hs = (0..k)
        .map(|_| {
            let mut h = Histogram::new_with_bounds(1, 60_000_000_000, 2).expect("bounds");
            let burst = rng.random_bool(0.2); // one interval in five is noisy
            for _ in 0..per {
                let f: f64 = rng.random_range(0.8..1.2) * if burst { 1.5 } else { 1.0 };
                h.record((center_ns as f64 * f) as u64).expect("in range");
            }
            h
        })
        .collect();
    let mut by_tag = BTreeMap::new();
    by_tag.insert("tick.end_to_end".to_string(), hs);
    Intervals { by_tag }
}

/// Two repeats of the same distribution (seeds `seed`, `seed + 100`).
fn two(k: usize, per: u64, center_ns: u64, seed: u64) -> [Intervals; 2] {
    [
        run(k, per, center_ns, seed),
        run(k, per, center_ns, seed + 100),
    ]
}

fn gated(mut rows: Vec<Compared>) -> Vec<Compared> {
    gate(&mut rows, &["tick.end_to_end".to_string()]);
    rows
}

#[test]
fn the_same_distribution_reads_same_and_a_slower_one_slower() {
    let o = Options::default();
    let (a, b) = (two(20, 500, 25_000, 1), two(20, 500, 25_000, 2));
    let r = &gated(compare(&a, &b, &o))[0];
    assert_eq!(r.verdict, Verdict::Same, "{r:?}");
    let (lo, hi) = r.p50_ratio_95.expect("an interval");
    assert!(lo < 1.0 && hi > 1.0, "{lo} {hi}");
    // 50 us more on 25 us: three times as long.
    let slow = two(20, 500, 75_000, 3);
    let r = &gated(compare(&a, &slow, &o))[0];
    assert_eq!(r.verdict, Verdict::Slower, "{r:?}");
    assert!((r.ratio_p50 - 3.0).abs() < 0.2, "{r:?}");
    assert_eq!(regressions(std::slice::from_ref(r), 0.5).len(), 1);
    assert!(
        regressions(std::slice::from_ref(r), 3.0).is_empty(),
        "within the threshold"
    );
    let r = &compare(&slow, &a, &o)[0];
    assert_eq!(r.verdict, Verdict::Faster, "{r:?}");
    assert!(
        regressions(&compare(&a, &slow, &o), 0.5).is_empty(),
        "not gated: a diagnostic"
    );
}

#[test]
fn one_run_a_side_is_unknown_however_far_apart() {
    let o = Options::default();
    let r = &gated(compare(
        &[run(20, 500, 25_000, 1)],
        &[run(20, 500, 75_000, 2)],
        &o,
    ))[0];
    assert_eq!(r.verdict, Verdict::Unknown, "{r:?}");
    assert!(
        r.reason
            .as_deref()
            .is_some_and(|w| w.contains("one run a side")),
        "{r:?}"
    );
    assert!(r.p50_ratio_95.is_some(), "the interval is still printed");
    assert!(
        regressions(std::slice::from_ref(r), 0.2).is_empty(),
        "unknown never fails"
    );
    assert!(markdown(std::slice::from_ref(r), &o).contains("unknown: 1 and 1 runs"));
}

#[test]
fn a_quantized_bimodal_input_has_no_zero_width_interval() {
    // Every value on one of two HdrHistogram buckets, in every interval:
    // resampling intervals alone gives the same median every time.
    let side = |seed: u64| -> Vec<Intervals> {
        (0..2)
            .map(|r| {
                let hs = (0..10)
                    .map(|i| {
                        let mut h =
                            Histogram::new_with_bounds(1, 60_000_000_000, 2).expect("bounds");
                        let lo = 600 + (i + r + seed as usize) % 2;
                        h.record_n(16_000, lo as u64).expect("in range");
                        h.record_n(21_000, 1000 - lo as u64).expect("in range");
                        h
                    })
                    .collect();
                Intervals {
                    by_tag: BTreeMap::from([("tick.end_to_end".to_string(), hs)]),
                }
            })
            .collect()
    };
    let r = &compare(&side(0), &side(1), &Options::default())[0];
    let (lo, hi) = r.p50_ratio_95.expect("an interval");
    assert!(hi > lo, "zero width: {lo} {hi}");
    let r16 = resolution(&side(0)[0].by_tag["tick.end_to_end"][0], 16_000);
    assert!(
        hi / lo >= (1.0 + r16).powi(2) * 0.999,
        "{lo} {hi}: narrower than the buckets"
    );
}

#[test]
fn a_tail_needs_its_samples() {
    assert_eq!(min_samples(0.5), 20);
    assert_eq!(min_samples(0.99), 1000);
    assert_eq!(min_samples(0.999), 10_000);
    let o = Options::default();
    // 2 x 20 x 50 = 2 000 values a side: p99 yes, p99.9 no.
    let r = &compare(&two(20, 50, 25_000, 1), &two(20, 50, 25_000, 2), &o)[0];
    assert!(r.ratio_p99.is_some());
    assert_eq!(r.ratio_p999, None);
    assert!(markdown(std::slice::from_ref(r), &o).contains("too few samples"));
}

#[test]
fn a_difference_within_the_tolerance_is_same() {
    let o = Options::default();
    let a = two(30, 2000, 25_000, 4);
    let b = two(30, 2000, 26_000, 5); // 4 % slower
    let r = &compare(&a, &b, &o)[0];
    assert_eq!(r.verdict, Verdict::Same, "{r:?}");
    // With no tolerance a 10 % shift is seen through the bursts.
    let strict = Options {
        tolerance: 0.0,
        ..o
    };
    let r = &compare(&a, &two(30, 2000, 27_500, 6), &strict)[0];
    assert_eq!(r.verdict, Verdict::Slower, "{r:?}");
}

#[test]
fn repeats_bring_the_noise_between_runs_into_the_interval() {
    let o = Options::default();
    // Runs of one build that settle 40 % apart (seen with one-core hops).
    let (a1, a2) = (run(20, 500, 25_000, 1), run(20, 500, 35_000, 2));
    let (b1, b2) = (run(20, 500, 35_000, 3), run(20, 500, 25_000, 4));
    // Two repeats a side: the interval knows the spread.
    let r = &compare(&[a1.clone(), a2.clone()], &[b1, b2], &o)[0];
    assert_eq!(r.verdict, Verdict::Same, "{r:?}");
    assert_eq!(r.base.repeats, 2);
    let slow = [run(20, 500, 80_000, 5), run(20, 500, 90_000, 6)];
    let r = &compare(&[a1, a2], &slow, &o)[0];
    assert_eq!(r.verdict, Verdict::Slower, "{r:?}");
}

#[test]
fn too_few_intervals_are_unknown_not_same() {
    let o = Options::default();
    let r = &gated(compare(
        &two(3, 500, 25_000, 1),
        &two(20, 500, 75_000, 2),
        &o,
    ))[0];
    assert_eq!(r.verdict, Verdict::Unknown);
    assert!(regressions(std::slice::from_ref(r), 0.0).is_empty());
    assert!(markdown(std::slice::from_ref(r), &o).contains("3 and 20 intervals"));
}

#[test]
fn the_interval_is_reproducible_and_the_median_weighted() {
    let o = Options::default();
    let (a, b) = (two(10, 100, 10_000, 7), two(10, 100, 20_000, 8));
    assert_eq!(compare(&a, &b, &o), compare(&a, &b, &o));
    assert_eq!(weighted_median(&[1, 2, 3], &[1, 1, 5]), 3);
    assert_eq!(weighted_median(&[1, 2, 3], &[5, 1, 1]), 1);
    assert_eq!(weighted_median(&[1, 2, 3], &[1, 1, 0]), 1);
}
