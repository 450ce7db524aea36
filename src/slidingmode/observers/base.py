"""The observer contract: estimators of the lumped uncertainty and of the joint velocity.

Read this module to write an observer of your own. An observer has a continuous state ``z``
(integrated with the plant at every RK stage, from :meth:`Observer.initial_state`) and two
kernels:

- ``output(t, q, qd, g, z, est)``: from its state and the measured ``q`` (and ``qd``, the measured
  velocity where there is one), write its estimates into ``est`` (an :class:`Estimate`):
  ``est.gamma_hat``, the lumped uncertainty of Sun (2022) eq (3), ``M0 qdd + C0 qd + G0 = tau +
  Gamma`` (in N m, or in rad/s^2 for ``estimate = "acceleration"``: then the loop multiplies it
  by ``M0``), and, for an observer that estimates the velocity (``velocity = True``), ``est.qd``;
  ``est.qd`` holds the measured velocity on entry, and what it holds on exit is what the
  controller and the nominal model use;
- ``deriv(t, x, g, z, dz)``: write ``dz/dt`` from :class:`ObserverSignals` ``x``: the measured
  ``q`` and ``qd``, ``qd_used`` (the velocity the controller used), the torque ``tau`` applied at
  this stage (after saturation), the nominal ``M0`` and ``h0 = C0 qd_used + G0``, the estimate
  ``gamma_hat`` (N m) and a scratch array ``work`` of n (n + 2) floats.

The controller never applies an observer's estimate itself: the loop subtracts ``gamma_hat``
from the torque, in one place, for every law (``tau = M0 u + h0 - gamma_hat``). Since the
torque depends only on the observer's *state*, there is no algebraic loop.

Parameters are declared once in ``params`` (see :mod:`slidingmode.params`).
"""

from __future__ import annotations

import collections
from typing import ClassVar

import numpy as np

from slidingmode.params import Component

#: What an observer's ``output`` writes: ``gamma_hat`` (the lumped uncertainty) and ``qd``.
Estimate = collections.namedtuple("Estimate", "gamma_hat qd")
#: What an observer's ``deriv`` reads.
ObserverSignals = collections.namedtuple("ObserverSignals", "q qd qd_used tau M0 h0 gamma_hat work")


class Observer(Component):
    """Base of every observer; set ``output`` and ``deriv`` (kernels) and the state size."""

    family = "observer"
    #: units of ``est.gamma_hat``: "torque" (N m) or "acceleration" (rad/s^2; the loop applies M0)
    estimate: ClassVar[str] = "torque"
    #: whether ``output`` writes a velocity estimate ``est.qd`` that the controller uses
    velocity: ClassVar[bool] = False
    state_per_joint: ClassVar[int] = 0
    output: ClassVar = None
    deriv: ClassVar = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.estimate not in ("torque", "acceleration"):  # anything else would run as a torque, silently
            raise TypeError(f"{cls.__name__}.estimate must be 'torque' or 'acceleration', got {cls.estimate!r}")
        if not isinstance(cls.velocity, bool):
            raise TypeError(f"{cls.__name__}.velocity must be True or False, got {cls.velocity!r}")

    def n_state(self, n: int) -> int:
        return self.state_per_joint * n

    def initial_state(self, q0, qd0) -> np.ndarray:
        """The state at t0 (zeros by default)."""
        return np.zeros(self.n_state(len(q0)))

    def kernels(self) -> dict:
        return {"output": type(self).output, "deriv": type(self).deriv}

    def uses_velocity_estimate(self) -> bool:
        return type(self).velocity

    def to_dict(self) -> dict:
        from slidingmode.params import kind_name

        return {"type": kind_name(type(self)), **self.table()}


class NoObserver(Observer):
    """No observer: ``Gamma_hat = 0``, the measured velocity is used."""

    id = "none"
    title = "none"
    source = ""

    def __init__(self, n_joints: int | None = None):
        super().__init__()  # accepts a joint count for compatibility; an absent observer fits any arm

    def kernels(self) -> dict:
        return {}


__all__ = ["Estimate", "NoObserver", "Observer", "ObserverSignals"]
