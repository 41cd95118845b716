//! The latency report of a pipeline run: `latency.json`, `latency.md`, and
//! (through `quad_latency::hlog`) `latency.hlog`.

use std::path::Path;

use serde_json::json;

use crate::outcome::{Outcome, PROCESSES};
use quad_flight::config::FlightConfig;
use quad_latency::cause::{self, LateCauses, Rules};
use quad_latency::realtime::{self, Verdict};
use quad_latency::{cpu_description, markdown_table, HotSwap, Metric, Summary};

/// Write the latency report of a pipeline run (`latency.json`,
/// `latency.md`, `latency.hlog`); returns the markdown.
pub fn write_latency(
    out: &Path,
    cfg: &FlightConfig,
    o: &Outcome,
    started: std::time::SystemTime,
) -> std::io::Result<String> {
    let summaries = o.latency.summaries();
    let doc = json_report(cfg, o, &summaries)?;
    std::fs::write(
        out.join("latency.json"),
        serde_json::to_string_pretty(&doc).map_err(std::io::Error::other)?,
    )?;
    let md = markdown_report(cfg, o, &summaries);
    std::fs::write(out.join("latency.md"), &md)?;
    o.latency.write_hlog(&out.join("latency.hlog"), started)?;
    Ok(md)
}

fn mode_name(cfg: &FlightConfig) -> &'static str {
    if cfg.pipeline.rate_hz.is_some() {
        "realtime"
    } else {
        "lockstep"
    }
}

fn ticks_per_s(o: &Outcome) -> f64 {
    if o.loop_s > 0.0 {
        o.rows.len() as f64 / o.loop_s
    } else {
        0.0
    }
}

/// The document of `latency.json`.
fn json_report(
    cfg: &FlightConfig,
    o: &Outcome,
    summaries: &[(Metric, Summary)],
) -> std::io::Result<serde_json::Value> {
    let p = &cfg.pipeline;
    let judged = judge(cfg, o);
    let mut hist = serde_json::Map::new();
    for (m, s) in summaries {
        hist.insert(
            m.name().to_string(),
            serde_json::to_value(s).map_err(std::io::Error::other)?,
        );
    }
    let placement: serde_json::Map<String, serde_json::Value> = PROCESSES
        .iter()
        .zip(o.settled.placement.cores.iter())
        .map(|(n, c)| (n.to_string(), json!(c)))
        .collect();
    let mut doc = json!({
        "run_id": format!("{:016x}", o.run_id),
        "mode": mode_name(cfg),
        "rate_hz": p.rate_hz,
        "complete": o.error.is_none(),
        "error": o.error.as_ref().map(|e| e.to_string()),
        "error_noticed_monotonic_ns": o.error_noticed_ns,
        "ticks_planned": cfg.ticks(),
        "ticks_completed": o.rows.len(),
        // Pushes of the tick thread that found the recorder's queue full and
        // waited for it (quad_record::sink): the record's cost to the flight.
        "record_waits": o.rows.record_waits(),
        "loop_wall_s": o.loop_s,
        "ticks_per_s": ticks_per_s(o),
        "lost_samples": o.latency.lost_samples,
        "duplicate_samples": o.latency.duplicate_samples,
        "out_of_order_samples": o.latency.out_of_order_samples,
        "deadline_misses": o.latency.deadline_misses,
        "late_start_threshold_us": p.late_start_us,
        "late_ticks_by_cause": judged.causes,
        "late_ticks_first": judged.listed,
        "late_ticks_not_attributed": o.latency.late_not_kept,
        "pipeline_core_stalls": (o.core_gaps.threshold_ns > 0).then(|| o.core_gaps.to_json()),
        "max_miss_rate": p.max_miss_rate,
        "realtime": judged.verdict,
        "floor": floor_json(o),
        "machine_stalls": o.stalls.as_ref().map(|s| s.to_json(o.latency.run_start_ns())),
        "tick_breakdown": o.latency.breakdown(),
        "placement": placement,
        "placement_name": o.settled.placement.to_string(),
        "wait_strategy": o.settled.wait.to_string(),
        "rt_clock": p.rt_clock.to_string(),
        "rt_priority_requested": p.rt_priority,
        "mlock_requested": p.mlock(),
        "rt_privileges": o.rt,
        "cpu": cpu_description(),
        "controller": cfg.controller_label(),
        "observer": cfg.observer_kind(),
        "histograms": hist,
        "restarts": o.restarts,
        "memory": o.memory,
        "swap": cfg.swap,
    });
    // The shape as configured and as settled (beside the rest:
    // one json! of them all exceeds the macro's recursion limit).
    let extra = [
        ("placement_setting", json!(p.placement.to_string())),
        ("event", json!(o.settled.event.to_string())),
        ("event_reason", json!(o.settled.event_reason)),
        ("placement_auto", value(&o.settled.auto)?),
        ("ahead", value(&o.settled.ahead)?),
        ("hot_swap", value(&hot_swap(cfg, o))?),
    ];
    if let Some(map) = doc.as_object_mut() {
        map.extend(extra.into_iter().map(|(k, v)| (k.to_string(), v)));
    }
    Ok(doc)
}

