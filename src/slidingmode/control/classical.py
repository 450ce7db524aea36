"""The classical baselines a user expects next to the paper's controllers.

- ``ctc_pd``, computed-torque PD: ``tau = M0 (qdd_d - Kd edot - Kp e) + C0 qd + G0 - Gamma_hat``;
- ``smc``, sliding-mode control on the linear surface ``S = edot + Lambda e``:
  ``tau = M0 (qdd_d - Lambda edot - K S - H sw(S)) + C0 qd + G0 - Gamma_hat``, any switching function.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from slidingmode._validate import joint_vector
from slidingmode.control.base import ControlLaw, as_array, check_switching, set_positive_gains
from slidingmode.control.switching import Sign, SwitchingFunction, switch, switching_from_table
from slidingmode.linalg import finish_torque


@njit(forceinline=True)
def ctc_pd_law(t, q, qd, qr, qdr, qddr, M0, h0, gh, xc, p, tau, s, dxc, diag, work):
    """``p = (Kp, Kd)``; no sliding variable (``s`` is NaN)."""
    n = q.shape[0]
    v = work
    for i in range(n):
        v[i] = qddr[i] - p[n + i] * (qd[i] - qdr[i]) - p[i] * (q[i] - qr[i])
        s[i] = np.nan
    finish_torque(M0, v, h0, gh, tau)


@njit(forceinline=True)
def smc_law(t, q, qd, qr, qdr, qddr, M0, h0, gh, xc, p, tau, s, dxc, diag, work):
    """``p = (Lambda, K, H, switching...)``."""
    n = q.shape[0]
    v = work
    for i in range(n):
        ed = qd[i] - qdr[i]
        s[i] = ed + p[i] * (q[i] - qr[i])
        v[i] = -p[i] * ed
    sw = tau
    switch(s, p, 3 * n, sw)
    for i in range(n):
        v[i] += qddr[i] - (p[n + i] * s[i] + p[2 * n + i] * sw[i])
    finish_torque(M0, v, h0, gh, tau)


@dataclass(frozen=True)
class ComputedTorquePD(ControlLaw):
    """Computed-torque (inverse dynamics) control with a PD outer loop, on the nominal model."""

    Kp: tuple[float, ...]
    Kd: tuple[float, ...]

    kernel = ctc_pd_law
    law = "ctc_pd"
    title = "Computed-torque PD"
    source = "textbook computed-torque control (e.g. Spong, Hutchinson & Vidyasagar, ch. 8)"
    equations = "-"
    has_surface = False
    KEYS = ({"Kp", "Kd"}, set())

    def __post_init__(self):
        n = len(joint_vector("Kp", self.Kp))
        set_positive_gains(self, n, "Kp", "Kd")

    @property
    def n_joints(self) -> int:
        return len(self.Kp)

    def pack(self) -> np.ndarray:
        return as_array(self.Kp, self.Kd)

    def table(self) -> dict:
        return {"Kp": list(self.Kp), "Kd": list(self.Kd)}

    @classmethod
    def from_table(cls, t: dict, n: int) -> ComputedTorquePD:
        return cls(joint_vector("Kp", t["Kp"], n), joint_vector("Kd", t["Kd"], n))


@dataclass(frozen=True)
class ClassicalSMC(ControlLaw):
    """Sliding-mode control on the linear surface ``S = edot + Lambda e`` (``lambda_i > 0``)."""

    Lambda: tuple[float, ...]
    K: tuple[float, ...]
    H: tuple[float, ...]
    switching: SwitchingFunction = field(default_factory=Sign)

    kernel = smc_law
    law = "smc"
    title = "SMC (linear surface)"
    source = "classical sliding-mode control (e.g. Slotine & Li, Applied Nonlinear Control, ch. 7)"
    equations = "-"
    KEYS = ({"Lambda", "K", "H"}, {"switching"})

    def __post_init__(self):
        set_positive_gains(self, len(joint_vector("Lambda", self.Lambda)), "Lambda", "K", "H")
        check_switching(self.switching)

    @property
    def n_joints(self) -> int:
        return len(self.Lambda)

    def pack(self) -> np.ndarray:
        return as_array(self.Lambda, self.K, self.H, self.switching.pack())

    def table(self) -> dict:
        return {"Lambda": list(self.Lambda), "K": list(self.K), "H": list(self.H), "switching": self.switching.to_dict()}

    @classmethod
    def from_table(cls, t: dict, n: int) -> ClassicalSMC:
        sw = switching_from_table(t["switching"]) if "switching" in t else Sign()
        return cls(*(joint_vector(k, t[k], n) for k in ("Lambda", "K", "H")), switching=sw)
