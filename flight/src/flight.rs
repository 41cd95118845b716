//! The in-process flight: the stage libraries stepped in the order the
//! pipeline runs them. This is the reference the multi-process run must
//! reproduce bit for bit.
//!
//! Order inside tick `k` (docs/decisions.md E1):
//! 1. the plant measures its state `x_k` (measurement noise drawn);
//! 2. the estimator corrects with the measurement;
//! 3. the controller computes `u_k` from the estimate and the reference at `t_k`;
//! 4. the estimator propagates with `u_k`;
//! 5. the plant integrates `x_k -> x_{k+1}` holding `u_k`, `Omega(u_k)` and
//!    the tick's disturbance.
//!
//! In the pipeline step 4 runs in the estimator process at the start of
//! tick `k + 1` and step 5 in the plant process on tick `k + 1`: the same
//! operations on the same values, so the same bits.

use quad_common::{tick_time, Command, Estimate, Measurement, Reference, State};
use quad_controller::reference::Trajectory;
use quad_controller::Controller;
use quad_estimator::Estimator;
use quad_plant::{Plant, PlantError};

use crate::config::FlightConfig;

/// Anything a flight can record its rows into (the streaming flight record
/// of `quad-record`, a metrics-only sink in the sweep, a vector in tests).
pub trait RowSink {
    /// Record the next row (tick numbers increase by one). By reference: a
    /// row is about 540 bytes, and a sink that only reads it (the sweep's
    /// metrics) need not copy it.
    fn push(&mut self, r: &Row);
}

/// Whole flights in memory: for tests and short flights only.
impl RowSink for Vec<Row> {
    fn push(&mut self, r: &Row) {
        Vec::push(self, *r);
    }
}

/// Everything recorded about one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// The tick `k`.
    pub tick: u64,
    /// `t_k = k dt` \[s\].
    pub t_s: f64,
    /// True state `x_k` (eq 3 order).
    pub truth: State,
    /// What the plant measured at `t_k`.
    pub meas: Measurement,
    /// The estimator's estimate from `meas`.
    pub est: Estimate,
    /// The controller's command `u_k`.
    pub cmd: Command,
    /// Residual rotor speed of `u_k` [rad/s] (eq 2).
    pub omega: f64,
    /// The position reference at `t_k`.
    pub reference: Reference,
}

impl Row {
    /// A row of zeros (what a row read from `trajectory.csv` holds in the
    /// fields the file does not have).
    pub fn zeroed() -> Self {
        Row {
            tick: 0,
            t_s: 0.0,
            truth: State::zeros(),
            meas: Measurement::default(),
            est: Estimate::default(),
            cmd: Command::default(),
            omega: 0.0,
            reference: Reference::default(),
        }
    }
}

/// A flight that stopped early: the plant could not step to tick `tick`.
/// Its text is the `error` of `metrics.json` (the pipeline writes the same).
#[derive(Debug, Clone, thiserror::Error)]
#[error("flight stopped at tick {tick} (t = {t_s:.3} s): {cause}")]
pub struct FlightError {
    /// The tick the plant could not step to.
    pub tick: u64,
    /// Its time `t = tick dt` \[s\].
    pub t_s: f64,
    /// Why the plant's step failed.
    #[source]
    pub cause: PlantError,
    /// The row of tick `tick` when it was complete (measured, estimated,
    /// commanded) and only the step to the next tick failed: it is kept, as
    /// the pipeline keeps it.
    pub row: Option<Box<Row>>,
}

/// The three stages in one process.
#[derive(Clone)]
pub struct Flight {
    /// The plant (truth, noise, integrator).
    pub plant: Plant,
    /// The estimator of the configured kind.
    pub estimator: Estimator,
    /// The control law flown (until a hot swap).
    pub controller: Controller,
    /// The position reference.
    pub reference: Trajectory,
    dt_s: f64,
    tick: u64,
    /// Hot swap: at this tick, the law changes to this controller.
    swap: Option<(u64, Controller)>,
}

impl Flight {
    /// A flight of `cfg`, at tick 0: every stage built from the config, the hot swap's law ready.
    pub fn new(cfg: &FlightConfig) -> Self {
        let params = cfg.plant.params;
        Flight {
            plant: Plant::new(&cfg.plant, cfg.seed, cfg.dt_s),
            estimator: Estimator::new(cfg.observer_kind(), &cfg.estimator, &params, cfg.dt_s),
            controller: Controller::new(cfg.controller, &cfg.control, &params, cfg.dt_s),
            reference: cfg.reference.clone(),
            dt_s: cfg.dt_s,
            tick: 0,
            // An external law (`to_cmd`) cannot fly in process; `sim` refuses such a config.
            swap: cfg.swap.as_ref().and_then(|sw| {
                sw.to.map(|to| {
                    (
                        sw.tick(cfg.dt_s),
                        Controller::new(to, &cfg.control, &params, cfg.dt_s),
                    )
                })
            }),
        }
    }

    /// Next tick number.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// One control tick; allocation-free. [`Flight::step_into`] into a new row.
    pub fn step(&mut self) -> Result<Row, FlightError> {
        let mut row = Row::zeroed();
        self.step_into(&mut row).map(|()| row)
    }

