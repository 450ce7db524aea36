"""What every control law here shares: its metadata, its TOML table, and the compiled-loop
contract.

A law is a frozen dataclass of gains with

- ``kernel``: an ``@njit(forceinline=True)`` function
  ``law(t, q, qd, qr, qdr, qddr, M0, h0, gh, xc, p, tau, s, dxc, diag, work)`` that writes the
  torque ``tau``, the sliding variable ``s`` (NaN for a law without one), the controller-state
  derivative ``dxc`` and its diagnostics ``diag``; ``p`` is :meth:`pack`'s array;
- ``n_state``, ``n_diag``, ``work_size`` (scratch entries, in units of ``n``);
- metadata: ``law`` (the scenario key), ``title``, ``source``, ``equations`` and
  ``reconstruction`` (True for a law rebuilt from a description rather than a full text).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from slidingmode._validate import ParameterError, all_positive, joint_vector
from slidingmode.control.switching import SwitchingFunction


class ControlLaw:
    law: ClassVar[str] = ""
    title: ClassVar[str] = ""
    source: ClassVar[str] = ""
    equations: ClassVar[str] = ""
    reconstruction: ClassVar[bool] = False
    has_surface: ClassVar[bool] = True
    n_diag: ClassVar[int] = 0
    work_size: ClassVar[int] = 1

    @property
    def n_state(self) -> int:
        return 0

    def initial_state(self, q0, qd0) -> np.ndarray:
        return np.zeros(self.n_state)

    def diagnostics(self, diag: np.ndarray) -> dict:
        return {}

    def describe(self) -> str:
        """One line for tables and legends: the title, and "reconstruction" where it is one."""
        return f"{self.title} (reconstruction)" if self.reconstruction else self.title

    # Each law also has ``KEYS`` (its TOML gain keys: required, optional), ``table()`` (its gains
    # as a flat TOML table) and ``from_table(t, n)`` (the inverse, validating every value).


def set_positive_gains(law, n: int, *names: str) -> None:
    """Coerce each named gain of the frozen ``law`` to ``n`` per-joint values (a scalar
    broadcasts), then check them all ``> 0``; the errors name the gain."""
    for name in names:
        object.__setattr__(law, name, joint_vector(name, getattr(law, name), n))
    for name in names:
        all_positive(name, getattr(law, name))


def check_switching(switching) -> None:
    if not isinstance(switching, SwitchingFunction):
        raise ParameterError(f"switching must be a SwitchingFunction, got {switching!r}")


def as_array(*parts) -> np.ndarray:
    """Concatenate gains (tuples, floats, switching packs) into the float64 ``p`` of a kernel."""
    flat = []
    for part in parts:
        if isinstance(part, int | float):
            flat.append(float(part))
        else:
            flat.extend(float(x) for x in np.asarray(part, dtype=float).ravel())
    return np.array(flat, dtype=np.float64)
