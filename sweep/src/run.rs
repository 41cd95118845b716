//! Flying the runs: each (run, scenario, controller) is one flight, in
//! process on every core (rayon over runs) with a metrics-only sink
//! ([`MetricsOnly`]: the incremental [`Accumulator`], no trajectory, no
//! plot rows; nothing grows per tick), or one after another through the
//! multi-process pipeline (`--pipeline`). A diverging flight is a row
//! with `failed`, its tick and time, never an error of the sweep.

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

use quad_flight::config::{self, FlightConfig, Named, Overrides, Scenario};
use quad_flight::metrics::{Accumulator, Metrics, Task};
use quad_flight::{Row, RowSink};

use crate::draw::{draw, run_sets, Draw};
use crate::row::{metric_values, RunRow};
use crate::shard::Shard;
use crate::spec::{Spec, SpecError};
use crate::SweepError;

/// Only the incremental metrics of a flight.
pub struct MetricsOnly {
    acc: Accumulator,
}

impl MetricsOnly {
    /// The metrics of a flight of control period `dt_s` \[s\].
    pub fn new(dt_s: f64) -> Self {
        MetricsOnly {
            acc: Accumulator::new(dt_s),
        }
    }

    /// The metrics of the rows pushed so far.
    pub fn finish(&self) -> Metrics {
        self.acc.finish()
    }
}

impl RowSink for MetricsOnly {
    #[inline]
    fn push(&mut self, r: &Row) {
        self.acc.push(r);
    }
}

/// The spec made ready to fly: each scenario's base config table (its
/// defaults with the spec's fixed `set`), on which relative draws act.
pub struct Plan {
    /// The spec.
    pub spec: Spec,
    /// Each scenario's base config table, in spec order.
    pub bases: Vec<(Scenario, toml::Table)>,
}

impl Plan {
    /// Check every key of the spec by loading, for each scenario and
    /// controller, the configs at each parameter's extreme values.
    pub fn new(spec: Spec) -> Result<Plan, SpecError> {
        let mut bases = Vec::new();
        for &s in &spec.scenarios {
            let cfg = config::load(&Overrides {
                scenario: Some(s),
                config_file: None,
                sets: spec.sets.clone(),
            })
            .map_err(|e| SpecError::field("set", e.to_string()))?;
            let t = match toml::Value::try_from(&cfg) {
                Ok(toml::Value::Table(t)) => t,
                _ => return Err(SpecError::field("set", "config is not a table")),
            };
            bases.push((s, t));
        }
        let plan = Plan { spec, bases };
        plan.check()?;
        Ok(plan)
    }

    /// Each controller's fixed `set` with nothing drawn (a refusal names
    /// `controllers[i].set`), each parameter alone at its extremes (a
    /// refusal names `params[i]`), then every parameter at run 0's draws
    /// (a refusal names the controller).
    fn check(&self) -> Result<(), SpecError> {
        self.check_controller_sets()?;
        let spec = &self.spec;
        let d0 = draw(spec, 0);
        for (i, p) in spec.params.iter().enumerate() {
            let alone = Spec {
                params: vec![p.clone()],
                ..spec.clone()
            };
            let one = Plan {
                spec: alone,
                bases: self.bases.clone(),
            };
            for x in p.extremes() {
                let d = Draw {
                    values: vec![x.clone()],
                    ..d0.clone()
                };
                one.check_draw(&d, true, |e| {
                    SpecError::field(
                        format!("params[{i}]"),
                        format!("({} = {}): {e}", p.name, super::draw::value_text(&x)),
                    )
                })?;
            }
        }
        self.check_draw(&d0, false, |e| {
            SpecError::field(
                "controllers",
                format!("with {}: {e}", drawn_text(spec, &d0)),
            )
        })
    }

