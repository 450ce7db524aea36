"""Compose a simulation's components into one compiled loop, cached on disk.

:class:`Loop` says what a compiled loop holds: the kernels of the models, friction, disturbance
and reference, the control laws (each a *slot*: a whole law, or a surface, a switching function
and a reaching law) and the observers it can run, the sizes and the structure compiled in as
constants (layouts, control mode, integration method). :func:`loop_source` writes the loop's
module: the template :mod:`slidingmode.simulation.loop` with its ``slots`` block replaced by
these components; :func:`compiled_loop` imports it from the cache folder, where numba caches its
machine code.

The cache key is a hash of the generated source (which names every kernel, the offsets of every
gain and every structural constant), of the source files of the modules whose code the loop
compiles (found from the kernels it imports, through the globals they use: the package's own and
a user's module alike), and of the numba and llvmlite versions and numba's optimization level.
Editing any of those files gives another key and a recompile; editing anything else (the CLI, a
docstring in the report) keeps the cache hit. Values (gains, masses, amplitudes, initial states)
are run-time arguments, so runs that differ only in them share one loop.

The cache folder (``$SLIDINGMODE_CACHE_DIR``, else ``$XDG_CACHE_HOME/slidingmode`` or
``~/.cache/slidingmode``) holds code that this process imports and runs: it is created private
(mode 0700), and a folder that another user owns or can write to is refused.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import inspect
import os
import re
import sys
import tempfile
import threading
import types as pytypes
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import llvmlite
import numba
from numba.core.dispatcher import Dispatcher

from slidingmode.errors import OutputError, ParameterError
from slidingmode.io import cache_root, private_folder
from slidingmode.kernels import KERNELS
from slidingmode.params import Component, _builtin
from slidingmode.simulation import _optimize

_LOCK = threading.Lock()
_LOADED: dict[str, object] = {}
TEMPLATE = Path(__file__).with_name("loop.py")
_BEGIN = "# --- slots: "
_END = "# --- end of slots ---"


# ---------------------------------------------------------------------------- what a loop holds

@dataclass(frozen=True)
class Slot:
    """One law or observer a loop can run: its component (any instance with this structure gives
    the same code) and its structural key."""

    component: object
    key: tuple

    @classmethod
    def of(cls, component, n: int) -> Slot:
        c = component.resolved(n) if isinstance(component, Component) else component
        return cls(c, (type(c), c.structure(), n))


@dataclass(frozen=True)
class Loop:
    """Which compiled loop runs a simulation.

    ``nominal``, ``true``: the models (the controller's and the true plant's, before its events);
    ``friction``; ``layouts``: the reference's and the disturbance's integer layouts;
    ``reference``, ``disturbance``: their kernels; ``laws``, ``observers``: the slots (the first
    observer slot is always "none"); ``sampled``: control sampled at instants (else at every RK
    stage); ``rk4`` (else forward Euler); ``n`` joints.

    A run's own loop holds its law and observer (:meth:`of`). :meth:`union` merges the loops of
    runs that differ only in the law and the observer into one that holds all of them: such runs
    (every controller of a scenario on its plant) share one compilation, and each gives the
    bit-identical result of its own loop.
    """

    n: int
    nominal: object
    true: object
    friction: object
    reference: object
    disturbance: object
    layouts: tuple
    laws: tuple[Slot, ...]
    observers: tuple[Slot, ...]
    sampled: bool
    rk4: bool

    @classmethod
    def of(cls, plant, nominal, controller, reference, observer, sampled: bool = False, rk4: bool = True) -> Loop:
        from slidingmode.observers import NoObserver

        n = plant.n_joints
        obs = [Slot.of(NoObserver(), n)]
        if observer is not None and not isinstance(observer, NoObserver):
            obs.append(Slot.of(observer, n))
        layouts = (("disturbance", tuple(plant.disturbance.layout())), ("reference", tuple(reference.layout())))
        return cls(n, nominal, plant.model, plant.friction.resolved(n), type(reference).kernel,
                   type(plant.disturbance).kernel, layouts, (Slot.of(controller, n),), tuple(obs), bool(sampled),
                   bool(rk4))

    def frame(self) -> tuple:
        """Everything but the laws and observers: loops with equal frames can be merged."""
        return (self.n, _model_key(self.nominal), _model_key(self.true), _key(self.friction), self.reference,
                self.disturbance, self.layouts, self.sampled, self.rk4)

    @classmethod
    def union(cls, loops) -> Loop:
        """One loop with every law and observer of ``loops``, which must agree on everything else
        (the slot order is canonical, so the result does not depend on the order of ``loops``)."""
        loops = list(loops)
        if not loops or not all(isinstance(lp, Loop) for lp in loops):
            raise ParameterError(f"Loop.union needs at least one Loop, got {loops!r}")
        first = loops[0]
        for other in loops[1:]:
            if other.frame() != first.frame():
                raise ParameterError("only loops that differ in the control law and the observer can be merged: "
                                     + (first.mismatch(other) or "other components"))
        laws = {s.key: s for lp in loops for s in lp.laws}
        obs = {s.key: s for lp in loops for s in lp.observers}
        none = first.observers[0]
        obs.pop(none.key)
        return cls(first.n, first.nominal, first.true, first.friction, first.reference, first.disturbance,
                   first.layouts, tuple(laws[k] for k in sorted(laws, key=_sort_key)),
                   (none, *(obs[k] for k in sorted(obs, key=_sort_key))), first.sampled, first.rk4)

    def law_index(self, controller) -> int:
        key = Slot.of(controller, self.n).key
        for i, s in enumerate(self.laws):
            if s.key == key:
                return i
        raise ParameterError(f"this loop has no slot for the law {type(controller).__name__} with this structure")

    def observer_index(self, observer) -> int:
        from slidingmode.observers import NoObserver

        if observer is None or isinstance(observer, NoObserver):
            return 0
        key = Slot.of(observer, self.n).key
        for i, s in enumerate(self.observers):
            if s.key == key:
                return i
        raise ParameterError(f"this loop has no slot for the observer {type(observer).__name__}")

    def mismatch(self, own: Loop) -> str:
        """What keeps this loop from running a simulation whose own loop is ``own`` ("" if nothing)."""
        why = []
        if own.sampled != self.sampled:
            mode = {True: "sampled", False: "continuous"}
            why.append(f"the run's control is {mode[own.sampled]}, the loop's {mode[self.sampled]}")
        if own.rk4 != self.rk4:
            why.append("another integration method")
        if own.layouts != self.layouts:
            why.append(f"component layouts differ: the run's {own.layouts}, the loop's {self.layouts}")
        if own.frame()[:6] != self.frame()[:6]:
            why.append("other models, friction, reference or disturbance kernels, or another joint count")
        keys = {s.key for s in self.laws}
        if not all(s.key in keys for s in own.laws):
            why.append("no slot for the run's law")
        okeys = {s.key for s in self.observers}
        if not all(s.key in okeys for s in own.observers):
            why.append("no slot for the run's observer")
        return "; ".join(why)

    def covers(self, own: Loop) -> bool:
        return not self.mismatch(own)

    @property
    def sizes(self) -> tuple[int, int, int, int]:
        """``(nz, nc, nd, np_ctrl)``: observer states, controller states, diagnostics, packed law floats."""
        n = self.n
        nz = max(s.component.n_state(n) for s in self.observers)
        nc = max(s.component.n_state(n) for s in self.laws)
        nd = max(s.component.n_diag(n) for s in self.laws)
        npc = max(len(s.component.pack(n)) for s in self.laws)
        return nz, nc, nd, npc


def _model_key(model):
    return (type(model), model.structure()) if isinstance(model, Component) else (type(model), _chain_key(model))


def _chain_key(model):
    key = getattr(model, "structure", None)
    return key() if callable(key) else (getattr(model, "n_joints", None), getattr(model, "forward_algorithm", None))


def _key(c):
    return (type(c), c.structure()) if isinstance(c, Component) else type(c)


def _sort_key(key) -> str:
    cls, structure, n = key
    return f"{cls.__module__}.{cls.__qualname__}:{structure!r}"


# ---------------------------------------------------------------------------- source generation

def kernel_name(kernel) -> tuple[str, str]:
    """A kernel's ``(module, qualname)``: what names it in a loop's source."""
    func = getattr(kernel, "py_func", kernel)
    return func.__module__, func.__qualname__


class _Writer:
    """Collects the imports and the functions of the slots block."""

    def __init__(self, n: int):
        self.n = n
        self.imports: dict[tuple[str, str], str] = {}
        self.funcs: list[str] = []

    def alias(self, fn, owner=None) -> str:
        """The name under which the loop imports kernel ``fn`` (of component ``owner``, named in
        the messages)."""
        who = f"{_label(owner)}: its kernel" if owner is not None else "a kernel"
        if fn is None:
            raise ParameterError(f"{who} is not set (set the class's kernel attribute to a function decorated "
                                 "with @slidingmode.kernel)", "kernel", "a kernel", None)
        fn = getattr(fn, "__func__", fn)  # a kernel stored on a class and read through an instance
        if not inspect.isfunction(fn) and not isinstance(fn, Dispatcher):
            raise ParameterError(f"{who} must be a function decorated with @slidingmode.kernel, got "
                                 f"{type(fn).__name__}", "kernel", "a kernel", type(fn).__name__)
        key = kernel_name(fn)
        if key[1] != key[1].split(".")[-1] or "<" in key[1]:
            raise ParameterError(f"{who} {key[0]}.{key[1]} must be a module-level function (the loop imports it)",
                                 "kernel", "a module-level function", key[1])
        if inspect.isfunction(fn) and fn not in KERNELS:  # numba would only say "Untyped global name"
            raise ParameterError(f"{who} {key[1]} is a plain function: decorate it with @slidingmode.kernel "
                                 "(from slidingmode import kernel)", "kernel", "decorated with @kernel", key[1])
        return self._import_name(key)

    def call(self, fn, owner, args: list[str], indent: int = 4) -> str:
        """The loop's call of ``owner``'s kernel ``fn`` with ``args`` (what the contract passes:
        a kernel that takes another number of arguments is refused here, before compiling)."""
        name = self.alias(fn, owner)
        py = getattr(getattr(fn, "__func__", fn), "py_func", getattr(fn, "__func__", fn))
        try:
            params = list(inspect.signature(py).parameters.values())
        except (TypeError, ValueError):
            params = None
        if params is not None and not any(p.kind is p.VAR_POSITIONAL for p in params):
            required = [p for p in params if p.default is p.empty and p.kind is not p.VAR_KEYWORD]
            if not len(required) <= len(args) <= len(params):
                raise ParameterError(
                    f"{_label(owner)}: its kernel {py.__name__}({', '.join(p.name for p in params)}) takes "
                    f"{len(params)} argument{'s' if len(params) != 1 else ''}; the loop calls it with {len(args)}: "
                    f"({', '.join(_contract_names(args))})", "kernel", f"{len(args)} arguments", len(params))
        return _call(name, args, indent)

    def alias_class(self, cls: type) -> str:
        """The name under which the loop imports the module-level class ``cls``."""
        return self._import_name((cls.__module__, cls.__qualname__))

    def _import_name(self, key: tuple[str, str]) -> str:
        """The loop's name for ``(module, name)``: the name itself, unless another import took it."""
        if key not in self.imports:
            base = key[1]
            self.imports[key] = base if base not in self.imports.values() else f"{base}_{len(self.imports)}"
        return self.imports[key]


