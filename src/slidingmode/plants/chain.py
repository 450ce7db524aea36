"""A serial chain of revolute and prismatic joints (an n-joint arm), compiled: the recursive Newton-Euler
(RNEA), composite-rigid-body (CRBA) and articulated-body (ABA) algorithms in numba, built from a
Pinocchio model's joint placements and inertias (Featherstone, Rigid Body Dynamics Algorithms,
2008, Tables 5.1, 6.2 and 7.1).

The controller's nominal model needs ``M(q)`` (CRBA) and ``h = C(q, qd) qd + G(q)`` (one RNEA pass
with ``qdd = 0``): :func:`chain_dynamics`. The true plant needs ``qdd`` under a torque: ABA,
:func:`chain_forward`, in O(n) and without forming M. Tests check all three against Pinocchio's
``crba``, ``nonLinearEffects`` and ``aba``, and MuJoCo's model of the same chain.

Spatial vectors are (angular; linear) in each link's frame (Featherstone's convention); joint i's
frame is its parent's frame moved by the fixed placement ``(R0_i, p_i)`` and then, for a revolute
joint, rotated by ``q_i`` about the unit ``axis_i`` (motion subspace ``S = (axis; 0)``), for a
prismatic joint translated by ``q_i`` along it (``S = (0; axis)``). A continuous joint (a revolute
joint without limits) is a revolute joint here: the state is its angle. Gravity enters as a base
acceleration of ``-g``.

Each joint's type is a code in the packed parameters (``REVOLUTE``, ``PRISMATIC``); the revolute
branch of every kernel is the arithmetic of the revolute-only kernels it replaced, so revolute
chains give the same bits as before.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from slidingmode._validate import joint_vector, nonnegative, positive
from slidingmode.errors import ParameterError
from slidingmode.kernels import compiled, kernel, scratch
from slidingmode.linalg import forward_solve
from slidingmode.plants.joints import trig, trigs

# R0 (9, row-major), p (3), axis (3), mass, com (3), inertia about the com (9), armature, joint type
JOINT_SIZE = 30
HEADER = 4  # n, gravity (3)
KIND = 29  # offset of the joint-type code in a joint's block
REVOLUTE = 0.0  # revolute and continuous joints: q is an angle, cs holds its cos and sin
PRISMATIC = 1.0  # q is a displacement along the axis; cs is ignored
JOINT_KINDS = {"revolute": REVOLUTE, "continuous": REVOLUTE, "prismatic": PRISMATIC}


@kernel
def _transforms(q, cs, p, n, R, P):
    """``R[i]`` (child to parent rotation) and ``P[i]`` (child origin in the parent frame), from
    ``cs = (cos q, sin q)`` (:func:`~slidingmode.plants.joints.joint_trig`) for a revolute joint
    and from ``q`` for a prismatic one."""
    for i in range(n):
        o = HEADER + JOINT_SIZE * i
        ax, ay, az = p[o + 12], p[o + 13], p[o + 14]
        if p[o + KIND] == PRISMATIC:  # R = R0, P = p0 + R0 axis q
            d = q[i]
            for r in range(3):
                a0, a1, a2 = p[o + 3 * r], p[o + 3 * r + 1], p[o + 3 * r + 2]
                R[i, 3 * r], R[i, 3 * r + 1], R[i, 3 * r + 2] = a0, a1, a2
                P[i, r] = p[o + 9 + r] + (a0 * ax + a1 * ay + a2 * az) * d
            continue
        c = cs[i]
        s = cs[n + i]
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


@kernel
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


@kernel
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
        if p[o + KIND] == PRISMATIC:  # S qd = (0; s): v_i x S qd = (0; w x s)
            sx, sy, sz = ax * wq, ay * wq, az * wq
            v0 += sx
            v1 += sy
            v2 += sz
            dv0 += ax * qdd[i] + (w1 * sz - w2 * sy)
            dv1 += ay * qdd[i] + (w2 * sx - w0 * sz)
            dv2 += az * qdd[i] + (w0 * sy - w1 * sx)
        else:  # S qd = (s; 0): v_i x S qd = (w x s; v x s)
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


@kernel
def _force_to_parent(R, P, i, n0, n1, n2, f0, f1, f2):
    """A force ``(n; f)`` of joint i's frame in its parent's frame: ``f_p = R f``,
    ``n_p = R n + p x (R f)``."""
    nn0 = R[i, 0] * n0 + R[i, 1] * n1 + R[i, 2] * n2
    nn1 = R[i, 3] * n0 + R[i, 4] * n1 + R[i, 5] * n2
    nn2 = R[i, 6] * n0 + R[i, 7] * n1 + R[i, 8] * n2
    ff0 = R[i, 0] * f0 + R[i, 1] * f1 + R[i, 2] * f2
    ff1 = R[i, 3] * f0 + R[i, 4] * f1 + R[i, 5] * f2
    ff2 = R[i, 6] * f0 + R[i, 7] * f1 + R[i, 8] * f2
    px, py, pz = P[i, 0], P[i, 1], P[i, 2]
    return nn0 + py * ff2 - pz * ff1, nn1 + pz * ff0 - px * ff2, nn2 + px * ff1 - py * ff0, ff0, ff1, ff2


@kernel
def _project(p, o, n0, n1, n2, f0, f1, f2):
    """``S^T (n; f)``: a force's component along the joint at ``p[o:]`` (its torque about a revolute
    axis, its force along a prismatic one)."""
    if p[o + KIND] == PRISMATIC:
        return p[o + 12] * f0 + p[o + 13] * f1 + p[o + 14] * f2
    return p[o + 12] * n0 + p[o + 13] * n1 + p[o + 14] * n2


@kernel
def _subspace(p, o):
    """The joint's motion subspace ``S`` as ``(w; v)``."""
    ax, ay, az = p[o + 12], p[o + 13], p[o + 14]
    if p[o + KIND] == PRISMATIC:
        return 0.0, 0.0, 0.0, ax, ay, az
    return ax, ay, az, 0.0, 0.0, 0.0


