"""ctypes mirrors of the pipeline's wire types (Rust: ``wire/src/wire.rs``).

Each class has the same fields, order and ``#[repr(C)]`` layout as its Rust
struct, and ``type_name()`` returns the iceoryx2 type name the Rust side
declares (``#[type_name("quadpipe.v1.EstimateMsg")]``): iceoryx2 compares
name, size and alignment when a service is opened. The end-to-end tests
compare these mirrors field by field with ``orchestrator wire-schema``, so a
layout change on either side fails a test instead of reading garbage.
"""

from __future__ import annotations

import ctypes
from typing import ClassVar

#: Version of the wire protocol these mirrors speak (``PROTOCOL_VERSION``).
PROTOCOL_VERSION = 1
#: Root of every service and node name.
NAMESPACE = "quadpipe"

#: ``Header.stage`` values.
ORCHESTRATOR, PLANT, ESTIMATOR, CONTROLLER = 0, 1, 2, 3
#: ``Header.flags`` bits.
FLAG_STOP, FLAG_ERROR = 1, 2
#: Error codes, bits 8..16 of ``Header.flags``.
ERROR_DIVERGED, ERROR_MALFORMED, ERROR_INTERNAL = 1, 2, 3
#: ``TickMsg.kind`` values.
TICK_STEP, TICK_STOP = 0, 1
#: A stage refusing protocol ``V`` exits with this plus its own version.
PROTOCOL_EXIT_BASE = 160

#: Observers the ``telemetry`` service admits at once, and each one's queue depth
#: [samples] (the oldest sample is overwritten when it is full).
MAX_OBSERVERS = 8
OBSERVER_BUFFER = 256

ESTIMATOR_STATE_LEN = 19
CONTROLLER_STATE_LEN = 11

_f64 = ctypes.c_double
_u32 = ctypes.c_uint32
_u64 = ctypes.c_uint64


def _versioned(name: str) -> str:
    return f"{NAMESPACE}.v{PROTOCOL_VERSION}.{name}"


class Mirror(ctypes.Structure):
    """Base of the mirrors: ``type_name()`` is ``quadpipe.v<protocol>.<class name>``.

    ``TOPIC`` is the service topic a message travels on (empty for ``Header``).
    """

    TOPIC: ClassVar[str] = ""

    @classmethod
    def type_name(cls) -> str:
        """The iceoryx2 type name of the Rust struct this class mirrors."""
        return _versioned(cls.__name__)


class Header(Mirror):
    """Common header of every sample (72 bytes, no padding)."""

    # The fields' Python types, for type checkers (ctypes makes the attributes from `_fields_`).
    protocol: int
    stage: int
    run_id: int
    tick: int
    sim_time_s: float
    publish_ns: int
    recv_ns: int
    compute_ns: int
    flags: int
    origin: int
    route: int
    reserved: int

    _fields_ = [
        ("protocol", _u32),
        ("stage", _u32),
        ("run_id", _u64),
        ("tick", _u64),
        ("sim_time_s", _f64),  # tick * dt [s]
        ("publish_ns", _u64),  # CLOCK_MONOTONIC [ns] just before publishing
        ("recv_ns", _u64),  # CLOCK_MONOTONIC [ns] when the answered input was taken
        ("compute_ns", _u64),  # time spent computing this sample [ns]
        ("flags", _u32),
        ("origin", _u32),
        ("route", _u32),  # hot-swap slot this tick is routed to
        ("reserved", _u32),
    ]

    def error_code(self) -> int:
        """The error code of an ERROR sample (bits 8..16 of ``flags``)."""
        return int((self.flags >> 8) & 0xFF)

    def set_error(self, origin: int, code: int) -> None:
        """Flag this sample ERROR with ``code``, raised by stage ``origin``."""
        self.flags = (self.flags & 0xFF) | FLAG_ERROR | ((code & 0xFF) << 8)
        self.origin = origin


class TickMsg(Mirror):
    """Orchestrator -> stages: advance or stop (topic ``tick``)."""

    _fields_ = [
        ("header", Header),
        ("kind", _u32),
        ("reserved", _u32),
        ("arg", _f64 * 4),
    ]
    TOPIC: ClassVar[str] = "tick"


