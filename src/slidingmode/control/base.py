"""The control-law contract: what a law receives, what it writes, its state and its diagnostics.

Read this module to write a law of your own. Every law here follows the same structure
(Sun 2022, eq 41)::

    tau = M0(q) u + h0(q, qd) - Gamma_hat,     u = qdd_d - phi - R

where ``u`` is the commanded acceleration the law computes, ``M0`` and ``h0 = C0 qd + G0`` are
the nominal model the controller knows, and ``Gamma_hat`` is the observer's estimate of the
lumped uncertainty (zero without an observer). **The loop applies** ``M0``, ``h0`` and
``- Gamma_hat`` in one place; a law never does. A law with ``output = "torque"`` writes the
torque itself instead (then nothing is added).

There are two ways to write a law:

1. **A sliding-mode law from pieces**: a :class:`Surface` (``s``, the gain ``G_s = ds/d(edot)``
   and the term ``phi`` with ``sdot = G_s (edd + phi)``), a :class:`ReachingLaw` (``R``) and,
   where the reaching law has one, a :class:`SwitchingFunction` (``sw(s)``), composed by
   :class:`SlidingModeLaw` (``u = qdd_d - phi - R``). Any surface works with any reaching law
   unless the reaching law needs a velocity-type surface (``G_s = 1``), which is checked.
2. **A whole law**: a :class:`ControlLaw` subclass with its own ``kernel``.

Kernels (plain Python functions decorated with :func:`slidingmode.kernels.kernel`) receive named
tuples, never positions to remember:

- ``law(t, x, g, state, out)`` (a whole law): ``x`` is :class:`Signals` (the measured state, the
  reference, the nominal model, the observer's estimate, the control period), ``g`` the law's
  gains (a named tuple with one field per packed parameter of its declaration: arrays for
  per-joint gains, floats for scalars), ``state`` a :class:`State` (``state.x`` the law's
  continuous state, ``state.dx`` where it writes the derivative; both of length ``n_state``),
  ``out`` a :class:`LawOutput` (write ``out.u``, the commanded acceleration, ``out.s``, the
  sliding variable -- NaN on entry, so a law without one leaves it -- and, if it has any,
  ``out.diag``).
- ``surface(t, x, g, state, out)``: ``out`` is :class:`SurfaceOutput` (write ``s``, ``phi``,
  ``diag`` and, for ``i in range(out.gs.shape[0])``, ``gs``: the array is empty when the reaching
  law does not read it, and the loop then compiles no ``G_s`` arithmetic).
- ``reaching(t, x, g, sliding, state, out)``: ``sliding`` is :class:`Sliding` (``s``, ``gs`` and
  ``sw``, the switching function of ``s`` if the law declares one; ``gs`` only if the reaching law
  sets :attr:`ReachingLaw.reads_gs`), ``out`` is :class:`ReachingOutput` (write ``r`` and ``diag``).
- ``switching(s, g, out)``: write ``sw(s)`` into ``out``.

The state is continuous (integrated with the plant at every RK stage from
:meth:`~ControlLaw.initial_state`; never update it in place) unless the law runs only with
sampled control (``modes = ("sampled",)``), where the loop holds the torque between instants and
the state advances by forward Euler over the period (``x.period``).

Parameters are declared once, in ``params`` (:class:`slidingmode.params.Param`); see
:mod:`slidingmode.params`. A law is registered under its ``id`` when its class is created; a law
from your own module is named ``"module:Class"`` in a scenario file.
"""

from __future__ import annotations

import collections
from typing import ClassVar

import numpy as np

from slidingmode.errors import ParameterError
from slidingmode.params import REQUIRED, Component, Param

