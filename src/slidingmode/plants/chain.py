"""A serial chain of revolute joints (an n-joint arm), compiled: the recursive Newton-Euler
algorithm (RNEA) in numba, built from a Pinocchio model's joint placements and inertias.

``h = C(q, qd) qd + G(q)`` is one RNEA pass with ``qdd = 0``; ``M(q)`` is n further passes with
unit accelerations, no velocity and no gravity (column k of M is the torque that ``qdd = e_k``
needs; those passes start at joint k and drop the velocity products). The joint transforms
depend only on q and are computed once for all n + 1 passes. This is one algorithm (not CRBA
and ABA) for both quantities; tests check it against Pinocchio's ``crba`` and
``nonLinearEffects`` and, through the loop's Cholesky solve, against ``aba``.

Spatial vectors are (angular; linear) in each link's frame (Featherstone's convention); joint i's
frame is its parent's frame moved by the fixed placement ``(R0_i, p_i)`` and rotated by ``q_i``
about the unit ``axis_i``. Gravity enters as a base acceleration of ``-g``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from slidingmode._validate import ParameterError, nonnegative, positive

JOINT_SIZE = 29  # R0 (9, row-major), p (3), axis (3), mass, com (3), inertia about the com (9), armature
HEADER = 4  # n, gravity (3)


@njit
def _transforms(q, p, n, R, P):
    """``R[i]`` (child to parent rotation) and ``P[i]`` (child origin in the parent frame)."""
    for i in range(n):
        o = HEADER + JOINT_SIZE * i
        ax, ay, az = p[o + 12], p[o + 13], p[o + 14]
        c = math.cos(q[i])
        s = math.sin(q[i])
        t = 1.0 - c
        # Rodrigues: rotation by q_i about the unit axis
        J00 = c + t * ax * ax
        J01 = t * ax * ay - s * az
        J02 = t * ax * az + s * ay
        J10 = t * ay * ax + s * az
        J11 = c + t * ay * ay
        J12 = t * ay * az - s * ax
        J20 = t * az * ax - s * ay
        J21 = t * az * ay + s * ax
        J22 = c + t * az * az
        for r in range(3):
            a0, a1, a2 = p[o + 3 * r], p[o + 3 * r + 1], p[o + 3 * r + 2]
            R[i, 3 * r] = a0 * J00 + a1 * J10 + a2 * J20
            R[i, 3 * r + 1] = a0 * J01 + a1 * J11 + a2 * J21
            R[i, 3 * r + 2] = a0 * J02 + a1 * J12 + a2 * J22
            P[i, r] = p[o + 9 + r]


@njit(forceinline=True)
def _motion_to_child(R, P, i, w0, w1, w2, v0, v1, v2):
    """A motion vector ``(w; v)`` of joint i's parent frame in joint i's frame:
    ``w' = R^T w``, ``v' = R^T (v + w x p)``."""
    px, py, pz = P[i, 0], P[i, 1], P[i, 2]
    u0 = v0 + w1 * pz - w2 * py
    u1 = v1 + w2 * px - w0 * pz
    u2 = v2 + w0 * py - w1 * px
    return (R[i, 0] * w0 + R[i, 3] * w1 + R[i, 6] * w2,
            R[i, 1] * w0 + R[i, 4] * w1 + R[i, 7] * w2,
            R[i, 2] * w0 + R[i, 5] * w1 + R[i, 8] * w2,
            R[i, 0] * u0 + R[i, 3] * u1 + R[i, 6] * u2,
            R[i, 1] * u0 + R[i, 4] * u1 + R[i, 7] * u2,
            R[i, 2] * u0 + R[i, 5] * u1 + R[i, 8] * u2)


@njit
def _rnea(p, n, R, P, qd, qdd, tau, V, A, F):
    """Torques ``tau`` for ``(qd, qdd)`` with gravity on the transforms ``R, P``.
    ``V, A, F``: (n, 6) scratch."""
    for i in range(n):
        o = HEADER + JOINT_SIZE * i
        ax, ay, az = p[o + 12], p[o + 13], p[o + 14]
        if i == 0:
            pw0 = pw1 = pw2 = pv0 = pv1 = pv2 = 0.0
            aw0 = aw1 = aw2 = 0.0
            al0, al1, al2 = -p[1], -p[2], -p[3]  # gravity as a base acceleration of -g
        else:
            pw0, pw1, pw2 = V[i - 1, 0], V[i - 1, 1], V[i - 1, 2]
            pv0, pv1, pv2 = V[i - 1, 3], V[i - 1, 4], V[i - 1, 5]
            aw0, aw1, aw2 = A[i - 1, 0], A[i - 1, 1], A[i - 1, 2]
            al0, al1, al2 = A[i - 1, 3], A[i - 1, 4], A[i - 1, 5]
        w0, w1, w2, v0, v1, v2 = _motion_to_child(R, P, i, pw0, pw1, pw2, pv0, pv1, pv2)
        dw0, dw1, dw2, dv0, dv1, dv2 = _motion_to_child(R, P, i, aw0, aw1, aw2, al0, al1, al2)
        wq = qd[i]
        # velocity: v_i = X v_p + S qd; acceleration: a_i = X a_p + S qdd + v_i x S qd
        w0 += ax * wq
        w1 += ay * wq
        w2 += az * wq
        sx, sy, sz = ax * wq, ay * wq, az * wq
        dw0 += ax * qdd[i] + (w1 * sz - w2 * sy)
        dw1 += ay * qdd[i] + (w2 * sx - w0 * sz)
        dw2 += az * qdd[i] + (w0 * sy - w1 * sx)
        dv0 += v1 * sz - v2 * sy
        dv1 += v2 * sx - v0 * sz
        dv2 += v0 * sy - v1 * sx
        V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5] = w0, w1, w2, v0, v1, v2
        A[i, 0], A[i, 1], A[i, 2], A[i, 3], A[i, 4], A[i, 5] = dw0, dw1, dw2, dv0, dv1, dv2
        # f = I a + v x* (I v)
        n0, n1, n2, f0, f1, f2 = _inertia_times(p, o, dw0, dw1, dw2, dv0, dv1, dv2)
        hn0, hn1, hn2, hf0, hf1, hf2 = _inertia_times(p, o, w0, w1, w2, v0, v1, v2)
        F[i, 0] = n0 + (w1 * hn2 - w2 * hn1) + (v1 * hf2 - v2 * hf1)
        F[i, 1] = n1 + (w2 * hn0 - w0 * hn2) + (v2 * hf0 - v0 * hf2)
        F[i, 2] = n2 + (w0 * hn1 - w1 * hn0) + (v0 * hf1 - v1 * hf0)
        F[i, 3] = f0 + (w1 * hf2 - w2 * hf1)
        F[i, 4] = f1 + (w2 * hf0 - w0 * hf2)
        F[i, 5] = f2 + (w0 * hf1 - w1 * hf0)
    _backward(p, n, R, P, tau, F)


@njit(forceinline=True)
def _backward(p, n, R, P, tau, F):
    """The RNEA's backward pass: joint torques, and each link's force added to its parent's."""
    for i in range(n - 1, -1, -1):
        o = HEADER + JOINT_SIZE * i
        tau[i] = p[o + 12] * F[i, 0] + p[o + 13] * F[i, 1] + p[o + 14] * F[i, 2]
        if i > 0:
            # child force to the parent frame: f_p = R f, n_p = R n + p x (R f)
            nn0 = R[i, 0] * F[i, 0] + R[i, 1] * F[i, 1] + R[i, 2] * F[i, 2]
            nn1 = R[i, 3] * F[i, 0] + R[i, 4] * F[i, 1] + R[i, 5] * F[i, 2]
            nn2 = R[i, 6] * F[i, 0] + R[i, 7] * F[i, 1] + R[i, 8] * F[i, 2]
            ff0 = R[i, 0] * F[i, 3] + R[i, 1] * F[i, 4] + R[i, 2] * F[i, 5]
            ff1 = R[i, 3] * F[i, 3] + R[i, 4] * F[i, 4] + R[i, 5] * F[i, 5]
            ff2 = R[i, 6] * F[i, 3] + R[i, 7] * F[i, 4] + R[i, 8] * F[i, 5]
            px, py, pz = P[i, 0], P[i, 1], P[i, 2]
            F[i - 1, 0] += nn0 + py * ff2 - pz * ff1
            F[i - 1, 1] += nn1 + pz * ff0 - px * ff2
            F[i - 1, 2] += nn2 + px * ff1 - py * ff0
            F[i - 1, 3] += ff0
            F[i - 1, 4] += ff1
            F[i - 1, 5] += ff2


