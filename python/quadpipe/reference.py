"""Position references (Rust: ``controller/src/reference.rs``), evaluated
from the job's ``reference`` at the tick's time, in the same operation order
as the Rust code (same bits)."""

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Reference:
    """Reference position [m], velocity [m/s] and acceleration [m/s^2] (numpy arrays of 3)."""

    pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acc: np.ndarray = field(default_factory=lambda: np.zeros(3))


def _rest(pos):
    return Reference(pos=np.array(pos, dtype=float))


class Trajectory:
    """``hold`` (constant position), ``min_jerk`` (minimum-jerk segments
    between waypoints) or ``step`` (from -> to at ``at_s``)."""

    def __init__(self, spec):
        self.kind = spec["kind"]
        self.spec = spec
        if self.kind not in ("hold", "min_jerk", "step"):
            raise ValueError(f"unknown reference kind `{self.kind}`")

    def eval(self, t_s):
        s = self.spec
        if self.kind == "hold":
            return _rest(s["pos"])
        if self.kind == "step":
            return _rest(s["from"] if t_s < s["at_s"] else s["to"])
        return self._min_jerk(t_s)

    def _min_jerk(self, t_s):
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
