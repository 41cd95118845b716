"""quadpipe: write a pipeline stage (a controller) in Python.

    from quadpipe import Controller, Command, run

    class Hover(Controller):
        def step(self, est, ref):
            ...
            return Command(u=[u1, u2, u3, u4])

    run(Hover)

``run`` speaks the stage protocol (``wire/src/stage.rs``) over iceoryx2;
``quadpipe.wire`` mirrors the wire types; ``quadpipe.model`` and
``quadpipe.reference`` give the model's coefficients and the reference.
"""

from .reference import Reference, Trajectory
from .stage import Command, Controller, Estimate, Job, run, serve

__all__ = ["Command", "Controller", "Estimate", "Job", "Reference", "Trajectory", "run", "serve"]
