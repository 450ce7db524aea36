"""The analytic arm of eq (47) against independent facts."""

import math

import numpy as np

import slidingmode as sm
from tests.conftest import passive_arm_run


def _dM_dq(arm, q, k, h=1e-6):
    dq = np.zeros(2)
    dq[k] = h
    return (arm.mass_matrix(q + dq) - arm.mass_matrix(q - dq)) / (2 * h)


def test_mass_matrix_symmetric_positive_definite(rng):
    for arm in (sm.TwoLinkArm(), sm.TwoLinkArm().scaled(1.2), sm.TwoLinkArm(m2=3.5)):
        for _ in range(100):
            M = arm.mass_matrix(rng.uniform(-np.pi, np.pi, 2))
            np.testing.assert_array_equal(M, M.T)
            assert np.linalg.eigvalsh(M).min() > 0


def test_coriolis_vector_matches_christoffel_symbols(rng):
    """C(q, qd) qd = sum_jk c_ijk qd_j qd_k with c_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2."""
    arm = sm.TwoLinkArm().scaled(1.2)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.uniform(-3, 3, 2)
        dM = np.stack([_dM_dq(arm, q, k) for k in range(2)], axis=-1)  # dM[i, j, k] = dM_ij / dq_k
        # c[i, j, k] = 0.5 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i)
        c = 0.5 * (dM + np.einsum("ikj->ijk", dM) - np.einsum("jki->ijk", dM))
        expected = np.einsum("ijk,j,k->i", c, qd, qd)
        coriolis = arm.bias(q, qd) - arm.gravity(q)
        np.testing.assert_allclose(coriolis, expected, rtol=0, atol=1e-8 * (1 + np.abs(expected).max()))
        np.testing.assert_allclose(arm.coriolis_matrix(q, qd) @ qd, coriolis, rtol=1e-14, atol=1e-13)


def test_gravity_is_gradient_of_potential(rng):
    arm = sm.TwoLinkArm()

    def V(q):
        return (arm.m1 + arm.m2) * arm.l1 * arm.g * np.sin(q[0]) + arm.m2 * arm.l2 * arm.g * np.sin(q[0] + q[1])

    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 2)
        grad = [(V(q + h) - V(q - h)) / 2e-6 for h in np.eye(2) * 1e-6]
        np.testing.assert_allclose(arm.gravity(q), grad, atol=1e-7)


def _energy(r):
    arm = sm.TwoLinkArm()
    E = []
    for q, qd in zip(r.q, r.qd, strict=True):
        V = (arm.m1 + arm.m2) * arm.l1 * arm.g * np.sin(q[0]) + arm.m2 * arm.l2 * arm.g * np.sin(q[0] + q[1])
        E.append(0.5 * qd @ arm.mass_matrix(q) @ qd + V)
    return np.array(E)


def test_rk4_conserves_energy_with_fourth_order_drift():
    drifts = []
    for dt in (4e-3, 2e-3, 1e-3):
        E = _energy(passive_arm_run(dt, horizon=2.0))
        drifts.append(np.abs(E - E[0]).max())
    assert drifts[-1] < 1e-7
    # halving dt divides the drift by ~2^4 = 16 (RK4's order); allow 12..20
    for a, b in zip(drifts, drifts[1:], strict=False):
        assert 12 < a / b < 20, drifts


def test_integrator_orders():
    """Final-state error against a fine RK4 run: slope 4 for RK4, 1 for Euler."""
    ref = passive_arm_run(1e-4, horizon=1.0)
    x_ref = np.concatenate([ref.q[-1], ref.qd[-1]])
    for method, order, dts in (("rk4", 4, (1e-2, 5e-3, 2.5e-3)), ("euler", 1, (2e-4, 1e-4, 5e-5))):
        errs = []
        for dt in dts:
            r = passive_arm_run(dt, horizon=1.0, method=method)
            errs.append(np.abs(np.concatenate([r.q[-1], r.qd[-1]]) - x_ref).max())
        slopes = np.diff(np.log(errs)) / np.diff(np.log(dts))
        np.testing.assert_allclose(slopes, order, atol=0.25, err_msg=f"{method}: errors {errs}")


def test_friction_and_disturbance_kernels():
    f = sm.ViscousCoulombFriction((5.0, 2.0), (5.0, 1.0))
    np.testing.assert_allclose(f([0, 0], [0.5, -2.0]), [5 * 0.5 + 5, 2 * -2.0 - 1])
    np.testing.assert_allclose(f([0, 0], [0.0, 0.0]), [0.0, 0.0])  # sign(0) = 0
    d = sm.SinusoidalDisturbance((sm.SinusoidTerm(1, 0.5, 200 * np.pi), sm.SinusoidTerm(2, 1.0, 2.0, np.pi / 2)))
    t = 0.123
    np.testing.assert_allclose(d(t, 2), [0.5 * np.sin(200 * np.pi * t), np.cos(2 * t)], rtol=1e-14)


