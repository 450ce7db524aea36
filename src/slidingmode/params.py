"""Parameters declared once.

A component (a control law, a sliding surface, a reaching law, a switching function, an
observer, a plant model) declares each of its parameters in one :class:`Param`: its name, whether
it has one value per joint or one in all, its constraint, its default, its tuning range, the
paper's symbol and equation. Everything else is derived from that declaration by
:class:`Component`: the constructor and its validation messages, equality and hashing, the TOML
table and its inverse (a round trip), the packed float layout the compiled kernels read (and the
named tuple of views they receive, so a kernel reads ``g.K[i]``, never an offset), the Optuna
search space of tuning and the rows of ``slidingmode list`` and of the docs.

Constraints are short strings: ``"> 0"``, ``">= 0"``, ``"< 1"``, intervals ``"(1, 2)"``,
``"[0.5, 1)"``, and comparisons with another parameter of the same component, element-wise per
joint: ``"> beta"``. Errors name the dotted field, the constraint and the value::

    controllers.rnftsmc.beta[1] must satisfy 1 < beta < 2, got 2.5
"""

from __future__ import annotations

import collections
import difflib
import importlib
import math
import os
import re
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from slidingmode.errors import ParameterError


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: the default of a parameter that must be given
REQUIRED: Any = _Required()


@dataclass(frozen=True)
class Tune:
    """A parameter's tuning range: Optuna draws one value in ``[lo, hi]`` (on a log scale if
    ``log``) shared by every joint (a per-joint space multiplies the dimension for the same
    budget). ``above``: the parameter must exceed another one (``alpha > beta``): the draw is
    then the offset above it."""

    lo: float
    hi: float
    log: bool = False
    above: str | None = None

    def __post_init__(self):
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo < self.hi):
            raise TypeError(f"a tuning range needs finite lo < hi, got ({self.lo!r}, {self.hi!r})")
        if self.log and self.lo <= 0:
            raise TypeError(f"a log tuning range needs lo > 0, got {self.lo!r}")


_FAMILIES_THAT_TUNE = ("law", "surface", "reaching", "switching", "observer")


@dataclass(frozen=True)
class Param:
    """One parameter of a component.

    - ``shape``: ``"joint"`` (one value per joint; a single number broadcasts), ``"scalar"`` or an
      int ``k`` (exactly ``k`` values, e.g. the three coefficients of a regressor);
    - ``kind``: ``"float"`` (packed for the kernels), ``"bool"`` (packed as 0/1), ``"int"``
      (packed), ``"choice"`` (one of ``choices``; Python-level: it selects code or an initial
      value, so it is part of the loop's structure) or ``"component"`` (a sub-component, an
      instance of ``base``, with its own parameters; e.g. a reaching law's switching function);
    - ``tune``: a :class:`Tune` (or ``(lo, hi)`` / ``(lo, hi, "log")``), or ``False`` for a
      parameter that tuning leaves alone. Float parameters of laws, surfaces, reaching laws,
      switching functions and observers must say which: a law without a tuning range fails at
      class creation, not by silently dropping out of a tuning study.
    """

    name: str
    doc: str = ""
    default: Any = REQUIRED
    shape: str | int = "joint"
    kind: str = "float"
    constraint: str = ""
    choices: tuple = ()
    base: type | None = None
    tune: Any = None
    symbol: str = ""
    equation: str = ""

    @property
    def packed(self) -> bool:
        """Whether the value is in the kernels' float array (else it is structure or a component)."""
        return self.kind in ("float", "bool", "int")

    def size(self, n: int) -> int:
        """Number of packed floats for ``n`` joints."""
        return n if self.shape == "joint" else (1 if self.shape == "scalar" else int(self.shape))

    def tuning(self) -> Tune | None:
        t = self.tune
        if t is None or t is False:
            return None
        if isinstance(t, Tune):
            return t
        lo, hi, *rest = t
        return Tune(float(lo), float(hi), log=bool(rest and rest[0] == "log"))

    def describe_shape(self) -> str:
        if self.kind == "component":
            return "component"
        if self.kind == "choice":
            return "one of " + ", ".join(map(str, self.choices))
        return {"joint": "per joint", "scalar": "scalar"}.get(self.shape, f"{self.shape} values")


