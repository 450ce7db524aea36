"""External disturbances as sums of sinusoids per joint, e.g. eq (49)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from slidingmode._validate import ParameterError, nonnegative, scalar


@njit(forceinline=True)
def sinusoid_sum(t, p, d):
    """``d_i(t) = sum_k a_k sin(w_k t + phi_k)`` over the terms of joint ``i``.

    ``p = (n_terms, [joint, a, w, phi] * n_terms)``; joints are 0-based here.
    """
    for i in range(d.shape[0]):
        d[i] = 0.0
    m = int(p[0])
    for k in range(m):
        j = int(p[1 + 4 * k])
        d[j] += p[2 + 4 * k] * math.sin(p[3 + 4 * k] * t + p[4 + 4 * k])


@dataclass(frozen=True)
class SinusoidTerm:
    """One term ``amplitude * sin(omega * t + phase)`` on ``joint`` (numbered from 1)."""

    joint: int
    amplitude: float
    omega: float
    phase: float = 0.0

    def __post_init__(self):
        if isinstance(self.joint, bool) or not isinstance(self.joint, int) or self.joint < 1:
            raise ParameterError(f"disturbance term joint must be an integer >= 1, got {self.joint!r}")
        object.__setattr__(self, "amplitude", scalar("disturbance amplitude", self.amplitude))
        object.__setattr__(self, "omega", nonnegative("disturbance omega", self.omega))
        object.__setattr__(self, "phase", scalar("disturbance phase", self.phase))


@dataclass(frozen=True)
class SinusoidalDisturbance:
    """``tau_d(t)``: a sum of sinusoids per joint; acts on the true plant only."""

    terms: tuple[SinusoidTerm, ...] = ()

    kernel = sinusoid_sum

    def __post_init__(self):
        object.__setattr__(self, "terms", tuple(self.terms))

    def check_joints(self, n: int) -> None:
        for t in self.terms:
            if t.joint > n:
                raise ParameterError(f"disturbance term joint must be <= {n} (the arm has {n} joints), got {t.joint}")

    def pack(self) -> np.ndarray:
        p = [float(len(self.terms))]
        for t in self.terms:
            p += [float(t.joint - 1), t.amplitude, t.omega, t.phase]
        return np.array(p, dtype=np.float64)

    def __call__(self, t: float, n: int) -> np.ndarray:
        d = np.empty(n)
        sinusoid_sum(float(t), self.pack(), d)
        return d