def test_reference_derivatives_are_analytic():
    ref = sm.Reference.sun2022()
    for t in (0.0, 0.3, 2.0, 10.0):
        qr, qdr, qddr = ref(t)
        np.testing.assert_allclose(qr, [1.25 - 1.4 * np.exp(-t) + 0.35 * np.exp(-4 * t),
                                        1.25 + np.exp(-t) - 0.25 * np.exp(-4 * t)], rtol=1e-15)
        h = 1e-5
        np.testing.assert_allclose(qdr, (ref(t + h)[0] - ref(t - h)[0]) / (2 * h), atol=1e-9)
        np.testing.assert_allclose(qddr, (ref(t + h)[1] - ref(t - h)[1]) / (2 * h), atol=1e-9)
    s = sm.Reference.sinusoid([1.0], [2.0], [3.0], [0.5])
    qr, qdr, qddr = s(0.7)
    np.testing.assert_allclose([qr[0], qdr[0], qddr[0]],
                               [1 + 2 * np.sin(2.1 + 0.5), 6 * np.cos(2.6), -18 * np.sin(2.6)], rtol=1e-14)


def test_shared_rates_and_frequencies_are_evaluated_once_and_sum_as_written():
    """The kernels group exponential rates and (omega, phase) pairs across joints, so each
    distinct exp or sin is one call; the sums must equal the terms added one by one as written
    (bit-equal when each joint lists shared terms in the same order, else to rounding)."""
    from slidingmode.plants import SinusoidalDisturbance, SinusoidTerm

    def by_terms(joint, t):  # the reference of one joint, term by term, in NumPy
        x = joint.offset + sum(c * np.exp(-r * t) for c, r in joint.exponentials)
        xd = sum(-r * c * np.exp(-r * t) for c, r in joint.exponentials)
        xdd = sum(r * r * c * np.exp(-r * t) for c, r in joint.exponentials)
        for term in joint.sinusoids:
            a, w, ph = term[:3]
            if len(term) == 4:
                if t < term[3]:
                    continue
                arg = w * (t - term[3]) + ph
                x += a * (np.sin(arg) - np.sin(ph))
            else:
                arg = w * t + ph
                x += a * np.sin(arg)
            xd += a * w * np.cos(arg)
            xdd -= a * w * w * np.sin(arg)
        return x, xd, xdd

    ref = sm.Reference((
        sm.JointReference(0.5, ((1.0, 2.0), (-0.3, 0.5)), ((0.2, 3.0, 0.1),)),
        sm.JointReference(-1.0, ((0.7, 0.5), (0.4, 2.0), (0.1, 7.0)), ((0.3, 1.0, -np.pi / 2, 0.4),)),
        sm.JointReference(2.0),
    ))
    assert ref.layout()[0] == 3  # three distinct rates among five exponentials
    for t in (0.0, 0.25, 1.3, 4.0):
        got = ref(t)
        for i, joint in enumerate(ref.joints):
            np.testing.assert_allclose([got[0][i], got[1][i], got[2][i]], by_terms(joint, t), rtol=1e-14, atol=1e-15)
    paper = sm.Reference.sun2022()
    assert paper.layout()[:7] == (2, 2, 0, 1, 2, 0, 1)  # e^-t and e^-4t, each for both joints
    for t in (0.0, 0.3, 2.0):  # same order on both joints: bit-equal to the sum as written (libm's exp)
        assert paper(t)[0][0] == 1.25 + -1.4 * math.exp(-1.0 * t) + 0.35 * math.exp(-4.0 * t)
    w = 200 * np.pi
    d = SinusoidalDisturbance((SinusoidTerm(1, 0.5, w), SinusoidTerm(1, 2.0, 1.0), SinusoidTerm(2, 0.5, w),
                               SinusoidTerm(2, 1.0, 2.0, np.pi / 2), SinusoidTerm(3, 0.2, w, 0.3)))
    assert d.layout()[0] == 4  # (w, 0) is shared by joints 1 and 2; (w, 0.3) is not the same sin
    for t in (0.0, 0.0123, 3.7):
        expect = [0.5 * np.sin(w * t) + 2.0 * np.sin(t), 0.5 * np.sin(w * t) + np.sin(2 * t + np.pi / 2),
                  0.2 * np.sin(w * t + 0.3)]
        np.testing.assert_allclose(d(t, 3), expect, rtol=1e-13, atol=1e-15)


def test_mass_matrices_of_a_stack_equal_one_by_one(rng):
    from slidingmode.plants import TwoLinkArm

    arm = TwoLinkArm()
    Q = rng.uniform(-3, 3, (50, 2))
    np.testing.assert_array_equal(arm.mass_matrices(Q), np.stack([arm.mass_matrix(q) for q in Q]))