/// `v` as JSON, an I/O error if it cannot be.
fn value<T: serde::Serialize>(v: &T) -> std::io::Result<serde_json::Value> {
    serde_json::to_value(v).map_err(std::io::Error::other)
}

/// The real-time clock and privileges of a run, for `latency.md` (empty
/// for a lockstep run without privileges asked for).
fn rt_lines(cfg: &FlightConfig, o: &Outcome) -> String {
    let p = &cfg.pipeline;
    let mut s = String::new();
    if p.rate_hz.is_some() {
        s.push_str(&format!("- real-time clock: {}\n", p.rt_clock));
    }
    if let Some(a) = &o.settled.ahead {
        s.push_str(&format!(
            "- `ahead` waits: awake {} us before each sample is due (period {} us; {}; timer overshoot p50 {:.1} us, p90 {:.1} us)\n",
            a.lead_us, a.period_us, a.source, a.wake_p50_us, a.wake_p90_us
        ));
    }
    if !o.rt.is_empty() {
        let got: Vec<String> =
            o.rt.iter()
                .map(|r| {
                    format!(
                        "{} {} {} ({} kB locked)",
                        r.process, r.state.policy, r.state.priority, r.state.locked_kb
                    )
                })
                .collect();
        s.push_str(&format!("- real-time privileges: {}\n", got.join(", ")));
    }
    if !s.is_empty() {
        s.push('\n');
    }
    s
}

/// The placement as `latency.md` states it: the cores, and how `auto` chose them.
fn placement_line(s: &quad_measure::shape::Settled) -> String {
    match &s.auto {
        None => s.placement.to_string(),
        Some(a) => format!(
            "{} (auto, {}; {}, {:.0} ms{})",
            s.placement,
            a.goal,
            a.source,
            a.took_ms,
            if a.chosen.is_none() {
                "; nothing could be measured: the fallback"
            } else {
                ""
            }
        ),
    }
}

/// `auto`'s candidates and their figures (empty for a fixed placement).
fn auto_table(s: &quad_measure::shape::Settled) -> String {
    let Some(a) = &s.auto else {
        return String::new();
    };
    let mut t = String::from("The candidates of `placement = \"auto\"` (a round = the chain's four hops without compute, back to back in lockstep, at the run's deadlines in real time; from the cache: bench ticks):\n\n| placement | wait | rounds/s | round p50 | round p90 | round p99 | rounds | |\n|---|---|---:|---:|---:|---:|---:|---|\n");
    for (i, m) in a.candidates.iter().enumerate() {
        let mark = if a.chosen == Some(i) { "chosen" } else { "" };
        let c = &m.candidate;
        match &m.figures {
            Ok(f) => t.push_str(&format!(
                "| {} | {} | {:.0} | {:.2} | {:.2} | {:.2} | {} | {mark} |\n",
                c.placement,
                c.wait,
                f.per_s,
                f.p50_ns as f64 / 1e3,
                f.p90_ns as f64 / 1e3,
                f.p99_ns as f64 / 1e3,
                f.rounds
            )),
            Err(e) => t.push_str(&format!(
                "| {} | {} | - | - | - | - | - | not measured: {e} |\n",
                c.placement, c.wait
            )),
        }
    }
    t.push('\n');
    t
}