def _label(component) -> str:
    """``module:Class`` of a component (what a scenario file writes for a user's class)."""
    cls = component if isinstance(component, type) else type(component)
    return f"{cls.__module__}:{cls.__qualname__}"


def _contract_names(args: list[str]) -> list[str]:
    """The names of the contract's arguments, from the expressions the loop passes."""
    names = []
    for a in args:
        head = a.split("(")[0].split("[")[0].split(".")[-1]
        names.append({"State": "state", "LawOutput": "out", "SurfaceOutput": "out", "ReachingOutput": "out",
                      "Sliding": "sliding", "g": "g"}.get(head, head))
        if head == "segment":  # a view of the observer's state (z), its derivative (dz), or a law's state
            var = a.split("(", 1)[1].split(",")[0].strip()
            names[-1] = var if var in ("z", "dz") else "state"
    return names


def _segment(var: str, offset: int, size: int) -> str:
    return f"segment({var}, {offset}, {size})"


def _call(name: str, args: list[str], indent: int = 4) -> str:
    """``name(args)`` on one line if it fits, else one argument per line (the module lints)."""
    pad = " " * indent
    one = f"{pad}{name}({', '.join(args)})"
    if len(one) <= 120:
        return one
    inner = " " * (indent + 4)
    return f"{pad}{name}(\n" + ",\n".join(inner + a for a in args) + ",\n" + pad + ")"