@kernel
def _backward(p, n, R, P, tau, F):
    """The RNEA's backward pass: joint torques, and each link's force added to its parent's."""
    for i in range(n - 1, -1, -1):
        o = HEADER + JOINT_SIZE * i
        tau[i] = _project(p, o, F[i, 0], F[i, 1], F[i, 2], F[i, 3], F[i, 4], F[i, 5])
        if i > 0:
            g = _force_to_parent(R, P, i, F[i, 0], F[i, 1], F[i, 2], F[i, 3], F[i, 4], F[i, 5])
            for c in range(6):
                F[i - 1, c] += g[c]


@kernel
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


@kernel
def _rotate3(R, i, A, out, add):
    """``out (+)= R A R^T`` for 3x3 ``A`` and joint i's rotation ``R`` (child to parent)."""
    for r in range(3):
        t0 = R[i, 3 * r] * A[0, 0] + R[i, 3 * r + 1] * A[1, 0] + R[i, 3 * r + 2] * A[2, 0]
        t1 = R[i, 3 * r] * A[0, 1] + R[i, 3 * r + 1] * A[1, 1] + R[i, 3 * r + 2] * A[2, 1]
        t2 = R[i, 3 * r] * A[0, 2] + R[i, 3 * r + 1] * A[1, 2] + R[i, 3 * r + 2] * A[2, 2]
        for c in range(3):
            v = t0 * R[i, 3 * c] + t1 * R[i, 3 * c + 1] + t2 * R[i, 3 * c + 2]
            out[r, c] = out[r, c] + v if add else v


