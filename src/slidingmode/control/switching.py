"""Switching functions for every sliding-mode controller.

One kernel, :func:`switch`, dispatches on an integer code so that any controller can use any
switching function without a recompile: sign, the boundary-layer saturation of eq (25), the
robust exponential saturation of eq (26), ``tanh(s/phi)`` and ``s/(|s| + delta)``.

Eqs (25) and (26) switch on the vector norm ``||S|| <= eps`` as printed; ``elementwise=True``
switches each joint on ``|s_i| <= eps`` instead (continuous in every joint).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from slidingmode._validate import ParameterError, positive

SIGN, SAT, ROBUST_SAT, TANH, FRACTION = 0, 1, 2, 3, 4
PACKED_SIZE = 6  # code, three parameters, elementwise flag, a derived constant


@njit(forceinline=True)
def sgn(x):
    """``sign(x)`` with ``sign(0) = 0``."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(forceinline=True)
def powabs(x, a):
    """``|x|^a`` with the common exponents 1 and 2 done without ``pow``."""
    ax = abs(x)
    if a == 1.0:
        return ax
    if a == 2.0:
        return ax * ax
    return ax**a


@njit(forceinline=True)
def switch(s, p, o, out):
    """Write the switching function of ``s`` into ``out``; its parameters start at ``p[o]``."""
    code = int(p[o])
    n = s.shape[0]
    if code == SIGN:
        for i in range(n):
            out[i] = sgn(s[i])
    elif code == SAT or code == ROBUST_SAT:
        eps = p[o + 3] if code == ROBUST_SAT else p[o + 1]
        elementwise = p[o + 4] != 0.0
        norm = 0.0
        for i in range(n):
            norm += s[i] * s[i]
        norm = math.sqrt(norm)
        for i in range(n):
            inside = abs(s[i]) <= eps if elementwise else norm <= eps
            if not inside:
                out[i] = sgn(s[i])
            elif code == SAT:
                out[i] = s[i] / eps  # eq (25)
            else:
                rho = p[o + 1]
                sigma = p[o + 2]
                # eq (26): (1 - exp(-|s|^rho / sigma)) / (1 - exp(-eps^rho / sigma)) sign(s);
                # p[o + 5] holds the denominator, expm1(-eps^rho / sigma), computed by pack()
                out[i] = (math.expm1(-powabs(s[i], rho) / sigma) / p[o + 5]) * sgn(s[i])
    elif code == TANH:
        for i in range(n):
            out[i] = math.tanh(s[i] / p[o + 1])
    else:  # FRACTION: s_i / (|s_i| + delta), or S / (||S|| + delta) on the vector norm
        if p[o + 4] != 0.0:
            for i in range(n):
                out[i] = s[i] / (abs(s[i]) + p[o + 1])
        else:
            norm = 0.0
            for i in range(n):
                norm += s[i] * s[i]
            norm = math.sqrt(norm)
            for i in range(n):
                out[i] = s[i] / (norm + p[o + 1])


class SwitchingFunction:
    """Base of the switching-function parameter objects; see :func:`switch`."""

    code: int = -1
    id: str = ""

    def _params(self) -> tuple[float, float, float, float]:
        return (0.0, 0.0, 0.0, 0.0)

    def _derived(self) -> float:
        return 0.0

    def pack(self) -> np.ndarray:
        a, b, c, elementwise = self._params()
        return np.array([self.code, a, b, c, elementwise, self._derived()], dtype=np.float64)

    def __call__(self, s) -> np.ndarray:
        s = np.asarray(s, dtype=np.float64)
        out = np.empty_like(s)
        switch(s, self.pack(), 0, out)
        return out

    def to_dict(self) -> dict:
        d = {"type": self.id}
        d.update({k: getattr(self, k) for k in self.__dataclass_fields__})
        return d