def _law_function(w: _Writer, k: int, law) -> str:
    """``law_k(t, x, g, xc, dxc, out)``: ``g`` is the tuple of the parts' gains."""
    n = w.n
    parts = law.parts()
    label = f"{type(law).__name__}: " + ", ".join(f"{role} {type(c).__name__}" for role, c in parts)
    head = f"@kernel\ndef law_{k}(t, x, g, xc, dxc, out):\n"
    if len(parts) == 1:
        ns, nd = law.n_state(n), law.n_diag(n)
        return (head + f'    """{label}."""\n'
                + w.call(law.kernels()["kernel"], law,
                         ["t", "x", "g[0]", f"State({_segment('xc', 0, ns)}, {_segment('dxc', 0, ns)})",
                          f"LawOutput(out.u, out.s, {_segment('out.diag', 0, nd)})"]) + "\n")
    # the parts' intermediates (phi, sw, R and G_s) on the stack of the law: after inlining LLVM
    # keeps them in registers, where buffers it cannot prove distinct from the signals would be
    # stored and loaded again at every use (and the law takes none of the stage's buffers)
    lines = [head + f'    """{label}; u = (qdd_d - R) - phi."""',
             "    phi, sw, r = stack_zeros(N, 1), stack_zeros(N, 1), stack_zeros(N, 1)  # on the stack"]
    xo, do = 0, 0
    # G_s only for a reaching law that reads it: otherwise the surface gets an empty array and
    # the loop compiles none of its arithmetic (a pow per joint and stage on the NFTSM surface)
    reads_gs = any(getattr(c, "reads_gs", False) for role, c in parts if role == "reaching")
    lines.append(f"    gs = stack_zeros({'N' if reads_gs else 0}, 1)")
    for j, (role, c) in enumerate(parts):
        kern = c.kernels()["kernel"]
        if role == "switching":
            lines.append(w.call(kern, c, ["out.s", f"g[{j}]", "sw"]))
            continue
        ns, nd = c.n_state(n), c.n_diag(n)
        st = f"State({_segment('xc', xo, ns)}, {_segment('dxc', xo, ns)})"
        dg = _segment("out.diag", do, nd)
        xo, do = xo + ns, do + nd
        if role == "surface":
            lines.append(w.call(kern, c, ["t", "x", f"g[{j}]", st, f"SurfaceOutput(out.s, gs, phi, {dg})"]))
        else:
            lines.append(w.call(kern, c, ["t", "x", f"g[{j}]", "Sliding(out.s, gs, sw)", st,
                                          f"ReachingOutput(r, {dg})"]))
    lines += ["    for i in range(N):", "        out.u[i] = (x.qddr[i] - r[i]) - phi[i]"]
    return "\n".join(lines) + "\n"


