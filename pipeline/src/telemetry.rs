//! The `telemetry` service's sample and a flight's row, both ways: what the
//! orchestrator publishes for the observers after each completed tick, and
//! what an observer (`orchestrator live RUN_ID`) makes of it.
//!
//! The sample carries the row but for three of the law's intermediate
//! values: the estimate's `angle_dot` and `accel_corr` (eq 7, 8) and the
//! command's sliding variables. An observer's row holds 0 there.

use quad_common::{Command, Estimate, Measurement, Reference, State};
use quad_flight::Row;
use quad_wire::wire::{self, TelemetryMsg};

/// The sample of `row` for run `run_id`.
pub fn message(row: &Row, run_id: u64) -> TelemetryMsg {
    let mut m = TelemetryMsg {
        header: wire::Header::new(wire::who::ORCHESTRATOR, run_id, row.tick, row.t_s),
        ..TelemetryMsg::default()
    };
    m.truth.copy_from_slice(row.truth.as_slice());
    m.meas_angles = row.meas.angles;
    m.meas_gyro = row.meas.gyro;
    m.meas_pos = row.meas.pos;
    m.meas_vel = row.meas.vel;
    m.est_angles = row.est.angles;
    m.est_rates = row.est.rates;
    m.est_pos = row.est.pos;
    m.est_vel = row.est.vel;
    m.u = row.cmd.u;
    m.omega = row.omega;
    m.angle_ref = row.cmd.angle_ref;
    m.ref_pos = row.reference.pos;
    m.ref_vel = row.reference.vel;
    m.ref_acc = row.reference.acc;
    m
}

/// The row a sample carries (0 for what it does not: see the module's doc).
pub fn row(m: &TelemetryMsg) -> Row {
    Row {
        tick: m.header.tick,
        t_s: m.header.sim_time_s,
        truth: State::from_column_slice(&m.truth),
        meas: Measurement {
            angles: m.meas_angles,
            gyro: m.meas_gyro,
            pos: m.meas_pos,
            vel: m.meas_vel,
        },
        est: Estimate {
            angles: m.est_angles,
            rates: m.est_rates,
            pos: m.est_pos,
            vel: m.est_vel,
            ..Estimate::default()
        },
        cmd: Command {
            u: m.u,
            angle_ref: m.angle_ref,
            ..Command::default()
        },
        omega: m.omega,
        reference: Reference {
            pos: m.ref_pos,
            vel: m.ref_vel,
            acc: m.ref_acc,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flown row through the sample and back: equal, but for the three
    /// values the sample does not carry.
    #[test]
    fn a_row_comes_back_from_its_sample_but_for_what_it_does_not_carry() {
        let o = quad_flight::config::Overrides {
            scenario: Some(quad_flight::config::Scenario::B),
            config_file: None,
            sets: vec![quad_flight::config::parse_set("duration_s=0.5").expect("set")],
        };
        let cfg = quad_flight::config::load(&o).expect("config");
        let (rows, err) = quad_flight::run(&cfg);
        assert!(err.is_none());
        let r = rows[rows.len() - 1];
        assert!(r.est.angle_dot != [0.0; 3] && r.cmd.sliding != [0.0; 6]);
        let m = message(&r, 0xabc);
        assert_eq!((m.header.run_id, m.header.tick), (0xabc, r.tick));
        let mut want = r;
        want.est.angle_dot = [0.0; 3];
        want.est.accel_corr = [0.0; 3];
        want.cmd.sliding = [0.0; 6];
        assert_eq!(row(&m), want);
    }
}
