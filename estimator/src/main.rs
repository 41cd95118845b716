//! The estimator process: on measurement `k`, propagate with the command of
//! tick `k - 1`, correct with the measurement (paper eq 6-8), publish the
//! estimate. Bit-identical to the in-process order (correct, control,
//! propagate) because the same operations run on the same values. A
//! [`Step`] over the `estimator` library; `quad_wire::stage` speaks the protocol.

use std::process::ExitCode;

use quad_estimator::{job::EstimatorJob, Estimator};
use quad_wire::stage::{self, Fault, JobError, Role, Step};
use quad_wire::wire::{who, CommandMsg, EstimateMsg, MeasurementMsg};

struct EstimatorStep {
    est: Estimator,
    /// Whether the state holds a correction that still has to be propagated.
    pending: bool,
}

impl Step for EstimatorStep {
    type In = MeasurementMsg;
    type Out = EstimateMsg;
    const WHO: u32 = who::ESTIMATOR;

    fn role(&self) -> Role {
        Role::Chain
    }

    /// The command of tick `k - 1`, published before tick `k` started.
    fn command_needed(&self, k: u64) -> Option<u64> {
        self.pending.then(|| k.wrapping_sub(1))
    }

    fn apply_command(
        &mut self,
        _k: u64,
        cmd: &CommandMsg,
        _: &mut EstimateMsg,
    ) -> Result<(), Fault> {
        self.est.propagate(cmd.u);
        self.pending = false;
        Ok(())
    }

    fn step(&mut self, m: &MeasurementMsg, out: &mut EstimateMsg) -> Result<(), Fault> {
        if !m.is_finite() {
            let k = m.header.tick;
            return Err(Fault::malformed(format!(
                "measurement of tick {k} has non-finite values"
            )));
        }
        let e = self.est.correct(&m.measurement());
        self.pending = true;
        out.set(&e);
        out.state = quad_estimator::job::state_to_wire(&self.est.snapshot());
        Ok(())
    }
}

fn main() -> ExitCode {
    stage::serve("estimator", |_| {
        let job: EstimatorJob = stage::read_job()?;
        job.estimator
            .validate()
            .map_err(|e| JobError::Invalid(e.within("estimator")))?;
        let est = Estimator::new(job.kind, &job.estimator, &job.params, job.dt_s);
        let pending = job.resume.is_some();
        let mut step = EstimatorStep { est, pending };
        if let Some(s) = job.resume {
            step.est.restore(s);
        }
        Ok(step)
    })
}