def _dispatch(name: str, args: str, calls: list[str], index: str) -> str:
    """``name(index, args)``: the call of slot ``index`` (each call is written at 8 spaces)."""
    lines = ["@kernel", f"def {name}({index}, {args}):"]
    real = [(i, c) for i, c in enumerate(calls) if c]
    if not real:
        lines.append("    pass")
    elif len(calls) == 1:
        lines.append("\n".join(ln[4:] for ln in calls[0].split("\n")))
    else:
        for j, (i, call) in enumerate(real):
            lines.append(f"    {'if' if j == 0 else 'elif'} {index} == {i}:")
            lines.append(call)
    return "\n".join(lines) + "\n"


def slots_source(loop: Loop) -> str:
    """The ``slots`` block of the template, for ``loop``."""
    n = loop.n
    w = _Writer(n)
    nz, nc, nd, _ = loop.sizes
    nominal_k = w.alias(type(loop.nominal).dynamics if isinstance(loop.nominal, Component) else
                        type(loop.nominal).kernel)
    true_k = w.alias(type(loop.true).forward if isinstance(loop.true, Component) else loop.true.forward_kernel)
    friction_k = w.alias(loop.friction.kernels()["kernel"])
    reference_k = w.alias(loop.reference)
    disturbance_k = w.alias(loop.disturbance)
    gains_src: list[str] = []
    classes: dict[type, str] = {}

    def params_function(name: str, model) -> str:
        """``name(p)``: a model's packed row as its kernel receives it (its gains, or the row)."""
        if not isinstance(model, Component):
            return f'@kernel\ndef {name}(p):\n    """The packed parameters, as the kernel reads them."""\n    return p\n'
        mcls = type(model)
        gcls = mcls.Gains
        if gcls not in classes:  # one class per model class: the nominal and the true arm share their kernel's code
            classes[gcls] = gname = gcls.__name__ if gcls.__name__ not in classes.values() else f"{gcls.__name__}_2"
            if mcls.__qualname__.isidentifier():
                # the model's own class, not a copy: every loop of a process passes the same type
                # to the model's kernels, which numba then compiles once per process, not per loop
                gains_src.append(f"{gname} = {w.alias_class(mcls)}.Gains")
            else:  # a class the loop cannot import (defined in a function): a copy with its fields
                gains_src.append(f'{gname} = collections.namedtuple("{gname}", {list(gcls._fields)!r})')
        fields = ", ".join(f"p[{o}]" if k == 0 else _segment("p", o, k) for _, o, k in model.layout())
        return (f'@kernel\ndef {name}(p):\n    """The packed parameters as the kernel receives them."""\n'
                f"    return {classes[gcls]}({fields})\n")

    funcs = [params_function("nominal_params", loop.nominal), params_function("true_params", loop.true)]
    law_calls = []
    for k, slot in enumerate(loop.laws):
        funcs.append(_law_function(w, k, slot.component))
        law_calls.append(f"        law_{k}(t, x, g[{k}], xc, dxc, out)")
    funcs.append(_dispatch("control_law", "t, x, g, xc, dxc, out", law_calls, "law"))
    out_calls, der_calls = [], []
    for k, slot in enumerate(loop.observers):
        o = slot.component
        kern = o.kernels()
        if not kern:
            out_calls.append("")
            der_calls.append("")
            continue
        m = o.n_state(n)
        out_calls.append(w.call(kern.get("output"), o, ["t", "q", "qd", f"g[{k}]", _segment("z", 0, m), "est"], 8))
        der_calls.append(w.call(kern.get("deriv"), o, ["t", "x", f"g[{k}]", _segment("z", 0, m),
                                                       _segment("dz", 0, m)], 8))
    funcs.append(_dispatch("observer_output", "t, q, qd, g, z, est", out_calls, "obs"))
    funcs.append(_dispatch("observer_deriv", "t, x, g, z, dz", der_calls, "obs"))
    law_torque = tuple(s.component.output == "torque" for s in loop.laws)
    obs_accel = tuple(getattr(s.component, "estimate", "torque") == "acceleration" for s in loop.observers)
    layouts = dict(loop.layouts)
    by_module: dict[str, list[str]] = {}
    for (mod, name), alias in w.imports.items():
        by_module.setdefault(mod, []).append(name if alias == name else f"{name} as {alias}")
    imports = [f"from {mod} import {', '.join(sorted(names))}  # noqa: E402" for mod, names in sorted(by_module.items())]
    roles = {"nominal_dynamics": nominal_k, "true_forward": true_k, "friction": friction_k, "reference": reference_k,
             "disturbance": disturbance_k}
    lines = [
        "# isort: split",
        "from slidingmode.control.base import ReachingOutput, Sliding, State, SurfaceOutput  # noqa: E402",
        *imports,
        "",
        *(f"{role} = {alias}" for role, alias in roles.items()),
        "",
        f"N = {n}  # joints",
        f"NZ = {max(nz, 1)}  # observer states (the largest of the loop's observers; at least 1)",
        f"NC = {max(nc, 1)}  # controller states (the largest of the loop's laws; at least 1)",
        f"SAMPLED = {bool(loop.sampled)}  # sampled-data control (zero-order hold) instead of control at every RK stage",
        f"RK4 = {bool(loop.rk4)}  # classical RK4, else forward Euler",
        f"LAYOUT_REFERENCE = {tuple(layouts['reference'])!r}  # see slidingmode.reference.exp_sine_reference",
        f"LAYOUT_DISTURBANCE = {tuple(layouts['disturbance'])!r}  # see slidingmode.plants.disturbance.sinusoid_sum",
        f"LAW_TORQUE = {law_torque!r}  # per law: it writes the torque itself",
        f"OBS_ACCEL = {obs_accel!r}  # per observer: its estimate is an acceleration (the loop applies M0)",
        f"RUNTIME = {needs_runtime(loop)}  # numba's runtime: code from outside the package, which may allocate",
        "",
        *gains_src,
    ]
    return "\n".join(lines) + "\n\n\n" + "\n\n".join(funcs)