    /// One control tick, its row written into `row` (every field; on an
    /// error the row of the failed tick is also in the error, as
    /// [`Flight::step`] returns it). Allocation-free on the good path. [`fly`]
    /// reuses one row for a whole flight: no row is built and then copied
    /// into a result a tick.
    pub fn step_into(&mut self, row: &mut Row) -> Result<(), FlightError> {
        let k = self.tick;
        let t_s = tick_time(k, self.dt_s);
        row.tick = k;
        row.t_s = t_s;
        row.truth = self.plant.state();
        row.meas = self.plant.measure();
        row.est = self.estimator.correct(&row.meas);
        row.reference = self.reference.eval(t_s);
        if self.swap.as_ref().is_some_and(|(at, _)| *at == k) {
            if let Some((_, mut next)) = self.swap.take() {
                // The new law takes over the previous command and its Omega (C4).
                next.restore(quad_controller::job::handover(&self.controller.snapshot()));
                self.controller = next;
            }
        }
        row.cmd = self.controller.step(&row.est, &row.reference);
        // `Omega(u_k)` with the nominal params (eq 2), as the controller keeps it for
        // the next tick: the bits of `quad_common::mixing::residual_omega(cmd.u, &params)`.
        row.omega = self.controller.snapshot().prev_omega;
        self.estimator.propagate_with_omega(row.cmd.u, row.omega);
        match self.plant.advance(row.cmd.u) {
            Ok(_) => {
                self.tick += 1;
                Ok(())
            }
            Err(cause) => Err(FlightError {
                tick: k + 1,
                t_s: tick_time(k + 1, self.dt_s),
                cause,
                row: Some(Box::new(*row)),
            }),
        }
    }
}

/// Fly the whole configured duration in process, recording every tick's
/// row into `record` as it is flown. On an early stop the rows up to the
/// last completed tick are recorded (the failing tick's row too when it was
/// complete, as the pipeline keeps it) and the error is returned.
pub fn fly(cfg: &FlightConfig, record: &mut impl RowSink) -> Option<FlightError> {
    let mut f = Flight::new(cfg);
    let mut row = Row::zeroed();
    for _ in 0..cfg.ticks() {
        match f.step_into(&mut row) {
            Ok(()) => record.push(&row),
            Err(mut e) => {
                if let Some(r) = e.row.take() {
                    record.push(&r);
                }
                return Some(e);
            }
        }
    }
    None
}

/// [`fly`] into memory: every row in a vector (tests and short flights;
/// memory grows with the flight, about 0.5 GB per million ticks).
pub fn run(cfg: &FlightConfig) -> (Vec<Row>, Option<FlightError>) {
    let mut rows = Vec::new();
    let err = fly(cfg, &mut rows);
    (rows, err)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{load, parse_set, Overrides, Scenario};

    fn cfg(sets: &[&str]) -> FlightConfig {
        load(&Overrides {
            scenario: Some(Scenario::A),
            config_file: None,
            sets: sets.iter().map(|s| parse_set(s).expect("set")).collect(),
        })
        .expect("config")
    }

    /// A row with every number NaN: a field `step_into` did not write stays NaN.
    fn nan_row() -> Row {
        const NAN: f64 = f64::NAN;
        let mut r = Row::zeroed();
        (r.tick, r.t_s, r.omega) = (u64::MAX, NAN, NAN);
        r.truth.fill(NAN);
        let (m, e, c, q) = (&mut r.meas, &mut r.est, &mut r.cmd, &mut r.reference);
        for v in [
            &mut m.angles,
            &mut m.gyro,
            &mut m.pos,
            &mut m.vel,
            &mut e.angles,
            &mut e.rates,
            &mut e.angle_dot,
            &mut e.accel_corr,
            &mut e.pos,
            &mut e.vel,
            &mut c.angle_ref,
            &mut q.pos,
            &mut q.vel,
            &mut q.acc,
        ] {
            v.fill(NAN);
        }
        c.u.fill(NAN);
        c.sliding.fill(NAN);
        r
    }

    #[test]
    fn step_into_writes_every_field_of_the_row_step_returns() {
        // The paper-literal Jr diverges within the first second (docs/decisions.md P3).
        for sets in [
            &["controller=\"smc\""][..],
            &["plant.params.paper_literal_jr=true"],
        ] {
            let c = cfg(sets);
            let (mut a, mut b) = (Flight::new(&c), Flight::new(&c));
            let mut row = nan_row();
            for k in 0..c.ticks() {
                let (x, y) = (a.step(), b.step_into(&mut row));
                match (x, y) {
                    (Ok(x), Ok(())) => assert_eq!(x, row, "{sets:?} tick {k}"),
                    (Err(x), Err(y)) => {
                        assert_eq!(x.row, y.row, "{sets:?}: the failed tick's row");
                        assert_eq!(y.row.as_deref(), Some(&row));
                        assert_eq!((x.tick, x.cause), (y.tick, y.cause));
                        break;
                    }
                    (x, y) => panic!("{sets:?} tick {k}: {:?} vs {:?}", x.err(), y.err()),
                }
                row = nan_row();
            }
            // `fly` (one row reused) records what `step` returns.
            let (rows, err) = run(&c);
            let mut f = Flight::new(&c);
            let want: Vec<Row> = (0..rows.len())
                .map(|_| match f.step() {
                    Ok(r) => r,
                    Err(e) => *e.row.expect("the failed tick's row"),
                })
                .collect();
            assert_eq!(rows, want, "{sets:?}");
            assert_eq!(err.is_some(), sets[0].contains("literal"), "{sets:?}");
        }
    }

    #[test]
    fn the_error_text_is_unchanged_and_the_plant_error_is_its_source() {
        let cause = PlantError::Diverged {
            t_s: 1.25,
            what: "phi",
            value: f64::INFINITY,
        };
        let e = FlightError {
            tick: 1250,
            t_s: 1.25,
            cause,
            row: None,
        };
        // metrics.json's `error` (sim and launch must write the same text).
        assert_eq!(
            e.to_string(),
            format!("flight stopped at tick 1250 (t = 1.250 s): {cause}")
        );
        let src = std::error::Error::source(&e).expect("the plant's error");
        assert_eq!(src.downcast_ref::<PlantError>(), Some(&cause));
    }
}