@dataclass(frozen=True)
class Sign(SwitchingFunction):
    """``sign(s)``: the discontinuous switch of eqs (7)-(8)."""

    code = SIGN
    id = "sign"


@dataclass(frozen=True)
class BoundaryLayerSat(SwitchingFunction):
    """``sat(S/eps)`` of eq (25): ``sign(S)`` outside ``||S|| <= eps``, ``S/eps`` inside."""

    eps: float = 1e-3
    elementwise: bool = False
    code = SAT
    id = "sat"

    def __post_init__(self):
        object.__setattr__(self, "eps", positive("switching.eps", self.eps))
        _check_bool("switching.elementwise", self.elementwise)

    def _params(self):
        return (self.eps, 0.0, 0.0, float(self.elementwise))


@dataclass(frozen=True)
class RobustSat(SwitchingFunction):
    """The continuous robust reaching law's saturation, eq (26)."""

    rho: float = 1.0
    sigma: float = 1e-3
    eps: float = 1e-3
    elementwise: bool = False
    code = ROBUST_SAT
    id = "robust_sat"

    def __post_init__(self):
        # The paper asks for an integer rho > 0; any rho > 0 keeps the function continuous
        # and monotone, so non-integers are accepted.
        object.__setattr__(self, "rho", positive("switching.rho", self.rho))
        object.__setattr__(self, "sigma", positive("switching.sigma", self.sigma))
        object.__setattr__(self, "eps", positive("switching.eps", self.eps))
        _check_bool("switching.elementwise", self.elementwise)

    def _params(self):
        return (self.rho, self.sigma, self.eps, float(self.elementwise))

    def _derived(self) -> float:
        return math.expm1(-(self.eps**self.rho) / self.sigma)


@dataclass(frozen=True)
class Tanh(SwitchingFunction):
    """``tanh(s / phi)``, smooth."""

    phi: float = 1e-2
    code = TANH
    id = "tanh"

    def __post_init__(self):
        object.__setattr__(self, "phi", positive("switching.phi", self.phi))

    def _params(self):
        return (self.phi, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Fraction(SwitchingFunction):
    """``s_i / (|s_i| + delta)`` per joint, smooth; ``elementwise=False`` gives the vector form
    ``S / (||S|| + delta)`` (the switching term of the Yang & Yang 2011 reconstruction)."""

    delta: float = 1e-3
    elementwise: bool = True
    code = FRACTION
    id = "fraction"

    def __post_init__(self):
        object.__setattr__(self, "delta", positive("switching.delta", self.delta))
        _check_bool("switching.elementwise", self.elementwise)

    def _params(self):
        return (self.delta, 0.0, 0.0, float(self.elementwise))


SWITCHING_TYPES: dict[str, type[SwitchingFunction]] = {
    cls.id: cls for cls in (Sign, BoundaryLayerSat, RobustSat, Tanh, Fraction)
}


def _check_bool(name: str, v) -> None:
    if not isinstance(v, bool):
        raise ParameterError(f"{name} must be true or false, got {v!r}")


def switching_from_table(t) -> SwitchingFunction:
    """``{type = "robust_sat", rho = 1, ...}`` -> :class:`RobustSat` etc., every key checked."""
    if not isinstance(t, dict) or "type" not in t:
        raise ParameterError(f"switching must be a table with a 'type' ({sorted(SWITCHING_TYPES)}), got {t!r}")
    kind = t["type"]
    if kind not in SWITCHING_TYPES:
        raise ParameterError(f"switching.type must be one of {sorted(SWITCHING_TYPES)}, got {kind!r}")
    cls = SWITCHING_TYPES[kind]
    names = set(cls.__dataclass_fields__)
    unknown = set(t) - names - {"type"}
    if unknown:
        raise ParameterError(f"switching: unknown key(s) {sorted(unknown)} for type {kind!r}; known keys: "
                             f"{', '.join(sorted(names)) or '(none)'}")
    return cls(**{k: v for k, v in t.items() if k != "type"})