class MeasurementMsg(Mirror):
    """Plant -> estimator: sensor sample plus truth (topic ``measurement``)."""

    _fields_ = [
        ("header", Header),
        ("truth", _f64 * 12),  # state, eq (3) order
        ("angles", _f64 * 3),  # [rad]
        ("gyro", _f64 * 3),  # [rad/s]
        ("pos", _f64 * 3),  # [m]
        ("vel", _f64 * 3),  # [m/s]
        ("disturbance", _f64 * 6),
        ("omega", _f64),  # residual rotor speed [rad/s]
        ("noise_pos", _u64 * 4),
    ]
    TOPIC: ClassVar[str] = "measurement"


class EstimateMsg(Mirror):
    """Estimator -> controller (topic ``estimate``)."""

    _fields_ = [
        ("header", Header),
        ("angles", _f64 * 3),  # phi, theta, psi [rad]
        ("rates", _f64 * 3),  # body rates [rad/s]
        ("angle_dot", _f64 * 3),  # observer's value of the angle derivative [rad/s]
        ("accel_corr", _f64 * 3),  # SMO disturbance correction [rad/s^2]
        ("pos", _f64 * 3),  # [m]
        ("vel", _f64 * 3),  # [m/s]
        ("state", _f64 * ESTIMATOR_STATE_LEN),
    ]
    TOPIC: ClassVar[str] = "estimate"


class CommandMsg(Mirror):
    """Controller -> plant and estimator (topic ``command``)."""

    _fields_ = [
        ("header", Header),
        ("u", _f64 * 4),  # u1..u3 [N m / m = N], u4 total thrust [N] (eq 2)
        ("sliding", _f64 * 6),
        ("angle_ref", _f64 * 3),  # desired phi, theta, psi [rad]
        ("state", _f64 * CONTROLLER_STATE_LEN),
    ]
    TOPIC: ClassVar[str] = "command"


class TelemetryMsg(Mirror):
    """Orchestrator -> observers: the row of every completed tick.

    On the lossy ``telemetry`` service: a slow observer loses its oldest
    samples, never the run.
    """

    _fields_ = [
        ("header", Header),
        ("truth", _f64 * 12),  # true state, eq (3) order
        ("meas_angles", _f64 * 3),  # [rad]
        ("meas_gyro", _f64 * 3),  # [rad/s]
        ("meas_pos", _f64 * 3),  # [m]
        ("meas_vel", _f64 * 3),  # [m/s]
        ("est_angles", _f64 * 3),
        ("est_rates", _f64 * 3),
        ("est_pos", _f64 * 3),
        ("est_vel", _f64 * 3),
        ("u", _f64 * 4),  # command (eq 2) [N]
        ("omega", _f64),  # residual rotor speed [rad/s]
        ("angle_ref", _f64 * 3),  # desired angles (eq 20) [rad]
        ("ref_pos", _f64 * 3),  # reference [m]
        ("ref_vel", _f64 * 3),  # [m/s]
        ("ref_acc", _f64 * 3),  # [m/s^2]
    ]
    TOPIC: ClassVar[str] = "telemetry"


#: Every mirrored type, by its Rust name.
TYPES: dict[str, type[Mirror]] = {
    c.__name__: c for c in (Header, TickMsg, MeasurementMsg, EstimateMsg, CommandMsg, TelemetryMsg)
}


def service_name(run_id: int, topic: str) -> str:
    """``quadpipe/v1/<run id, 16 hex digits>/<topic>``."""
    return f"{NAMESPACE}/v{PROTOCOL_VERSION}/{run_id:016x}/{topic}"


def node_name(run_id: int, stage: str) -> str:
    """``quadpipe-v1-<run id, 16 hex digits>-<stage>``."""
    return f"{NAMESPACE}-v{PROTOCOL_VERSION}-{run_id:016x}-{stage}"


def layout(cls: type[Mirror]) -> tuple[int, int, list[tuple[str, int, int]]]:
    """The layout of a mirror as ``orchestrator wire-schema`` describes a type.

    Returns ``(size, alignment, [(field, offset, size), ...])``.
    """
    fields = [
        (name, getattr(cls, name).offset, getattr(cls, name).size) for name in (f[0] for f in cls._fields_)
    ]
    return ctypes.sizeof(cls), ctypes.alignment(cls), fields