@njit
def _unit_column(p, n, R, P, k, col, A, F):
    """Column k of M: the RNEA torques for ``qdd = e_k`` with no velocity and no gravity. Links
    before k do not move, so the forward pass starts at k; all velocity products vanish."""
    for i in range(k):
        for c in range(6):
            F[i, c] = 0.0
    for i in range(k, n):
        o = HEADER + JOINT_SIZE * i
        ax, ay, az = p[o + 12], p[o + 13], p[o + 14]
        if i == k:
            dw0, dw1, dw2, dv0, dv1, dv2 = ax, ay, az, 0.0, 0.0, 0.0
        else:
            dw0, dw1, dw2, dv0, dv1, dv2 = _motion_to_child(R, P, i, A[i - 1, 0], A[i - 1, 1], A[i - 1, 2],
                                                            A[i - 1, 3], A[i - 1, 4], A[i - 1, 5])
        A[i, 0], A[i, 1], A[i, 2], A[i, 3], A[i, 4], A[i, 5] = dw0, dw1, dw2, dv0, dv1, dv2
        F[i, 0], F[i, 1], F[i, 2], F[i, 3], F[i, 4], F[i, 5] = _inertia_times(p, o, dw0, dw1, dw2, dv0, dv1, dv2)
    _backward(p, n, R, P, col, F)


