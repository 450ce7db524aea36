"""The nonlinear disturbance observer (NDOB), eq (36) of Sun (2022), after Mohammadi et al. (2013).

``dz/dt = -Lambda M0^-1 (tau + Gamma_hat - C0 qd - G0)``, ``Gamma_hat = z + Lambda qd``.

It estimates the lumped uncertainty ``Gamma`` of eq (3). With ``dGamma/dt = 0`` the error
``Gamma~ = Gamma - Gamma_hat`` obeys eq (38), ``dGamma~/dt = -Lambda M0^-1 Gamma~``. Any controller
can be combined with it: the loop subtracts ``Gamma_hat`` from the torque (eq 41).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from slidingmode._validate import ParameterError, all_positive, joint_vector
from slidingmode.linalg import solve_spd


@njit(forceinline=True)
def ndob_output(q, qd, z, p, gh):
    """``Gamma_hat = z + Lambda qd``; ``p = Lambda`` (diagonal, n entries)."""
    for i in range(qd.shape[0]):
        gh[i] = z[i] + p[i] * qd[i]


@njit(forceinline=True)
def ndob_deriv(q, qd, z, tau, gh, M0, h0, p, dz, work):
    """``dz/dt = -Lambda M0^-1 (tau + Gamma_hat - h0)`` with ``h0 = C0 qd + G0``."""
    n = qd.shape[0]
    r = work
    for i in range(n):
        r[i] = tau[i] + gh[i] - h0[i]
    solve_spd(M0, r, dz)
    for i in range(n):
        dz[i] = -p[i] * dz[i]


@dataclass(frozen=True)
class NoObserver:
    """No disturbance compensation: ``Gamma_hat = 0``.

    Runs the NDOB kernels with ``Lambda = 0`` (then ``z`` stays 0 and ``Gamma_hat = z = 0``
    exactly), so a controller with and without the observer shares one compiled loop.
    """

    n_joints: int
    output_kernel = ndob_output
    deriv_kernel = ndob_deriv
    id = "none"

    @property
    def n_state(self) -> int:
        return self.n_joints

    def pack(self) -> np.ndarray:
        return np.zeros(self.n_joints)

    def initial_state(self, q0, qd0) -> np.ndarray:
        return np.zeros(self.n_joints)

    def to_dict(self) -> dict:
        return {"type": self.id}


@dataclass(frozen=True)
class NDOB:
    """Eq (36) with ``Lambda = diag(lambda_i)``, ``lambda_i > 0``.

    ``start``: ``"zero"`` starts the integrator at ``z(0) = 0`` (the canonical reading);
    ``"no_estimate"`` starts at ``Gamma_hat(0) = 0``, i.e. ``z(0) = -Lambda qd(0)``.
    """

    Lambda: tuple[float, ...]
    start: str = "zero"

    output_kernel = ndob_output
    deriv_kernel = ndob_deriv
    id = "ndob"
    STARTS = ("zero", "no_estimate")

    def __post_init__(self):
        object.__setattr__(self, "Lambda", joint_vector("observer.Lambda", self.Lambda))
        all_positive("observer.Lambda", self.Lambda)
        if self.start not in self.STARTS:
            raise ParameterError(f"observer.start must be one of {self.STARTS}, got {self.start!r}")

    @property
    def n_state(self) -> int:
        return len(self.Lambda)

    def pack(self) -> np.ndarray:
        return np.array(self.Lambda, dtype=np.float64)

    def initial_state(self, q0, qd0) -> np.ndarray:
        if self.start == "zero":
            return np.zeros(self.n_state)
        return -np.asarray(self.Lambda) * np.asarray(qd0, dtype=float)

    def to_dict(self) -> dict:
        return {"type": self.id, "Lambda": list(self.Lambda), "start": self.start}
