"""Reference [27] of Sun (2022), Yang & Yang (2011): NFTSMC with a smooth switching term.

**Reconstruction.** The text of [27] is not available to us; this law is rebuilt from Sun's
description of it, public re-implementations and the authors' related work
(``shared/specs/controllers.md``, item 5):

    tau = tau_eq - M0 (K S + (rho(q, qd) + eta) S / (||S|| + delta)) - Gamma_hat,
    rho = ||M0^-1||_2 (b0 + b1 ||q|| + b2 ||qd||^2),

on the manifold of eq (4) with ``tau_eq`` of eq (8); ``rho`` is a norm bound on the lumped
uncertainty and ``||M0^-1||_2 = 1 / lambda_min(M0)``. Its switching function defaults to the
vector fraction ``S / (||S|| + delta)`` and, as for every sliding-mode law here, can be replaced.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from slidingmode._validate import ParameterError, joint_vector, nonnegative
from slidingmode.control.base import ControlLaw, as_array, check_switching, set_positive_gains
from slidingmode.control.nftsmc import NFTSManifold, nftsm_all
from slidingmode.control.switching import Fraction, SwitchingFunction, switch, switching_from_table
from slidingmode.linalg import finish_torque, sym_eigmin


@njit(forceinline=True)
def state_regressor(q, qd):
    """``(||q||, ||qd||^2)``: with 1, the regressor ``psi`` of the uncertainty bound ``rho``
    (also the "norm" variant of the Boukattaya 2018 reconstruction)."""
    qn = 0.0
    qdn = 0.0
    for i in range(q.shape[0]):
        qn += q[i] * q[i]
        qdn += qd[i] * qd[i]
    return math.sqrt(qn), qdn


@njit(forceinline=True)
def yang2011_law(t, q, qd, qr, qdr, qddr, M0, h0, gh, xc, p, tau, s, dxc, diag, work):
    """``p = (K1, K2, alpha, beta, K, eta, b0, b1, b2, switching...)``; ``work``: n + n * n."""
    n = q.shape[0]
    v = work
    nftsm_all(q, qd, qr, qdr, p, s, v)
    qn, qdn = state_regressor(q, qd)
    o = 6 * n
    rho = (p[o] + p[o + 1] * qn + p[o + 2] * qdn) / sym_eigmin(M0, work[n:])
    sw = tau
    switch(s, p, o + 3, sw)
    for i in range(n):
        v[i] += qddr[i] - (p[4 * n + i] * s[i] + (rho + p[5 * n + i]) * sw[i])
    finish_torque(M0, v, h0, gh, tau)


@dataclass(frozen=True)
class Yang2011(ControlLaw):
    """[27] Yang & Yang (2011), NFTSMC with a smooth switching term -- a reconstruction."""

    manifold: NFTSManifold
    K: tuple[float, ...]
    eta: tuple[float, ...]
    b: tuple[float, float, float] = (12.0, 2.2, 2.8)
    switching: SwitchingFunction = field(default_factory=lambda: Fraction(delta=1e-3, elementwise=False))

    kernel = yang2011_law
    law = "yang2011"
    title = "[27] Yang & Yang 2011 NFTSMC"
    source = ("reconstruction of [27] L. Yang, J. Yang, Int. J. Robust Nonlinear Control 21(16), 2011, "
              "from Sun (2022) and shared/specs/controllers.md item 5")
    equations = "4, 8 (tau_eq); switching term reconstructed"
    reconstruction = True
    KEYS = ({"K1", "K2", "alpha", "beta", "K", "eta"}, {"b", "switching"})

    def __post_init__(self):
        set_positive_gains(self, self.manifold.n_joints, "K", "eta")
        b = joint_vector("b", self.b)
        if len(b) != 3:
            raise ParameterError(f"b must be (b0, b1, b2), three entries, got {self.b!r}")
        object.__setattr__(self, "b", tuple(nonnegative(f"b[{k}]", x) for k, x in enumerate(b)))
        check_switching(self.switching)

    @classmethod
    def sun2022(cls) -> Yang2011:
        """The defaults of ``controllers.md`` on the paper's manifold: K = 2 I, eta = 1."""
        return cls(NFTSManifold((1.0, 1.0), (1.0, 1.0), (2.0, 2.0), (5 / 3, 5 / 3)), K=(2.0, 2.0), eta=(1.0, 1.0))

    @property
    def n_joints(self) -> int:
        return self.manifold.n_joints

    @property
    def work_size(self) -> int:
        return 1 + self.n_joints

    def pack(self) -> np.ndarray:
        return as_array(self.manifold.pack(), self.K, self.eta, self.b, self.switching.pack())

    def table(self) -> dict:
        return {**self.manifold.table(), "K": list(self.K), "eta": list(self.eta), "b": list(self.b),
                "switching": self.switching.to_dict()}

    @classmethod
    def from_table(cls, t: dict, n: int) -> Yang2011:
        kw = {"switching": switching_from_table(t["switching"])} if "switching" in t else {}
        if "b" in t:
            kw["b"] = joint_vector("b", t["b"], 3)
        return cls(NFTSManifold.from_table(t, n), joint_vector("K", t["K"], n), joint_vector("eta", t["eta"], n), **kw)
