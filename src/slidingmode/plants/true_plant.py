"""The true plant: the arm the controller never sees, with friction, disturbance and events.

The controller is built from a separate nominal model object; nothing in this module is
passed to a controller kernel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from slidingmode._validate import nonnegative
from slidingmode.errors import ParameterError
from slidingmode.plants.disturbance import SinusoidalDisturbance
from slidingmode.plants.friction import ViscousCoulombFriction


@dataclass(frozen=True)
class ParameterEvent:
    """At ``time`` (s), set the listed true-plant parameters to absolute values.

    The event takes effect at a step boundary: every RK stage of the step that starts at
    ``time`` sees the new plant, the step that ends at ``time`` the old one.
    """

    time: float
    set: dict

    def __post_init__(self):
        object.__setattr__(self, "time", nonnegative("event time", self.time))
        if not isinstance(self.set, dict) or not self.set:
            raise ParameterError(f"event set must be a non-empty table of parameter = value, got {self.set!r}")
        object.__setattr__(self, "set", dict(self.set))


@dataclass(frozen=True)
class TruePlant:
    """``M(q) qdd + C(q, qd) qd + G(q) + F(q, qd) = tau + tau_d`` (eq 1)."""

    model: object  # an ArmModel (e.g. TwoLinkArm) or a SerialChain
    friction: ViscousCoulombFriction | None = None
    disturbance: SinusoidalDisturbance = field(default_factory=SinusoidalDisturbance)
    events: tuple[ParameterEvent, ...] = ()

    def __post_init__(self):
        n = getattr(self.model, "n_joints", None)
        if not isinstance(n, int) or not hasattr(self.model, "with_params"):
            raise ParameterError(f"model must be an arm model (e.g. slidingmode.TwoLinkArm, or a robot's SerialChain), "
                                 f"got {type(self.model).__name__}", "model", "an arm model", self.model)
        from slidingmode.plants.base import Friction

        if self.friction is None:
            object.__setattr__(self, "friction", ViscousCoulombFriction.none(n))
        elif not isinstance(self.friction, Friction):
            raise ParameterError(f"friction must be a friction model (e.g. slidingmode.ViscousCoulombFriction) or "
                                 f"None, got {type(self.friction).__name__}", "friction", "a Friction", self.friction)
        else:
            object.__setattr__(self, "friction", self.friction.resolved(n))
        if not isinstance(self.disturbance, SinusoidalDisturbance):
            raise ParameterError(f"disturbance must be a slidingmode.SinusoidalDisturbance, got "
                                 f"{type(self.disturbance).__name__}", "disturbance", "a SinusoidalDisturbance",
                                 self.disturbance)
        self.disturbance.check_joints(n)
        if not isinstance(self.events, list | tuple) or not all(isinstance(e, ParameterEvent) for e in self.events):
            raise ParameterError(f"events must be a list of slidingmode.ParameterEvent (time, set), got "
                                 f"{self.events!r}", "events", "ParameterEvents", self.events)
        events = tuple(sorted(self.events, key=lambda e: e.time))
        for e in events:
            self.model.with_params(**e.set)  # validates names and values now
        object.__setattr__(self, "events", events)

    @property
    def n_joints(self) -> int:
        return self.model.n_joints

    @property
    def joint_types(self) -> tuple[str, ...]:
        """The model's ``joint_types`` (all ``"revolute"`` for a model that does not say)."""
        return tuple(getattr(self.model, "joint_types", None) or ("revolute",) * self.n_joints)

    def models(self) -> list:
        """The arm before the first event and after each event, in time order."""
        out = [self.model]
        for e in self.events:
            out.append(out[-1].with_params(**e.set))
        return out

    def event_steps(self, dt: float) -> np.ndarray:
        """Step index at which each event takes effect; off-grid event times are rejected."""
        steps = []
        for i, e in enumerate(self.events):
            k = e.time / dt
            kr = round(k)
            if not math.isclose(k, kr, rel_tol=0.0, abs_tol=1e-6):
                raise ParameterError(
                    f"events[{i}].time must be a whole multiple of dt = {dt!r} so the event lands on a "
                    f"step boundary, got {e.time!r} (= {k:.6f} steps)"
                )
            steps.append(kr)
        return np.array(steps, dtype=np.int64)
