"""Conventional terminal sliding-mode control, Remark 1 of Sun (2022), eqs (21)-(22).

- manifold, eq (21): ``S1 = edot + K3 sig^{B1}(e)``, ``k3_i > 0``, ``1/2 < beta1_i < 1``;
- law, eq (22) (printed ``M0 q_d``; it means ``M0 qdd_d``):
  ``tau = M0 qdd_d - M0 K3 B1 diag(|e|^{B1-1}) edot + C0 qd + G0 - M0 (K S1 + H sign(S1))``.

Since ``beta1 - 1 < 0``, ``|e|^{B1-1}`` is singular at ``e_i = 0`` with ``edot_i != 0``: the point
of Remark 1. The law is implemented as printed with one explicit guard: ``|e_i|`` is floored at
``e_floor`` inside ``|e|^{B1-1}`` (so the torque peaks at ``k3 beta1 e_floor^{beta1-1} |edot|`` per unit
of ``M0`` instead of becoming infinite). The result's diagnostics count the evaluations at which
the guard acted, per joint, with the first and last time, so the singularity is visible rather
than a NaN. ``K3 = K2^{-1/beta}`` and ``beta1 = 1/beta`` make it comparable with NFTSMC (eq 24).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from slidingmode._validate import all_in_open, joint_vector, positive
from slidingmode.control.base import ControlLaw, as_array, check_switching, set_positive_gains
from slidingmode.control.switching import Sign, SwitchingFunction, powabs, sgn, switch, switching_from_table
from slidingmode.linalg import finish_torque


@njit(forceinline=True)
def tsmc_law(t, q, qd, qr, qdr, qddr, M0, h0, gh, xc, p, tau, s, dxc, diag, work):
    """Eq (22). ``p = (K3, B1, K, H, e_floor, switching...)``;
    ``diag = (guard count, first time, last time)`` per joint."""
    n = q.shape[0]
    v = work
    floor = p[4 * n]
    for i in range(n):
        e = q[i] - qr[i]
        ed = qd[i] - qdr[i]
        k3 = p[i]
        b1 = p[n + i]
        ae = abs(e)
        if ae < floor:  # the singularity guard of Remark 1
            if diag[i] == 0.0:
                diag[n + i] = t
            diag[i] += 1.0
            diag[2 * n + i] = t
            ae = floor
        s[i] = ed + k3 * powabs(e, b1) * sgn(e)  # eq (21)
        v[i] = -k3 * b1 * powabs(ae, b1 - 1.0) * ed
    sw = tau
    switch(s, p, 4 * n + 1, sw)
    for i in range(n):
        v[i] += qddr[i] - (p[2 * n + i] * s[i] + p[3 * n + i] * sw[i])
    finish_torque(M0, v, h0, gh, tau)


@dataclass(frozen=True)
class TSMC(ControlLaw):
    """Conventional TSMC, eqs (21)-(22), with the documented singularity guard ``e_floor``."""

    K3: tuple[float, ...]
    beta1: tuple[float, ...]
    K: tuple[float, ...]
    H: tuple[float, ...]
    e_floor: float = 1e-6
    switching: SwitchingFunction = field(default_factory=Sign)

    kernel = tsmc_law
    law = "tsmc"
    title = "TSMC"
    source = "Sun (2022), Remark 1, eqs (21)-(22); singularity guard e_floor (ours)"
    equations = "21, 22"
    KEYS = ({"K3", "beta1", "K", "H"}, {"e_floor", "switching"})

    def __post_init__(self):
        n = len(joint_vector("K3", self.K3))
        set_positive_gains(self, n, "K3", "K", "H")
        object.__setattr__(self, "beta1", joint_vector("beta1", self.beta1, n))
        all_in_open("beta1", self.beta1, 0.5, 1.0, "1/2 < beta1 < 1")
        object.__setattr__(self, "e_floor", positive("e_floor", self.e_floor))
        check_switching(self.switching)

    @property
    def n_joints(self) -> int:
        return len(self.K3)

    @property
    def n_diag(self) -> int:
        return 3 * self.n_joints

    def pack(self) -> np.ndarray:
        return as_array(self.K3, self.beta1, self.K, self.H, self.e_floor, self.switching.pack())

    def diagnostics(self, diag: np.ndarray) -> dict:
        n = self.n_joints
        count = diag[:n].astype(int)
        return {
            "guard_e_floor": self.e_floor,
            "guard_evaluations": count.tolist(),
            "guard_first_time": [float(x) if c else None for x, c in zip(diag[n:2 * n], count, strict=True)],
            "guard_last_time": [float(x) if c else None for x, c in zip(diag[2 * n:], count, strict=True)],
        }

    def table(self) -> dict:
        return {"K3": list(self.K3), "beta1": list(self.beta1), "K": list(self.K), "H": list(self.H),
                "e_floor": self.e_floor, "switching": self.switching.to_dict()}

    @classmethod
    def from_table(cls, t: dict, n: int) -> TSMC:
        sw = switching_from_table(t["switching"]) if "switching" in t else Sign()
        return cls(*(joint_vector(k, t[k], n) for k in ("K3", "beta1", "K", "H")),
                   e_floor=t.get("e_floor", 1e-6), switching=sw)
