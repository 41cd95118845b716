"""The SDK's errors."""

from __future__ import annotations


class StageExit(Exception):
    """Ends the stage with exit ``code`` after printing ``message`` (if any) on stderr.

    Codes: 0 a clean end, 1 a failure, 2 a usage error (bad stage
    arguments), ``wire.PROTOCOL_EXIT_BASE + v`` a protocol mismatch (this
    SDK speaks protocol ``v``).
    """

    def __init__(self, code: int, message: str = "") -> None:
        super().__init__(message)
        self.code = code
        self.message = message


class JobError(ValueError):
    """The job document (JSON on stdin) lacks a field or has a bad one."""


class CommandError(ValueError):
    """A controller's answer is not a command: not 4 inputs, wrong lengths, or not finite."""


class StepFailure(Exception):
    """A tick the stage answers with the ERROR flag.

    ``code`` is the wire error code, ``what`` the one-line reason, ``detail``
    the traceback (if any).
    """

    def __init__(self, code: int, what: str, detail: str = "") -> None:
        super().__init__(what)
        self.code = code
        self.what = what
        self.detail = detail
