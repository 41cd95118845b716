//! The plant process: on tick `k`, integrate the previous tick's command
//! (`x_{k-1} -> x_k`, paper eq 5), measure, publish the measurement and the
//! truth. A [`Step`] over the `plant` library; `quad_wire::stage` speaks the
//! protocol (including the wait for the command of tick `k - 1`).

use std::process::ExitCode;

use quad_plant::{job::PlantJob, Plant};
use quad_wire::stage::{self, Fault, Role, Step};
use quad_wire::wire::{who, CommandMsg, MeasurementMsg, TickMsg};

/// The plant and the extra loop iterations a tick of [`EXTRA_WORK_VAR`].
struct PlantStep(Plant, u32);

/// A test hook of the cost tier: this many iterations of an empty loop are
/// added to every tick's compute, so that `compare-cost`'s own test can
/// build a "slower plant" without a second build. Unset (the normal case)
/// it costs one comparison a tick.
const EXTRA_WORK_VAR: &str = "QUADPIPE_TEST_PLANT_EXTRA_WORK";

/// `n` iterations the optimiser cannot remove.
#[inline(never)]
fn extra_work(n: u32) {
    for i in 0..n {
        std::hint::black_box(i);
    }
}

impl Step for PlantStep {
    type In = TickMsg;
    type Out = MeasurementMsg;
    const WHO: u32 = who::PLANT;

    fn role(&self) -> Role {
        Role::Chain
    }

    /// Each tick before `k` not integrated yet (normally `k - 1`, once).
    fn command_needed(&self, k: u64) -> Option<u64> {
        (self.0.ticks() < k).then(|| self.0.ticks())
    }

    fn apply_command(
        &mut self,
        k: u64,
        cmd: &CommandMsg,
        out: &mut MeasurementMsg,
    ) -> Result<(), Fault> {
        match self.0.advance(cmd.u) {
            Ok(_) => Ok(()),
            Err(e) => {
                out.set(&self.0.state(), &Default::default());
                Err(Fault::diverged(format!("at tick {k}: {e}")))
            }
        }
    }

    fn step(&mut self, tick: &TickMsg, out: &mut MeasurementMsg) -> Result<(), Fault> {
        let k = tick.header.tick;
        if self.0.ticks() != k {
            let at = self.0.ticks();
            return Err(Fault::internal(format!(
                "tick {k} is behind the plant (at tick {at})"
            )));
        }
        if self.1 > 0 {
            extra_work(self.1);
        }
        out.set(&self.0.state(), &self.0.measure());
        out.noise_pos = quad_plant::job::noise_to_wire(&self.0.snapshot().noise);
        Ok(())
    }
}

fn main() -> ExitCode {
    stage::serve("plant", |_| {
        let job: PlantJob = stage::read_job()?;
        job.plant
            .validate()
            .map_err(|e| stage::JobError::Invalid(e.within("plant")))?;
        let mut p = Plant::new(&job.plant, job.seed, job.dt_s);
        if let Some(s) = &job.resume {
            p.restore(s);
        }
        let extra = match std::env::var(EXTRA_WORK_VAR) {
            Ok(v) => v.parse::<u32>().map_err(|e| {
                stage::JobError::Refused(format!("{EXTRA_WORK_VAR}={v}: {e}").into())
            })?,
            Err(_) => 0,
        };
        Ok(PlantStep(p, extra))
    })
}
