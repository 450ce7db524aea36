"""Joint friction acting on the true plant only: eq (48), viscous plus Coulomb per joint."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from slidingmode._validate import ParameterError, joint_vector


@njit(forceinline=True)
def viscous_coulomb(q, qd, p, F):
    """``F_i = b_i qd_i + c_i sign(qd_i)`` with ``sign(0) = 0``; ``p = (b_1..b_n, c_1..c_n)``."""
    n = qd.shape[0]
    for i in range(n):
        v = qd[i]
        s = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        F[i] = p[i] * v + p[n + i] * s


@dataclass(frozen=True)
class ViscousCoulombFriction:
    """``F(q, qd) = viscous * qd + coulomb * sign(qd)`` per joint (eq 48)."""

    viscous: tuple[float, ...]
    coulomb: tuple[float, ...]

    kernel = viscous_coulomb

    def __post_init__(self):
        v = joint_vector("friction.viscous", self.viscous)
        c = joint_vector("friction.coulomb", self.coulomb, len(v))
        for name, vals in (("friction.viscous", v), ("friction.coulomb", c)):
            for i, x in enumerate(vals):
                if x < 0:
                    raise ParameterError(f"{name}[{i}] must be >= 0, got {x!r}")
        object.__setattr__(self, "viscous", v)
        object.__setattr__(self, "coulomb", c)

    @classmethod
    def none(cls, n: int) -> ViscousCoulombFriction:
        return cls((0.0,) * n, (0.0,) * n)

    @property
    def n_joints(self) -> int:
        return len(self.viscous)

    def pack(self) -> np.ndarray:
        return np.array(self.viscous + self.coulomb, dtype=np.float64)

    def __call__(self, q, qd) -> np.ndarray:
        F = np.empty(self.n_joints)
        viscous_coulomb(np.asarray(q, float), np.asarray(qd, float), self.pack(), F)
        return F