#: What a law (or a surface or reaching law) receives as ``x``; arrays of length n unless noted:
#: ``q``, ``qd`` the joint positions and velocities the controller sees (measured, or the
#: observer's estimate of qd), ``qr``, ``qdr``, ``qddr`` the reference and its derivatives,
#: ``M0`` (n x n) and ``h0`` the nominal model at (q, qd), ``gamma_hat`` the observer's estimate
#: of the lumped uncertainty (zeros without one; the loop subtracts it, the law need not),
#: ``period`` the control period in s (0.0 for continuous-time control), ``work`` a scratch array
#: of n (n + 2) floats the kernel may overwrite (e.g. for an eigenvalue of M0).
Signals = collections.namedtuple("Signals", "q qd qr qdr qddr M0 h0 gamma_hat period work")
#: A component's state: ``x`` its current value, ``dx`` where it writes the derivative.
State = collections.namedtuple("State", "x dx")
#: What a whole law writes: ``u`` the commanded acceleration (or the torque, for
#: ``output = "torque"``), ``s`` the sliding variable (NaN on entry, left so by a law without
#: one), ``diag`` its diagnostics.
LawOutput = collections.namedtuple("LawOutput", "u s diag")
#: What a surface writes: ``s``, ``gs`` = ds/d(edot) (1 for a velocity-type surface), ``phi`` with
#: sdot = gs (edd + phi), ``diag``.
SurfaceOutput = collections.namedtuple("SurfaceOutput", "s gs phi diag")
#: What a reaching law reads: ``s``, ``gs`` from the surface, ``sw`` = switching(s).
Sliding = collections.namedtuple("Sliding", "s gs sw")
#: What a reaching law writes: ``r`` (the reaching term R) and ``diag``.
ReachingOutput = collections.namedtuple("ReachingOutput", "r diag")


class _Stateful(Component):
    """State and diagnostics, shared by laws, surfaces and reaching laws."""

    #: continuous state per joint (``state_per_joint``) plus a fixed number (``state_fixed``)
    state_per_joint: ClassVar[int] = 0
    state_fixed: ClassVar[int] = 0
    #: diagnostics per joint and fixed
    diag_per_joint: ClassVar[int] = 0
    diag_fixed: ClassVar[int] = 0
    #: control modes the component is defined for
    modes: ClassVar[tuple[str, ...]] = ("continuous", "sampled")

    def n_state(self, n: int) -> int:
        return self.state_per_joint * n + self.state_fixed

    def n_diag(self, n: int) -> int:
        return self.diag_per_joint * n + self.diag_fixed

    def initial_state(self, q0, qd0, qr0, qdr0) -> np.ndarray:
        """The state at t0, from the initial joint state and reference (zeros by default)."""
        return np.zeros(self.n_state(len(q0)))

    def state_names(self, n: int) -> list[str]:
        return [f"x{k}" for k in range(self.n_state(n))]

    def diagnostics(self, diag: np.ndarray, n: int) -> dict:
        """A dict for the result from the diagnostics the kernel wrote (default: none)."""
        return {}

    def kernels(self) -> dict:
        """The kernel(s) the loop compiles for this component, by role."""
        return {"kernel": type(self).kernel}


class ControlLaw(_Stateful):
    """Base of every law. A whole law sets ``kernel`` (see the module docstring)."""

    family = "law"
    #: "acceleration": ``out.u`` is the commanded acceleration (the loop applies M0, h0, -Gamma_hat);
    #: "torque": ``out.u`` is the torque itself
    output: ClassVar[str] = "acceleration"
    has_surface: ClassVar[bool] = True
    kernel: ClassVar = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.output not in ("acceleration", "torque"):  # anything else would run as an acceleration, silently
            raise TypeError(f"{cls.__name__}.output must be 'acceleration' or 'torque', got {cls.output!r}")

    def parts(self) -> list[tuple[str, Component]]:
        """The pieces the loop composes, in evaluation order: ``[("law", self)]`` for a whole law."""
        return [("law", self)]

    def describe(self) -> str:
        """One line for tables and legends: the title, and "reconstruction" where it is one."""
        return f"{self.title} (reconstruction)" if self.reconstruction else (self.title or type(self).__name__)


class Surface(_Stateful):
    """A sliding surface ``s = S(e, edot, xi)``; ``kernel(t, x, g, state, out)``."""

    family = "surface"
    #: ``G_s = 1``: ``s = edot + f(e, xi)``
    velocity_type: ClassVar[bool] = False
    kernel: ClassVar = None


class SwitchingFunction(Component):
    """A switching function ``sw(s)``; ``kernel(s, g, out)``."""

    family = "switching"
    kernel: ClassVar = None

    def kernels(self) -> dict:
        return {"kernel": type(self).kernel}

    def __call__(self, s) -> np.ndarray:
        """``sw(s)`` evaluated with the kernel (from Python)."""
        s = np.asarray(s, dtype=np.float64)
        out = np.empty_like(s)
        type(self).kernel(s, self.gains(s.shape[0]), out)
        return out