/// The text of `latency.md`.
fn markdown_report(cfg: &FlightConfig, o: &Outcome, summaries: &[(Metric, Summary)]) -> String {
    let p = &cfg.pipeline;
    let mut md = String::new();
    md.push_str(&format!(
        "## Latency report ({}{}){}\n\n",
        mode_name(cfg),
        p.rate_hz.map(|r| format!(" at {r} Hz")).unwrap_or_default(),
        if o.error.is_none() {
            ""
        } else {
            " — INCOMPLETE"
        }
    ));
    if let Some(e) = &o.error {
        md.push_str(&format!("Run stopped early: {e}\n\n"));
    }
    md.push_str(&format!(
        "- machine: {}\n- placement (orchestrator, plant, estimator, controller): {}\n- wait strategy: {}\n- wake-up event: {} ({})\n- ticks: {} of {} in {:.3} s ({:.0} ticks/s)\n- lost / duplicate / out-of-order samples: {} / {} / {}\n- deadline misses: {}\n- record waits (tick thread waited for the recorder's queue): {}\n",
        cpu_description(),
        placement_line(&o.settled),
        o.settled.wait,
        o.settled.event,
        o.settled.event_reason,
        o.rows.len(),
        cfg.ticks(),
        o.loop_s,
        ticks_per_s(o),
        o.latency.lost_samples,
        o.latency.duplicate_samples,
        o.latency.out_of_order_samples,
        o.latency.deadline_misses,
        o.rows.record_waits(),
    ));
    if let Some(h) = hot_swap(cfg, o) {
        md.push_str(&format!("- {h}\n"));
    }
    md.push_str("\nAll times in microseconds.\n\n");
    md.push_str(&rt_lines(cfg, o));
    md.push_str(&auto_table(&o.settled));
    md.push_str(&markdown_table(summaries));
    if let Some(b) = o.latency.breakdown() {
        md.push_str(&b.markdown());
    }
    if cfg.pipeline.rate_hz.is_some() || o.stalls.is_some() {
        md.push_str(&stalls_markdown(cfg, o));
    }
    if !o.restarts.is_empty() {
        md.push_str("\nRestarts:\n");
        for r in &o.restarts {
            md.push_str(&format!("- at tick {}: {}\n", r.tick, r.reason));
        }
    }
    if !o.memory.is_empty() {
        md.push_str(&format!(
            "\n| process | RSS after {} ticks [kB] | RSS at the end [kB] |\n|---|---:|---:|\n",
            // Sampled at this tick, or at the last one of a shorter flight.
            crate::MEMORY_SAMPLE_TICK.min(cfg.ticks())
        ));
        for m in &o.memory {
            md.push_str(&format!(
                "| {} | {} | {} |\n",
                m.process, m.rss_kb_start, m.rss_kb_end
            ));
        }
    }
    md
}

/// The run's hot swap, if it had one: its tick, controllers and the ticks
/// it missed (in real time, the deadline misses from the stand-by's start
/// to as long after the swap).
pub fn hot_swap(cfg: &FlightConfig, o: &Outcome) -> Option<HotSwap> {
    let sw = cfg.swap.as_ref()?;
    let (from, to) = (cfg.controller_label(), sw.to_label());
    let mut h = HotSwap::new(sw.tick(cfg.dt_s), sw.at_s, from, to, o.rows.len());
    if cfg.pipeline.rate_hz.is_some() {
        let window = crate::swap::lead_ticks(cfg.dt_s);
        h.count_misses(&o.latency.late, window, o.latency.late_not_kept > 0);
    }
    Some(h)
}

/// The causes of a run's late ticks and, in real time, whether it held real time.
pub struct Judgement {
    /// How many late ticks each cause explains.
    pub causes: LateCauses,
    /// The first late ticks with their lateness and cause (JSON).
    pub listed: serde_json::Value,
    /// Real time only.
    pub verdict: Option<Verdict>,
}

/// Find the cause of every late tick of `o` ([`quad_latency::cause::attribute`])
/// and judge whether a real-time run held real time (`pipeline.max_miss_rate`).
pub fn judge(cfg: &FlightConfig, o: &Outcome) -> Judgement {
    let p = &cfg.pipeline;
    let period_ns = p.rate_hz.map_or(0, |r| (1e9 / r).round() as u64);
    let medians = o.latency.medians();
    let rules = Rules {
        period_ns,
        start_allowance_ns: p.late_start_us * 1000,
        medians,
        slack_ns: p.stall_threshold_us * 1000,
    };
    let gaps = o.stalls.as_ref().map(|s| s.gap_lists()).unwrap_or_default();
    let causes = cause::attribute(&o.latency.late, &rules, &gaps, &o.core_gaps.gaps);
    let listed = cause::listed(&o.latency.late, &causes, period_ns);
    let causes = LateCauses::count(&o.latency.late, &causes);
    let verdict = p.rate_hz.map(|_| {
        realtime::verdict(
            o.rows.len(),
            o.latency.deadline_misses,
            p.max_miss_rate,
            &causes.deadline_misses,
            &medians,
            period_ns,
        )
    });
    Judgement {
        causes,
        listed,
        verdict,
    }
}

