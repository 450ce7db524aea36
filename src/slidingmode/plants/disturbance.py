"""External disturbances as sums of sinusoids per joint, e.g. eq (49)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from slidingmode._layout import grouped_terms
from slidingmode._validate import nonnegative, scalar
from slidingmode.errors import ParameterError
from slidingmode.kernels import kernel


@kernel
def sinusoid_sum(t, p, lay, d):
    """``d_j = sum of amplitude * sin(omega t + phase)`` over the terms on joint ``j`` (eq 49).

    ``lay = (n_groups, (n_terms, joint * n_terms) * n_groups)`` (integers, joints 0-based; a
    compile-time constant in the compiled loop, see :mod:`slidingmode._layout`) and
    ``p = ((omega, phase, amplitude * n_terms) * n_groups)``: terms with the same
    ``(omega, phase)`` share one ``sin`` (eq 49's 100 Hz term acts on both joints, so the
    paper's disturbance takes 3 calls instead of 4).
    """
    for i in range(d.shape[0]):
        d[i] = 0.0
    k = 0
    j = 1
    for _ in range(lay[0]):
        sn = math.sin(p[k] * t + p[k + 1])
        k += 2
        m = lay[j]
        j += 1
        for _ in range(m):
            d[lay[j]] += p[k] * sn
            j += 1
            k += 1


@dataclass(frozen=True)
class SinusoidTerm:
    """One term ``amplitude * sin(omega * t + phase)`` on ``joint`` (numbered from 1)."""

    joint: int
    amplitude: float
    omega: float
    phase: float = 0.0

    def __post_init__(self):
        if isinstance(self.joint, bool) or not isinstance(self.joint, int) or self.joint < 1:
            raise ParameterError(f"joint must be an integer >= 1, got {self.joint!r}", "joint", "an integer >= 1",
                                 self.joint)
        object.__setattr__(self, "amplitude", scalar("amplitude", self.amplitude))
        object.__setattr__(self, "omega", nonnegative("omega", self.omega))
        object.__setattr__(self, "phase", scalar("phase", self.phase))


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

    def scaled(self, factor: float) -> SinusoidalDisturbance:
        """Every amplitude times ``factor``. The layout stays, so the scaled disturbance runs in
        the same compiled loop; ``scaled(0.0)`` is no disturbance (every term adds exactly 0)
        without compiling another loop."""
        k = scalar("disturbance scale", factor)
        return SinusoidalDisturbance(tuple(replace(t, amplitude=t.amplitude * k) for t in self.terms))

    @cached_property  # the parameters are frozen; Python-level calls (per RK stage in a NumPy loop) reuse it
    def _parts(self) -> tuple[tuple[int, ...], list[float]]:
        return grouped_terms(((t.omega, t.phase), t.joint - 1, t.amplitude) for t in self.terms)

    def layout(self) -> tuple[int, ...]:
        """The kernel's integer layout (see :func:`sinusoid_sum`): terms grouped by
        ``(omega, phase)`` in order of first appearance (each joint's sum keeps its terms' order
        unless joints list shared frequencies in different orders, which can change the last
        bit)."""
        return self._parts[0]

    def pack(self) -> np.ndarray:
        """The kernel's float values, in the order of :meth:`layout`."""
        return np.array(self._parts[1], dtype=np.float64)

    def __call__(self, t: float, n: int) -> np.ndarray:
        d = np.empty(n)
        lay, p = self._parts
        sinusoid_sum(float(t), np.array(p, dtype=np.float64), np.array(lay, dtype=np.int64), d)
        return d