@cache
def _template() -> tuple[str, str]:
    text = TEMPLATE.read_text()
    start = text.index(_BEGIN)
    start = text.index("\n", start) + 1
    end = text.index(_END)
    return text[:start], text[end:]


def loop_source(loop: Loop) -> tuple[str, str]:
    """``(key, source)`` of the module of ``loop``: the template with its slots block replaced."""
    head, tail = _template()
    body = slots_source(loop)
    source = head + body + "\n\n" + tail
    deps = dependency_digest(source, tuple(_imported_objects(loop)))
    spec = repr((source, deps, numba.__version__, llvmlite.__version__, str(numba.config.OPT), _optimize.pipeline()))
    key = hashlib.sha256(spec.encode()).hexdigest()[:24]
    header = f"# Generated by slidingmode.simulation.compose from loop.py -- do not edit.\n# key: {key}\n"
    return key, header + source


def _imported_objects(loop: Loop) -> list:
    objs = [loop.reference, loop.disturbance]
    for m in (loop.nominal, loop.true):
        objs.append(type(m).dynamics if isinstance(m, Component) else getattr(type(m), "kernel", None))
        objs.append(type(m).forward if isinstance(m, Component) else getattr(m, "forward_kernel", None))
    objs.extend(loop.friction.kernels().values())
    for s in (*loop.laws, *loop.observers):
        c = s.component
        objs.extend(c.kernels().values())
        for _, part in getattr(c, "parts", lambda: [])():
            objs.extend(part.kernels().values())
    from slidingmode.control import base as control_base
    from slidingmode.linalg import matvec
    from slidingmode.observers import base as observer_base
    from slidingmode.plants.joints import joint_trig
    from slidingmode.simulation import _borrow

    objs += [matvec, joint_trig, control_base, observer_base, _borrow]  # what the template's own code uses
    return [o for o in objs if o is not None]


