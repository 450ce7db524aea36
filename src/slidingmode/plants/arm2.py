"""The paper's two-link planar arm, eq (47) of Sun (2022).

Joint angles are measured as in the paper: ``G1 = (m1 + m2) l1 g cos(q1) + ...``, i.e. from
the horizontal. Units: kg, m, kg m^2, m/s^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np
from numba import njit

from slidingmode._validate import ParameterError, positive, scalar
from slidingmode.linalg import forward_solve
from slidingmode.plants.joints import trig, trigs


@njit(forceinline=True)
def arm2_dynamics(q, cs, qd, p, M, h):
    """Fill ``M = M(q)`` and ``h = C(q, qd) qd + G(q)`` of eq (47).

    ``cs = (cos q1, cos q2, sin q1, sin q2)`` (:func:`~slidingmode.plants.joints.joint_trig`);
    ``cos(q1 + q2) = cos q1 cos q2 - sin q1 sin q2``. ``p = (m1, m2, l1, l2, J1, J2, g)``.
    """
    m1 = p[0]
    m2 = p[1]
    l1 = p[2]
    l2 = p[3]
    J1 = p[4]
    J2 = p[5]
    g = p[6]
    c1 = cs[0]
    c2 = cs[1]
    s1 = cs[2]
    s2 = cs[3]
    c12 = c1 * c2 - s1 * s2
    a = m2 * l1 * l2
    M[0, 0] = (m1 + m2) * l1 * l1 + m2 * l2 * l2 + 2.0 * a * c2 + J1
    M[0, 1] = m2 * l2 * l2 + a * c2
    M[1, 0] = M[0, 1]
    M[1, 1] = m2 * l2 * l2 + J2
    # C(q, qd) qd with C11 = -2 a s2 qd2, C12 = -a s2 qd2, C21 = a s2 qd1, C22 = 0.
    h[0] = -2.0 * a * s2 * qd[1] * qd[0] - a * s2 * qd[1] * qd[1]
    h[1] = a * s2 * qd[0] * qd[0]
    h[0] += (m1 + m2) * l1 * g * c1 + m2 * l2 * g * c12
    h[1] += m2 * l2 * g * c12


@njit(forceinline=True)
def arm2_forward(q, cs, qd, taud, fr, p, M, h, qdd):
    """The true plant's forward dynamics: eq (47)'s ``M`` and ``h``, then eq (1) solved for
    ``qdd`` (:func:`~slidingmode.linalg.forward_solve`; the 2x2 solve is closed-form)."""
    arm2_dynamics(q, cs, qd, p, M, h)
    forward_solve(M, h, taud, fr, qdd)


@njit(cache=True)  # safe to cache: the kernel it inlines lives in this file
def arm2_mass_matrices(Q, CS, p, out):
    """``out[k] = M(Q[k])`` for a stack of configurations with their ``CS[k]`` (one call, not
    one per sample)."""
    h = np.empty(2)
    qd = np.zeros(2)
    for k in range(Q.shape[0]):
        arm2_dynamics(Q[k], CS[k], qd, p, out[k], h)


@njit
def arm2_coriolis_matrix(q, qd, p, C):
    """The matrix ``C(q, qd)`` of eq (47), for analysis and tests (the loop uses ``C qd``)."""
    a = p[1] * p[2] * p[3]
    s2 = math.sin(q[1])
    C[0, 0] = -2.0 * a * s2 * qd[1]
    C[0, 1] = -a * s2 * qd[1]
    C[1, 0] = a * s2 * qd[0]
    C[1, 1] = 0.0


@dataclass(frozen=True)
class TwoLinkArm:
    """Rigid two-link arm of eq (47); the nominal values are those of Section 4."""

    m1: float = 0.5
    m2: float = 1.5
    l1: float = 1.0
    l2: float = 0.8
    J1: float = 5.0
    J2: float = 5.0
    g: float = 9.8

    kernel = arm2_dynamics  # M and h: the nominal model's kernel
    forward_kernel = arm2_forward  # qdd: the true plant's kernel
    n_joints = 2
    #: parameters that a "x% fluctuation" scales (``g`` is a constant of nature)
    physical = ("m1", "m2", "l1", "l2", "J1", "J2")

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "g":
                object.__setattr__(self, f.name, scalar("g", v))
            else:
                object.__setattr__(self, f.name, positive(f.name, v))

    def pack(self) -> np.ndarray:
        return np.array([getattr(self, f.name) for f in fields(self)], dtype=np.float64)

    def scaled(self, factor: float) -> TwoLinkArm:
        """The arm with every physical parameter multiplied by ``factor``."""
        positive("scale", factor)
        return replace(self, **{k: getattr(self, k) * factor for k in self.physical})

    def with_params(self, **changes) -> TwoLinkArm:
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            known = [f.name for f in fields(self)]
            raise ParameterError(f"unknown parameter(s) of TwoLinkArm: {sorted(unknown)}; known: {known}")
        return replace(self, **changes)

    # Python-level evaluation shares the compiled kernel (one implementation of eq 47).
    def mass_matrix(self, q) -> np.ndarray:
        M = np.empty((2, 2))
        h = np.empty(2)
        arm2_dynamics(np.asarray(q, float), trig(q), np.zeros(2), self.pack(), M, h)
        return M

    def mass_matrices(self, Q) -> np.ndarray:
        """``M(q)`` for each row of ``Q`` (shape ``(k, 2)``), in one compiled call."""
        Q = np.ascontiguousarray(Q, dtype=float)
        out = np.empty((Q.shape[0], 2, 2))
        arm2_mass_matrices(Q, trigs(Q), self.pack(), out)
        return out

    def bias(self, q, qd) -> np.ndarray:
        """``C(q, qd) qd + G(q)``."""
        M = np.empty((2, 2))
        h = np.empty(2)
        arm2_dynamics(np.asarray(q, float), trig(q), np.asarray(qd, float), self.pack(), M, h)
        return h

    def gravity(self, q) -> np.ndarray:
        return self.bias(q, np.zeros(2))

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        C = np.empty((2, 2))
        arm2_coriolis_matrix(np.asarray(q, float), np.asarray(qd, float), self.pack(), C)
        return C
