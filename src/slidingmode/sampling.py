"""The distributions of a scenario's ``[sweep]`` table (Monte Carlo robustness studies).

``[sweep]`` declares ``uniform = [lo, hi]`` or ``normal = [mean, sd]`` distributions of

- ``plant_scale``: a factor on every true-plant parameter (the arm's physical parameters; a
  robot's ``inertia_scale``), applied after
- ``[sweep.plant]``: single true-plant parameters drawn as absolute values (``m1`` ... ``J2`` of
  the arm; ``payload_mass``, ``inertia_scale`` of a robot);
- ``q0``, ``qd0``: offsets added to each joint's initial position / velocity (one draw per joint);
- ``disturbance_scale``: a factor on every disturbance amplitude;
- ``load_value``: the value the first timed event sets (e.g. the load step's m2);
- ``load_time``: the first event's time, rounded to the integration grid.

The studies that draw from them are in :mod:`slidingmode.studies.sweep`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slidingmode.errors import ParameterError
from slidingmode.params import Component, did_you_mean

KNOBS = ("plant_scale", "q0", "qd0", "disturbance_scale", "load_value", "load_time")


@dataclass(frozen=True)
class Distribution:
    kind: str  # "uniform" or "normal"
    a: float
    b: float

    def __post_init__(self):
        if self.kind not in ("uniform", "normal"):
            raise ParameterError(f"distribution must be 'uniform' or 'normal', got {self.kind!r}", "kind",
                                 "uniform or normal", self.kind)
        if self.kind == "uniform" and not self.a <= self.b:
            raise ParameterError(f"uniform = [lo, hi] needs lo <= hi, got [{self.a!r}, {self.b!r}]", "uniform",
                                 "lo <= hi", (self.a, self.b))
        if self.kind == "normal" and not self.b >= 0:
            raise ParameterError(f"normal = [mean, sd] needs sd >= 0, got sd = {self.b!r}", "normal", "sd >= 0",
                                 self.b)

    def draw(self, rng: np.random.Generator, size=None):
        return rng.uniform(self.a, self.b, size) if self.kind == "uniform" else rng.normal(self.a, self.b, size)

    def to_dict(self) -> dict:
        return {self.kind: [self.a, self.b]}


def plant_knobs(model) -> list[str]:
    """The true-plant parameters a ``[sweep.plant]`` table may draw: the model's scalar numeric
    parameters (e.g. ``m2`` of the arm), or a robot's ``payload_mass`` and ``inertia_scale``."""
    if isinstance(model, Component):
        return [p.name for p in type(model).params if p.kind == "float" and p.shape == "scalar"]
    return [k for k in ("payload_mass", "inertia_scale") if hasattr(model, k)]


def parse_sweep(t, model=None) -> dict[str, Distribution]:
    """The ``[sweep]`` table: ``{knob: {uniform = [lo, hi]} | {normal = [mean, sd]}}``, and a
    ``[sweep.plant]`` sub-table of distributions of single true-plant parameters of ``model``
    (absolute values, e.g. ``m2 = {normal = [2.0, 0.2]}``), kept as ``plant.<name>``."""
    if not isinstance(t, dict):
        raise ParameterError(f"sweep must be a table, got {t!r}", "sweep", "a table", t)
    t = dict(t)
    flat = {}
    plant = t.pop("plant", {})
    if not isinstance(plant, dict):
        raise ParameterError(f"sweep.plant must be a table of plant parameters, got {plant!r}", "sweep.plant",
                             "a table", plant)
    if plant:
        known = plant_knobs(model) if model is not None else []
        for name, spec in plant.items():
            if name not in known:
                raise ParameterError(f"sweep.plant: unknown parameter {name!r}{did_you_mean(name, known)}; this "
                                     f"plant's: {', '.join(known)}", f"sweep.plant.{name}", "a plant parameter", name)
            flat[f"plant.{name}"] = spec
    out = {}
    for name, spec in [*t.items(), *flat.items()]:
        if name not in KNOBS and not name.startswith("plant."):
            raise ParameterError(f"sweep: unknown key {name!r}{did_you_mean(name, KNOBS)}; known keys: "
                                 f"{', '.join(KNOBS)}, plant", f"sweep.{name}", "a known key", name)
        if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in ("uniform", "normal"):
            hint = did_you_mean(next(iter(spec)), ("uniform", "normal")) if isinstance(spec, dict) and spec else ""
            raise ParameterError(f"sweep.{name} must be {{uniform = [lo, hi]}} or {{normal = [mean, sd]}}, got "
                                 f"{spec!r}{hint}", f"sweep.{name}", "a distribution", spec)
        kind, vals = next(iter(spec.items()))
        if (not isinstance(vals, list) or len(vals) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in vals)):
            raise ParameterError(f"sweep.{name}.{kind} must be two finite numbers, got {vals!r}", f"sweep.{name}.{kind}",
                                 "two numbers", vals)
        try:
            out[name] = Distribution(kind, float(vals[0]), float(vals[1]))
        except ParameterError as exc:
            raise ParameterError(f"sweep.{name}: {exc}", f"sweep.{name}", exc.constraint, exc.value) from None
    return out


def check_load_time(sweep: dict, horizon: float) -> None:
    """A study that draws ``load_time`` must draw it inside the run: as for a fixed event, a load
    step after the horizon would never happen, and each such draw would be a sample without the
    load step it is about. Checked where a study starts (a scenario may keep a ``[sweep]`` table
    that its shortened ``run`` does not use)."""
    d = sweep.get("load_time")
    if d is None:
        return
    inside = (0.0 <= d.a and d.b <= horizon) if d.kind == "uniform" else 0.0 <= d.a <= horizon
    if not inside:
        what = f"uniform = [{d.a:g}, {d.b:g}]" if d.kind == "uniform" else f"normal mean {d.a:g}"
        raise ParameterError(f"sweep.load_time must lie within the horizon [0, {horizon:g}] s, got {what}: the load "
                             "step of those draws would never happen", "sweep.load_time", f"within [0, {horizon:g}]",
                             d.to_dict())

