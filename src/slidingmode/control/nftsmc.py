"""The nonsingular fast terminal sliding manifold (eq 4) and the NFTSMC / RNFTSMC laws.

``e = q - q_d``, ``sig^a(x) = |x|^a sign(x)`` element-wise.

- manifold, eq (4): ``S = e + K1 sig^A(e) + K2 sig^B(edot)``;
- equivalent control, eq (8) (eq 6 as printed has typos, see ``docs``):
  ``tau_eq = M0 qdd_d + C0 qd + G0 - M0 K2^-1 B^-1 (I + K1 A |e|^{A-I}) |edot|^{2I-B} sign(edot)``;
- NFTSMC, eq (8): ``tau = tau_eq - M0 (K S + H sign(S))``;
- RNFTSMC, eq (41): ``tau = tau_eq - M0 (K S + H sat(S)) - Gamma_hat`` with eq (26)'s sat and
  the NDOB of eq (36) (the observer is a separate component, :mod:`slidingmode.observers`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from slidingmode._validate import ParameterError, all_in_open, all_positive, joint_vector
from slidingmode.control.base import ControlLaw, as_array, check_switching, set_positive_gains
from slidingmode.control.switching import (
    RobustSat,
    Sign,
    SwitchingFunction,
    powabs,
    sgn,
    switch,
    switching_from_table,
)
from slidingmode.linalg import finish_torque


@njit(forceinline=True)
def nftsm_terms(e, ed, k1, k2, a, b):
    """Joint terms of eqs (4) and (8): returns ``(s_i, u_eq_i)`` with

    ``s_i = e + k1 sig^a(e) + k2 sig^b(ed)`` (eq 4) and
    ``u_eq_i = -(1 + k1 a |e|^{a-1}) |ed|^{2-b} sign(ed) / (k2 b)`` (the bracket of eq 8).
    Uses two ``pow`` calls: ``|e|^a = |e|^{a-1} |e|`` and ``|ed|^{2-b} = |ed|^2 / |ed|^b``.
    """
    ae = abs(e)
    aed = abs(ed)
    ea1 = powabs(ae, a - 1.0)
    edb = aed**b
    sed = sgn(ed)
    s = e + k1 * ea1 * ae * sgn(e) + k2 * edb * sed
    ed2b = aed * aed / edb if aed > 0.0 else 0.0
    u = -(1.0 + k1 * a * ea1) * ed2b * sed / (k2 * b)
    return s, u


@njit(forceinline=True)
def nftsm_all(q, qd, qr, qdr, p, s, v):
    """Eqs (4) and (8) for every joint: ``s`` and the bracket of eq (8) into ``v``.
    ``p`` starts with ``K1, K2, alpha, beta`` (n each)."""
    n = q.shape[0]
    for i in range(n):
        s[i], v[i] = nftsm_terms(q[i] - qr[i], qd[i] - qdr[i], p[i], p[n + i], p[2 * n + i], p[3 * n + i])


@njit(forceinline=True)
def nftsm_surface(e, ed, p, s):
    """Eq (4) for all joints. ``p`` starts with ``K1, K2, alpha, beta`` (n each)."""
    n = e.shape[0]
    for i in range(n):
        s[i] = nftsm_terms(e[i], ed[i], p[i], p[n + i], p[2 * n + i], p[3 * n + i])[0]


@njit(forceinline=True)
def nftsmc_law(t, q, qd, qr, qdr, qddr, M0, h0, gh, xc, p, tau, s, dxc, diag, work):
    """Eq (8) / eq (41): ``tau = M0 (qdd_d + eq - K S - H sw(S)) + C0 qd + G0 - Gamma_hat``.

    ``p = (K1, K2, alpha, beta, K, H, switching...)``; ``gh`` is zero without an observer.
    """
    n = q.shape[0]
    v = work
    nftsm_all(q, qd, qr, qdr, p, s, v)
    sw = tau  # tau is free until finish_torque
    switch(s, p, 6 * n, sw)
    for i in range(n):
        v[i] += qddr[i] - (p[4 * n + i] * s[i] + p[5 * n + i] * sw[i])
    finish_torque(M0, v, h0, gh, tau)


@dataclass(frozen=True)
class NFTSManifold:
    """Eq (4) gains: ``k1i > 0, k2i > 0, 1 < beta_i < 2, alpha_i > beta_i``."""

    K1: tuple[float, ...]
    K2: tuple[float, ...]
    alpha: tuple[float, ...]
    beta: tuple[float, ...]

    def __post_init__(self):
        n = len(joint_vector("K1", self.K1)) if not np.isscalar(self.K1) else None
        for name in ("K2", "alpha", "beta"):
            v = getattr(self, name)
            if n is None and not np.isscalar(v):
                n = len(joint_vector(name, v))
        if n is None:
            raise ParameterError("manifold gains need at least one per-joint list to fix the joint count")
        for name in ("K1", "K2", "alpha", "beta"):
            object.__setattr__(self, name, joint_vector(name, getattr(self, name), n))
        all_positive("K1", self.K1)
        all_positive("K2", self.K2)
        all_in_open("beta", self.beta, 1.0, 2.0, "1 < beta < 2")
        for i, (a, b) in enumerate(zip(self.alpha, self.beta, strict=True)):
            if not a > b:
                raise ParameterError(f"alpha[{i}] must be > beta[{i}] = {b!r}, got {a!r}")

    @property
    def n_joints(self) -> int:
        return len(self.K1)

    def pack(self) -> list[float]:
        return [*self.K1, *self.K2, *self.alpha, *self.beta]

    KEYS = ("K1", "K2", "alpha", "beta")

    def table(self) -> dict:
        return {k: list(getattr(self, k)) for k in self.KEYS}

    @classmethod
    def from_table(cls, t: dict, n: int) -> NFTSManifold:
        return cls(*(joint_vector(k, t[k], n) for k in cls.KEYS))

    def __call__(self, e, ed) -> np.ndarray:
        s = np.empty(self.n_joints)
        nftsm_surface(np.asarray(e, float), np.asarray(ed, float), np.array(self.pack()), s)
        return s


@dataclass(frozen=True)
class NFTSMC(ControlLaw):
    """Nonsingular fast terminal sliding-mode control, eq (8); with :class:`RobustSat` and an
    NDOB it is the paper's RNFTSMC, eq (41); with :class:`BoundaryLayerSat`, eq (25).

    ``K`` (``k_i > 0``) and ``H`` (``eta_i > 0``) are the switching gains of eq (7).
    """

    manifold: NFTSManifold
    K: tuple[float, ...]
    H: tuple[float, ...]
    switching: SwitchingFunction = field(default_factory=Sign)

    kernel = nftsmc_law
    law = "nftsmc"
    title = "NFTSMC"
    source = "Sun (2022), eqs (4), (8); eq (41) with the robust sat (26) and the NDOB (36)"
    equations = "4, 8, 25, 26, 41"
    KEYS = ({"K1", "K2", "alpha", "beta", "K", "H"}, {"switching"})

    def __post_init__(self):
        set_positive_gains(self, self.manifold.n_joints, "K", "H")
        check_switching(self.switching)

    @classmethod
    def sun2022(cls, switching: SwitchingFunction | None = None) -> NFTSMC:
        """Section 4's gains; the robust sat of eq (26) unless told otherwise."""
        return cls(
            NFTSManifold(K1=(1.0, 1.0), K2=(1.0, 1.0), alpha=(2.0, 2.0), beta=(5 / 3, 5 / 3)),
            K=(100.0, 100.0),
            H=(2.0, 2.0),
            switching=RobustSat(rho=1.0, sigma=1e-3, eps=1e-3) if switching is None else switching,
        )

    @property
    def n_joints(self) -> int:
        return self.manifold.n_joints

    def pack(self) -> np.ndarray:
        return as_array(self.manifold.pack(), self.K, self.H, self.switching.pack())

    def table(self) -> dict:
        return {**self.manifold.table(), "K": list(self.K), "H": list(self.H), "switching": self.switching.to_dict()}

    @classmethod
    def from_table(cls, t: dict, n: int) -> NFTSMC:
        sw = switching_from_table(t["switching"]) if "switching" in t else Sign()
        return cls(NFTSManifold.from_table(t, n), joint_vector("K", t["K"], n), joint_vector("H", t["H"], n), sw)
