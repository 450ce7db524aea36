"""The plant-model contract: what the arm's kernels receive and write.

Read this module to add an arm model of your own (most users bring a URDF instead: see
:mod:`slidingmode.robots`). A model provides two kernels (plain Python functions decorated with
:func:`slidingmode.kernels.kernel`); ``n`` is the number of joints:

- ``dynamics(q, cs, qd, p, M, h)`` -- the model the controller knows (and the true plant's, for
  analysis): fill ``M`` (n x n) with the mass matrix ``M(q)`` and ``h`` (n) with
  ``C(q, qd) qd + G(q)``;
- ``forward(q, cs, qd, taud, fr, p, M, h, qdd)`` -- the true plant's forward dynamics, eq (1) of
  Sun (2022) solved for the acceleration: ``M(q) qdd = taud - h(q, qd) - fr``, with ``taud`` the
  applied torque plus the external disturbance and ``fr`` the friction torque; write ``qdd``
  (``M`` and ``h`` are scratch).

``q``, ``qd`` are the joint positions and velocities, ``cs`` holds ``cos(q_i)`` then ``sin(q_i)``
for every joint (computed once per stage for both models, since every revolute model needs
them), ``p`` the model's parameters: for a model declared with :class:`~slidingmode.params.Param`
(:class:`ArmModel`), its gains as a named tuple (``p.m1``); otherwise its own packed float array
(``pack()``). Timed events (a payload, a load step) replace the true plant's parameters at a step
boundary; the kernels never see time.

Friction (``friction(q, qd, g, F)``: write the friction torque ``F``) and external disturbances
(``disturbance(t, p, layout, d)``) act on the true plant only; the controller never sees them.
"""

from __future__ import annotations

from typing import ClassVar

from slidingmode.params import Component


class ArmModel(Component):
    """Base of an arm model with declared parameters; set ``dynamics`` and ``forward`` (kernels)
    and ``n_joints``. ``physical``: the parameters a "x % fluctuation" scales."""

    family = "model"
    dynamics: ClassVar = None
    forward: ClassVar = None
    physical: ClassVar[tuple[str, ...]] = ()

    def kernels(self) -> dict:
        return {"dynamics": type(self).dynamics, "forward": type(self).forward}

    @property
    def joint_types(self) -> tuple[str, ...]:
        """Per joint ``"revolute"``, ``"continuous"`` or ``"prismatic"`` (a prismatic joint's
        position is in m and its effort in N); an arm model's joints are revolute unless it says
        otherwise."""
        return ("revolute",) * self.n_joints

    def scaled(self, factor: float) -> ArmModel:
        """The model with every physical parameter multiplied by ``factor``."""
        from slidingmode.params import as_float

        k = as_float("scale", factor)
        if not k > 0:
            from slidingmode.errors import ParameterError

            raise ParameterError(f"scale must be > 0, got {k!r}", "scale", "> 0", k)
        return self.replace(**{name: _times(self._values[name], k) for name in type(self).physical})

    def with_params(self, **changes) -> ArmModel:
        known = [p.name for p in type(self).params]
        unknown = [k for k in changes if k not in known]
        if unknown:
            from slidingmode.errors import ParameterError
            from slidingmode.params import did_you_mean

            raise ParameterError(f"unknown parameter {unknown[0]!r} of {type(self).__name__}"
                                 f"{did_you_mean(unknown[0], known)}; known: {', '.join(known)}", unknown[0],
                                 "a known parameter", unknown[0])
        return self.replace(**changes)


class Friction(Component):
    """Base of a friction model; set ``kernel`` (``friction(q, qd, g, F)``)."""

    family = "friction"
    kernel: ClassVar = None

    def kernels(self) -> dict:
        return {"kernel": type(self).kernel}


def _times(v, k):
    return tuple(x * k for x in v) if isinstance(v, tuple) else v * k


__all__ = ["ArmModel", "Friction"]