@kernel
def chain_mass_matrix(p, n, R, P, M):
    """``M(q)`` by the composite-rigid-body algorithm (CRBA; Featherstone 2008, Table 6.2) on the
    transforms ``R, P``, plus each joint's armature. The composite inertias are kept as rigid
    bodies (mass, centre of mass, inertia about it; the layout of ``p``), moved to the parent
    frame and merged by the parallel-axis theorem, which is cheaper than 6x6 congruences."""
    cp = scratch(p.shape[0])  # the composites, merged in place
    for k in range(p.shape[0]):
        cp[k] = p[k]
    Ic = scratch((3, 3))
    Ip = scratch((3, 3))
    c2, ct, d1, d2 = scratch(3), scratch(3), scratch(3), scratch(3)
    for i in range(n - 1, 0, -1):  # composite of link i and its descendants, into link i - 1
        oc = HEADER + JOINT_SIZE * i
        op = oc - JOINT_SIZE
        m2, m1 = cp[oc + 15], cp[op + 15]
        mt = m1 + m2
        for r in range(3):  # the child's centre of mass in the parent frame
            c2[r] = R[i, 3 * r] * cp[oc + 16] + R[i, 3 * r + 1] * cp[oc + 17] + R[i, 3 * r + 2] * cp[oc + 18] + P[i, r]
            for c in range(3):
                Ic[r, c] = cp[oc + 19 + 3 * r + c]
        _rotate3(R, i, Ic, Ip, False)
        for r in range(3):  # a massless composite keeps the parent's centre (its rotational inertia still adds)
            ct[r] = (m1 * cp[op + 16 + r] + m2 * c2[r]) / mt if mt > 0.0 else cp[op + 16 + r]
        for r in range(3):
            d1[r] = cp[op + 16 + r] - ct[r]
            d2[r] = c2[r] - ct[r]
        s1 = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
        s2 = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
        for r in range(3):
            for c in range(3):
                k = op + 19 + 3 * r + c
                eye = 1.0 if r == c else 0.0
                cp[k] += Ip[r, c] + m1 * (s1 * eye - d1[r] * d1[c]) + m2 * (s2 * eye - d2[r] * d2[c])
        cp[op + 15] = mt
        cp[op + 16], cp[op + 17], cp[op + 18] = ct[0], ct[1], ct[2]
    for i in range(n):
        o = HEADER + JOINT_SIZE * i
        # the force the composite needs for qdd_i = 1, carried up the chain (F = X^T F)
        s0, s1, s2, s3, s4, s5 = _subspace(p, o)
        f = _inertia_times(cp, o, s0, s1, s2, s3, s4, s5)
        M[i, i] = _project(p, o, f[0], f[1], f[2], f[3], f[4], f[5]) + p[o + 28]
        for j in range(i, 0, -1):
            f = _force_to_parent(R, P, j, f[0], f[1], f[2], f[3], f[4], f[5])
            oj = o - JOINT_SIZE * (i - j + 1)
            M[i, j - 1] = _project(p, oj, f[0], f[1], f[2], f[3], f[4], f[5])
            M[j - 1, i] = M[i, j - 1]


@kernel
def chain_dynamics(q, cs, qd, p, M, h):
    """Fill ``M = M(q)`` (CRBA) and ``h = C(q, qd) qd + G(q)`` (one RNEA pass with ``qdd = 0``)
    of the chain packed in ``p``: what a controller's nominal model provides."""
    n = q.shape[0]
    R = scratch((n, 9))
    P = scratch((n, 3))
    V = scratch((n, 6))
    A = scratch((n, 6))
    F = scratch((n, 6))
    _transforms(q, cs, p, n, R, P)
    _rnea(p, n, R, P, qd, scratch(n), h, V, A, F)  # qdd = 0
    chain_mass_matrix(p, n, R, P, M)


