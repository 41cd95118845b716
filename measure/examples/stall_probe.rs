//! Run the stall probe alone: `cargo run --release -p quad-measure --example
//! stall_probe -- [SECONDS] [CORES] [THRESHOLD_US]` (defaults 20, every
//! online core, 10). Prints each core's gaps and how many of one core's
//! gaps over 50 us overlap a gap over the threshold on another core (how
//! well a probe on an idle core stands for the pipeline's core).

use std::time::Duration;

use quad_measure::probe::StallProbe;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let secs: f64 = args
        .first()
        .map_or(Ok(20.0), |s| s.parse())
        .map_err(|e| format!("SECONDS: {e}"))?;
    // SAFETY: sysconf has no preconditions.
    let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }.max(1) as usize;
    let cores: Vec<usize> = match args.get(1) {
        Some(s) => s
            .split(',')
            .map(|c| c.parse().map_err(|e| format!("CORES: {e}")))
            .collect::<Result<_, _>>()?,
        None => (0..online).collect(),
    };
    let threshold_us: u64 = args
        .get(2)
        .map_or(Ok(10), |s| s.parse())
        .map_err(|e| format!("THRESHOLD_US: {e}"))?;
    let probe = StallProbe::start(&cores, threshold_us * 1000).map_err(|e| e.to_string())?;
    std::thread::sleep(Duration::from_secs_f64(secs));
    let st = probe.stop();
    for l in st.summary_lines() {
        println!("{l}");
    }
    for a in &st.cores {
        let stalled: u64 = a.gaps.iter().map(|g| g.len_ns).sum();
        println!(
            "core {}: stalled {:.1} % of the time",
            a.core,
            100.0 * stalled as f64 / a.probed_ns.max(1) as f64
        );
        for b in &st.cores {
            if a.core == b.core {
                continue;
            }
            let big: Vec<_> = a.gaps.iter().filter(|g| g.len_ns > 50_000).collect();
            let shared = big
                .iter()
                .filter(|g| b.gaps.iter().any(|h| h.overlaps(g.start_ns, g.end_ns())))
                .count();
            // The same gaps shifted by 1.37 ms: how many overlap by chance.
            let chance = big
                .iter()
                .filter(|g| {
                    b.gaps
                        .iter()
                        .any(|h| h.overlaps(g.start_ns + 1_370_000, g.end_ns() + 1_370_000))
                })
                .count();
            println!(
                "core {} gaps > 50 us overlapped by a gap on core {}: {} of {} (shifted by 1.37 ms, by chance: {})",
                a.core,
                b.core,
                shared,
                big.len(),
                chance
            );
        }
    }
    Ok(())
}
