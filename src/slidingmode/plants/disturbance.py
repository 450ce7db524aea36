"""External disturbances as sums of sinusoids per joint, e.g. eq (49)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from slidingmode._layout import grouped_terms
from slidingmode._validate import ParameterError, nonnegative, scalar


@njit(forceinline=True)
def sinusoid_sum(t, p, d):
    """``d_j = sum of amplitude * sin(omega t + phase)`` over the terms on joint ``j`` (eq 49).

    ``p = (n_groups, [omega, phase, n_terms, (joint, amplitude) * n_terms] * n_groups)``, joints
    0-based: terms with the same ``(omega, phase)`` share one ``sin`` (eq 49's 100 Hz term acts
    on both joints, so the paper's disturbance takes 3 calls instead of 4).
    """
    for i in range(d.shape[0]):
        d[i] = 0.0
    k = 1
    for _ in range(int(p[0])):
        sn = math.sin(p[k] * t + p[k + 1])
        m = int(p[k + 2])
        k += 3
        for _ in range(m):
            d[int(p[k])] += p[k + 1] * sn
            k += 2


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
        """The kernel's layout: terms grouped by ``(omega, phase)`` in order of first appearance
        (each joint's sum keeps its terms' order unless joints list shared frequencies in
        different orders, which can change the last bit)."""
        p = grouped_terms(((t.omega, t.phase), float(t.joint - 1), t.amplitude) for t in self.terms)
        return np.array(p, dtype=np.float64)

    def __call__(self, t: float, n: int) -> np.ndarray:
        d = np.empty(n)
        sinusoid_sum(float(t), self.pack(), d)
        return d