_SKIP = ("numba", "numpy", "llvmlite", "math", "builtins", "collections", "scipy")


def _wanted(module_name: str) -> bool:
    return module_name.split(".")[0] not in _SKIP and module_name in sys.modules and getattr(
        sys.modules[module_name], "__file__", None) is not None


def _reached(roots) -> tuple[set[str], list]:
    """The modules and the functions whose code the loop compiles: ``roots`` and every function,
    dispatcher, intrinsic or module their code refers to, recursively (numba's, NumPy's and the
    standard library's modules left out: their versions cover them)."""
    modules: set[str] = set()
    functions: list = []
    seen: set[int] = set()
    stack = list(roots)
    while stack:
        obj = stack.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        if isinstance(obj, Dispatcher):
            stack.append(obj.py_func)
            continue
        if isinstance(obj, pytypes.ModuleType):
            if _wanted(obj.__name__):
                modules.add(obj.__name__)
            continue
        defn = getattr(obj, "_defn", None)  # a numba intrinsic
        if defn is not None and inspect.isfunction(defn):
            stack.append(defn)
            continue
        if isinstance(obj, type):
            if _wanted(obj.__module__):
                modules.add(obj.__module__)
            continue
        if not inspect.isfunction(obj):
            continue
        functions.append(obj)
        if _wanted(obj.__module__):
            modules.add(obj.__module__)
        g = obj.__globals__
        for name in _code_names(obj.__code__):
            v = g.get(name)
            if v is None:
                continue
            if inspect.isfunction(v) or isinstance(v, Dispatcher | pytypes.ModuleType | type) or hasattr(v, "_defn"):
                stack.append(v)
                if isinstance(v, pytypes.ModuleType):  # module.attr references: follow the attributes used
                    for attr in _code_names(obj.__code__):
                        a = getattr(v, attr, None)
                        if a is not None and (inspect.isfunction(a) or isinstance(a, Dispatcher)):
                            stack.append(a)
    return modules, functions


