//! `summary.md`: per scenario and controller the success rate, median and
//! p95 of the main metrics, and the worst run with the command that flies
//! it again.

use quad_flight::config::{FlightConfig, Scenario};
use quad_flight::metrics::Task;

use crate::row::{RunRow, POS_FINAL, POS_RMS, SETTLING};
use crate::spec::{Dist, Spec};

/// The task a scenario sets (regulation for A and C, tracking for B).
pub fn task(s: Scenario) -> Task {
    Task::of(&FlightConfig::for_scenario(s).reference)
}

/// Nearest-rank quantile `q` of `v` (sorted in place); `None` when empty.
pub fn quantile(v: &mut [f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let k = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    Some(v[k])
}

/// How bad a row is (larger is worse): a divergence, earliest first; then
/// for regulation never settling, then the settling time; for tracking the
/// RMS position error.
pub fn badness(r: &RunRow, task: Task) -> (u8, f64) {
    if r.failed {
        return (3, -r.fail_time_s.unwrap_or(0.0));
    }
    match task {
        Task::Regulation => match r.metric(SETTLING) {
            None => (
                2,
                r.metric("phi_rms_error").unwrap_or(0.0)
                    + r.metric("theta_rms_error").unwrap_or(0.0),
            ),
            Some(t) => (1, t),
        },
        Task::Tracking => (1, r.metric(POS_RMS).unwrap_or(f64::INFINITY)),
    }
}

fn fmt_q(v: Option<f64>, digits: usize) -> String {
    match v {
        None => "-".into(),
        Some(x) if x.is_infinite() => "never".into(),
        Some(x) => format!("{x:.digits$}"),
    }
}

/// A metric of the table: (column, header, digits, `None` counts as never).
type Col = (&'static str, &'static str, usize, bool);

/// Regulation (A, C): the 2 % settling, the final attitude errors, the chattering.
const REGULATION: [Col; 4] = [
    (SETTLING, "settling 2% φ,θ [s]", 3, true),
    ("phi_final_error", "final φ error [rad]", 5, false),
    ("theta_final_error", "final θ error [rad]", 5, false),
    ("chattering_u1_u2_per_s", "chattering u1+u2 [N/s]", 1, false),
];

/// Tracking (B): the position errors, the chattering.
const TRACKING: [Col; 4] = [
    (POS_RMS, "RMS position error [m]", 4, false),
    (POS_FINAL, "final position error [m]", 4, false),
    ("z_max_error", "max z error [m]", 4, false),
    ("chattering_u1_u2_per_s", "chattering u1+u2 [N/s]", 1, false),
];

fn cols(t: Task) -> &'static [Col] {
    match t {
        Task::Regulation => &REGULATION,
        Task::Tracking => &TRACKING,
    }
}

fn describe(spec: &Spec) -> String {
    let mut s = String::from("| parameter | keys | distribution |\n|---|---|---|\n");
    for p in &spec.params {
        let d = match &p.dist {
            Dist::Uniform { low, high } => format!("uniform [{low}, {high})"),
            Dist::Normal {
                mean,
                std,
                min,
                max,
            } => {
                format!("normal mean {mean} std {std}, clipped to [{min}, {max}]")
            }
            Dist::Choice { values } => format!(
                "choice of {}",
                values
                    .iter()
                    .map(super::draw::value_text)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        };
        let rel = if p.relative {
            " (factor on the scenario's value)"
        } else {
            ""
        };
        let idx = p.index.map_or(String::new(), |i| format!("[{i}]"));
        s.push_str(&format!(
            "| {} | `{}`{idx} | {d}{rel} |\n",
            p.name,
            p.keys.join("`, `")
        ));
    }
    s
}

/// The whole `summary.md`.
pub fn markdown(spec: &Spec, rows: &[RunRow]) -> String {
    let mut s = format!(
        "# Sweep summary\n\nSpec hash `{}`, {}. {} runs per scenario and controller, base seed {}; every controller flies the same draws.\n\n",
        spec.hash(),
        super::table::tool_version(),
        spec.runs,
        spec.seed
    );
    s.push_str(&describe(spec));
    s.push_str(&format!(
        "\nSuccess: the whole flight flown, and for regulation (A, C) roll and pitch inside the 2 % band for good within {} s; for tracking (B) an RMS position error of at most {} m. Quantiles (nearest rank) over the runs that flew the whole flight; settling `never` where more than that share never settled.\n",
        spec.success.settle_within_s, spec.success.max_pos_rms_m
    ));
    for &sc in &spec.scenarios {
        s.push_str(&scenario_table(spec, rows, sc));
    }
    s
}

fn scenario_table(spec: &Spec, rows: &[RunRow], sc: Scenario) -> String {
    let t = task(sc);
    let mut s = format!(
        "\n## Scenario {}\n\n| controller | runs | success | diverged |",
        sc.name()
    );
    for (_, h, _, _) in cols(t) {
        s.push_str(&format!(" {h} median | p95 |"));
    }
    s.push_str("\n|---|---:|---:|---:|");
    s.push_str(&"---:|---:|".repeat(cols(t).len()));
    s.push('\n');
    let mut worst = String::new();
    for v in &spec.variants {
        let mine: Vec<&RunRow> = rows
            .iter()
            .filter(|r| r.scenario == sc && r.controller_name == v.name)
            .collect();
        let n = mine.len();
        let ok = mine.iter().filter(|r| r.success).count();
        let failed = mine.iter().filter(|r| r.failed).count();
        let pct = |k: usize| {
            if n == 0 {
                0.0
            } else {
                100.0 * k as f64 / n as f64
            }
        };
        s.push_str(&format!(
            "| {} | {n} | {:.1} % | {:.1} % |",
            v.name,
            pct(ok),
            pct(failed)
        ));
        let flown: Vec<&&RunRow> = mine.iter().filter(|r| !r.failed).collect();
        for &(col, _, digits, never) in cols(t) {
            let mut vals: Vec<f64> = flown
                .iter()
                .filter_map(|r| r.metric(col).or(never.then_some(f64::INFINITY)))
                .collect();
            let med = quantile(&mut vals, 0.5);
            let p95 = quantile(&mut vals, 0.95);
            s.push_str(&format!(
                " {} | {} |",
                fmt_q(med, digits),
                fmt_q(p95, digits)
            ));
        }
        s.push('\n');
        if let Some(w) = mine.iter().max_by(|a, b| {
            let (x, y) = (badness(a, t), badness(b, t));
            x.0.cmp(&y.0)
                .then(x.1.total_cmp(&y.1))
                .then(b.run.cmp(&a.run))
        }) {
            worst.push_str(&worst_line(w, t));
        }
    }
    s.push_str(&format!(
        "\nWorst run of each controller on scenario {}:\n\n{worst}",
        sc.name()
    ));
    s
}

/// A figure of the worst-run line, or `-` where it is undefined.
fn figure(v: Option<f64>, digits: usize, unit: &str) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$} {unit}"))
}