# ---------------------------------------------------------------------------- constraints

_OPS = {">": (lambda a, b: a > b, "> "), ">=": (lambda a, b: a >= b, ">= "), "<": (lambda a, b: a < b, "< "),
        "<=": (lambda a, b: a <= b, "<= ")}
_INTERVAL = re.compile(r"^\s*([\(\[])\s*([^,]+?)\s*,\s*([^\]\)]+?)\s*([\)\]])\s*$")
_COMPARE = re.compile(r"^\s*(>=|<=|>|<)\s*(\S+)\s*$")


@dataclass(frozen=True)
class Constraint:
    """A parsed constraint: bounds ``(op, rhs)`` with ``rhs`` a number or another parameter's name."""

    text: str
    bounds: tuple[tuple[str, Any], ...]

    @classmethod
    def parse(cls, text: str) -> Constraint:
        text = text.strip()
        if not text:
            return cls("", ())
        m = _INTERVAL.match(text)
        if m:
            lo_b, lo, hi, hi_b = m.groups()
            return cls(text, ((">" if lo_b == "(" else ">=", _number(lo, text)),
                              ("<" if hi_b == ")" else "<=", _number(hi, text))))
        m = _COMPARE.match(text)
        if m:
            op, rhs = m.groups()
            try:
                return cls(text, ((op, float(rhs)),))
            except ValueError:
                if not rhs.isidentifier():
                    raise TypeError(f"constraint {text!r}: {rhs!r} is neither a number nor a parameter name") from None
                return cls(text, ((op, rhs),))
        raise TypeError(f"constraint {text!r} must look like '> 0', '(1, 2)', '[0.5, 1)' or '> beta'")

    def refs(self) -> list[str]:
        return [rhs for _, rhs in self.bounds if isinstance(rhs, str)]

    def describe(self, name: str) -> str:
        """``1 < beta < 2``, ``K > 0``, ``alpha > beta``."""
        if len(self.bounds) == 2 and self.bounds[0][0] in (">", ">=") and self.bounds[1][0] in ("<", "<="):
            (o1, lo), (o2, hi) = self.bounds
            return f"{_g(lo)} {'<' if o1 == '>' else '<='} {name} {o2} {_g(hi)}"
        return " and ".join(f"{name} {op} {_g(rhs)}" for op, rhs in self.bounds)


def _number(s: str, text: str) -> float:
    try:
        return float(s)
    except ValueError:
        raise TypeError(f"constraint {text!r}: {s!r} is not a number") from None


def _g(x) -> str:
    return x if isinstance(x, str) else f"{x:g}"


# ---------------------------------------------------------------------------- value checks

def _is_number(v) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool | np.bool_)


def as_float(field: str, v) -> float:
    if not _is_number(v):
        raise ParameterError(f"{field} must be a number, got {v!r}", field, "a number", v)
    f = float(v)
    if not math.isfinite(f):
        raise ParameterError(f"{field} must be finite, got {f!r}", field, "finite", f)
    return f


def as_floats(field: str, v, length: int | None = None, allow_scalar: bool = True):
    """A number (kept as a float when ``allow_scalar``) or a sequence of numbers as a tuple."""
    if _is_number(v):
        if allow_scalar:
            return as_float(field, v)
        if length is not None and length != 1:
            raise ParameterError(f"{field} must be a list of {length} numbers, got {v!r}", field, f"{length} values", v)
        return (as_float(field, v),)
    if isinstance(v, str | bytes | dict) or not hasattr(v, "__len__"):
        raise ParameterError(f"{field} must be a number or a list of numbers, got {v!r}", field, "numbers", v)
    values = list(np.asarray(v, dtype=object).ravel()) if isinstance(v, np.ndarray) else list(v)
    if length is not None and len(values) != length:
        raise ParameterError(f"{field} must have {length} entries, got {len(values)}: {_short(v)}", field,
                             f"{length} entries", v)
    if not values:
        raise ParameterError(f"{field} must not be empty", field, "not empty", v)
    return tuple(as_float(f"{field}[{i}]", x) for i, x in enumerate(values))


def _short(v) -> str:
    r = repr(v)
    return r if len(r) <= 80 else r[:77] + "..."