class ReachingLaw(_Stateful):
    """A reaching law ``R(s, ...)``; ``kernel(t, x, g, sliding, state, out)``. Declare a
    ``switching`` parameter (``kind="component", base=SwitchingFunction``) for an ``sw(s)`` term."""

    family = "reaching"
    #: the theory needs ``G_s = 1`` (e.g. super-twisting): composing with a position-type surface is refused
    requires_velocity_surface: ClassVar[bool] = False
    #: the kernel reads ``sliding.gs`` (``G_s = ds/d(edot)``); when false the surface receives an
    #: empty ``gs`` and computes none (a class attribute or a property of the instance)
    reads_gs: ClassVar[bool] = False
    kernel: ClassVar = None

    @property
    def switching_function(self) -> SwitchingFunction | None:
        sw = getattr(self, "switching", None)
        return sw if isinstance(sw, SwitchingFunction) else None


def _check_pair(surface: Surface, reaching: ReachingLaw, path: str = "") -> None:
    if reaching.requires_velocity_surface and not surface.velocity_type:
        where = f"{path}: " if path else ""
        raise ParameterError(f"{where}the reaching law {type(reaching).__name__} needs a velocity-type surface "
                             f"(G_s = 1, e.g. 'linear'), got {type(surface).__name__}", f"{path}.surface" if path else
                             "surface", "a velocity-type surface", type(surface).__name__)


