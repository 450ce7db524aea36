"""Reference trajectories with analytic first and second derivatives.

Each joint's reference is ``offset + sum_k c_k exp(-r_k t) + sum_j a_j sin(w_j t + phi_j)``,
which covers the paper's family (Section 4), sinusoids and constants with one kernel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from slidingmode._validate import ParameterError, nonnegative, scalar


@njit(forceinline=True)
def exp_sine_reference(t, p, qr, qdr, qddr):
    """Evaluate the reference and its derivatives at ``t``.

    ``p`` layout, per joint in order: ``offset, n_exp, (c, r) * n_exp, n_sin, (a, w, phi) * n_sin``.
    """
    k = 0
    for i in range(qr.shape[0]):
        x = p[k]
        xd = 0.0
        xdd = 0.0
        m = int(p[k + 1])
        k += 2
        for _ in range(m):
            c = p[k]
            r = p[k + 1]
            ex = c * math.exp(-r * t)
            x += ex
            xd -= r * ex
            xdd += r * r * ex
            k += 2
        m = int(p[k])
        k += 1
        for _ in range(m):
            a = p[k]
            w = p[k + 1]
            ph = p[k + 2]
            arg = w * t + ph
            sn = math.sin(arg)
            cs = math.cos(arg)
            x += a * sn
            xd += a * w * cs
            xdd -= a * w * w * sn
            k += 3
        qr[i] = x
        qdr[i] = xd
        qddr[i] = xdd


@dataclass(frozen=True)
class JointReference:
    """One joint: ``offset + sum c exp(-rate t) + sum amplitude sin(omega t + phase)``."""

    offset: float = 0.0
    exponentials: tuple[tuple[float, float], ...] = ()  # (coef, rate)
    sinusoids: tuple[tuple[float, float, float], ...] = ()  # (amplitude, omega, phase)

    def __post_init__(self):
        object.__setattr__(self, "offset", scalar("reference offset", self.offset))
        ex = []
        for c, r in self.exponentials:
            ex.append((scalar("reference exponential coef", c), nonnegative("reference exponential rate", r)))
        sn = []
        for a, w, ph in self.sinusoids:
            sn.append((scalar("reference sinusoid amplitude", a), nonnegative("reference sinusoid omega", w),
                       scalar("reference sinusoid phase", ph)))
        object.__setattr__(self, "exponentials", tuple(ex))
        object.__setattr__(self, "sinusoids", tuple(sn))


@dataclass(frozen=True)
class Reference:
    """A joint-space reference ``q_d(t)``, twice differentiable, one entry per joint."""

    joints: tuple[JointReference, ...]

    kernel = exp_sine_reference

    def __post_init__(self):
        joints = tuple(self.joints)
        if not joints:
            raise ParameterError("reference.joints must list one entry per joint, got none")
        object.__setattr__(self, "joints", joints)

    @classmethod
    def constant(cls, values) -> Reference:
        return cls(tuple(JointReference(offset=float(v)) for v in values))

    @classmethod
    def sinusoid(cls, offset, amplitude, omega, phase=None) -> Reference:
        n = len(offset)
        phase = [0.0] * n if phase is None else phase
        return cls(tuple(JointReference(offset[i], (), ((amplitude[i], omega[i], phase[i]),)) for i in range(n)))

    @classmethod
    def sun2022(cls) -> Reference:
        """``q_d = [1.25 - 1.4 e^-t + 0.35 e^-4t, 1.25 + e^-t - 0.25 e^-4t]`` (Section 4)."""
        return cls((
            JointReference(1.25, ((-1.4, 1.0), (0.35, 4.0))),
            JointReference(1.25, ((1.0, 1.0), (-0.25, 4.0))),
        ))

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    def pack(self) -> np.ndarray:
        p: list[float] = []
        for j in self.joints:
            p += [j.offset, float(len(j.exponentials))]
            for c, r in j.exponentials:
                p += [c, r]
            p.append(float(len(j.sinusoids)))
            for a, w, ph in j.sinusoids:
                p += [a, w, ph]
        return np.array(p, dtype=np.float64)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q_d, qd_d, qdd_d)`` at time ``t``."""
        n = self.n_joints
        out = np.empty(n), np.empty(n), np.empty(n)
        exp_sine_reference(float(t), self.pack(), *out)
        return out

    def check_joints(self, n: int) -> None:
        if self.n_joints != n:
            raise ParameterError(f"reference has {self.n_joints} joints, the arm has {n}")
