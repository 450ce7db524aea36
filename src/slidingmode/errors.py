"""The package's exceptions.

Every exception here carries its fields as attributes and survives pickling with its message
and fields, so one raised in a forked, spawned or Dask worker reaches the caller as itself
(Python's default pickling rebuilds an exception from ``args`` alone, which fails for any
``__init__`` that takes more than the message).

- :class:`ParameterError` (a ``ValueError``): a parameter or input violates its constraint;
  the message names the dotted field, the constraint and the value.
- :class:`ScenarioError`: the same, for a scenario file (a ``ParameterError``).
- :class:`SimulationDivergedError` (a ``RuntimeError``): a run became non-finite or exceeded a
  bound; the message says when (``t``), what (``signal``, ``index``) and the ``value``.
- :class:`OutputError` (an ``OSError``): writing results failed (full or read-only disk, a
  vanished folder); the message names the path and the cause.
- :class:`StorageError`: a tuning database failed or is unreachable (URL with the password
  masked).
"""

from __future__ import annotations


class _Fields:
    """Pickle as ``cls(message, **fields)``: the fields are keyword arguments of ``__init__``."""

    _fields: tuple[str, ...] = ()

    def __reduce__(self):
        return (_rebuild, (type(self), str(self), {k: getattr(self, k, None) for k in self._fields}))


def _rebuild(cls, message, fields):
    return cls(message, **fields)


class ParameterError(_Fields, ValueError):
    """A parameter violates its documented constraint.

    ``field`` is the dotted path of the value (``controllers.rnftsmc.switching.eps``) where known,
    ``constraint`` what it must satisfy and ``value`` what it was."""

    _fields = ("field", "constraint", "value")

    def __init__(self, message: str, field: str | None = None, constraint: str | None = None, value=None):
        super().__init__(message)
        self.field = field
        self.constraint = constraint
        self.value = value


class ScenarioError(ParameterError):
    """A scenario file has an unknown key, a wrong type or a value that violates its constraint."""


#: the divergence signals whose ``index`` is a joint (the others' is a state's entry)
JOINT_SIGNALS = ("position", "velocity", "torque")


class SimulationDivergedError(_Fields, RuntimeError):
    """The closed loop produced a non-finite value or one beyond its bound.

    Fields: ``t`` (s), ``step``, ``signal`` (``"position"``, ``"velocity"``, ``"torque"``,
    ``"observer state"``, ``"controller state"``), ``index`` (1-based: the joint, or the state's
    index), ``value``, ``bound`` (the limit it exceeded; ``None`` for a non-finite value) and
    ``controller`` (the controller's id in a scenario, where known)."""

    _fields = ("t", "step", "signal", "index", "value", "bound", "controller")

    def __init__(self, message: str, t: float | None = None, step: int | None = None, signal: str | None = None,
                 index: int | None = None, value: float | None = None, bound: float | None = None,
                 controller: str | None = None):
        super().__init__(message)
        self.t = t
        self.step = step
        self.signal = signal
        self.index = index
        self.value = value
        self.bound = bound
        self.controller = controller

    @property
    def joint(self) -> int | None:
        """The joint (1-based) for a position, velocity or torque; else ``None``."""
        return self.index if self.signal in JOINT_SIGNALS else None

    def for_controller(self, cid: str, run: str = "") -> SimulationDivergedError:
        """The same divergence, attributed to the scenario's controller ``cid`` (and, if given, to
        which of its runs it was, e.g. ``"MuJoCo comparison (our loop, dt = 0.0001 s)"``)."""
        if self.controller == cid and not run:
            return self
        fields = {k: getattr(self, k) for k in self._fields}
        fields["controller"] = cid
        return type(self)(f"controller {cid!r}{', ' + run if run else ''}: {self}", **fields)


class OutputError(_Fields, OSError):
    """Writing a result failed; ``path`` is where, the message says why."""

    _fields = ("path",)

    def __init__(self, message: str, path: str | None = None):
        super().__init__(message)
        self.path = path


class StorageError(_Fields, RuntimeError):
    """A tuning study's database failed or could not be reached (the URL's password masked)."""

    _fields = ("url",)

    def __init__(self, message: str, url: str | None = None):
        super().__init__(message)
        self.url = url


__all__ = ["OutputError", "ParameterError", "ScenarioError", "SimulationDivergedError", "StorageError"]
