//! The bench's tables in markdown: the rows, the stall probe beside them,
//! where a tick goes, the controller's share.

use super::{BenchReport, BenchRow};

/// The bench's tables in markdown: the rows (the one `auto` chose marked
/// `*`), the default launch beside the best row, then the side tables.
pub fn table(report: &BenchReport) -> String {
    let mut all = report.rows.clone();
    all.extend(report.default_launch.as_ref().map(|d| d.row.clone()));
    let mut s = rows_table(&all);
    if let Some(d) = &report.default_launch {
        s.push_str(&default_lines(report, d));
    }
    if let Some(p) = &report.saved_to {
        s.push_str(&format!(
            "\nSaved for `placement = \"auto\"`: {}\n",
            p.display()
        ));
    }
    s.push_str(&side_tables(&all));
    s
}

/// The default launch beside the best row, and what `auto` chose from.
fn default_lines(report: &BenchReport, d: &super::DefaultLaunch) -> String {
    let mut s = String::new();
    if let (Some(i), Some(f)) = (d.best_row, d.of_best) {
        let b = &report.rows[i];
        s.push_str(&format!(
            "\nDefault launch: {:.0} ticks/s, {:.0} % of the best row ({} / {} / {}: {:.0} ticks/s).\n",
            d.row.ticks_per_s,
            f * 100.0,
            b.placement,
            b.wait,
            b.event,
            b.ticks_per_s
        ));
    }
    s.push_str(&format!(
        "The default launch flew {} / {} / {} (`*` above); event: {}.\n",
        d.settled.placement, d.settled.wait, d.settled.event, d.settled.event_reason
    ));
    if let Some(a) = &d.settled.auto {
        s.push_str(&format!(
            "auto ({}; {}, {:.0} ms):",
            a.goal, a.source, a.took_ms
        ));
        for (i, m) in a.candidates.iter().enumerate() {
            let chosen = if a.chosen == Some(i) { " (chosen)" } else { "" };
            match &m.figures {
                Ok(f) => s.push_str(&format!(
                    " {} / {}: {:.0} rounds/s, p50 {:.2} us, p99 {:.2} us{chosen};",
                    m.candidate.placement,
                    m.candidate.wait,
                    f.per_s,
                    f.p50_ns as f64 / 1e3,
                    f.p99_ns as f64 / 1e3
                )),
                Err(e) => s.push_str(&format!(
                    " {} / {}: not measured ({e});",
                    m.candidate.placement, m.candidate.wait
                )),
            }
        }
        s.push('\n');
    }
    s
}

/// The rows in markdown.
fn rows_table(rows: &[BenchRow]) -> String {
    let mut s = String::from(
        "| placement (o,p,e,c) | wait | event | ticks | ticks/s | tick p50 [us] | tick p99 [us] | hop p50 [us] | raw hop p50 [us] | hop/raw | CPU [cores] |\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {}{} | {} | {} | {}{} | {:.0} | {:.1} | {:.1} | {:.2} | {:.2} | {:.2} | {:.2} |\n",
            r.placement,
            if r.auto_choice { " *" } else { "" },
            r.wait,
            r.event,
            r.ticks,
            if r.failed.is_some() {
                " (failed)"
            } else if r.truncated {
                " (time budget)"
            } else {
                ""
            },
            r.ticks_per_s,
            r.tick_p50_us,
            r.tick_p99_us,
            r.hop_p50_us,
            r.raw_hop_p50_us,
            r.hop_over_raw,
            r.cpu_cores
        ));
    }
    s
}

/// The stall probe's figures and the tick breakdown beside the rows.
fn side_tables(rows: &[BenchRow]) -> String {
    let mut s = String::from(
        "\nMachine stalls during each row (probe on the cores the placement leaves idle; gaps over the threshold):\n\n| placement | wait | probed cores | stalls/s | > 100 us | max [us] |\n|---|---|---|---:|---:|---:|\n",
    );
    for r in rows {
        match &r.stalls {
            Some(x) => s.push_str(&format!(
                "| {} | {} | {} | {:.0} | {} | {:.0} |\n",
                r.placement, r.wait, x.cores, x.per_s, x.over_100us, x.max_us
            )),
            None => s.push_str(&format!(
                "| {} | {} | not probed (off, or no idle core) | - | - | - |\n",
                r.placement, r.wait
            )),
        }
    }
    s.push_str("\nWhere a tick goes (medians [us]; hops + computes + stage overheads = the chain; the orchestrator's share is from a command to the next tick; cycle = 1 / ticks per second):\n\n| placement | wait | 4 hops | 3 computes | 3 overheads | chain (sum) | end to end | orchestrator | cycle |\n|---|---|---:|---:|---:|---:|---:|---:|---:|\n");
    for r in rows {
        if let Some(b) = &r.breakdown {
            s.push_str(&format!(
                "| {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |\n",
                r.placement,
                r.wait,
                b.hops_us(),
                b.computes_us(),
                b.overheads_us(),
                b.chain_sum_p50_us,
                b.end_to_end_p50_us,
                b.between_ticks_p50_us.unwrap_or(0.0),
                1e6 / r.ticks_per_s.max(1e-9)
            ));
        }
    }
    s.push_str("\nThe controller stage (p50 / p99 [us]):\n\n| placement | wait | controller | compute | hop estimator -> controller | hop controller -> orchestrator |\n|---|---|---|---:|---:|---:|\n");
    for r in rows {
        let c = &r.controller;
        s.push_str(&format!(
            "| {} | {} | {} | {:.2} / {:.2} | {:.2} / {:.2} | {:.2} / {:.2} |\n",
            r.placement,
            r.wait,
            c.program,
            c.compute_p50_us,
            c.compute_p99_us,
            c.hop_in_p50_us,
            c.hop_in_p99_us,
            c.hop_out_p50_us,
            c.hop_out_p99_us
        ));
    }
    s
}