    /// Load each controller's config on each scenario with the spec's and
    /// the controller's `set` alone.
    fn check_controller_sets(&self) -> Result<(), SpecError> {
        for (vi, v) in self.spec.variants.iter().enumerate() {
            for &(s, _) in &self.bases {
                let mut sets = self.spec.sets.clone();
                sets.extend(v.sets.iter().cloned());
                config::load(&Overrides {
                    scenario: Some(s),
                    config_file: None,
                    sets,
                })
                .map_err(|e| {
                    SpecError::field(
                        format!("controllers[{vi}].set"),
                        format!("on scenario {}: {e}", s.name()),
                    )
                })?;
            }
        }
        Ok(())
    }

    /// Load every scenario's and controller's config of draw `d`; `name`
    /// turns a refusal into the error (also a spec refusal of the draw
    /// itself when `rename`).
    fn check_draw(
        &self,
        d: &Draw,
        rename: bool,
        name: impl Fn(String) -> SpecError,
    ) -> Result<(), SpecError> {
        for si in 0..self.bases.len() {
            for (vi, v) in self.spec.variants.iter().enumerate() {
                match self.config(si, vi, d) {
                    Ok(_) => {}
                    Err(RunConfigError::Spec(SpecError::Field { msg, .. })) if rename => {
                        return Err(name(msg))
                    }
                    Err(RunConfigError::Spec(e)) => return Err(e),
                    Err(RunConfigError::Load(e)) => {
                        return Err(name(format!(
                            "{} on scenario {}: {e}",
                            v.name,
                            self.bases[si].0.name()
                        )))
                    }
                }
            }
        }
        Ok(())
    }

    /// The `--set` pairs of one flight: the spec's fixed ones, the
    /// controller's, then the drawn ones.
    pub fn sets(&self, si: usize, vi: usize, d: &Draw) -> Result<Vec<(String, String)>, SpecError> {
        let mut sets = self.spec.sets.clone();
        sets.extend(self.spec.variants[vi].sets.iter().cloned());
        sets.extend(run_sets(&self.spec, &self.bases[si].1, d)?);
        Ok(sets)
    }

    /// The config of one flight, loaded exactly as
    /// `orchestrator sim --scenario S --seed SEED --set ...` loads it.
    pub fn config(&self, si: usize, vi: usize, d: &Draw) -> Result<FlightConfig, RunConfigError> {
        let sets = self.sets(si, vi, d).map_err(RunConfigError::Spec)?;
        let mut named = Named::default();
        named.set("seed", &d.seed).map_err(RunConfigError::Load)?;
        config::load_with(
            &Overrides {
                scenario: Some(self.bases[si].0),
                config_file: None,
                sets,
            },
            &named,
        )
        .map_err(RunConfigError::Load)
    }

    /// The command that flies one row again.
    pub fn replay(&self, si: usize, vi: usize, d: &Draw) -> String {
        let mut s = format!(
            "orchestrator sim --scenario {} --seed {}",
            self.bases[si].0.name(),
            d.seed
        );
        for (k, v) in self.sets(si, vi, d).unwrap_or_default() {
            s.push_str(&format!(" --set {}", shell_word(&format!("{k}={v}"))));
        }
        s
    }
}

/// `name = value, ...` of a draw, for messages.
fn drawn_text(spec: &Spec, d: &Draw) -> String {
    let v: Vec<String> = spec
        .params
        .iter()
        .zip(&d.values)
        .map(|(p, v)| format!("{} = {}", p.name, super::draw::value_text(v)))
        .collect();
    format!("seed = {}, {}", d.seed, v.join(", "))
}

/// Quote a word for a POSIX shell when it needs it.
fn shell_word(w: &str) -> String {
    if w.chars()
        .all(|c| c.is_ascii_alphanumeric() || "_-.=+/:,".contains(c))
    {
        w.to_string()
    } else {
        format!("'{}'", w.replace('\'', r"'\''"))
    }
}