def dependency_digest(source: str, roots: tuple) -> str:
    """A hash of the source files of every module whose code the loop compiles (:func:`_reached`
    from ``roots``)."""
    h = hashlib.sha256()
    for name in sorted(_reached(roots)[0]):
        h.update(name.encode())
        h.update(Path(sys.modules[name].__file__).read_bytes())
    return h.hexdigest()


def needs_runtime(loop: Loop) -> bool:
    """Whether ``loop`` is compiled with numba's runtime (reference counting, allocation): when
    it compiles any function from outside this package (a user's code, which may allocate; the
    package's kernels do not, see :func:`~slidingmode.kernels.scratch`). Without it, numba
    generates no incref and decref of the arrays in every named tuple passed and copied (a
    tenth of the compile), and cannot compile an allocation."""
    for fn in _reached(tuple(_imported_objects(loop)))[1]:
        top = fn.__module__.split(".")[0] if isinstance(fn.__module__, str) else ""
        if top != "slidingmode" and top not in _SKIP:
            return True
    return False


def _code_names(code) -> set[str]:
    names = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, pytypes.CodeType):
            names |= _code_names(c)
    return names


# ---------------------------------------------------------------------------- the cache

def cache_dir(create: bool = True) -> Path:
    """Where generated loops and their numba cache live, made private (0700). A folder owned or
    writable by another user is refused: it would let them run code in this process."""
    base = cache_root()
    d = base / f"numba-{numba.__version__}-py{sys.version_info.major}{sys.version_info.minor}"
    if create:
        for folder in (base, d, d / "__pycache__"):
            private_folder(folder)
    return d


def is_cached(key: str) -> bool:
    """Whether the loop ``key`` has machine code in the disk cache (numba's index file)."""
    return any((cache_dir(create=False) / "__pycache__").glob(f"loop_{key}.run-*.nbc"))


def forget(key: str) -> None:
    """Drop the loop ``key`` from this process's memory (the next :func:`compiled_loop` loads it
    from the disk cache, or compiles it if it is not there)."""
    with _LOCK:
        _LOADED.pop(key, None)


def loaded(key: str) -> bool:
    return key in _LOADED


def compiled_loop(loop: Loop):
    """The generated module of ``loop`` (written once, atomically); its ``run`` is the compiled loop."""
    key, src = loop_source(loop)
    return load_module(key, src)


def load_module(key: str, src: str):
    with _LOCK:
        if key in _LOADED:
            return _LOADED[key]
        d = cache_dir()
        path = d / f"loop_{key}.py"
        try:
            if not path.exists() or path.read_text() != src:
                fd, tmp = tempfile.mkstemp(dir=d, prefix=f".loop_{key}.", suffix=".tmp")
                try:
                    with os.fdopen(fd, "w") as f:
                        f.write(src)
                    os.replace(tmp, path)
                except BaseException:
                    Path(tmp).unlink(missing_ok=True)
                    raise
        except OSError as exc:
            raise OutputError(f"cannot write the compiled loop to {d}: {exc.strerror or exc}", str(d)) from None
        modname = f"slidingmode_generated_loop_{key}"
        spec = importlib.util.spec_from_file_location(modname, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[modname] = module
        spec.loader.exec_module(module)
        _LOADED[key] = module
        return module


@contextlib.contextmanager
def compile_lock(module):
    """Held while this process compiles (or loads) the loop of ``module``: another process that
    needs the same loop at the same moment (a pool's spawned workers, Dask workers, a second
    command) waits here and then loads the machine code this one wrote to the cache, instead of
    compiling the same loop again on another core. A lock per loop (loops of other structures
    compile side by side); released when the holder ends, also if it is killed. Where no lock
    can be taken (no ``fcntl``, a read-only cache folder) each process compiles on its own."""
    try:
        import fcntl

        fd = os.open(Path(module.__file__).with_suffix(".lock"), os.O_RDWR | os.O_CREAT, 0o600)
    except (ImportError, OSError):
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)  # a signal's handler (Ctrl-C) still interrupts the wait
        yield
    finally:
        os.close(fd)  # releases the lock