/// The machine-stall section of `latency.md`: the probe's figures and the attribution.
fn stalls_markdown(cfg: &FlightConfig, o: &Outcome) -> String {
    let mut md = String::from("\n### Machine stalls and who missed the deadlines\n\n");
    match &o.stalls {
        Some(s) => {
            md.push_str(&format!(
                "Stall probe (a pinned thread reading CLOCK_MONOTONIC on each probed core; gaps over {} us):\n\n",
                s.threshold_ns / 1000
            ));
            for l in s.summary_lines() {
                md.push_str(&format!("- {l}\n"));
            }
        }
        None => md.push_str(
            "No stall probe ran (no idle core, or `pipeline.stall_probe = \"off\"`): no late tick can be the machine's.\n",
        ),
    }
    md.push_str(&causes_markdown(cfg, &judge(cfg, o)));
    if o.latency.late_not_kept > 0 {
        md.push_str(&format!(
            "\n{} late ticks beyond the first {} were counted, not attributed.\n",
            o.latency.late_not_kept,
            o.latency.late.len()
        ));
    }
    md
}

/// The causes of the late ticks, for `latency.md`: one row per kind, the
/// stage overruns by part, and the verdict when real time was not held.
fn causes_markdown(cfg: &FlightConfig, j: &Judgement) -> String {
    let c = &j.causes;
    let mut md = String::from(
        "\nCauses of the late ticks (each tick one cause, explained by length: see docs/stall-probe.md):\n\n| late ticks | stage_overrun | machine | pipeline_core | unexplained |\n|---|---:|---:|---:|---:|\n"
    );
    for (what, n) in [
        (
            "deadline misses (chain not through within the period)".to_string(),
            &c.deadline_misses,
        ),
        (
            format!(
                "late starts (tick left > {} us after its deadline)",
                cfg.pipeline.late_start_us
            ),
            &c.late_starts,
        ),
    ] {
        md.push_str(&format!(
            "| {what} | {} | {} | {} | {} |\n",
            n.stage_overrun.values().sum::<u64>(),
            n.machine,
            n.pipeline_core,
            n.unexplained
        ));
    }
    if !c.all.stage_overrun.is_empty() {
        let parts: Vec<String> = c
            .all
            .stage_overrun
            .iter()
            .map(|(m, n)| format!("{m} {n}"))
            .collect();
        md.push_str(&format!(
            "\nStage overruns by part: {}.\n",
            parts.join(", ")
        ));
    }
    if let Some(line) = j.verdict.as_ref().and_then(|v| v.line.as_ref()) {
        md.push_str(&format!("\n**{line}**\n"));
    }
    md
}

/// The run's floor as relative budgets use it. A raw hop measured before
/// the first tick cannot honestly be slower than the run's own fastest hop:
/// when that measurement was disturbed (seen under load: a 1 ms floor beside
/// 10 us hops), the fastest hop's p50 bounds it, and `bounded_by_fastest_hop`
/// says so; `measured_raw_hop_p50_ns` keeps what was measured.
fn floor_json(o: &Outcome) -> serde_json::Value {
    let Some(f) = &o.floor else {
        return serde_json::Value::Null;
    };
    let fastest_hop_ns = Metric::HOPS
        .iter()
        .map(|m| o.latency.histogram(*m))
        .filter(|h| !h.is_empty())
        .map(|h| h.value_at_quantile(0.5))
        .min();
    let p50 = fastest_hop_ns.map_or(f.raw_hop_p50_ns, |h| f.raw_hop_p50_ns.min(h));
    let mut v = serde_json::to_value(f).unwrap_or(serde_json::Value::Null);
    v["measured_raw_hop_p50_ns"] = f.raw_hop_p50_ns.into();
    v["raw_hop_p50_ns"] = p50.into();
    v["bounded_by_fastest_hop"] = (p50 < f.raw_hop_p50_ns).into();
    v
}
