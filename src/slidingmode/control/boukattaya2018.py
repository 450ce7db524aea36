"""Reference [28] of Sun (2022), Boukattaya, Mezghani & Damak (2018): adaptive NFTSMC.

**Reconstruction.** The text of [28] is not available to us; this law is rebuilt from Sun's
description of it, public re-implementations and the authors' related work
(``shared/specs/controllers.md``, item 6). On the manifold of eq (4), with ``tau_eq`` of eq (8):

    tau = tau_eq - M0 (K S + Khat o sign(S)) - Gamma_hat

- ``variant = "joint"`` (default): ``Khat_i = a0_i + a1_i |e_i| + a2_i |edot_i|`` with
  ``da_ki/dt = mu_k |s_i| k2_i beta_i |edot_i|^{beta_i - 1} psi_ki``, ``psi_i = (1, |e_i|, |edot_i|)``;
- ``variant = "norm"``: ``Khat = ||M0^-1|| (b0 + b1 ||q|| + b2 ||qd||^2)`` (every joint) with
  ``db_k/dt = mu_k ||S|| ||M0^-1|| psi_k``, ``psi = (1, ||q||, ||qd||^2)``.

The adaptive gains (all zero at t = 0) are controller state: they are integrated with the plant
and logged (``result.xc``: ``a0``, ``a1``, ``a2`` per joint, or ``b0, b1, b2``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from slidingmode._validate import ParameterError, all_positive, joint_vector
from slidingmode.control.base import ControlLaw, as_array, check_switching, set_positive_gains
from slidingmode.control.nftsmc import NFTSManifold, nftsm_all
from slidingmode.control.switching import Sign, SwitchingFunction, switch, switching_from_table
from slidingmode.control.yang2011 import state_regressor
from slidingmode.linalg import finish_torque, sym_eigmin

VARIANTS = ("joint", "norm")


@njit(forceinline=True)
def boukattaya_joint_law(t, q, qd, qr, qdr, qddr, M0, h0, gh, xc, p, tau, s, dxc, diag, work):
    """``p = (K1, K2, alpha, beta, K, mu0, mu1, mu2, switching...)``; ``xc = (a0, a1, a2)`` per joint."""
    n = q.shape[0]
    v = work
    nftsm_all(q, qd, qr, qdr, p, s, v)
    o = 5 * n
    sw = tau
    switch(s, p, o + 3, sw)
    for i in range(n):
        ae = abs(q[i] - qr[i])
        aed = abs(qd[i] - qdr[i])
        khat = xc[i] + xc[n + i] * ae + xc[2 * n + i] * aed
        v[i] += qddr[i] - (p[4 * n + i] * s[i] + khat * sw[i])
        b = p[3 * n + i]
        g = abs(s[i]) * p[n + i] * b * (aed ** (b - 1.0))
        dxc[i] = p[o] * g
        dxc[n + i] = p[o + 1] * g * ae
        dxc[2 * n + i] = p[o + 2] * g * aed
    finish_torque(M0, v, h0, gh, tau)


@njit(forceinline=True)
def boukattaya_norm_law(t, q, qd, qr, qdr, qddr, M0, h0, gh, xc, p, tau, s, dxc, diag, work):
    """``p`` as for the joint variant; ``xc = (b0, b1, b2)``; ``work``: n + n * n."""
    n = q.shape[0]
    v = work
    nftsm_all(q, qd, qr, qdr, p, s, v)
    qn, qdn = state_regressor(q, qd)
    sn = 0.0
    for i in range(n):
        sn += s[i] * s[i]
    sn = math.sqrt(sn)
    minv = 1.0 / sym_eigmin(M0, work[n:])
    khat = minv * (xc[0] + xc[1] * qn + xc[2] * qdn)
    o = 5 * n
    sw = tau
    switch(s, p, o + 3, sw)
    for i in range(n):
        v[i] += qddr[i] - (p[4 * n + i] * s[i] + khat * sw[i])
    dxc[0] = p[o] * sn * minv
    dxc[1] = p[o + 1] * sn * minv * qn
    dxc[2] = p[o + 2] * sn * minv * qdn
    finish_torque(M0, v, h0, gh, tau)


@dataclass(frozen=True)
class Boukattaya2018(ControlLaw):
    """[28] Boukattaya, Mezghani & Damak (2018), adaptive NFTSMC -- a reconstruction."""

    manifold: NFTSManifold
    K: tuple[float, ...]
    mu: tuple[float, float, float] = (20.0, 20.0, 20.0)
    variant: str = "joint"
    switching: SwitchingFunction = field(default_factory=Sign)

    law = "boukattaya2018"
    title = "[28] Boukattaya et al. 2018 adaptive NFTSMC"
    source = ("reconstruction of [28] M. Boukattaya, N. Mezghani, T. Damak, ISA Transactions 77, 2018, "
              "from Sun (2022) and shared/specs/controllers.md item 6")
    equations = "4, 8 (tau_eq); adaptive switching gain reconstructed"
    reconstruction = True
    KEYS = ({"K1", "K2", "alpha", "beta", "K"}, {"mu", "variant", "switching"})

    def __post_init__(self):
        set_positive_gains(self, self.manifold.n_joints, "K")
        mu = joint_vector("mu", self.mu, 3)
        all_positive("mu", mu)
        object.__setattr__(self, "mu", mu)
        if self.variant not in VARIANTS:
            raise ParameterError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        check_switching(self.switching)

    @classmethod
    def sun2022(cls, variant: str = "joint") -> Boukattaya2018:
        """The defaults of ``controllers.md`` on the paper's manifold: K = 10 I, mu = 20."""
        return cls(NFTSManifold((1.0, 1.0), (1.0, 1.0), (2.0, 2.0), (5 / 3, 5 / 3)), K=(10.0, 10.0), variant=variant)

    @property
    def kernel(self):
        return boukattaya_joint_law if self.variant == "joint" else boukattaya_norm_law

    @property
    def n_joints(self) -> int:
        return self.manifold.n_joints

    @property
    def n_state(self) -> int:
        return 3 * self.n_joints if self.variant == "joint" else 3

    @property
    def work_size(self) -> int:
        return 1 + self.n_joints

    def state_names(self) -> list[str]:
        if self.variant == "norm":
            return ["b0", "b1", "b2"]
        return [f"a{k}_{i + 1}" for k in range(3) for i in range(self.n_joints)]

    def pack(self) -> np.ndarray:
        return as_array(self.manifold.pack(), self.K, self.mu, self.switching.pack())

    def table(self) -> dict:
        return {**self.manifold.table(), "K": list(self.K), "mu": list(self.mu), "variant": self.variant,
                "switching": self.switching.to_dict()}

    @classmethod
    def from_table(cls, t: dict, n: int) -> Boukattaya2018:
        kw = {"switching": switching_from_table(t["switching"])} if "switching" in t else {}
        if "mu" in t:
            kw["mu"] = joint_vector("mu", t["mu"], 3)
        if "variant" in t:
            kw["variant"] = t["variant"]
        return cls(NFTSManifold.from_table(t, n), joint_vector("K", t["K"], n), **kw)
