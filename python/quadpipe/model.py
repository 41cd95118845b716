"""The quadrotor model's numbers a controller needs: :class:`QuadParams` and eq (4).

Rust: ``common/src/params.rs``, ``common/src/mixing.rs``. The arithmetic is
written in the same order as the Rust code, so that the same IEEE-754
operations give the same bits.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Union

#: The paper's printed rotor inertia (docs/decisions.md P3), used only with ``paper_literal_jr``.
PAPER_LITERAL_JR = 1.4193

#: A field of :class:`QuadParams` as it travels in the job's JSON.
ParamValue = Union[float, bool]


@dataclass(frozen=True)
class QuadParams:
    """The quadrotor of the job (Rust ``quad_common::QuadParams``), SI units, read only.

    The defaults are Rust's ``QuadParams::default()``: paper Table 1 with
    docs/decisions.md P3 and P4, and the chosen rotor constants of section 1.
    Building one refuses a value that is not finite, not positive (``jr_kgm2``:
    negative) or of the wrong type, naming the field (``ValueError``).
    """

    #: Mass ``m`` [kg].
    mass_kg: float = 0.23
    #: Lever arm ``l`` [m].
    arm_m: float = 0.215
    #: Body inertia about x, ``Ix`` [kg m^2].
    ix_kgm2: float = 5.136e-3
    #: Body inertia about y, ``Iy`` [kg m^2].
    iy_kgm2: float = 5.136e-3
    #: Body inertia about z, ``Iz`` [kg m^2].
    iz_kgm2: float = 1.0616e-2
    #: Rotor inertia ``Jr`` [kg m^2] (P3: 1.4193e-5; the paper prints 1.4193).
    jr_kgm2: float = 1.4193e-5
    #: Gravity ``g`` [m/s^2].
    gravity_mps2: float = 9.8
    #: Thrust factor ``t`` of eq (2) [N s^2].
    thrust_factor_ns2: float = 2.98e-6
    #: Rotor drag torque coefficient [N m s^2]; eq (2)'s ``d`` is this over ``l`` (P5).
    drag_torque_nms2: float = 1.14e-7
    #: P2 as printed: both gyroscopic terms with a ``+`` sign (``s_p = +1``).
    paper_literal_gyro_sign: bool = False
    #: P3 as printed: ``Jr = 1.4193``.
    paper_literal_jr: bool = False

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(f.default, bool):
                if not isinstance(value, bool):
                    raise ValueError(f"`{f.name}` is true or false, got {value!r}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"`{f.name}` is a number, got {value!r}")
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f"`{f.name}` must be finite, got {value}")
            if f.name == "jr_kgm2" and value < 0.0:
                raise ValueError(f"`{f.name}` must be >= 0, got {value}")
            if f.name != "jr_kgm2" and not value > 0.0:
                raise ValueError(f"`{f.name}` must be > 0, got {value}")
            object.__setattr__(self, f.name, value)  # an int of the JSON becomes the f64 Rust reads

    @classmethod
    def from_json(cls, doc: object) -> QuadParams:
        """The parameters of the job's ``params`` object: every field, and no other.

        Raises ``ValueError`` naming the missing, unknown or bad field.
        """
        if not isinstance(doc, Mapping):
            raise ValueError(f"is a JSON object, got {type(doc).__name__}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = [k for k in doc if k not in names]
        if unknown:
            raise ValueError(f"unknown field `{unknown[0]}` (the fields: {', '.join(names)})")
        missing = [n for n in names if n not in doc]
        if missing:
            raise ValueError(f"missing field `{missing[0]}`")
        return cls(**doc)

    def to_json(self) -> dict[str, ParamValue]:
        """The ``params`` object of a job document (what :meth:`from_json` reads)."""
        return dataclasses.asdict(self)

    def jr_effective(self) -> float:
        """Rotor inertia actually used [kg m^2] (the P3 switch applied)."""
        return PAPER_LITERAL_JR if self.paper_literal_jr else self.jr_kgm2

    def drag_factor(self) -> float:
        """The ``d`` of eq (2): the drag torque coefficient over the arm length (P5) [N s^2]."""
        return self.drag_torque_nms2 / self.arm_m


@dataclass(frozen=True)
class Coeffs:
    """Coefficients of eq (4) with docs/decisions.md P1 and P2 applied."""

    c1: float  # (Iy - Iz)/Ix
    c2: float  # Jr/Ix
    c3: float  # (Iz - Ix)/Iy (P1)
    c4: float  # Jr/Iy
    c5: float  # (Ix - Iy)/Iz
    c6: float  # l/Ix [1/(kg m)]
    c7: float  # l/Iy
    c8: float  # l/Iz
    s_r: float  # gyroscopic sign, roll
    s_p: float  # gyroscopic sign, pitch (P2: -1)
    m: float  # mass [kg]
    g: float  # gravity [m/s^2]


def coeffs(p: QuadParams) -> Coeffs:
    """Eq (4) coefficients of the quadrotor ``p``."""
    jr = p.jr_effective()
    ix, iy, iz, arm = p.ix_kgm2, p.iy_kgm2, p.iz_kgm2, p.arm_m
    return Coeffs(
        c1=(iy - iz) / ix,
        c2=jr / ix,
        c3=(iz - ix) / iy,
        c4=jr / iy,
        c5=(ix - iy) / iz,
        c6=arm / ix,
        c7=arm / iy,
        c8=arm / iz,
        s_r=1.0,
        s_p=1.0 if p.paper_literal_gyro_sign else -1.0,
        m=p.mass_kg,
        g=p.gravity_mps2,
    )


def omega_squared(u: Sequence[float], p: QuadParams) -> list[float]:
    """Inverse of eq (2): squared rotor speeds [rad^2/s^2], each clipped at zero."""
    t = p.thrust_factor_ns2
    d = p.drag_factor()
    a = u[0] / t
    b = u[1] / t
    c = u[2] / d
    s = u[3] / t
    even = 0.5 * (s + c)
    odd = 0.5 * (s - c)
    o2 = 0.5 * (even - a)
    o4 = 0.5 * (even + a)
    o1 = 0.5 * (odd - b)
    o3 = 0.5 * (odd + b)
    return [max(o1, 0.0), max(o2, 0.0), max(o3, 0.0), max(o4, 0.0)]


def residual_omega(u: Sequence[float], p: QuadParams) -> float:
    """Residual rotor speed ``Omega = O2 + O4 - O1 - O3`` [rad/s] of eq (2)."""
    sq = omega_squared(u, p)
    return math.sqrt(sq[1]) + math.sqrt(sq[3]) - math.sqrt(sq[0]) - math.sqrt(sq[2])
