"""The laws of Sun (2022) and the baselines, as compositions of a surface and a reaching law
(:class:`~slidingmode.control.base.SlidingModeLaw`) or as whole laws.

- ``nftsmc``: surface ``nftsm`` (eq 4), reaching ``sun26``: Sun (2022), eq (8); with ``robust_sat`` and the
  NDOB it is RNFTSMC, eq (41); with ``sat``, eq (25);
- ``tsmc``: surface ``tsm`` (eq 21, guarded), reaching ``sun26``: Sun (2022), Remark 1, eqs (21)-(22);
- ``yang2011``: ``nftsm`` and the ``yang2011`` reaching law: the [27] reconstruction;
- ``boukattaya2018``: ``nftsm`` and the ``boukattaya2018`` reaching law: the [28] reconstruction;
- ``smc``: surface ``linear``, reaching ``sun26``: classical sliding-mode control;
- ``ctc_pd``: computed-torque PD (a whole law); ``zero``: zero torque, for physics checks.

``sliding_mode`` composes any surface with any reaching law in a scenario file
(``surface = {type = ...}``, ``reaching = {type = ...}``).
"""

from __future__ import annotations

import math

from slidingmode.control.base import ControlLaw, SlidingModeLaw
from slidingmode.control.reaching import Boukattaya2018Reaching, Sun26Reaching, Yang2011Reaching
from slidingmode.control.surfaces import LinearSurface, NFTSMSurface, TSMSurface
from slidingmode.control.switching import RobustSat
from slidingmode.kernels import kernel
from slidingmode.params import Param

PAPER_MANIFOLD = {"K1": (1.0, 1.0), "K2": (1.0, 1.0), "alpha": (2.0, 2.0), "beta": (5 / 3, 5 / 3)}  # Section 4


class NFTSMC(SlidingModeLaw):
    """Nonsingular fast terminal sliding-mode control, eq (8): ``tau = tau_eq - M0 (K S + H sw(S))``;
    with :class:`RobustSat` and an NDOB it is the paper's RNFTSMC, eq (41); with
    :class:`BoundaryLayerSat`, eq (25)."""

    id = "nftsmc"
    title = "NFTSMC"
    source = "Sun (2022), eqs (4), (8); eq (41) with the robust sat (26) and the NDOB (36)"
    equations = "4, 8, 25, 26, 41"
    surface_type = NFTSMSurface
    reaching_type = Sun26Reaching

    @classmethod
    def sun2022(cls, switching=None) -> NFTSMC:
        """Section 4's gains; the robust sat of eq (26) unless told otherwise."""
        return cls(**PAPER_MANIFOLD, K=(100.0, 100.0), H=(2.0, 2.0),
                   switching=RobustSat(rho=1.0, sigma=1e-3, eps=1e-3) if switching is None else switching)


class TSMC(SlidingModeLaw):
    """Conventional terminal sliding-mode control, Remark 1 of Sun (2022), eqs (21)-(22) (eq 22
    prints ``M0 q_d``; it means ``M0 qdd_d``), with the documented singularity guard ``e_floor``.
    ``K3 = K2^(-1/beta)`` and ``beta1 = 1/beta`` make it comparable with NFTSMC (eq 24)."""

    id = "tsmc"
    title = "TSMC"
    source = "Sun (2022), Remark 1, eqs (21)-(22); singularity guard e_floor (ours)"
    equations = "21, 22"
    surface_type = TSMSurface
    reaching_type = Sun26Reaching


class ClassicalSMC(SlidingModeLaw):
    """Sliding-mode control on the linear surface ``S = edot + Lambda e``:
    ``tau = M0 (qdd_d - Lambda edot - K S - H sw(S)) + C0 qd + G0 - Gamma_hat``."""

    id = "smc"
    title = "SMC (linear surface)"
    source = "classical sliding-mode control (e.g. Slotine & Li, Applied Nonlinear Control, ch. 7)"
    surface_type = LinearSurface
    reaching_type = Sun26Reaching