/// What the worst run did, in the figures its scenario's task asks for (as
/// the metrics table of `sim` does): for regulation the 2 % settling of
/// roll and pitch and their overshoot, for tracking the RMS position error
/// and the max error of each position channel.
fn worst_figures(w: &RunRow, task: Task) -> String {
    match task {
        Task::Regulation => format!(
            "settling {}, overshoot φ {}, θ {}",
            w.metric(SETTLING)
                .map_or("never".into(), |t| format!("{t:.3} s")),
            figure(w.metric("phi_overshoot_pct"), 2, "%"),
            figure(w.metric("theta_overshoot_pct"), 2, "%"),
        ),
        Task::Tracking => format!(
            "RMS position error {}, max error x {}, y {}, z {}",
            figure(w.metric(POS_RMS), 4, "m"),
            figure(w.metric("x_max_error"), 4, "m"),
            figure(w.metric("y_max_error"), 4, "m"),
            figure(w.metric("z_max_error"), 4, "m"),
        ),
    }
}

fn worst_line(w: &RunRow, task: Task) -> String {
    let what = match &w.fail_reason {
        Some(r) => format!("stopped: {r}"),
        None => worst_figures(w, task),
    };
    format!(
        "- {} run {} (seed {}): {}\n\n  ```sh\n  {}\n  ```\n\n",
        w.controller_name,
        w.run,
        w.seed,
        what.replace('|', "/"),
        w.replay
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::row::{metric_index, metric_names};

    /// A flown row of `scenario` with the metric columns `set` (all others undefined).
    fn row(scenario: Scenario, set: &[(&str, f64)]) -> RunRow {
        let mut metrics = vec![None; metric_names().len()];
        for (name, v) in set {
            metrics[metric_index(name).expect("a metric column")] = Some(*v);
        }
        RunRow {
            run: 3,
            scenario,
            controller_name: "nsmc-smo".into(),
            controller: "nsmc".into(),
            observer: "smo".into(),
            seed: 9,
            params: vec![],
            failed: false,
            fail_tick: None,
            fail_time_s: None,
            fail_reason: None,
            metrics,
            success: false,
            replay: "orchestrator sim --seed 9".into(),
        }
    }

    #[test]
    fn the_worst_tracking_run_reads_in_tracking_errors() {
        let w = row(
            Scenario::B,
            &[
                (SETTLING, 59.999),
                (POS_RMS, 0.0123),
                ("x_max_error", 0.02),
                ("y_max_error", 0.03),
                ("z_max_error", 0.04),
            ],
        );
        let line = worst_line(&w, task(Scenario::B));
        assert!(
            line.starts_with(
                "- nsmc-smo run 3 (seed 9): RMS position error 0.0123 m, max error x 0.0200 m, y 0.0300 m, z 0.0400 m\n"
            ),
            "{line}"
        );
        assert!(!line.contains("settling"), "{line}");
    }

    #[test]
    fn the_worst_regulation_run_reads_in_settling_and_overshoot() {
        let w = row(
            Scenario::A,
            &[(SETTLING, 1.25), (POS_RMS, 0.5), ("phi_overshoot_pct", 3.5)],
        );
        let line = worst_line(&w, task(Scenario::A));
        assert!(
            line.starts_with(
                "- nsmc-smo run 3 (seed 9): settling 1.250 s, overshoot φ 3.50 %, θ -\n"
            ),
            "{line}"
        );
        let never = worst_line(&row(Scenario::C, &[]), task(Scenario::C));
        assert!(
            never.contains(": settling never, overshoot φ -, θ -\n"),
            "{never}"
        );
        assert!(
            !line.contains("RMS") && !never.contains("RMS"),
            "{line}{never}"
        );
    }

    #[test]
    fn nearest_rank_quantiles() {
        let mut v = vec![5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(quantile(&mut v, 0.5), Some(3.0));
        assert_eq!(quantile(&mut v, 0.95), Some(5.0));
        assert_eq!(quantile(&mut v, 0.0), Some(1.0));
        assert_eq!(quantile(&mut [], 0.5), None);
    }
}