@njit(forceinline=True)
def _inertia_times(p, o, w0, w1, w2, v0, v1, v2):
    """Spatial inertia of the link at ``p[o:]`` (about the frame origin) times ``(w; v)``."""
    m = p[o + 15]
    cx, cy, cz = p[o + 16], p[o + 17], p[o + 18]
    # linear: m (v - c x w) = m (v + w x c)
    f0 = m * (v0 + w1 * cz - w2 * cy)
    f1 = m * (v1 + w2 * cx - w0 * cz)
    f2 = m * (v2 + w0 * cy - w1 * cx)
    # angular: Ic w + c x f  (Io = Ic - m [c]x^2, and Io w + m c x v = Ic w + c x (m (v + w x c)))
    n0 = p[o + 19] * w0 + p[o + 20] * w1 + p[o + 21] * w2 + (cy * f2 - cz * f1)
    n1 = p[o + 22] * w0 + p[o + 23] * w1 + p[o + 24] * w2 + (cz * f0 - cx * f2)
    n2 = p[o + 25] * w0 + p[o + 26] * w1 + p[o + 27] * w2 + (cx * f1 - cy * f0)
    return n0, n1, n2, f0, f1, f2


@njit
def chain_dynamics(q, qd, p, M, h):
    """Fill ``M = M(q)`` and ``h = C(q, qd) qd + G(q)`` of the chain packed in ``p``."""
    n = q.shape[0]
    R = np.empty((n, 9))
    P = np.empty((n, 3))
    V = np.empty((n, 6))
    A = np.empty((n, 6))
    F = np.empty((n, 6))
    e = np.zeros(n)
    col = np.empty(n)
    _transforms(q, p, n, R, P)
    _rnea(p, n, R, P, qd, e, h, V, A, F)
    for k in range(n):
        _unit_column(p, n, R, P, k, col, A, F)
        for i in range(n):
            M[i, k] = col[i]
        M[k, k] += p[HEADER + JOINT_SIZE * k + 28]  # rotor inertia (armature) of joint k
    for i in range(n):  # exact symmetry (the columns agree with the rows to rounding)
        for k in range(i + 1, n):
            s = 0.5 * (M[i, k] + M[k, i])
            M[i, k] = s
            M[k, i] = s