class Yang2011(SlidingModeLaw):
    """[27] Yang & Yang (2011), NFTSMC with a smooth switching term -- a reconstruction:
    ``tau = tau_eq - M0 (K S + (rho(q, qd) + eta) S / (||S|| + delta)) - Gamma_hat``."""

    id = "yang2011"
    title = "[27] Yang & Yang 2011 NFTSMC"
    source = ("reconstruction of [27] L. Yang, J. Yang, Int. J. Robust Nonlinear Control 21(16), 2011, "
              "from Sun (2022)")
    equations = "4, 8 (tau_eq); switching term reconstructed"
    reconstruction = True
    surface_type = NFTSMSurface
    reaching_type = Yang2011Reaching

    @classmethod
    def sun2022(cls) -> Yang2011:
        """The defaults on the paper's manifold: K = 2 I, eta = 1, b = (12, 2.2, 2.8)."""
        return cls(**PAPER_MANIFOLD, K=(2.0, 2.0), eta=(1.0, 1.0))


class Boukattaya2018(SlidingModeLaw):
    """[28] Boukattaya, Mezghani & Damak (2018), adaptive NFTSMC -- a reconstruction:
    ``tau = tau_eq - M0 (K S + Khat o sign(S)) - Gamma_hat`` with adaptive ``Khat``."""

    id = "boukattaya2018"
    title = "[28] Boukattaya et al. 2018 adaptive NFTSMC"
    source = ("reconstruction of [28] M. Boukattaya, N. Mezghani, T. Damak, ISA Transactions 77, 2018, "
              "from Sun (2022)")
    equations = "4, 8 (tau_eq); adaptive switching gain reconstructed"
    reconstruction = True
    surface_type = NFTSMSurface
    reaching_type = Boukattaya2018Reaching

    @classmethod
    def sun2022(cls, variant: str = "joint") -> Boukattaya2018:
        """The defaults on the paper's manifold: K = 10 I, mu = 20."""
        return cls(**PAPER_MANIFOLD, K=(10.0, 10.0), variant=variant)


@kernel
def ctc_pd_law(t, x, g, state, out):
    """``u = qdd_d - Kd edot - Kp e``; no sliding variable."""
    for i in range(x.q.shape[0]):
        out.u[i] = x.qddr[i] - g.Kd[i] * (x.qd[i] - x.qdr[i]) - g.Kp[i] * (x.q[i] - x.qr[i])
        out.s[i] = math.nan


class ComputedTorquePD(ControlLaw):
    """Computed-torque (inverse dynamics) control with a PD outer loop, on the nominal model."""

    id = "ctc_pd"
    title = "Computed-torque PD"
    source = "textbook computed-torque control (e.g. Spong, Hutchinson & Vidyasagar, ch. 8)"
    has_surface = False
    kernel = ctc_pd_law
    params = (
        Param("Kp", "position gain", shape="joint", constraint="> 0", tune=(1.0, 2000.0, "log"), symbol="K_p"),
        Param("Kd", "velocity gain", shape="joint", constraint="> 0", tune=(1.0, 200.0, "log"), symbol="K_d"),
    )


@kernel
def zero_torque_law(t, x, g, state, out):
    for i in range(x.q.shape[0]):
        out.u[i] = 0.0


class ZeroTorque(ControlLaw):
    """``tau = 0``: the open-loop arm, for physics checks (energy, integrator order); an observer's
    estimate is not applied."""

    id = "zero"
    title = "zero torque"
    source = "open loop"
    output = "torque"
    has_surface = False
    kernel = zero_torque_law

    def __init__(self, n_joints: int | None = None):
        super().__init__()  # no parameters: it runs on any number of joints (n_joints is accepted and unused)


__all__ = ["PAPER_MANIFOLD", "Boukattaya2018", "ClassicalSMC", "ComputedTorquePD", "NFTSMC", "TSMC", "Yang2011",
           "ZeroTorque"]
