"""The sun2022 tracking task set up with OpenSMC's own pieces, for ``bench_compare.py``.

OpenSMC (PyPI ``opensmc``, 2.0.0) ships a 2-DOF arm (``opensmc.plants.TwoLinkArm``), a nonsingular
fast terminal SMC (``opensmc.controllers.NFTSMC``) and a fixed-step simulator
(``opensmc.simulator.Simulator``), but its NFTSMC is a single-axis law on ``x = [x1, x2]`` and the
Python package has no multi-joint wrapper (the MATLAB version's ``DirectSMC`` is not in it). What a
user would write, and what this module does: one NFTSMC per joint produces an acceleration command
``v_i``; a computed-torque wrapper turns it into joint torques with OpenSMC's arm model at the
*nominal* parameters, ``tau = M0(q) (qdd_d + v) + C0(q, qd) qd + G0(q)``.

Nothing here calls slidingmode at simulation time: the reference and the disturbance are plain
NumPy closures built from the scenario's parameters. Differences from slidingmode's run:

- OpenSMC's arm puts the second link's inertia ``I2`` in ``M11`` and ``M12`` as well (the usual
  Spong form); the paper's eq (47) puts ``J2`` in ``M22`` only. Masses at the link ends
  (``lc = l``) otherwise make the two models the same.
- its friction is viscous only (no Coulomb term); there is no load step event;
- its simulator holds the torque and the disturbance over each RK4 step (evaluated once per step,
  at the step start); slidingmode evaluates controller, observer and disturbance at every RK stage;
- OpenSMC's NFTSMC (surface ``s = edot + alpha e + beta sig^gamma(e)``, reaching law
  ``k1 s + k2 sig^rho(s) + eta s/(|s| + delta)``) with its default gains, no NDOB.
"""

from __future__ import annotations

import math

import numpy as np
from opensmc.controllers import NFTSMC
from opensmc.core import Controller
from opensmc.plants import TwoLinkArm
from opensmc.simulator import Simulator


def opensmc_arm(arm, viscous=(0.0, 0.0)):
    """OpenSMC's ``TwoLinkArm`` with slidingmode ``TwoLinkArm`` parameters (point masses: lc = l)."""
    return TwoLinkArm(m1=arm.m1, m2=arm.m2, l1=arm.l1, l2=arm.l2, lc1=arm.l1, lc2=arm.l2,
                      I1=arm.J1, I2=arm.J2, g=arm.g, b1=float(viscous[0]), b2=float(viscous[1]))


def reference_functions(reference):
    """Plain NumPy ``ref_fn(t) -> [q1d, qd1d, q2d, qd2d]`` and ``qdd_fn(t)`` from a slidingmode Reference."""
    joints = [(j.offset, tuple(j.exponentials), tuple(j.sinusoids)) for j in reference.joints]

    def joint(t, off, ex, sn):
        x, xd, xdd = off, 0.0, 0.0
        for c, r in ex:
            v = c * math.exp(-r * t)
            x, xd, xdd = x + v, xd - r * v, xdd + r * r * v
        for a, w, ph in sn:
            s, co = math.sin(w * t + ph), math.cos(w * t + ph)
            x, xd, xdd = x + a * s, xd + a * w * co, xdd - a * w * w * s
        return x, xd, xdd

    def ref_fn(t):
        out = np.empty(2 * len(joints))
        for i, j in enumerate(joints):
            out[2 * i], out[2 * i + 1], _ = joint(t, *j)
        return out

    def qdd_fn(t):
        return np.array([joint(t, *j)[2] for j in joints])

    return ref_fn, qdd_fn


def disturbance_function(disturbance, n=2):
    """Plain NumPy ``dist_fn(t)`` in OpenSMC's layout: torque on joint i at index ``2 i + 1``."""
    terms = [(t.joint - 1, t.amplitude, t.omega, t.phase) for t in disturbance.terms]

    def dist_fn(t):
        d = np.zeros(2 * n)
        for j, a, w, ph in terms:
            d[2 * j + 1] += a * math.sin(w * t + ph)
        return d

    return dist_fn


class JointNFTSMC(Controller):
    """One OpenSMC ``NFTSMC`` per joint plus computed torque on a nominal OpenSMC arm model."""

    def __init__(self, model, qdd_fn, laws):
        super().__init__()
        self.model = model
        self.qdd_fn = qdd_fn
        self.laws = list(laws)

    def compute(self, t, x, xref, plant=None, **kwargs):
        n = len(self.laws)
        v = np.empty(n)
        s = np.empty(n)
        for i, law in enumerate(self.laws):
            v[i], info = law.compute(t, x[2 * i:2 * i + 2], xref[2 * i:2 * i + 2])
            s[i] = info["s"]
        q1, qd1, q2, qd2 = x
        m = self.model
        tau = m.mass_matrix(q1, q2) @ (self.qdd_fn(t) + v) + m.coriolis_vector(q1, q2, qd1, qd2) + m.gravity_vector(q1, q2)
        return tau, {"s": s}

    def reset(self):
        for law in self.laws:
            law.reset()


def build(sc, horizon, dt):
    """``run()`` simulates the scenario's tracking task with OpenSMC and returns its result dict."""
    true_arm = sc.plant.models()[0]
    plant = opensmc_arm(true_arm, sc.plant.friction.viscous)
    model = opensmc_arm(sc.nominal)
    ref_fn, qdd_fn = reference_functions(sc.reference)
    dist_fn = disturbance_function(sc.plant.disturbance)
    controller = JointNFTSMC(model, qdd_fn, [NFTSMC(dt=dt) for _ in range(2)])
    x0 = np.array([sc.q0[0], sc.qd0[0], sc.q0[1], sc.qd0[1]], dtype=float)
    sim = Simulator(dt=dt, T=horizon, method="rk4")

    def run():
        return sim.run(controller, plant, ref_fn, dist_fn, x0=x0)

    return run