_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_WHERE = re.compile(r'File "(?P<file>[^"]+)", line (?P<line>\d+)')


def compile_error(exc: Exception, loop: Loop) -> Exception:
    """What to raise when numba cannot compile ``loop``: if a user's component is in it (a class
    from outside the package), one :class:`ParameterError` line naming it, numba's reason and
    where in the user's file (a kernel that does not follow numba's rules is the user's input);
    otherwise ``exc`` itself (a bug of the package: its traceback is wanted)."""
    comps = [s.component for s in (*loop.laws, *loop.observers)]
    comps += [c for s in loop.laws for _, c in getattr(s.component, "parts", lambda: [])()]
    comps += [loop.nominal, loop.true, loop.friction]
    users = {}
    for c in comps:
        if not _builtin(type(c)):
            users.setdefault(_label(c), getattr(sys.modules.get(type(c).__module__), "__file__", None))
    if not users:
        return exc
    text = _ANSI.sub("", str(exc))
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    # numba nests the failure of each callee in its caller's: the innermost is the reason
    inner = [i for i, ln in enumerate(lines) if ln.endswith("raised a specific error:")]
    rest = lines[inner[-1] + 1:] if inner else lines
    reason = next((ln for ln in rest if not ln.startswith(("Failed in", "TypingError: Failed in", "During:", "File "))),
                  lines[0] if lines else type(exc).__name__)
    reason = re.sub(r"array\([^()]*\)", "array", reason)  # numba's types, shortened for one line
    reason = re.sub(r"\(([^()]{40,})\)", "(...)", reason)
    files = {str(Path(f).resolve()): label for label, f in users.items() if f}
    where = ""
    for m in _WHERE.finditer(text):
        path = str(Path(m["file"]).resolve()) if Path(m["file"]).exists() else m["file"]
        if path in files or Path(m["file"]).name in {Path(f).name for f in files}:
            where = f" ({Path(m['file']).name}, line {m['line']})"
    name = re.search(r"NameError: name '(\w+)' is not defined", reason)
    if name:  # numba's NameError has no location of its own (at most a call site): the first line that uses it
        where = _line_using(name[1], [c for c in comps if not _builtin(type(c))]) or where
    who = ", ".join(sorted(users))
    return ParameterError(f"{who}: a kernel does not compile with numba: {reason}{where} (slidingmode --debug, or "
                          "SLIDINGMODE_DEBUG=1, shows numba's whole message)", "kernel", "compiles with numba", who)


def _line_using(name: str, comps) -> str:
    """`` (FILE, line N)``: the first line of the components' kernels whose code (not a comment
    or a string) uses ``name``, else the first such line of their modules (a helper the kernel
    calls), else ``""``."""
    import io
    import tokenize

    def first_use(source: str) -> int | None:
        prev = None
        try:
            for tok in tokenize.generate_tokens(io.StringIO(source).readline):
                # the name itself, not an attribute of that name (g.K where K is undefined)
                if tok.type == tokenize.NAME and tok.string == name and not (prev is not None and prev.string == "."):
                    return tok.start[0]
                if tok.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.COMMENT, tokenize.INDENT, tokenize.DEDENT):
                    prev = tok
        except (tokenize.TokenError, SyntaxError):
            pass
        return None

    files = []
    for c in comps:
        kernels = getattr(c, "kernels", None)
        for fn in (kernels() if callable(kernels) else {}).values():
            try:
                lines, start = inspect.getsourcelines(fn)
                file = inspect.getsourcefile(fn)
            except (OSError, TypeError):
                continue
            files.append(file)
            line = first_use("".join(lines))
            if line is not None:
                return f" ({Path(file).name}, line {start + line - 1})"
    for file in dict.fromkeys(files):
        try:
            line = first_use(Path(file).read_text())
        except (OSError, UnicodeDecodeError):
            continue
        if line is not None:
            return f" ({Path(file).name}, line {line})"
    return ""