class SlidingModeLaw(ControlLaw):
    """A surface and a reaching law: ``u = qdd_d - phi - R`` (the composition rule of every
    sliding-mode law here; Sun 2022 eq 41 for the NFTSM surface with the reaching law of eqs 26-27).

    Subclasses that fix ``surface_type`` and ``reaching_type`` take the parameters of both as
    their own (a flat table, e.g. ``NFTSMC``); this generic one takes ``surface`` and ``reaching``
    components."""

    id = "sliding_mode"
    title = "Sliding-mode law (surface + reaching law)"
    source = "composition u = qdd_d - phi - R (Sun 2022, eqs 27, 41)"
    surface_type: ClassVar[type | None] = None
    reaching_type: ClassVar[type | None] = None
    params = (
        Param("surface", "the sliding surface", REQUIRED, kind="component", base=Surface),
        Param("reaching", "the reaching law", REQUIRED, kind="component", base=ReachingLaw),
    )

    def __init_subclass__(cls, **kwargs):
        st, rt = cls.__dict__.get("surface_type"), cls.__dict__.get("reaching_type")
        if st is not None and rt is not None and "params" not in cls.__dict__:
            names = [p.name for p in st.params] + [p.name for p in rt.params]
            if len(set(names)) != len(names):
                raise TypeError(f"{cls.__name__}: {st.__name__} and {rt.__name__} share parameter names")
            cls.params = st.params + rt.params
            cls.state_per_joint = st.state_per_joint + rt.state_per_joint
            cls.state_fixed = st.state_fixed + rt.state_fixed
            cls.diag_per_joint = st.diag_per_joint + rt.diag_per_joint
            cls.diag_fixed = st.diag_fixed + rt.diag_fixed
            cls.modes = tuple(m for m in st.modes if m in rt.modes)
        super().__init_subclass__(**kwargs)

    def check(self) -> None:
        _check_pair(self.surface, self.reaching)

    @property
    def _flat(self) -> bool:
        return type(self).surface_type is not None

    @property
    def surface(self) -> Surface:
        if not self._flat:
            return self._values["surface"]
        return self._piece("_surface", type(self).surface_type)

    @property
    def reaching(self) -> ReachingLaw:
        if not self._flat:
            return self._values["reaching"]
        return self._piece("_reaching", type(self).reaching_type)

    def _piece(self, attr: str, cls: type):
        piece = self.__dict__.get(attr)
        if piece is None:
            piece = cls(**{p.name: self._values[p.name] for p in cls.params})
            object.__setattr__(self, attr, piece)
        return piece

    @property
    def modes(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(m for m in self.surface.modes if m in self.reaching.modes)

    def parts(self) -> list[tuple[str, Component]]:
        out = [("surface", self.surface)]
        sw = self.reaching.switching_function
        if sw is not None:
            out.append(("switching", sw))
        out.append(("reaching", self.reaching))
        return out

    def n_state(self, n: int) -> int:
        return self.surface.n_state(n) + self.reaching.n_state(n)

    def n_diag(self, n: int) -> int:
        return self.surface.n_diag(n) + self.reaching.n_diag(n)

    def initial_state(self, q0, qd0, qr0, qdr0) -> np.ndarray:
        return np.concatenate([self.surface.initial_state(q0, qd0, qr0, qdr0),
                               self.reaching.initial_state(q0, qd0, qr0, qdr0)])

    def state_names(self, n: int) -> list[str]:
        return self.surface.state_names(n) + self.reaching.state_names(n)

    def diagnostics(self, diag: np.ndarray, n: int) -> dict:
        k = self.surface.n_diag(n)
        return {**self.surface.diagnostics(diag[:k], n), **self.reaching.diagnostics(diag[k:], n)}

    def pack(self, n: int | None = None) -> np.ndarray:
        n = self._joints(n)
        return np.concatenate([c.pack(n) for _, c in self.parts()])

    def structure(self) -> tuple:
        from slidingmode.params import kind_name

        return tuple((role, kind_name(type(c)), c.structure()) for role, c in self.parts())

    def kernels(self) -> dict:
        return {role: type(c).kernel for role, c in self.parts()}

    def _joints(self, n):
        n = self.n_joints if n is None else n
        if n is None:
            raise ParameterError(f"{type(self).__name__}: the joint count is not fixed by the gains; pass n or use "
                                 ".resolved(n)", "n_joints", "known", None)
        return n

    def describe(self) -> str:
        if self.title and self._flat:
            return super().describe()
        return f"{self.surface.title or type(self.surface).__name__} + {self.reaching.title or type(self.reaching).__name__}"

    def tuning_space(self, prefix: str = ""):
        if self._flat:
            return super().tuning_space(prefix)
        return {**self.surface.tuning_space(f"{prefix}surface."), **self.reaching.tuning_space(f"{prefix}reaching.")}




LawResult = collections.namedtuple("LawResult", "u tau s dxc diag")


def evaluate(law: ControlLaw, t: float, x: Signals, xc=None, diag=None, compiled: bool = True) -> LawResult:
    """One evaluation of ``law`` from Python, composed as the compiled loop composes it:
    ``u`` (the commanded acceleration), ``tau = M0 u + h0 - gamma_hat`` (or ``u`` for a law whose
    output is the torque), ``s``, the state derivative and the diagnostics (``diag`` is updated
    in place when given). ``compiled``: run the kernels compiled (else as Python)."""
    from slidingmode.kernels import compiled as jit

    def k(fn):
        return jit(fn) if compiled else fn

    n = x.q.shape[0]
    law = law.resolved(n)
    xc = np.zeros(law.n_state(n)) if xc is None else np.asarray(xc, dtype=float)
    dxc = np.zeros_like(xc)
    diag = np.zeros(law.n_diag(n)) if diag is None else diag
    u, s = np.zeros(n), np.full(n, np.nan)  # as in the loop: s is NaN until the law writes it
    parts = law.parts()
    if len(parts) == 1:
        k(law.kernels()["kernel"])(t, x, law.gains(n), State(xc, dxc), LawOutput(u, s, diag))
    else:
        gs, phi, sw, r = (np.zeros(n) for _ in range(4))
        xo = do = 0
        for role, c in parts:
            kern = k(c.kernels()["kernel"])
            g = c.gains(n)
            if role == "switching":
                kern(s, g, sw)
                continue
            ns, nd = c.n_state(n), c.n_diag(n)
            st = State(xc[xo:xo + ns], dxc[xo:xo + ns])
            dg = diag[do:do + nd]
            xo, do = xo + ns, do + nd
            if role == "surface":
                kern(t, x, g, st, SurfaceOutput(s, gs, phi, dg))
            else:
                kern(t, x, g, Sliding(s, gs, sw), st, ReachingOutput(r, dg))
        u = (x.qddr - r) - phi
    tau = u.copy() if law.output == "torque" else x.M0 @ u + x.h0 - x.gamma_hat
    return LawResult(u, tau, s, dxc, diag)


def signals(q, qd, qr, qdr, qddr, M0, h0, gamma_hat=None, period: float = 0.0) -> Signals:
    """:class:`Signals` from arrays (for :func:`evaluate`)."""
    q = np.ascontiguousarray(q, dtype=float)
    n = q.shape[0]
    arr = [np.ascontiguousarray(v, dtype=float) for v in (qd, qr, qdr, qddr)]
    gh = np.zeros(n) if gamma_hat is None else np.ascontiguousarray(gamma_hat, dtype=float)
    return Signals(q, *arr, np.ascontiguousarray(M0, dtype=float), np.ascontiguousarray(h0, dtype=float), gh,
                   float(period), np.zeros(n * (n + 2)))


__all__ = ["ControlLaw", "LawOutput", "LawResult", "ReachingLaw", "ReachingOutput", "Signals", "Sliding",
           "SlidingModeLaw", "State", "Surface", "SurfaceOutput", "SwitchingFunction", "evaluate", "signals"]
