"""quadpipe: write a pipeline stage (a controller) in Python.

    from quadpipe import Command, Controller, run

    class Hover(Controller):
        def step(self, est, ref):
            ...
            return Command(u=[u1, u2, u3, u4])

    if __name__ == "__main__":
        run(Hover)

``run`` speaks the stage protocol (``wire/src/stage/``) over iceoryx2;
``quadpipe.wire`` mirrors the wire types; ``quadpipe.model`` and
``quadpipe.reference`` give the model's coefficients and the reference;
``quadpipe.testing`` steps a controller without a pipeline. Units: see
:class:`quadpipe.Controller`; ``Controller.params`` is a frozen
:class:`quadpipe.QuadParams` (``self.params.mass_kg`` [kg], ...).
"""

from .args import user_args
from .controller import Command, Controller, Estimate, Job
from .errors import CommandError, JobError, StageExit, StepFailure
from .model import QuadParams
from .reference import Reference, Trajectory
from .stage import run, serve

__all__ = [
    "Command",
    "CommandError",
    "Controller",
    "Estimate",
    "Job",
    "JobError",
    "QuadParams",
    "Reference",
    "StageExit",
    "StepFailure",
    "Trajectory",
    "run",
    "serve",
    "user_args",
]
