"""Parameter checks shared by every component.

Every check raises :class:`ParameterError` (a ``ValueError``) whose message names the
field, the constraint and the value received, e.g. ``K2[1] must be > 0, got -1.0``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from slidingmode.errors import ParameterError


def joint_vector(name: str, value, n: int | None = None, per: str = "one per joint") -> tuple[float, ...]:
    """Return ``value`` as a tuple of finite floats of length ``n``.

    A scalar broadcasts to ``n`` joints (``n`` must then be given). ``per`` says what the entries
    are, for the messages; any other than the default (a point's ``"x, y, z"``, say) takes no
    scalar.
    """
    if np.isscalar(value) and not isinstance(value, str | bytes):
        if per != "one per joint":
            raise ParameterError(f"{name} must be a list of {n} numbers ({per}), got {value!r}", name,
                                 f"{n} numbers", value)
        if n is None:
            raise ParameterError(f"{name} must be a list with one value per joint, got {value!r}", name,
                                 "one value per joint", value)
        values = [value] * n
    elif isinstance(value, Sequence | np.ndarray) and not isinstance(value, str | bytes):
        if isinstance(value, np.ndarray) and value.ndim != 1:
            raise ParameterError(f"{name} must be a flat list of numbers ({per}), got an array of shape "
                                 f"{value.shape}", name, "a flat list", value.shape)
        values = list(value)
        if n is not None and len(values) != n:
            raise ParameterError(f"{name} must have {n} entries ({per}), got {len(values)}: {value!r}", name,
                                 f"{n} entries", value)
        if len(values) == 0:
            raise ParameterError(f"{name} must not be empty", name, "not empty", value)
    else:
        raise ParameterError(f"{name} must be a number or a list of numbers, got {value!r}", name, "numbers", value)
    out = []
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
            raise ParameterError(f"{name}[{i}] must be a number, got {v!r}", f"{name}[{i}]", "a number", v)
        f = float(v)
        if not math.isfinite(f):
            raise ParameterError(f"{name}[{i}] must be finite, got {f!r}", f"{name}[{i}]", "finite", f)
        out.append(f)
    return tuple(out)


def scalar(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ParameterError(f"{name} must be a number, got {value!r}", name, "a number", value)
    f = float(value)
    if not math.isfinite(f):
        raise ParameterError(f"{name} must be finite, got {f!r}", name, "finite", f)
    return f


def positive(name: str, value: float) -> float:
    value = scalar(name, value)
    if not value > 0:
        raise ParameterError(f"{name} must be > 0, got {value!r}", name, "> 0", value)
    return value


def nonnegative(name: str, value: float) -> float:
    value = scalar(name, value)
    if not value >= 0:
        raise ParameterError(f"{name} must be >= 0, got {value!r}", name, ">= 0", value)
    return value


def integer(name: str, value, minimum: int = 0, maximum: int | None = None) -> int:
    """An int (not a bool) >= ``minimum`` (and <= ``maximum``)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum or (
            maximum is not None and value > maximum):
        bound = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
        raise ParameterError(f"{name} must be an integer {bound}, got {value!r}", name, f"an integer {bound}", value)
    return int(value)


def all_positive(name: str, values: Sequence[float]) -> None:
    for i, v in enumerate(values):
        if not v > 0:
            raise ParameterError(f"{name}[{i}] must be > 0, got {v!r}", f"{name}[{i}]", "> 0", v)


def all_in_open(name: str, values: Sequence[float], lo: float, hi: float, what: str) -> None:
    for i, v in enumerate(values):
        if not lo < v < hi:
            raise ParameterError(f"{name}[{i}] must satisfy {what}, got {v!r}", f"{name}[{i}]", what, v)