@kernel
def _inertia6(p, o, out):
    """The link's spatial inertia about its joint origin as a 6x6 matrix (the map of
    :func:`_inertia_times`): ``[[Ic + m (c.c 1 - c c^T), m [c]x], [-m [c]x, m 1]]``."""
    m = p[o + 15]
    c0, c1, c2 = p[o + 16], p[o + 17], p[o + 18]
    cc = c0 * c0 + c1 * c1 + c2 * c2
    c = (c0, c1, c2)
    for r in range(3):
        for k in range(3):
            out[r, k] = p[o + 19 + 3 * r + k] + m * ((cc if r == k else 0.0) - c[r] * c[k])
            out[r + 3, k + 3] = m if r == k else 0.0
    out[0, 3], out[0, 4], out[0, 5] = 0.0, -m * c2, m * c1
    out[1, 3], out[1, 4], out[1, 5] = m * c2, 0.0, -m * c0
    out[2, 3], out[2, 4], out[2, 5] = -m * c1, m * c0, 0.0
    for r in range(3):
        for k in range(3):
            out[k + 3, r] = out[r, k + 3]


@kernel
def _inertia_to_parent(R, P, i, Ia, out, S3):
    """``out += X^T Ia X`` for a symmetric 6x6 ``Ia`` of joint i's frame (an articulated
    inertia): blocks rotated, ``R A R^T``, then moved to the parent origin ``p``:
    ``A' = A + [p]x B^T - B [p]x - [p]x C [p]x``, ``B' = B + [p]x C``, ``C' = C``."""
    px, py, pz = P[i, 0], P[i, 1], P[i, 2]
    A, B, C, B3, T3 = S3[0], S3[1], S3[2], S3[3], S3[4]  # 3x3 scratch
    for r in range(3):
        for k in range(3):
            T3[r, k] = Ia[r, k]
    _rotate3(R, i, T3, A, False)
    for r in range(3):
        for k in range(3):
            T3[r, k] = Ia[r, k + 3]
    _rotate3(R, i, T3, B, False)
    for r in range(3):
        for k in range(3):
            T3[r, k] = Ia[r + 3, k + 3]
    _rotate3(R, i, T3, C, False)
    # [p]x X (rows) and X [p]x (columns) for the 3x3 products
    for k in range(3):  # B3 = [p]x C
        B3[0, k] = py * C[2, k] - pz * C[1, k]
        B3[1, k] = pz * C[0, k] - px * C[2, k]
        B3[2, k] = px * C[1, k] - py * C[0, k]
    for r in range(3):
        for k in range(3):
            out[r, k + 3] += B[r, k] + B3[r, k]
            out[k + 3, r] += B[r, k] + B3[r, k]
            out[r + 3, k + 3] += C[r, k]
    # A' = A + [p]x B^T - B [p]x - [p]x C [p]x = A + (Bp + B3') ... computed as A - G [p]x + [p]x B^T
    # with G = B + [p]x C = B + B3
    for r in range(3):  # T3 = (B + B3) [p]x
        g0, g1, g2 = B[r, 0] + B3[r, 0], B[r, 1] + B3[r, 1], B[r, 2] + B3[r, 2]
        T3[r, 0] = g1 * pz - g2 * py
        T3[r, 1] = g2 * px - g0 * pz
        T3[r, 2] = g0 * py - g1 * px
    for k in range(3):  # + [p]x B^T (row r of [p]x times column k of B^T = row k of B)
        out[0, k] += A[0, k] - T3[0, k] + (py * B[k, 2] - pz * B[k, 1])
        out[1, k] += A[1, k] - T3[1, k] + (pz * B[k, 0] - px * B[k, 2])
        out[2, k] += A[2, k] - T3[2, k] + (px * B[k, 1] - py * B[k, 0])


