"""Position references (Rust: ``controller/src/reference.rs``).

Evaluated from the job's ``reference`` at the tick's time, in the same
operation order as the Rust code (same bits).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: The reference kinds a job may carry.
KINDS = ("hold", "min_jerk", "step")


def _zeros() -> NDArray[np.float64]:
    return np.zeros(3)


@dataclass
class Reference:
    """Reference position [m], velocity [m/s] and acceleration [m/s^2] (numpy float64 arrays of 3)."""

    pos: NDArray[np.float64] = field(default_factory=_zeros)
    vel: NDArray[np.float64] = field(default_factory=_zeros)
    acc: NDArray[np.float64] = field(default_factory=_zeros)


def _rest(pos: Sequence[float]) -> Reference:
    return Reference(pos=np.array(pos, dtype=np.float64))


class Trajectory:
    """A reference of the job: ``hold``, ``min_jerk`` or ``step``.

    - ``{"kind": "hold", "pos": [x, y, z]}``: constant position [m].
    - ``{"kind": "min_jerk", "waypoints": [[x, y, z], ...], "start_s": t0,
      "segment_s": T}``: minimum-jerk segments ``s(tau) = 10 tau^3 - 15 tau^4
      + 6 tau^5`` of ``T`` [s] each between consecutive waypoints [m] from
      ``t0`` [s]; at rest at every waypoint, the first one before ``t0`` and
      the last one after the end.
    - ``{"kind": "step", "from": [..], "to": [..], "at_s": t}``: ``from``
      before ``t`` [s], ``to`` from ``t`` on.
    """

    def __init__(self, spec: dict[str, Any]) -> None:
        """Check the kind of ``spec`` (raises ``ValueError`` for an unknown one)."""
        self.kind = spec["kind"]
        self.spec = spec
        if self.kind not in KINDS:
            raise ValueError(f"unknown reference kind `{self.kind}`")

    def eval(self, t_s: float) -> Reference:
        """The reference at time ``t_s`` [s]."""
        s = self.spec
        if self.kind == "hold":
            return _rest(s["pos"])
        if self.kind == "step":
            return _rest(s["from"] if t_s < s["at_s"] else s["to"])
        return self._min_jerk(t_s)

    def _min_jerk(self, t_s: float) -> Reference:
        wps = self.spec["waypoints"]
        if not wps:
            return Reference()
        seg = self.spec["segment_s"]
        n_seg = len(wps) - 1
        tau = t_s - self.spec["start_s"]
        if not (tau > 0.0) or not (seg > 0.0) or n_seg == 0:
            return _rest(wps[-1] if tau >= 0.0 and n_seg == 0 else wps[0])
        kf = math.floor(tau / seg)
        if kf >= n_seg:
            return _rest(wps[-1])
        k = int(kf)
        a, b = wps[k], wps[k + 1]
        s_ = tau / seg - kf
        s2, s3 = s_ * s_, s_ * s_ * s_
        pos_f = s3 * (10.0 - 15.0 * s_ + 6.0 * s2)
        vel_f = s2 * (30.0 - 60.0 * s_ + 30.0 * s2) / seg
        acc_f = s_ * (60.0 - 180.0 * s_ + 120.0 * s2) / (seg * seg)
        r = Reference()
        for i in range(3):
            d = b[i] - a[i]
            r.pos[i] = a[i] + d * pos_f
            r.vel[i] = d * vel_f
            r.acc[i] = d * acc_f
        return r