@dataclass(frozen=True)
class Link:
    """Joint i and its link: fixed placement in the parent frame (``rotation`` 3x3, ``translation``),
    revolute ``axis`` (unit, in the joint frame), and the link's mass, centre of mass and
    rotational inertia about the centre of mass (in the joint frame), and the joint's armature."""

    name: str
    rotation: tuple
    translation: tuple
    axis: tuple
    mass: float
    com: tuple
    inertia: tuple
    armature: float = 0.0  # rotor inertia reflected to the joint: adds to M_ii only

    def pack(self) -> list[float]:
        return [*np.ravel(self.rotation), *self.translation, *self.axis, self.mass, *self.com, *np.ravel(self.inertia),
                self.armature]


def _combine(mass, com, inertia, m2, c2, i2=None):
    """Two rigid bodies in one frame as one: total mass, centre of mass, inertia about it."""
    mt = mass + m2
    if mt <= 0:
        return mass, com, inertia
    c1, c2 = np.asarray(com, float), np.asarray(c2, float)
    ct = (mass * c1 + m2 * c2) / mt

    def shift(m, c, inertia_c):  # parallel axis to ct
        d = c - ct
        return np.asarray(inertia_c, float) + m * (d @ d * np.eye(3) - np.outer(d, d))

    it = shift(mass, c1, np.reshape(inertia, (3, 3))) + shift(m2, c2, np.zeros((3, 3)) if i2 is None else i2)
    return mt, ct, it


@dataclass(frozen=True)
class SerialChain:
    """An n-joint revolute serial arm (kernel :func:`chain_dynamics`).

    ``inertia_scale`` multiplies every link's mass and inertia (the controller's +20 % model
    error is ``inertia_scale = 1.2``); ``payload_mass`` (kg) at ``payload_com`` (in the last
    link's frame) is a point mass added to the last link, e.g. by a timed event
    ``ParameterEvent(t, {"payload_mass": 2.0})``.
    """

    name: str
    links: tuple[Link, ...]
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    inertia_scale: float = 1.0
    payload_mass: float = 0.0
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.0)

    kernel = chain_dynamics

    def __post_init__(self):
        if not self.links:
            raise ParameterError("a SerialChain needs at least one link")
        object.__setattr__(self, "inertia_scale", positive("inertia_scale", self.inertia_scale))
        object.__setattr__(self, "payload_mass", nonnegative("payload_mass", self.payload_mass))

    @property
    def n_joints(self) -> int:
        return len(self.links)

    def effective_links(self) -> tuple[Link, ...]:
        """The links as the dynamics see them: masses and inertias scaled, the payload merged
        into the last link (what :meth:`pack` compiles and the MuJoCo model is built from)."""
        out = []
        k = self.inertia_scale
        for i, link in enumerate(self.links):
            mass, com, inertia = k * link.mass, np.asarray(link.com, float), k * np.asarray(link.inertia, float)
            if i == self.n_joints - 1 and self.payload_mass > 0:
                mass, com, inertia = _combine(mass, com, inertia, self.payload_mass, self.payload_com)
            out.append(replace(link, mass=float(mass), com=tuple(com), inertia=tuple(np.ravel(inertia))))
        return tuple(out)

    def pack(self) -> np.ndarray:
        out = [float(self.n_joints), *self.gravity]
        for link in self.effective_links():
            out += link.pack()
        return np.array(out, dtype=np.float64)

    def scaled(self, factor: float) -> SerialChain:
        return replace(self, inertia_scale=self.inertia_scale * positive("factor", factor))

    def with_params(self, **changes) -> SerialChain:
        allowed = {"payload_mass", "payload_com", "inertia_scale"}
        unknown = set(changes) - allowed
        if unknown:
            raise ParameterError(f"unknown parameter(s) {sorted(unknown)} of a SerialChain; known: {sorted(allowed)}")
        return replace(self, **changes)

    def mass_matrix(self, q) -> np.ndarray:
        M = np.empty((self.n_joints, self.n_joints))
        chain_dynamics(np.asarray(q, float), np.zeros(self.n_joints), self.pack(), M, np.empty(self.n_joints))
        return M

    def bias(self, q, qd) -> np.ndarray:
        h = np.empty(self.n_joints)
        chain_dynamics(np.asarray(q, float), np.asarray(qd, float), self.pack(), np.empty((self.n_joints,) * 2), h)
        return h