/// A flight's config could not be built.
#[derive(Debug)]
pub enum RunConfigError {
    /// A drawn value does not fit its key.
    Spec(SpecError),
    /// The config built from the draws is refused.
    Load(config::LoadError),
}

impl std::fmt::Display for RunConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunConfigError::Spec(e) => e.fmt(f),
            RunConfigError::Load(e) => e.fmt(f),
        }
    }
}

/// How the flights fly.
pub enum Mode<'a> {
    /// In process, on `threads` worker threads (`None`: one per core).
    InProcess {
        /// Worker threads (`None`: one per core).
        threads: Option<usize>,
    },
    /// Through the multi-process pipeline, one flight at a time.
    #[cfg(feature = "pipeline")]
    Pipeline(&'a quad_pipeline::StageCommands),
    #[doc(hidden)]
    #[cfg(not(feature = "pipeline"))]
    _Lifetime(std::marker::PhantomData<&'a ()>),
}

/// The runs `shard` owns, in index order.
pub fn shard_runs(plan: &Plan, shard: Shard) -> Vec<u64> {
    (0..plan.spec.runs).filter(|&r| shard.owns(r)).collect()
}

/// The number of flights (rows) of one run: scenarios × controllers.
pub fn flights_per_run(plan: &Plan) -> u64 {
    (plan.bases.len() * plan.spec.variants.len()) as u64
}

/// Fly the runs `runs`, handing each finished run's rows (scenario, then
/// controller, in spec order) to `sink` on the calling thread, in the
/// order the runs finish. No new run starts once `stop` is set (the runs
/// in flight finish and reach `sink`); `fly_each` then returns `Ok`, and
/// the caller tells an interrupted sweep from a whole one by `stop`. An
/// error of `sink` stops the flights too and is returned.
pub fn fly_each(
    plan: &Plan,
    runs: &[u64],
    mode: &Mode<'_>,
    stop: &AtomicBool,
    sink: &mut dyn FnMut(Vec<RunRow>) -> Result<(), SweepError>,
) -> Result<(), SweepError> {
    let halt = AtomicBool::new(false);
    let halted = || stop.load(Ordering::Relaxed) || halt.load(Ordering::Relaxed);
    match mode {
        Mode::InProcess { threads } => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads.unwrap_or(0))
                .build()
                .map_err(SweepError::Fly)?;
            let (tx, rx) = std::sync::mpsc::channel::<Vec<RunRow>>();
            std::thread::scope(|s| {
                s.spawn(|| {
                    pool.install(|| {
                        runs.par_iter().for_each_with(tx, |tx, &r| {
                            if !halted() {
                                // The receiver outlives the workers.
                                let _ = tx.send(fly_run(plan, r, mode));
                            }
                        })
                    })
                });
                let mut res = Ok(());
                for rows in rx {
                    if res.is_ok() {
                        res = sink(rows);
                        if res.is_err() {
                            halt.store(true, Ordering::Relaxed);
                        }
                    }
                }
                res
            })
        }
        #[cfg(feature = "pipeline")]
        Mode::Pipeline(_) => {
            for &r in runs {
                if halted() {
                    break;
                }
                sink(fly_run(plan, r, mode))?;
            }
            Ok(())
        }
        #[cfg(not(feature = "pipeline"))]
        Mode::_Lifetime(_) => Ok(()),
    }
}

/// Every scenario and controller of run `r`.
fn fly_run(plan: &Plan, r: u64, mode: &Mode<'_>) -> Vec<RunRow> {
    let d = draw(&plan.spec, r);
    let mut out = Vec::with_capacity(plan.bases.len() * plan.spec.variants.len());
    for si in 0..plan.bases.len() {
        for vi in 0..plan.spec.variants.len() {
            out.push(fly_one(plan, si, vi, &d, mode));
        }
    }
    out
}

/// The end of one flight: metrics and, if it stopped early, where and why.
struct Flown {
    metrics: Option<Metrics>,
    fail: Option<(Option<u64>, Option<f64>, String)>,
}