@kernel
def chain_forward(q, cs, qd, taud, fr, p, M, h, qdd):
    """Forward dynamics of the true plant by the articulated-body algorithm (ABA; Featherstone
    2008, Table 7.1): ``qdd`` under the joint torque ``taud - fr`` (control plus disturbance,
    minus friction), in O(n); joint armature enters each joint's D. ``M`` and ``h`` are unused
    (the analytic arm's forward kernel fills them; this signature is the loop's)."""
    n = q.shape[0]
    R = scratch((n, 9))
    P = scratch((n, 3))
    IA = scratch((n, 6, 6))
    _transforms(q, cs, p, n, R, P)
    V = scratch((n, 6))
    C = scratch((n, 6))
    PA = scratch((n, 6))
    U = scratch((n, 6))
    D = scratch(n)
    u = scratch(n)
    for i in range(n):  # velocities, velocity-product accelerations, bias forces
        o = HEADER + JOINT_SIZE * i
        _inertia6(p, o, IA[i])
        ax, ay, az = p[o + 12], p[o + 13], p[o + 14]
        if i == 0:
            w0 = w1 = w2 = v0 = v1 = v2 = 0.0
        else:
            w0, w1, w2, v0, v1, v2 = _motion_to_child(R, P, i, V[i - 1, 0], V[i - 1, 1], V[i - 1, 2],
                                                      V[i - 1, 3], V[i - 1, 4], V[i - 1, 5])
        sx, sy, sz = ax * qd[i], ay * qd[i], az * qd[i]
        if p[o + KIND] == PRISMATIC:
            v0 += sx
            v1 += sy
            v2 += sz
            V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5] = w0, w1, w2, v0, v1, v2
            # c = v x (S qd), with S qd = (0; s): (0; w x s)
            C[i, 0], C[i, 1], C[i, 2] = 0.0, 0.0, 0.0
            C[i, 3], C[i, 4], C[i, 5] = w1 * sz - w2 * sy, w2 * sx - w0 * sz, w0 * sy - w1 * sx
        else:
            w0 += sx
            w1 += sy
            w2 += sz
            V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5] = w0, w1, w2, v0, v1, v2
            # c = v x (S qd), with S qd = (s; 0): (w x s; v x s)
            C[i, 0], C[i, 1], C[i, 2] = w1 * sz - w2 * sy, w2 * sx - w0 * sz, w0 * sy - w1 * sx
            C[i, 3], C[i, 4], C[i, 5] = v1 * sz - v2 * sy, v2 * sx - v0 * sz, v0 * sy - v1 * sx
        # p = v x* (I v)
        hn0, hn1, hn2, hf0, hf1, hf2 = _inertia_times(p, o, w0, w1, w2, v0, v1, v2)
        PA[i, 0] = (w1 * hn2 - w2 * hn1) + (v1 * hf2 - v2 * hf1)
        PA[i, 1] = (w2 * hn0 - w0 * hn2) + (v2 * hf0 - v0 * hf2)
        PA[i, 2] = (w0 * hn1 - w1 * hn0) + (v0 * hf1 - v1 * hf0)
        PA[i, 3] = w1 * hf2 - w2 * hf1
        PA[i, 4] = w2 * hf0 - w0 * hf2
        PA[i, 5] = w0 * hf1 - w1 * hf0
    Ia = scratch((6, 6))
    pa = scratch(6)
    S3 = scratch((5, 3, 3))
    for i in range(n - 1, -1, -1):  # articulated inertias and bias forces, leaf to root
        o = HEADER + JOINT_SIZE * i
        ax, ay, az = p[o + 12], p[o + 13], p[o + 14]
        c0 = 3 if p[o + KIND] == PRISMATIC else 0  # the columns of IA that S picks
        for r in range(6):
            U[i, r] = IA[i, r, c0] * ax + IA[i, r, c0 + 1] * ay + IA[i, r, c0 + 2] * az
        D[i] = ax * U[i, c0] + ay * U[i, c0 + 1] + az * U[i, c0 + 2] + p[o + 28]
        u[i] = (taud[i] - fr[i]) - (ax * PA[i, c0] + ay * PA[i, c0 + 1] + az * PA[i, c0 + 2])
        if i > 0:
            for r in range(6):
                for c in range(6):
                    Ia[r, c] = IA[i, r, c] - U[i, r] * U[i, c] / D[i]
            for r in range(6):
                acc = PA[i, r] + U[i, r] * u[i] / D[i]
                for k in range(6):
                    acc += Ia[r, k] * C[i, k]
                pa[r] = acc
            _inertia_to_parent(R, P, i, Ia, IA[i - 1], S3)
            g = _force_to_parent(R, P, i, pa[0], pa[1], pa[2], pa[3], pa[4], pa[5])
            for r in range(6):
                PA[i - 1, r] += g[r]
    a0, a1, a2, a3, a4, a5 = 0.0, 0.0, 0.0, -p[1], -p[2], -p[3]  # gravity as a base acceleration of -g
    for i in range(n):  # accelerations, root to leaf
        o = HEADER + JOINT_SIZE * i
        b = _motion_to_child(R, P, i, a0, a1, a2, a3, a4, a5)
        a0, a1, a2 = b[0] + C[i, 0], b[1] + C[i, 1], b[2] + C[i, 2]
        a3, a4, a5 = b[3] + C[i, 3], b[4] + C[i, 4], b[5] + C[i, 5]
        ua = U[i, 0] * a0 + U[i, 1] * a1 + U[i, 2] * a2 + U[i, 3] * a3 + U[i, 4] * a4 + U[i, 5] * a5
        qdd[i] = (u[i] - ua) / D[i]
        if p[o + KIND] == PRISMATIC:
            a3 += p[o + 12] * qdd[i]
            a4 += p[o + 13] * qdd[i]
            a5 += p[o + 14] * qdd[i]
        else:
            a0 += p[o + 12] * qdd[i]
            a1 += p[o + 13] * qdd[i]
            a2 += p[o + 14] * qdd[i]


