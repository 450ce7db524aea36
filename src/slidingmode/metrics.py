"""Metrics computed from a :class:`~slidingmode.simulation.SimulationResult`, never by re-running.

All integrals use the trapezoid rule on the result's time grid (the logging grid). Per-joint
metrics return arrays of shape ``(n_joints,)``.
"""

from __future__ import annotations

import numpy as np

from slidingmode._validate import ParameterError


def _trapz(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.trapezoid(y, t, axis=0)


def iae(r) -> np.ndarray:
    """Eq (50): ``int_0^tn |e_i| dt``."""
    return _trapz(np.abs(r.e), r.t)


def itae(r) -> np.ndarray:
    """Eq (51): ``int_0^tn t |e_i| dt``."""
    return _trapz(r.t[:, None] * np.abs(r.e), r.t)


def ise(r) -> np.ndarray:
    return _trapz(r.e**2, r.t)


def rms_error(r) -> np.ndarray:
    span = r.t[-1] - r.t[0]
    return np.sqrt(ise(r) / span) if span > 0 else np.full(r.n_joints, np.nan)


def max_abs_error(r, after: float | None = None) -> np.ndarray:
    """``max |e_i|`` over the run, or over ``t >= after``."""
    mask = np.ones_like(r.t, dtype=bool) if after is None else r.t >= after
    if not mask.any():
        raise ParameterError(f"after must be within the run [{r.t[0]}, {r.t[-1]}], got {after!r}")
    return np.abs(r.e[mask]).max(axis=0)


def max_abs_error_after(r, after: float | None) -> np.ndarray:
    """``max |e_i|`` over ``t >= after`` (the load step); NaN per joint without ``after`` or
    when the run ends before it (there is no "after")."""
    if after is None or after > r.t[-1]:
        return np.full(r.n_joints, np.nan)
    return max_abs_error(r, after)


def _settle_time(t: np.ndarray, inside: np.ndarray) -> float:
    """First time after which ``inside`` holds to the end (NaN if it never settles)."""
    if not inside[-1]:
        return float("nan")
    outside = np.flatnonzero(~inside)
    return float(t[0] if outside.size == 0 else t[outside[-1] + 1])


def convergence_time(r, tol: float = 1e-3) -> np.ndarray:
    """Per joint: the first time after which ``|e_i|`` stays below ``tol`` (NaN: never)."""
    return np.array([_settle_time(r.t, np.abs(r.e[:, i]) < tol) for i in range(r.n_joints)])


def reaching_time(r, tol: float = 1e-3) -> float:
    """The first time after which ``||S||`` stays below ``tol`` (NaN: never)."""
    return _settle_time(r.t, np.linalg.norm(r.s, axis=1) < tol)


def control_effort(r) -> float:
    """``int ||tau||^2 dt``."""
    return float(_trapz(np.sum(r.tau**2, axis=1), r.t))


def max_abs_torque(r) -> np.ndarray:
    return np.abs(r.tau).max(axis=0)


def chattering_index(r, grid_hz: float = 1000.0) -> np.ndarray:
    """Total variation of ``tau`` per second on a fixed ``grid_hz`` grid, per joint.

    The log is sampled at the grid, so the index does not depend on the integration step; NaN
    where the log cannot give that grid (a log interval that does not divide ``1/grid_hz``, or a
    run shorter than two grid points)."""
    if isinstance(grid_hz, bool) or not isinstance(grid_hz, int | float | np.integer | np.floating) \
            or not (np.isfinite(grid_hz) and grid_hz > 0):
        raise ValueError(f"grid_hz must be a finite number > 0, got {grid_hz!r}")
    nan = np.full(r.n_joints, np.nan)
    if r.t.shape[0] < 2:
        return nan
    dt_log = float(np.median(np.diff(r.t)))
    stride = (1.0 / grid_hz) / dt_log
    k = round(stride)
    if k < 1 or abs(stride - k) > 1e-6:
        return nan
    tau = r.tau[::k]
    duration = r.t[::k][-1] - r.t[0]
    if tau.shape[0] < 2 or not duration > 0:
        return nan
    return np.abs(np.diff(tau, axis=0)).sum(axis=0) / duration


PER_JOINT = ("iae", "itae", "ise", "rms_error", "max_abs_error", "max_abs_error_after", "convergence_time",
             "max_abs_torque", "chattering_index")
SCALAR = ("reaching_time", "control_effort")


def all_metrics(r, after: float | None = None, convergence_tol: float = 1e-3, reaching_tol: float = 1e-3) -> dict:
    """Every metric: per-joint ones as arrays, the rest as floats (``max_abs_error_after`` is NaN
    without ``after``, e.g. without a load step, or when the run ends before it)."""
    return {
        "iae": iae(r),
        "itae": itae(r),
        "ise": ise(r),
        "rms_error": rms_error(r),
        "max_abs_error": max_abs_error(r),
        "max_abs_error_after": max_abs_error_after(r, after),
        "convergence_time": convergence_time(r, convergence_tol),
        "max_abs_torque": max_abs_torque(r),
        "chattering_index": chattering_index(r),
        "reaching_time": reaching_time(r, reaching_tol),
        "control_effort": control_effort(r),
    }
