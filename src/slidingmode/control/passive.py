"""Zero torque: the open-loop arm, for physics checks (energy, integrator order)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from slidingmode._validate import ParameterError


@njit(forceinline=True)
def zero_torque_law(t, q, qd, qr, qdr, qddr, M0, h0, gh, xc, p, tau, s, dxc, diag, work):
    for i in range(q.shape[0]):
        tau[i] = 0.0
        s[i] = 0.0


@dataclass(frozen=True)
class ZeroTorque:
    """``tau = 0``; the observer, if any, is ignored by the plant (no compensation)."""

    n_joints: int

    kernel = zero_torque_law
    n_state = 0
    n_diag = 0
    work_size = 1

    def __post_init__(self):
        if isinstance(self.n_joints, bool) or not isinstance(self.n_joints, int) or self.n_joints < 1:
            raise ParameterError(f"n_joints must be an integer >= 1, got {self.n_joints!r}")

    def pack(self) -> np.ndarray:
        return np.zeros(1)

    def initial_state(self, q0, qd0) -> np.ndarray:
        return np.zeros(0)