@njit(cache=True)  # safe to cache: every kernel it inlines lives in this file
def chain_mass_matrices(Q, CS, p, out):
    """``out[k] = M(Q[k])`` for a stack of configurations with their ``CS[k]`` (one call, not
    one per sample)."""
    n = Q.shape[1]
    h = np.empty(n)
    qd = np.zeros(n)
    for k in range(Q.shape[0]):
        chain_dynamics(Q[k], CS[k], qd, p, out[k], h)


@kernel
def chain_forward_crba(q, cs, qd, taud, fr, p, M, h, qdd):
    """Forward dynamics as :func:`chain_forward` computes it, by another route: ``M`` (CRBA) and
    ``h`` (RNEA), then a Cholesky solve of ``M qdd = taud - h - fr``, O(n^3), as fast as ABA
    at 6-7 joints within measurement noise (``benchmarks/bench_chain.py``). ``h`` is overwritten
    with the right-hand side."""
    chain_dynamics(q, cs, qd, p, M, h)
    forward_solve(M, h, taud, fr, qdd)


FORWARD = {"aba": chain_forward, "crba": chain_forward_crba}


def _check_inertia(joint: str, inertia) -> None:
    """Refuse a rotational inertia (about the centre of mass) that is not a symmetric matrix with
    principal moments >= 0 (up to rounding): a negative one can make the mass
    matrix indefinite, and the dynamics undefined. Moments that break the triangle inequality (a
    body has each at most the sum of the other two) are accepted: placeholders such as
    (0.001, 0.001, 0.01) are common in URDFs, and the mass matrix stays positive definite."""
    I = np.asarray(inertia, dtype=float)
    if I.size != 9 or not np.isfinite(I).all():
        raise ParameterError(f"joint {joint!r}: the link's inertia must be 9 finite numbers (a 3 x 3 matrix), got "
                             f"{tuple(inertia)!r}")
    I = I.reshape(3, 3)
    # rounding: a part in 1e9, and at least 1e-12 kg m^2 (a gram at a millimetre is 1e-9), so that
    # an "empty" inertia of -5e-20 (as a shipped URDF has) counts as the zero it is
    tol = 1e-9 * float(np.abs(I).max()) + 1e-12
    if np.abs(I - I.T).max() > tol:
        raise ParameterError(f"joint {joint!r}: the link's inertia is not symmetric: {tuple(I.ravel())!r}")
    w = np.linalg.eigvalsh(I)
    moments = ", ".join(f"{x:.6g}" for x in w)
    if w[0] < -tol:
        raise ParameterError(f"joint {joint!r}: the link's rotational inertia has a negative principal moment "
                             f"(principal moments {moments}): no body has it")


