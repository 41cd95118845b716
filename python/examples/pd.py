"""A PD attitude and altitude hold in Python: level attitude, z = 0.

The Python twin of examples/rust-controller/src/main.rs.

    orchestrator launch --scenario A --controller-cmd "python3 python/examples/pd.py"
"""

from __future__ import annotations

import numpy as np

from quadpipe import Command, Controller, Estimate, Reference, run

KP, KD = 25.0, 10.0  # angular acceleration [rad/s^2] per rad and per rad/s
KPZ, KDZ = 4.0, 4.0  # vertical acceleration [m/s^2] per m and per m/s


class Pd(Controller):
    """PD on the angles and on z; the reference is not used."""

    def step(self, est: Estimate, ref: Reference) -> Command:
        p = self.params
        inertia = np.array([p.ix_kgm2, p.iy_kgm2, p.iz_kgm2])
        alpha = -KP * est.angles - KD * est.rates  # [rad/s^2]
        m, g = p.mass_kg, p.gravity_mps2
        az = -KPZ * est.pos[2] - KDZ * est.vel[2]
        tilt = max(np.cos(est.angles[0]) * np.cos(est.angles[1]), 0.3)
        u4 = min(max(m * (g + az) / tilt, 0.0), 3.0 * m * g)
        return Command(u=[*(alpha * inertia / p.arm_m), u4])


if __name__ == "__main__":
    run(Pd)