def did_you_mean(word: str, options) -> str:
    """`` (did you mean 'sign'?)`` for a near miss among ``options``, else ``""``."""
    if not isinstance(word, str):
        return ""
    options = [str(o) for o in options]
    same_case = [o for o in options if o.lower() == word.lower()]  # 'M2' for 'm2'
    # short names differ in one character of two or three ('m3' for 'm2'): a lower cutoff for them
    close = same_case or difflib.get_close_matches(word, options, n=1, cutoff=0.5 if len(word) <= 3 else 0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_keys(table, path: str, required, optional, error=ParameterError) -> None:
    """``table`` is a dict with every required key and no unknown one (the message suggests the
    near miss of each unknown key)."""
    if not isinstance(table, dict):
        raise error(f"{path} must be a table, got {_short(table)}", path, "a table", table)
    known = set(required) | set(optional)
    unknown = [k for k in table if k not in known]
    if unknown:
        hints = "".join(did_you_mean(k, known) for k in unknown[:1])
        raise error(f"{path}: unknown key {', '.join(repr(k) for k in unknown)}{hints}; known keys: "
                    f"{', '.join(sorted(known)) or '(none)'}", f"{path}.{unknown[0]}", "a known key", unknown[0])
    missing = sorted(set(required) - set(table))
    if missing:
        raise error(f"{path}: missing required key {', '.join(repr(k) for k in missing)}", f"{path}.{missing[0]}",
                    "required", None)


# ---------------------------------------------------------------------------- components

class Component:
    """A component: a frozen set of validated parameters declared once in :attr:`params`.

    Subclasses set ``family`` (the kind of component; the registry ``slidingmode list`` shows),
    ``id`` (its name in scenario files: ``type = "..."`` or ``law = "..."``), ``title``,
    ``source`` (paper or book), ``equations`` and ``reconstruction`` (rebuilt from a description
    rather than a full text), and ``params``. Construct with keywords (or positionally in
    declaration order); per-joint parameters take a list or one number for every joint.
    """

    family: ClassVar[str] = "component"
    id: ClassVar[str] = ""
    title: ClassVar[str] = ""
    source: ClassVar[str] = ""
    equations: ClassVar[str] = ""
    reconstruction: ClassVar[bool] = False
    params: ClassVar[tuple[Param, ...]] = ()
    #: names of values computed from the parameters once, in Python (e.g. a constant denominator),
    #: appended to the packed floats and to the gains the kernel receives; see :meth:`derive`
    derived: ClassVar[tuple[str, ...]] = ()
    Gains: ClassVar[type]

    _registry: ClassVar[dict[str, dict[str, type]]] = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if not isinstance(cls.params, tuple | list) or not all(isinstance(p, Param) for p in cls.params):
            raise TypeError(f"{cls.__name__}.params must be a tuple of slidingmode.Param, got {cls.params!r}")
        for attr in ("state_per_joint", "state_fixed", "diag_per_joint", "diag_fixed"):
            v = getattr(cls, attr, 0)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise TypeError(f"{cls.__name__}.{attr} must be an integer >= 0, got {v!r}")
        names = [p.name for p in cls.params]
        if len(set(names)) != len(names):
            raise TypeError(f"{cls.__name__}: parameter names must be unique, got {names}")
        constraints = {}
        for p in cls.params:
            if not p.name.isidentifier() or p.name.startswith("_") or hasattr(Component, p.name):
                raise TypeError(f"{cls.__name__}: parameter name {p.name!r} is not an identifier or shadows a "
                                "Component attribute")
            if p.kind not in ("float", "bool", "int", "choice", "component"):
                raise TypeError(f"{cls.__name__}.{p.name}: unknown kind {p.kind!r}")
            c = Constraint.parse(p.constraint)
            for ref in c.refs():
                if ref not in names:
                    raise TypeError(f"{cls.__name__}.{p.name}: constraint {p.constraint!r} names no parameter")
            constraints[p.name] = c
            if p.kind == "float" and p.tune is None and cls.family in _FAMILIES_THAT_TUNE:
                raise TypeError(f"{cls.__name__}.{p.name}: a {cls.family} parameter needs a tuning range "
                                f"(tune=(lo, hi) or Tune(...)) or tune=False")
            p.tuning()  # a malformed range fails here
            if p.kind == "component" and p.base is None:
                raise TypeError(f"{cls.__name__}.{p.name}: a component parameter needs base=")
        cls._constraints = constraints
        cls.Gains = collections.namedtuple(f"{cls.__name__}Gains", [p.name for p in cls.params if p.packed]
                                           + list(cls.derived))
        # pickled by reference (numba's cache keys a compiled loop on its argument types)
        cls.Gains.__module__ = cls.__module__
        cls.Gains.__qualname__ = f"{cls.__qualname__}.Gains"
        # the built-ins by id; a user's class (any id it declares) is named "module:Class", so it
        # can never replace a built-in for everyone else in the process
        if cls.id and (cls.__module__ == "slidingmode" or cls.__module__.startswith("slidingmode.")):
            Component._registry.setdefault(cls.family, {})[cls.id] = cls

    # -- construction

    def __init__(self, *args, **kwargs):
        cls = type(self)
        if len(args) > len(cls.params):
            raise TypeError(f"{cls.__name__} takes at most {len(cls.params)} positional arguments, got {len(args)}")
        values = {p.name: a for p, a in zip(cls.params, args, strict=False)}
        for k, v in kwargs.items():
            if k in values:
                raise TypeError(f"{cls.__name__}: {k} given twice")
            if k not in {p.name for p in cls.params}:
                raise TypeError(f"{cls.__name__} has no parameter {k!r}{did_you_mean(k, [p.name for p in cls.params])};"
                                f" its parameters: {', '.join(p.name for p in cls.params) or '(none)'}")
            values[k] = v
        self._set(values, prefix="")

    def _set(self, values: dict, prefix: str, arm: int | None = None) -> None:
        """Check and store ``values``; ``arm``: the arm's joint count where known (a scenario's),
        which every per-joint list must match (else the first list sets it)."""
        cls = type(self)
        out = {}
        n = arm
        per = "one per joint of the arm" if arm is not None else "one per joint, as the other gains"
        for p in cls.params:
            field = f"{prefix}{p.name}"
            if p.name in values:
                v = values[p.name]
            elif p.default is REQUIRED:
                raise ParameterError(f"{field} is required ({p.doc or p.describe_shape()})", field, "required", None)
            else:
                v = p.default
            v = _coerce(p, field, v)
            if p.shape == "joint" and isinstance(v, tuple):
                if n is not None and len(v) != n:
                    raise ParameterError(f"{field} must have {n} entries ({per}), got {len(v)}", field,
                                         f"{n} entries", v)
                n = len(v)
            if p.kind == "component" and v.n_joints is not None:
                if n is not None and v.n_joints != n:
                    raise ParameterError(f"{field} is for {v.n_joints} joints, "
                                         f"{'the arm has' if arm is not None else 'the other gains for'} {n}", field,
                                         f"{n} joints", v.n_joints)
                n = v.n_joints
            out[p.name] = v
        # constraints, now that every value is known: each value's own range first (1 < beta < 2),
        # then how the values compare (alpha > beta), so a message blames the value that is wrong
        for relative in (False, True):
            for p in cls.params:
                c = cls._constraints[p.name]
                if c.bounds:
                    _check_bounds(p, c, f"{prefix}{p.name}", out, relative)
        object.__setattr__(self, "_values", out)
        object.__setattr__(self, "_n", n)
        for k, v in out.items():
            if not isinstance(getattr(type(self), k, None), property):  # a class may expose a value its own way
                object.__setattr__(self, k, v)
        try:
            self.check()
        except ParameterError as exc:
            if prefix and not str(exc).startswith(prefix):
                raise ParameterError(f"{prefix.rstrip('.')}: {exc}", exc.field, exc.constraint, exc.value) from None
            raise
        except Exception as exc:
            if _builtin(type(self)):
                raise
            # a user's check that fails another way: still the user's input, in one line
            cls = type(self)
            where = f"{prefix.rstrip('.')}: " if prefix else ""
            raise ParameterError(f"{where}{cls.__module__}:{cls.__qualname__}.check() raised {type(exc).__name__}: "
                                 f"{exc}", prefix.rstrip(".") or None, "check() passes", None) from exc

    @property
    def n_joints(self) -> int | None:
        """The joint count the parameters fix (``None`` while every per-joint value is one number)."""
        return self._n

    def derive(self, n: int) -> dict:
        """The :attr:`derived` values (floats), computed from the parameters for ``n`` joints."""
        return {}

    def check(self) -> None:
        """Cross-parameter checks a declaration cannot express; raise :class:`ParameterError`."""

    def __setattr__(self, key, value):
        raise AttributeError(f"{type(self).__name__} is frozen; use .replace({key}=...)")

    def replace(self, **changes) -> Component:
        return type(self)(**{**self._values, **changes})

    def resolved(self, n: int) -> Component:
        """This component for ``n`` joints: every per-joint number broadcast to ``n`` entries (a
        list of another length is an error)."""
        if self.n_joints is not None and self.n_joints != n:
            raise ParameterError(f"{type(self).__name__} has {self.n_joints} joints, the arm has {n}",
                                 "n_joints", f"{n} joints", self.n_joints)
        changes = {}
        for p in type(self).params:
            v = self._values[p.name]
            if p.shape == "joint" and p.packed and not isinstance(v, tuple):
                changes[p.name] = (float(v),) * n
            elif p.kind == "component":
                r = v.resolved(n)
                if r is not v:
                    changes[p.name] = r
        if not changes and self.n_joints == n:
            return self
        return self.replace(**changes)

    # -- identity

    def _key(self):
        return (type(self), tuple(self._values.items()))

    def __eq__(self, other):
        return type(other) is type(self) and self._values == other._values

    def __hash__(self):
        return hash(self._key())

    def __repr__(self):
        return f"{type(self).__name__}({', '.join(f'{k}={v!r}' for k, v in self._values.items())})"

    def __reduce__(self):
        return (_rebuild, (type(self), self._values))

    # -- what the kernels get

    def pack(self, n: int | None = None) -> np.ndarray:
        """The packed float parameters, in declaration order (a per-joint parameter as ``n`` floats)."""
        n = self._joints(n)
        out: list[float] = []
        for p in type(self).params:
            if not p.packed:
                continue
            v = self._values[p.name]
            k = p.size(n)
            if isinstance(v, tuple):
                out.extend(v)
            else:
                out.extend([float(v)] * k)
        derived = self.derive(n)
        want = type(self).derived
        if want and (not isinstance(derived, dict) or any(name not in derived for name in want)):
            got = sorted(derived) if isinstance(derived, dict) else type(derived).__name__
            raise ParameterError(f"{kind_name(type(self))}.derive() must return a dict with {', '.join(want)} (its "
                                 f"derived values), got {got}", "derive", "a dict of the derived values", got)
        for name in want:
            v = derived[name]
            try:
                x = float(v) if not isinstance(v, bool | str) and np.ndim(v) == 0 else None
            except (TypeError, ValueError):
                x = None
            if x is None:
                raise ParameterError(f"{kind_name(type(self))}.derive()[{name!r}] must be one number, got "
                                     f"{_short(v)}", "derive", "a number", None)
            out.append(x)
        return np.array(out, dtype=np.float64)

    def layout(self, n: int | None = None) -> list[tuple[str, int, int]]:
        """``(name, offset, length)`` of each packed parameter in :meth:`pack` (length 0: a scalar)."""
        n = self._joints(n)
        out, o = [], 0
        for p in type(self).params:
            if p.packed:
                k = p.size(n)
                out.append((p.name, o, 0 if p.shape == "scalar" else k))
                o += k
        for name in type(self).derived:
            out.append((name, o, 0))
            o += 1
        return out

    def gains(self, n: int | None = None):
        """The named tuple a kernel receives as ``g`` (arrays for vector parameters, floats for
        scalars), for calling a kernel from Python."""
        p = self.pack(n)
        return type(self).Gains(*(p[o] if k == 0 else p[o:o + k] for _, o, k in self.layout(n)))

    def _joints(self, n: int | None) -> int:
        n = self.n_joints if n is None else n
        if n is None:
            raise ParameterError(f"{type(self).__name__}: the joint count is not fixed by the parameters; "
                                 "pass n or use .resolved(n)", "n_joints", "known", None)
        return n

    def structure(self) -> tuple:
        """What selects compiled code (choices and sub-components' structure): part of a loop's
        cache key. Values (floats) are not: runs that differ only in them share a loop."""
        out = []
        for p in type(self).params:
            v = self._values[p.name]
            if p.kind == "choice":
                out.append((p.name, v))
            elif p.kind == "component":
                out.append((p.name, kind_name(type(v)), v.structure()))
        return tuple(out)

    # -- scenario files

    def table(self) -> dict:
        """The parameters as a TOML table (a sub-component as a table with its ``type``)."""
        out = {}
        for p in type(self).params:
            v = self._values[p.name]
            if p.kind == "component":
                out[p.name] = {"type": kind_name(type(v)), **v.table()}
            elif isinstance(v, tuple):
                out[p.name] = list(v)
            else:
                out[p.name] = v
        return out

    @classmethod
    def keys(cls) -> tuple[set[str], set[str]]:
        """The TOML keys: (required, optional)."""
        req = {p.name for p in cls.params if p.default is REQUIRED}
        return req, {p.name for p in cls.params} - req

    @classmethod
    def from_table(cls, t: dict, path: str, n: int | None = None, error=ParameterError, extra=(),
                   search=()) -> Component:
        """The inverse of :meth:`table`, every key and value checked; errors name ``path.key``.
        ``extra``: keys of ``t`` that belong to the caller (ignored here); ``search``: folders where
        ``"module:Class"`` names of sub-components are imported from."""
        req, opt = cls.keys()
        check_keys({k: v for k, v in t.items() if k not in extra}, path, req, opt, error)
        values = {}
        for p in cls.params:
            if p.name not in t:
                continue
            v = t[p.name]
            if p.kind == "component":
                v = component_from_table(p.base, v, f"{path}.{p.name}", n, error, search)
            values[p.name] = v
        obj = cls.__new__(cls)
        try:
            obj._set(values, prefix=f"{path}.", arm=n)
            return obj.resolved(n) if n is not None else obj
        except ParameterError as exc:
            if isinstance(exc, error):
                raise
            raise error(str(exc), exc.field, exc.constraint, exc.value) from None

    # -- tuning

    @classmethod
    def space(cls, prefix: str = "") -> dict[str, tuple[Param, Tune]]:
        """The tunable parameters (dotted names for sub-components' are built by the caller)."""
        return {f"{prefix}{p.name}": (p, p.tuning()) for p in cls.params if p.tuning() is not None}

    def tuning_space(self, prefix: str = "") -> dict[str, tuple[Param, Tune]]:
        """The Optuna search space of this component and its sub-components: dotted name ->
        (declaration, range)."""
        out = type(self).space(prefix)
        for p in type(self).params:
            if p.kind == "component":
                out.update(self._values[p.name].tuning_space(f"{prefix}{p.name}."))
        return out

    # -- documentation

    @classmethod
    def describe_params(cls) -> list[dict]:
        """One row per parameter: name, symbol, shape, constraint, default, tuning range, equation."""
        rows = []
        for p in cls.params:
            t = p.tuning()
            rows.append({
                "name": p.name, "symbol": p.symbol, "shape": p.describe_shape(),
                "constraint": Constraint.parse(p.constraint).describe(p.name) if p.constraint else "",
                "default": "required" if p.default is REQUIRED else _plain(p.default),
                "tune": "" if t is None else f"[{t.lo:g}, {t.hi:g}]" + (" log" if t.log else "")
                        + (f" above {t.above}" if t.above else ""),
                "equation": p.equation, "doc": p.doc,
            })
        return rows


def _plain(v):
    if isinstance(v, Component):
        return kind_name(type(v))
    return list(v) if isinstance(v, tuple) else v


def _rebuild(cls, values):
    obj = cls.__new__(cls)
    obj._set(dict(values), prefix="")
    return obj


def _coerce(p: Param, field: str, v):
    if p.kind == "float" or p.kind == "int":
        if p.shape == "scalar":
            f = as_float(field, v)
            if p.kind == "int":
                if f != int(f):
                    raise ParameterError(f"{field} must be an integer, got {v!r}", field, "an integer", v)
            return f
        length = None if p.shape == "joint" else int(p.shape)
        return as_floats(field, v, length, allow_scalar=p.shape == "joint")
    if p.kind == "bool":
        if not isinstance(v, bool | np.bool_):
            raise ParameterError(f"{field} must be true or false, got {v!r}", field, "true or false", v)
        return bool(v)
    if p.kind == "choice":
        if v not in p.choices:
            raise ParameterError(f"{field} must be one of {', '.join(map(repr, p.choices))}, got {v!r}"
                                 f"{did_you_mean(v, p.choices)}", field, f"one of {p.choices}", v)
        return v
    # component
    if not isinstance(v, p.base):
        raise ParameterError(f"{field} must be a {p.base.__name__} (e.g. {', '.join(sorted(registry(p.base.family)))}),"
                             f" got {_short(v)}", field, p.base.__name__, v)
    return v


def _check_bounds(p: Param, c: Constraint, field: str, values: dict, relative: bool) -> None:
    """The bounds of ``c`` on ``p``'s value: those against numbers, or (``relative``) those
    against other parameters."""
    v = values[p.name]
    items = v if isinstance(v, tuple) else (v,)
    for op, rhs in c.bounds:
        if isinstance(rhs, str) != relative:
            continue
        fn = _OPS[op][0]
        for i, x in enumerate(items):
            where = f"{field}[{i}]" if isinstance(v, tuple) else field
            if isinstance(rhs, str):
                other = values[rhs]
                o = other[min(i, len(other) - 1)] if isinstance(other, tuple) else other
                ref = f"{rhs}[{i}]" if isinstance(other, tuple) else rhs
                what = f"be {op} {ref} = {o!r}"
            else:
                o = rhs
                what = f"satisfy {c.describe(p.name)}" if len(c.bounds) > 1 else f"be {op} {rhs:g}"
            if not fn(x, o):
                raise ParameterError(f"{where} must {what}, got {x!r}", where, c.text, x)


# ---------------------------------------------------------------------------- registries

def registry(family: str) -> dict[str, type]:
    """The built-in components of ``family`` by id."""
    return dict(Component._registry.get(family, {}))


def kind_name(cls: type) -> str:
    """The name a scenario file uses for ``cls``: its id if it is registered as the package's,
    else ``"module:Class"``."""
    if cls.id and Component._registry.get(cls.family, {}).get(cls.id) is cls and cls.__module__.startswith(
            "slidingmode."):
        return cls.id
    return f"{cls.__module__}:{cls.__qualname__}"


#: folders a user's module was imported from by :func:`resolve_kind` (a scenario's folder, put
#: on ``sys.path`` only for the import): worker processes put them on theirs (see
#: :func:`import_paths`), so they can import the module when a job names one of its classes
_USER_FOLDERS: list[str] = []


def _builtin(cls: type) -> bool:
    return cls.__module__ == "slidingmode" or cls.__module__.startswith("slidingmode.")


def _remember_folder(mod, added: list[str]) -> None:
    file = getattr(mod, "__file__", None)
    if not file:
        return
    here = Path(file).resolve()
    for d in added:
        if here.is_relative_to(Path(d).resolve()) and d not in _USER_FOLDERS:
            _USER_FOLDERS.append(d)


def import_paths() -> list[str]:
    """What a worker process needs on ``sys.path`` to import every component this process can:
    the folders of the users' modules named in scenarios, then this process's ``sys.path``."""
    return list(dict.fromkeys([*_USER_FOLDERS, *sys.path]))


def resolve_kind(family: str, name: str, path: str, base: type | None = None, error=ParameterError,
                 search: tuple[Path, ...] = ()) -> type:
    """The component class a scenario names: a built-in id of ``family`` or ``"module:Class"``,
    importable from ``search`` (the scenario's folder) or ``sys.path``."""
    if not isinstance(name, str) or not name:
        raise error(f"{path} must be a name, got {_short(name)}", path, "a name", name)
    if ":" not in name:
        reg = registry(family)
        if name not in reg:
            raise error(f"{path} must be one of {', '.join(sorted(reg))} or 'module:Class', got {name!r}"
                        f"{did_you_mean(name, reg)}", path, "a known name", name)
        return reg[name]
    module, _, qual = name.partition(":")
    _check_one_module_of_the_name(module, search, path, name, error)
    added = [str(d) for d in search if str(d) not in sys.path]
    sys.path[:0] = added
    try:
        mod = importlib.import_module(module)
        _remember_folder(mod, added)
    except ImportError as exc:
        missing = getattr(exc, "name", None)
        if isinstance(exc, ModuleNotFoundError) and missing and (module + ".").startswith(missing + "."):
            raise error(f"{path}: cannot import module {module!r} ({exc}); it must be importable from the "
                        "scenario's folder or sys.path", path, "an importable module", name) from None
        # the module was found: an import inside it failed
        raise error(f"{path}: importing {module!r} failed{_where(exc)}: {type(exc).__name__}: {exc}", path,
                    "importable", name) from None
    except Exception as exc:  # an error inside the user's module
        raise error(f"{path}: importing {module!r} failed{_where(exc)}: {type(exc).__name__}: {exc}", path,
                    "importable", name) from None
    except SystemExit as exc:  # the module calls sys.exit() when imported (a script, not a module)
        raise error(f"{path}: importing {module!r} called sys.exit({exc.code!r}); a module of components must "
                    "not run a script when imported (guard it with if __name__ == '__main__':)", path, "importable",
                    name) from None
    finally:
        for d in added:
            if d in sys.path:
                sys.path.remove(d)
    obj = mod
    for part in qual.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            names = [k for k in dir(mod) if not k.startswith("_")]
            raise error(f"{path}: module {module!r} has no {qual!r}{did_you_mean(qual, names)}", path, "a class", name)
    want = base or Component
    if not (isinstance(obj, type) and issubclass(obj, want)):
        raise error(f"{path}: {name!r} is not a {want.__name__} subclass", path, want.__name__, name)
    return obj


def _where(exc: BaseException) -> str:
    """`` at FILE, line N``: the line of the imported module that raised ``exc`` (the outermost
    frame below the import machinery: the module's own statement, even where the error comes from
    deeper down), or ``""``."""
    machinery = (__file__, importlib.__file__)
    frames = [f for f in traceback.extract_tb(exc.__traceback__)
              if not f.filename.startswith("<") and f.filename not in machinery]
    return f" at {Path(frames[0].filename).name}, line {frames[0].lineno}" if frames else ""


def _check_one_module_of_the_name(module: str, search, path: str, name: str, error) -> None:
    """Refuse a module the scenario's folder has that another file of the same name and other
    contents, already imported in this process, would silently stand in for (v1/lawx.py and
    v2/lawx.py compared in one run or one notebook: Python imports a name once). A copy with the
    same contents is the same module."""
    top = module.split(".")[0]
    loaded = sys.modules.get(top)
    have = getattr(loaded, "__file__", None)
    if not have:
        return
    for d in search:
        for candidate in (Path(d) / f"{top}.py", Path(d) / top / "__init__.py"):
            if candidate.is_file() and os.path.realpath(candidate) != os.path.realpath(have) \
                    and not _same_bytes(candidate, have):
                raise error(f"{path}: module {top!r} is already imported from {have}; the scenario's folder has "
                            f"another, {candidate}, which Python would not import (it imports a name once per "
                            "process): rename one of them", path, "one module of the name", name)


def _same_bytes(a, b) -> bool:
    try:
        return Path(a).read_bytes() == Path(b).read_bytes()
    except OSError:
        return False


def component_from_table(base: type, t, path: str, n: int | None, error=ParameterError, search=()):
    """A sub-component from ``{type = "...", ...}``."""
    if not isinstance(t, dict) or "type" not in t:
        raise error(f"{path} must be a table with a 'type' ({', '.join(sorted(registry(base.family)))}), got "
                    f"{_short(t)}", f"{path}.type", "a table with a type", t)
    cls = resolve_kind(base.family, t["type"], f"{path}.type", base, error, search)
    return cls.from_table({k: v for k, v in t.items() if k != "type"}, path, n, error, (), search)


__all__ = ["REQUIRED", "Component", "Constraint", "Param", "Tune", "as_float", "as_floats", "check_keys",
           "component_from_table", "did_you_mean", "kind_name", "registry", "resolve_kind"]