@dataclass(frozen=True)
class Link:
    """Joint i and its link: fixed placement in the parent frame (``rotation`` 3x3, ``translation``),
    the joint's ``axis`` (unit, in the joint frame) and ``kind`` (``"revolute"``, ``"continuous"``:
    a revolute joint without position limits, or ``"prismatic"``), the link's mass, centre of mass
    and rotational inertia about the centre of mass (in the joint frame), and the joint's armature
    (rotor inertia for a revolute joint, reflected mass for a prismatic one)."""

    name: str
    rotation: tuple
    translation: tuple
    axis: tuple
    mass: float
    com: tuple
    inertia: tuple
    armature: float = 0.0  # rotor inertia reflected to the joint: adds to M_ii only
    kind: str = "revolute"

    def __post_init__(self):
        if self.kind not in JOINT_KINDS:
            raise ParameterError(f"joint {self.name!r}: kind must be one of {sorted(JOINT_KINDS)}, got {self.kind!r}")
        _check_inertia(self.name, self.inertia)

    @property
    def prismatic(self) -> bool:
        return self.kind == "prismatic"

    def pack(self) -> list[float]:
        return [*np.ravel(self.rotation), *self.translation, *self.axis, self.mass, *self.com, *np.ravel(self.inertia),
                self.armature, JOINT_KINDS[self.kind]]


_IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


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
    """An n-joint serial arm of revolute, continuous and prismatic joints (kernel
    :func:`chain_dynamics`).

    ``inertia_scale`` multiplies every link's mass and inertia (the controller's +20 % model
    error is ``inertia_scale = 1.2``); ``payload_mass`` (kg) at ``payload_com`` (in the tip
    frame) is a point mass added to the last link, e.g. by a timed event
    ``ParameterEvent(t, {"payload_mass": 2.0})``. The tip frame is the last link's frame moved by
    the fixed ``tip_rotation`` (3x3, row-major) and ``tip_translation`` (a tool flange, say;
    named ``tip``); by default it is the last link's frame itself.
    """

    name: str
    links: tuple[Link, ...]
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    inertia_scale: float = 1.0
    payload_mass: float = 0.0
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.0)

    forward_algorithm: str = "crba"  # the true plant's forward dynamics: "crba" (CRBA + Cholesky) or "aba"
    tip: str = ""  # the tip link's name ("" for the last link)
    tip_rotation: tuple = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    tip_translation: tuple[float, float, float] = (0.0, 0.0, 0.0)

    kernel = chain_dynamics  # M (CRBA) and h (RNEA): the nominal model's kernel

    @property
    def forward_kernel(self):
        """The true plant's kernel (``qdd``), by :attr:`forward_algorithm`."""
        return FORWARD[self.forward_algorithm]

    def __post_init__(self):
        if not self.links:
            raise ParameterError("a SerialChain needs at least one link")
        object.__setattr__(self, "inertia_scale", positive("inertia_scale", self.inertia_scale))
        object.__setattr__(self, "payload_mass", nonnegative("payload_mass", self.payload_mass))
        object.__setattr__(self, "payload_com", joint_vector("payload_com", self.payload_com, 3, per="x, y, z in m"))
        if self.forward_algorithm not in FORWARD:
            from slidingmode.params import did_you_mean

            raise ParameterError(f"forward_algorithm must be one of {sorted(FORWARD)}, got {self.forward_algorithm!r}"
                                 f"{did_you_mean(self.forward_algorithm, FORWARD)}", "forward_algorithm",
                                 " or ".join(sorted(FORWARD)), self.forward_algorithm)
        rot, tr = np.asarray(self.tip_rotation, float).ravel(), np.asarray(self.tip_translation, float).ravel()
        if rot.shape != (9,) or tr.shape != (3,):
            raise ParameterError(f"{self.name}: tip_rotation needs 9 entries and tip_translation 3, got "
                                 f"{rot.size} and {tr.size}")
        object.__setattr__(self, "tip_rotation", tuple(float(x) for x in rot))
        object.__setattr__(self, "tip_translation", tuple(float(x) for x in tr))

    @property
    def n_joints(self) -> int:
        return len(self.links)

    @property
    def joint_types(self) -> tuple[str, ...]:
        """Per joint its link's ``kind``: ``"revolute"``, ``"continuous"`` or ``"prismatic"``."""
        return tuple(lk.kind for lk in self.links)

    def payload_in_last_link(self) -> np.ndarray:
        """``payload_com`` (given in the tip frame) in the last link's frame."""
        c = np.asarray(self.payload_com, float)
        if self.tip_rotation == _IDENTITY and self.tip_translation == (0.0, 0.0, 0.0):
            return c
        return np.reshape(self.tip_rotation, (3, 3)) @ c + np.asarray(self.tip_translation, float)

    def effective_links(self) -> tuple[Link, ...]:
        """The links as the dynamics see them: masses and inertias scaled, the payload merged
        into the last link (what :meth:`pack` compiles and the MuJoCo model is built from)."""
        out = []
        k = self.inertia_scale
        for i, link in enumerate(self.links):
            mass, com, inertia = k * link.mass, np.asarray(link.com, float), k * np.asarray(link.inertia, float)
            if i == self.n_joints - 1 and self.payload_mass > 0:
                mass, com, inertia = _combine(mass, com, inertia, self.payload_mass, self.payload_in_last_link())
            out.append(replace(link, mass=float(mass), com=tuple(com), inertia=tuple(np.ravel(inertia))))
        return tuple(out)

    def pack(self) -> np.ndarray:
        out = [float(self.n_joints), *self.gravity]
        for link in self.effective_links():
            out += link.pack()
        return np.array(out, dtype=np.float64)

    def scaled(self, factor: float) -> SerialChain:
        return replace(self, inertia_scale=self.inertia_scale * positive("factor", factor))

    def structure(self) -> tuple:
        """What selects compiled code: the joint count and the forward algorithm (the links'
        values, joint types included, are run-time parameters)."""
        return (self.n_joints, self.forward_algorithm)

    def with_params(self, **changes) -> SerialChain:
        allowed = {"payload_mass", "payload_com", "inertia_scale", "forward_algorithm"}
        unknown = set(changes) - allowed
        if unknown:
            from slidingmode.params import did_you_mean

            first = sorted(unknown)[0]
            raise ParameterError(f"unknown parameter {first!r} of a SerialChain{did_you_mean(first, allowed)}; known: "
                                 f"{', '.join(sorted(allowed))}", first, "a known parameter", first)
        return replace(self, **changes)

    def mass_matrix(self, q) -> np.ndarray:
        M = np.empty((self.n_joints, self.n_joints))
        compiled(chain_dynamics)(np.asarray(q, float), trig(q), np.zeros(self.n_joints), self.pack(), M,
                                 np.empty(self.n_joints))
        return M

    def mass_matrices(self, Q) -> np.ndarray:
        """``M(q)`` for each row of ``Q`` (shape ``(k, n)``), in one compiled call."""
        Q = np.ascontiguousarray(Q, dtype=float)
        out = np.empty((Q.shape[0], self.n_joints, self.n_joints))
        chain_mass_matrices(Q, trigs(Q), self.pack(), out)
        return out

    def forward(self, q, qd, tau) -> np.ndarray:
        """``qdd`` under the joint torque ``tau`` (by :attr:`forward_algorithm`)."""
        n = self.n_joints
        qdd = np.empty(n)
        compiled(self.forward_kernel)(np.asarray(q, float), trig(q), np.asarray(qd, float), np.asarray(tau, float),
                                      np.zeros(n), self.pack(), np.empty((n, n)), np.empty(n), qdd)
        return qdd

    def bias(self, q, qd) -> np.ndarray:
        h = np.empty(self.n_joints)
        compiled(chain_dynamics)(np.asarray(q, float), trig(q), np.asarray(qd, float), self.pack(),
                                 np.empty((self.n_joints,) * 2),
                       h)
        return h