fn fly_one(plan: &Plan, si: usize, vi: usize, d: &Draw, mode: &Mode<'_>) -> RunRow {
    let (scenario, _) = &plan.bases[si];
    let v = &plan.spec.variants[vi];
    let flown = match plan.config(si, vi, d) {
        Err(e) => Flown {
            metrics: None,
            fail: Some((None, None, format!("config: {e}"))),
        },
        Ok(cfg) => fly_config(&cfg, mode),
    };
    let task = Task::of(&FlightConfig::for_scenario(*scenario).reference);
    let metrics = metric_values(flown.metrics.as_ref(), *scenario);
    let (fail_tick, fail_time_s, fail_reason) = match flown.fail {
        Some((t, s, w)) => (t, s, Some(w)),
        None => (None, None, None),
    };
    let mut row = RunRow {
        run: d.index,
        scenario: *scenario,
        controller_name: v.name.clone(),
        controller: v.controller.clone(),
        observer: v.observer.clone(),
        seed: d.seed,
        params: d.values.clone(),
        failed: fail_reason.is_some(),
        fail_tick,
        fail_time_s,
        fail_reason,
        metrics,
        success: false,
        replay: plan.replay(si, vi, d),
    };
    row.success = row.judge(task, &plan.spec.success);
    row
}

fn fly_config(cfg: &FlightConfig, mode: &Mode<'_>) -> Flown {
    match mode {
        Mode::InProcess { .. } => {
            let mut sink = MetricsOnly::new(cfg.dt_s);
            let err = quad_flight::fly(cfg, &mut sink);
            Flown {
                metrics: Some(sink.finish()),
                fail: err.map(|e| (Some(e.tick), Some(e.t_s), e.cause.to_string())),
            }
        }
        #[cfg(feature = "pipeline")]
        Mode::Pipeline(cmds) => {
            let record = quad_record::FlightRecord::without_file(cfg.dt_s);
            let mut outcome = quad_pipeline::launch(cfg, cmds, record, &mut |_| true);
            let ticks = outcome.rows.len();
            let fin = outcome.rows.finish();
            let fail = match (&outcome.error, &fin) {
                (Some(e), _) => Some((
                    Some(ticks),
                    Some(quad_common::tick_time(ticks, cfg.dt_s)),
                    e.to_string(),
                )),
                (None, Err(e)) => Some((None, None, e.to_string())),
                (None, Ok(_)) => None,
            };
            Flown {
                metrics: fin.ok().map(|f| f.metrics),
                fail,
            }
        }
        #[cfg(not(feature = "pipeline"))]
        Mode::_Lifetime(_) => unreachable!("no such mode without the pipeline feature"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(controller_set: &str) -> Result<Plan, SpecError> {
        let text = format!(
            r#"
runs = 2
seed = 3
scenarios = ["A", "B"]
[[controllers]]
controller = "nsmc"
observer = "smo"
[[controllers]]
controller = "pid"
observer = "gyro"
{controller_set}
[[params]]
name = "mass"
key = "plant.mismatch.mass"
dist = "uniform"
low = 0.8
high = 1.2
"#
        );
        Plan::new(Spec::from_table(text.parse().expect("toml"))?)
    }

    #[test]
    fn a_bad_key_in_a_controllers_set_names_that_controllers_set_and_the_key() {
        plan("set = { \"estimator.smo.inner\" = \"linear\" }").expect("a good set");
        for (set, key) in [
            (
                "set = { \"estimator.smo.innr\" = \"linear\" }",
                "estimator.smo.innr",
            ),
            (
                "set = { \"plant.mismatch.mass\" = \"heavy\" }",
                "plant.mismatch.mass",
            ),
        ] {
            let e = plan(set).err().expect(set).to_string();
            assert!(
                e.contains("`controllers[1].set`") && e.contains(key) && !e.contains("params"),
                "{set}: {e}"
            );
        }
    }
}
