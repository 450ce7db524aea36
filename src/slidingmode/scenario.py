"""Scenarios: TOML files loaded into frozen, validated objects.

A scenario holds every number of a run: the nominal model the controllers know, the true plant
(parameters, friction, disturbance, timed events), the reference, the initial state, the
integration options, the controllers with their gains and observers, and the metric settings.
Every key and value is checked before any work; an error is one line with the dotted path of the
field (controllers by id: ``controllers.rnftsmc.switching.eps``), the constraint, the value and,
for a near miss of a key, a name or a kind, a suggestion. Controllers, surfaces, reaching laws,
switching functions and observers are read through their declarations
(:mod:`slidingmode.params`): a built-in id or ``"module:Class"`` from the scenario's folder or
``sys.path``. Arms are the paper's (``type = "arm2"``), a built-in robot (``robot = "panda"``) or
any URDF (``urdf = "my_arm.urdf"``, relative to the scenario file).

``dump_toml`` writes the fully resolved scenario, which loads back to an equal one;
``Scenario.text`` keeps the file as written (comments and all) for ``slidingmode scenario show``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import tomli_w

from slidingmode._validate import joint_vector, nonnegative, positive
from slidingmode.control import ControlLaw
from slidingmode.errors import ParameterError, ScenarioError
from slidingmode.observers import NoObserver, Observer
from slidingmode.params import check_keys, component_from_table, did_you_mean, kind_name, resolve_kind
from slidingmode.plants import ParameterEvent, SinusoidalDisturbance, SinusoidTerm, TruePlant, TwoLinkArm
from slidingmode.plants.friction import ViscousCoulombFriction
from slidingmode.reference import JointReference, Reference
from slidingmode.simulation import SimOptions

MAX_BYTES = 1 << 20  # a scenario file is a few KB; anything above 1 MiB is not one


def builtin_names() -> tuple[str, ...]:
    """The scenarios shipped with the package (``slidingmode scenario list``)."""
    folder = resources.files("slidingmode.scenarios")
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")))


BUILTIN = builtin_names()


@dataclass(frozen=True)
class ControllerSpec:
    """One controller of a scenario: a stable ``id``, a display ``label``, the law object,
    its observer, and the paper's Table 1 numbers for it where the paper has them."""

    id: str
    label: str
    controller: object
    observer: object
    paper_iae: tuple[float, ...] | None = None
    paper_itae: tuple[float, ...] | None = None
    source: str = ""


@dataclass(frozen=True)
class MetricSettings:
    """``after``: time (s) after which ``max_abs_e_after`` is taken (the load step; ``None``: the
    first event's time, if there is one); ``convergence_tol`` (rad) and ``reaching_tol`` for the
    convergence and reaching times."""

    after: float | None = None
    convergence_tol: float = 1e-3
    reaching_tol: float = 1e-3

    def __post_init__(self):
        if self.after is not None:
            object.__setattr__(self, "after", nonnegative("metrics.after", self.after))
        object.__setattr__(self, "convergence_tol", positive("metrics.convergence_tol", self.convergence_tol))
        object.__setattr__(self, "reaching_tol", positive("metrics.reaching_tol", self.reaching_tol))


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    horizon: float
    options: SimOptions
    q0: tuple[float, ...]
    qd0: tuple[float, ...]
    nominal: object
    plant: TruePlant
    reference: Reference
    controllers: tuple[ControllerSpec, ...]
    metrics: MetricSettings = MetricSettings()
    figure_controllers: tuple[str, ...] = ()  # Figs 2-7 show these (all if empty); extended/ shows all
    sweep: dict = field(default_factory=dict)  # Monte Carlo distributions, see slidingmode.sampling
    tuning: dict = field(default_factory=dict)  # objective weights, see slidingmode.studies.tune
    robots: tuple = ()  # (("nominal" | "plant", loader table), ...) for arms read from URDF
    origin: str = field(default="", compare=False)  # "builtin:NAME" or the file's path
    text: str = field(default="", compare=False)  # the file as written
    folder: str | None = field(default=None, compare=False)  # where relative paths and user modules are found

    def controller(self, cid: str) -> ControllerSpec:
        for c in self.controllers:
            if c.id == cid:
                return c
        ids = [c.id for c in self.controllers]
        raise ScenarioError(f"no controller {cid!r} in scenario {self.name!r}{did_you_mean(cid, ids)}; it has "
                            f"{', '.join(ids)}", "controller", "a controller id", cid)

    @property
    def after(self) -> float | None:
        """When "after the load step" starts: ``metrics.after``, else the first event's time."""
        if self.metrics.after is not None:
            return self.metrics.after
        return self.plant.events[0].time if self.plant.events else None


# ---------------------------------------------------------------------------- parsing

def _wrap(path: str, fn, *args, **kwargs):
    """Call a constructor, prefixing its error with the scenario path."""
    try:
        return fn(*args, **kwargs)
    except ScenarioError:
        raise
    except ParameterError as exc:
        msg = str(exc)
        full = f"{path}.{exc.field}" if exc.field and not exc.field.startswith(path) else (exc.field or path)
        if exc.field and msg.startswith(exc.field):
            msg = f"{path}.{msg}" if not msg.startswith(path) else msg
        elif not msg.startswith(path):
            msg = f"{path}: {msg}"
        raise ScenarioError(msg, full, exc.constraint, exc.value) from None
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{path}: {exc}", path, None, None) from None


def _check(table, path, required, optional):
    check_keys(table, path, required, optional, ScenarioError)


_ROBOT_LOADER = ("robot", "urdf", "controlled", "locked", "lock_positions", "tip")
_ROBOT_KEYS = {"type", *_ROBOT_LOADER, "inertia_scale", "payload_mass", "payload_com", "forward_algorithm"}


def _parse_robot(t: dict, path: str, folder, base_spec: dict | None):
    """A robot from ``robot = NAME`` or ``urdf = FILE`` (relative to the scenario's folder), with
    the loader's options and the model's (``inertia_scale``, ``payload_*``, ``forward_algorithm``).
    The plant defaults to the nominal model's robot."""
    from slidingmode.robots import load_robot

    spec = {k: t[k] for k in _ROBOT_LOADER if k in t}
    if "robot" in spec and "urdf" in spec:
        raise ScenarioError(f"{path}: give either robot or urdf, not both", f"{path}.urdf", "one of robot, urdf", None)
    if "robot" not in spec and "urdf" not in spec:
        if base_spec is None:
            raise ScenarioError(f"{path}: a robot needs robot = NAME or urdf = FILE", f"{path}.robot", "required", None)
        spec = {**base_spec, **spec}
    name = spec.get("urdf", spec.get("robot"))
    if not isinstance(name, str):
        raise ScenarioError(f"{path}.{'urdf' if 'urdf' in spec else 'robot'} must be a name or a file, got {name!r}",
                            f"{path}.robot", "a string", name)
    if "urdf" in spec:
        p = Path(name)
        if not p.is_absolute() and folder is not None:
            p = Path(folder) / p
        spec["urdf"] = str(p.resolve())
        name = spec["urdf"]
    options = {k: spec[k] for k in ("controlled", "locked", "lock_positions", "tip") if k in spec}
    chain = _wrap(path, load_robot, name, **options)
    # checked by the chain (as a payload event's are), the message prefixed with the path
    changes = {k: t[k] for k in ("inertia_scale", "payload_mass", "payload_com", "forward_algorithm") if k in t}
    return (_wrap(path, chain.with_params, **changes) if changes else chain), spec


def _parse_model(t, path: str, extra: set[str], folder, base=None, base_spec=None):
    """The arm of ``nominal`` or ``plant``: ``type = "arm2"`` (eq 47) or ``"robot"``."""
    if not isinstance(t, dict):
        raise ScenarioError(f"{path} must be a table, got {t!r}", path, "a table", t)
    kind = t.get("type", "robot" if ("robot" in t or "urdf" in t or base_spec is not None) else "arm2")
    if kind == "arm2":
        if base is not None and not isinstance(base, TwoLinkArm):
            raise ScenarioError(f"{path}.type 'arm2' needs an arm2 nominal model", f"{path}.type", "robot", kind)
        keys = {p.name for p in TwoLinkArm.params}
        _check(t, path, set(), keys | {"type", "scale"} | extra)
        arm = base if base is not None else TwoLinkArm()
        if "scale" in t:
            arm = _wrap(path, arm.scaled, t["scale"])
        values = {k: v for k, v in t.items() if k in keys}
        return (_wrap(path, arm.with_params, **values) if values else arm), None
    if kind == "robot":
        _check(t, path, set(), _ROBOT_KEYS | extra)
        return _parse_robot(t, path, folder, base_spec)
    raise ScenarioError(f"{path}.type must be 'arm2' or 'robot', got {kind!r}{did_you_mean(kind, ('arm2', 'robot'))}",
                        f"{path}.type", "arm2 or robot", kind)


def _parse_plant(t, nominal, nominal_spec, horizon: float, dt: float, folder):
    path = "plant"
    if not isinstance(t, dict):
        raise ScenarioError(f"{path} must be a table, got {t!r}", path, "a table", t)
    model, spec = _parse_model(t, path, {"friction", "disturbance", "events"}, folder, base=nominal,
                               base_spec=nominal_spec)
    n = model.n_joints
    friction = None
    if "friction" in t:
        f = t["friction"]
        if not isinstance(f, dict):
            raise ScenarioError(f"plant.friction must be a table, got {f!r}", "plant.friction", "a table", f)
        f = {"type": "viscous_coulomb", **f}
        from slidingmode.plants.base import Friction

        friction = _wrap("plant.friction", component_from_table, Friction, f, "plant.friction", n, ScenarioError,
                         _search(folder))
    terms = []
    dist = t.get("disturbance", [])
    if not isinstance(dist, list):
        raise ScenarioError(f"plant.disturbance must be an array of tables ([[plant.disturbance]]), got {dist!r}",
                            "plant.disturbance", "an array of tables", dist)
    for i, d in enumerate(dist):
        p = f"plant.disturbance[{i}]"
        _check(d, p, {"joint", "amplitude", "omega"}, {"phase"})
        term = _wrap(p, SinusoidTerm, d["joint"], d["amplitude"], d["omega"], d.get("phase", 0.0))
        if term.joint > n:
            raise ScenarioError(f"{p}.joint must be <= {n} (the arm has {n} joints), got {term.joint}", f"{p}.joint",
                                f"<= {n}", term.joint)
        terms.append(term)
    events = []
    evs = t.get("events", [])
    if not isinstance(evs, list):
        raise ScenarioError(f"plant.events must be an array of tables ([[plant.events]]), got {evs!r}",
                            "plant.events", "an array of tables", evs)
    for i, e in enumerate(evs):
        p = f"plant.events[{i}]"
        _check(e, p, {"time", "set"}, set())
        time = _wrap(f"{p}.time", nonnegative, f"{p}.time", e["time"])
        if time > horizon:
            raise ScenarioError(f"{p}.time must be within the horizon [0, {horizon:g}] s, got {time:g}: the event "
                                "would never happen", f"{p}.time", f"<= {horizon:g}", time)
        k = time / dt
        if not math.isclose(k, round(k), rel_tol=0.0, abs_tol=1e-6):
            raise ScenarioError(f"{p}.time must be a whole multiple of dt = {dt!r} so the event lands on a step "
                                f"boundary, got {time!r} (= {k:.6f} steps)", f"{p}.time", "a multiple of dt", time)
        changes = e["set"]
        if not isinstance(changes, dict) or not changes:
            raise ScenarioError(f"{p}.set must be a non-empty table of parameter = value, got {changes!r}", f"{p}.set",
                                "a table", changes)
        _wrap(f"{p}.set", model.with_params, **changes)  # the values as the plant's own fields
        events.append(ParameterEvent(time, changes))
    return _wrap(path, TruePlant, model, friction, SinusoidalDisturbance(tuple(terms)), tuple(events)), spec


def _parse_reference(t, n: int) -> Reference:
    _check(t, "reference", {"joints"}, set())
    js = t["joints"]
    if not isinstance(js, list):
        raise ScenarioError(f"reference.joints must be an array of tables ([[reference.joints]]), got {js!r}",
                            "reference.joints", "an array of tables", js)
    if len(js) != n:
        raise ScenarioError(f"reference.joints must list {n} joints (one per joint of the arm), got {len(js)}",
                            "reference.joints", f"{n} entries", len(js))
    joints = []
    for i, j in enumerate(js):
        p = f"reference.joints[{i}]"
        _check(j, p, set(), {"offset", "exponentials", "sinusoids", "quintic"})
        rows = {}
        for key, sizes, what in (("exponentials", (2,), "[coef, rate]"),
                                 ("sinusoids", (3, 4), "[amplitude, omega, phase] or [amplitude, omega, phase, t_on]")):
            v = j.get(key, [])
            if not isinstance(v, list) or any(not isinstance(x, list) for x in v):
                raise ScenarioError(f"{p}.{key} must be a list of {what}, got {v!r}", f"{p}.{key}", "a list", v)
            for k, x in enumerate(v):
                if len(x) not in sizes:
                    raise ScenarioError(f"{p}.{key}[{k}] must be {what}, got {x!r}", f"{p}.{key}[{k}]", what, x)
            rows[key] = tuple(tuple(x) for x in v)
        qu = j.get("quintic", [])
        if not isinstance(qu, list) or (qu and len(qu) != 3):
            raise ScenarioError(f"{p}.quintic must be [q_end, t_start, duration], got {qu!r}", f"{p}.quintic",
                                "three numbers", qu)
        joints.append(_wrap(p, JointReference, j.get("offset", 0.0), rows["exponentials"], rows["sinusoids"],
                            tuple(qu)))
    return _wrap("reference", Reference, tuple(joints))


def _search(folder) -> tuple:
    return (Path(folder),) if folder is not None else ()


def _parse_observer(t, path: str, n: int, folder):
    if t is None:
        return NoObserver()
    if not isinstance(t, dict) or "type" not in t:
        raise ScenarioError(f"{path} must be a table with a type, e.g. {{type = \"ndob\", Lambda = [20.0, 20.0]}}, "
                            f"got {t!r}", f"{path}.type", "a table with a type", t)
    return _wrap(path, component_from_table, Observer, t, path, n, ScenarioError, _search(folder))


def _parse_controller(t, i: int, n: int, folder, ids_seen=()) -> ControllerSpec:
    if not isinstance(t, dict):
        raise ScenarioError(f"controllers[{i}] must be a table, got {t!r}", f"controllers[{i}]", "a table", t)
    cid = t.get("id")
    path = f"controllers.{cid}" if isinstance(cid, str) and cid.isidentifier() else f"controllers[{i}]"
    if not isinstance(cid, str) or not cid.isidentifier():
        raise ScenarioError(f"{path}.id must be an identifier such as 'rnftsmc', got {cid!r}", f"{path}.id",
                            "an identifier", cid)
    if cid in ids_seen:
        raise ScenarioError(f"controllers: the id {cid!r} is used twice; ids must be unique", f"{path}.id", "unique",
                            cid)
    if "law" not in t:
        raise ScenarioError(f"{path}: missing required key 'law'", f"{path}.law", "required", None)
    cls = _wrap(f"{path}.law", resolve_kind, "law", t["law"], f"{path}.law", ControlLaw, ScenarioError,
                _search(folder))
    common = {"id", "law", "label", "observer", "paper", "source"}
    controller = _wrap(path, cls.from_table, {k: v for k, v in t.items() if k not in common}, path, n,
                       ScenarioError, (), _search(folder))
    observer = _parse_observer(t.get("observer"), f"{path}.observer", n, folder)
    paper = t.get("paper", {})
    _check(paper, f"{path}.paper", set(), {"iae", "itae"})
    piae = _wrap(f"{path}.paper.iae", joint_vector, f"{path}.paper.iae", paper["iae"], n) if "iae" in paper else None
    pitae = (_wrap(f"{path}.paper.itae", joint_vector, f"{path}.paper.itae", paper["itae"], n)
             if "itae" in paper else None)
    for key in ("label", "source"):
        if key in t and not isinstance(t[key], str):
            raise ScenarioError(f"{path}.{key} must be a string, got {t[key]!r}", f"{path}.{key}", "a string", t[key])
    label = str(t.get("label", controller.describe()))
    if controller.reconstruction and "reconstruction" not in label.lower():
        label += " (reconstruction)"
    return ControllerSpec(cid, label, controller, observer, piae, pitae, str(t.get("source", cls.source)))


_SIM_KEYS = {"horizon", "dt", "method", "control_period", "log_interval", "max_abs", "max_state", "max_torque",
             "torque_limit", "delay", "q_noise", "q_quantum", "velocity_filter", "seed"}
_TOP = {"name", "description", "simulation", "initial", "nominal", "plant", "reference", "controllers", "metrics",
        "figures", "sweep", "tuning"}


def check_control_mode(spec: ControllerSpec, options) -> None:
    """A law defined for sampled control only (or continuous only) in a scenario of the other mode
    is refused by its field."""
    mode = "sampled" if options.sampled else "continuous"
    if mode not in spec.controller.modes:
        raise ScenarioError(f"controllers.{spec.id}.law: {type(spec.controller).__name__} is defined for "
                            f"{' and '.join(spec.controller.modes)} control only; set simulation.control_period",
                            f"controllers.{spec.id}.law", "a control mode", mode)


def scenario_from_dict(d: dict, name: str = "scenario", folder=None, origin: str = "", text: str = "") -> Scenario:
    _check(d, "scenario", {"simulation", "initial", "nominal", "plant", "reference", "controllers"}, _TOP)
    for key in ("name", "description"):
        if key in d and not isinstance(d[key], str):
            raise ScenarioError(f"{key} must be a string, got {d[key]!r}", key, "a string", d[key])
    if "name" in d and (d["name"].strip() in ("", ".", "..") or any(c in d["name"] for c in "/\\\0")):
        # the default output folder is results/<name>: a name is one folder's, inside it
        raise ScenarioError(f"name must be a non-empty name without a path separator (the default output folder "
                            f"is results/<name>), got {d['name']!r}", "name", "a folder name", d["name"])
    sim = d["simulation"]
    _check(sim, "simulation", {"horizon"}, _SIM_KEYS - {"horizon"})
    cp = sim.get("control_period", 0.0)
    if not isinstance(cp, int | float) or isinstance(cp, bool) or not math.isfinite(cp) or cp < 0:
        raise ScenarioError(f"simulation.control_period must be >= 0 (0 = continuous-time control), got {cp!r}",
                            "simulation.control_period", ">= 0", cp)
    opts = {k: sim[k] for k in _SIM_KEYS - {"horizon", "control_period"} if k in sim}
    options = _wrap("simulation", SimOptions, control_period=None if cp == 0 else float(cp), **opts)
    horizon = _wrap("simulation.horizon", positive, "simulation.horizon", sim["horizon"])
    _wrap("simulation", options.steps_per, "horizon", horizon)
    nominal, nominal_spec = _parse_model(d["nominal"], "nominal", set(), folder)
    if isinstance(d["nominal"], dict) and "scale" in d["nominal"]:
        raise ScenarioError("nominal: 'scale' belongs to the plant (the nominal model is what the controller knows)",
                            "nominal.scale", "absent", d["nominal"]["scale"])
    n = nominal.n_joints
    _wrap("simulation", options.check_log, horizon, n)
    _wrap("simulation", options.knobs, n)  # per-joint settings (torque_limit, q_noise, q_quantum): n of them
    plant, plant_spec = _parse_plant(d["plant"], nominal, nominal_spec, horizon, options.dt, folder)
    if plant.n_joints != n:
        raise ScenarioError(f"plant has {plant.n_joints} joints, the nominal model {n}", "plant", f"{n} joints",
                            plant.n_joints)
    ini = d["initial"]
    _check(ini, "initial", {"q", "qd"}, set())
    q0 = _wrap("initial.q", joint_vector, "initial.q", ini["q"], n)
    qd0 = _wrap("initial.qd", joint_vector, "initial.qd", ini["qd"], n)
    reference = _parse_reference(d["reference"], n)
    ctrls = d["controllers"]
    if not isinstance(ctrls, list) or not ctrls:
        raise ScenarioError("controllers must be a non-empty array of tables ([[controllers]])", "controllers",
                            "a non-empty array", ctrls)
    specs: list[ControllerSpec] = []
    for i, c in enumerate(ctrls):
        specs.append(_parse_controller(c, i, n, folder, [s.id for s in specs]))
        check_control_mode(specs[-1], options)
    ids = [c.id for c in specs]
    m = d.get("metrics", {})
    _check(m, "metrics", set(), {"after", "convergence_tol", "reaching_tol"})
    metrics = _wrap("metrics", MetricSettings, **m)
    if metrics.after is not None and metrics.after > horizon:
        raise ScenarioError(f"metrics.after must be within the horizon [0, {horizon:g}] s, got {metrics.after:g}",
                            "metrics.after", f"<= {horizon:g}", metrics.after)
    figs = d.get("figures", {})
    _check(figs, "figures", set(), {"controllers"})
    fig_ids = figs.get("controllers", [])
    if not isinstance(fig_ids, list):
        raise ScenarioError(f"figures.controllers must be a list of controller ids, got {fig_ids!r}",
                            "figures.controllers", "a list", fig_ids)
    for c in fig_ids:
        if c not in ids:
            raise ScenarioError(f"figures.controllers: {c!r} is not a controller of this scenario{did_you_mean(c, ids)}"
                                f" ({', '.join(ids)})", "figures.controllers", "a controller id", c)
    from slidingmode.sampling import parse_sweep

    sweep = _wrap("sweep", parse_sweep, d.get("sweep", {}), plant.model)
    tuning = d.get("tuning", {})
    _check(tuning, "tuning", set(), {"itae", "chattering", "torque", "penalty", "samples"})
    out = {}
    for k, v in tuning.items():
        if k == "samples":
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ScenarioError(f"tuning.samples must be an integer >= 0, got {v!r}", "tuning.samples", ">= 0", v)
            out[k] = v
        else:
            out[k] = _wrap(f"tuning.{k}", nonnegative, f"tuning.{k}", v)
    robots = tuple((k, s) for k, s in (("nominal", nominal_spec), ("plant", plant_spec)) if s is not None)
    return Scenario(str(d.get("name", name)), str(d.get("description", "")), horizon, options, q0, qd0,
                    nominal, plant, reference, tuple(specs), metrics, tuple(fig_ids), sweep, out, robots, origin, text,
                    None if folder is None else str(folder))


def read_text(source) -> tuple[str, str, Path | None, str]:
    """``(text, name, folder, origin)`` of a built-in scenario name or a scenario file; every way a
    file can be unreadable is one :class:`ScenarioError` line."""
    if isinstance(source, str) and source in BUILTIN and not Path(source).exists():
        text = resources.files("slidingmode.scenarios").joinpath(f"{source}.toml").read_text(encoding="utf-8")
        return text, source, None, f"builtin:{source}"
    path = Path(source)
    where = str(source)
    if not path.exists():
        hint = did_you_mean(str(source), BUILTIN)
        raise ScenarioError(f"scenario {where!r} is neither a built-in scenario ({', '.join(BUILTIN)}) nor a file"
                            f"{hint}", "scenario", "a built-in name or a file", where)
    if path.is_dir():
        raise ScenarioError(f"scenario {where!r} is a folder, not a TOML file", "scenario", "a file", where)
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise ScenarioError(f"scenario {where!r} is {size / 2**20:.1f} MiB; a scenario file is at most "
                                f"{MAX_BYTES // 2**20} MiB", "scenario", f"<= {MAX_BYTES} bytes", size)
        with open(path, "rb") as f:
            data = f.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario {where!r}: {exc.strerror or exc}", "scenario", "readable",
                            where) from None
    if len(data) > MAX_BYTES:
        raise ScenarioError(f"scenario {where!r} is larger than {MAX_BYTES // 2**20} MiB", "scenario", "small", where)
    nul = data.find(b"\x00")
    if nul >= 0:
        raise ScenarioError(f"scenario {where!r} is a binary file, not TOML text (a NUL byte at offset {nul})",
                            "scenario", "UTF-8 text", where)
    try:
        text = data.decode("utf-8-sig")  # a byte-order mark (as some Windows editors write) is not TOML's
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise ScenarioError(f"scenario {where!r} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
                            f"{exc.start}, line {line})", "scenario", "UTF-8 text", where) from None
    return text, path.stem, path.resolve().parent, str(path.resolve())


#: the first line of a run folder's ``scenario.toml``: the folder its scenario was loaded from
FOLDER_LINE = "# scenario folder: "


def recorded_folder(text: str) -> str | None:
    """The folder named by a :data:`FOLDER_LINE` heading ``text``, if it names one that exists."""
    import json

    first = text.split("\n", 1)[0]
    if not first.startswith(FOLDER_LINE):
        return None
    try:
        folder = json.loads(first[len(FOLDER_LINE):])
    except ValueError:
        return None
    return folder if isinstance(folder, str) and Path(folder).is_dir() else None


def load_scenario(source) -> Scenario:
    """Load a built-in scenario by name (``"sun2022"``) or a TOML file by path. A run folder's
    ``scenario.toml`` (headed by the folder its scenario came from) finds its user modules and
    relative files there, so a run can be rerun or redrawn from its folder; any other file,
    beside itself."""
    text, name, folder, origin = read_text(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}", "scenario", "valid TOML", None) from None
    return scenario_from_dict(data, name, recorded_folder(text) or folder, origin, text)


# ---------------------------------------------------------------------------- dumping

def _arm_dict(arm, spec) -> dict:
    if isinstance(arm, TwoLinkArm):
        return {"type": "arm2", **arm.table()}
    out = {"type": "robot", **{k: (list(v) if isinstance(v, tuple) else v) for k, v in (spec or {}).items()}}
    out.update({"inertia_scale": arm.inertia_scale, "payload_mass": arm.payload_mass,
                "payload_com": list(arm.payload_com), "forward_algorithm": arm.forward_algorithm})
    if "robot" not in out and "urdf" not in out:
        out["robot"] = arm.name
    return out


def _plain(v):
    return list(v) if isinstance(v, tuple) else v


def _observer_dict(o) -> dict:
    if isinstance(o, NoObserver):
        return {"type": "none"}
    return {"type": kind_name(type(o)), **o.table()}


def scenario_to_dict(sc: Scenario) -> dict:
    o = sc.options
    robots = dict(sc.robots)
    sim = {"horizon": sc.horizon, "dt": o.dt, "method": o.method, "control_period": o.control_period or 0.0,
           "log_interval": o.log_interval, "max_abs": o.max_abs, "max_state": o.max_state, "max_torque": o.max_torque,
           "delay": o.delay, "q_noise": _plain(o.q_noise), "q_quantum": _plain(o.q_quantum), "seed": o.seed}
    if o.torque_limit is not None:
        sim["torque_limit"] = _plain(o.torque_limit)
    if o.velocity_filter is not None:
        sim["velocity_filter"] = o.velocity_filter
    friction = sc.plant.friction
    d: dict = {
        "name": sc.name,
        "description": sc.description,
        "simulation": sim,
        "initial": {"q": list(sc.q0), "qd": list(sc.qd0)},
        "nominal": _arm_dict(sc.nominal, robots.get("nominal")),
        "plant": {
            **_arm_dict(sc.plant.model, robots.get("plant")),
            "friction": ({"type": kind_name(type(friction))} if not isinstance(friction, ViscousCoulombFriction)
                         else {}) | {k: _plain(v) for k, v in friction.resolved(sc.plant.n_joints).table().items()},
            "disturbance": [{"joint": t.joint, "amplitude": t.amplitude, "omega": t.omega, "phase": t.phase}
                            for t in sc.plant.disturbance.terms],
            "events": [{"time": e.time, "set": dict(e.set)} for e in sc.plant.events],
        },
        "reference": {"joints": [{"offset": j.offset, "exponentials": [list(x) for x in j.exponentials],
                                  "sinusoids": [list(x) for x in j.sinusoids],
                                  **({"quintic": list(j.quintic)} if j.quintic else {})}
                                 for j in sc.reference.joints]},
        "metrics": {"convergence_tol": sc.metrics.convergence_tol, "reaching_tol": sc.metrics.reaching_tol,
                    **({"after": sc.metrics.after} if sc.metrics.after is not None else {})},
        "figures": {"controllers": list(sc.figure_controllers)},
        "controllers": [],
    }
    if sc.sweep:
        d["sweep"] = {k: v.to_dict() for k, v in sc.sweep.items() if not k.startswith("plant.")}
        single = {k.split(".", 1)[1]: v.to_dict() for k, v in sc.sweep.items() if k.startswith("plant.")}
        if single:
            d["sweep"]["plant"] = single
    if sc.tuning:
        d["tuning"] = dict(sc.tuning)
    for c in sc.controllers:
        t = {"id": c.id, "label": c.label, "law": kind_name(type(c.controller)), "source": c.source,
             **c.controller.table(), "observer": _observer_dict(c.observer)}
        paper = {}
        if c.paper_iae is not None:
            paper["iae"] = list(c.paper_iae)
        if c.paper_itae is not None:
            paper["itae"] = list(c.paper_itae)
        if paper:
            t["paper"] = paper
        d["controllers"].append(t)
    return d


def dump_toml(sc: Scenario) -> str:
    return tomli_w.dumps(scenario_to_dict(sc))


def paper_differences(sc: Scenario) -> list[str]:
    """The dotted fields in which ``sc``'s runs differ from those of the paper's benchmark as shipped
    (``sun2022``): the simulation, initial state, models, plant and reference, and each controller
    against the paper's controller of the same id (gains, switching, observer; a controller the
    paper's scenario does not have is listed by its id). ``[]``: the paper's own runs (or a subset
    of its controllers). Names, labels, figures, sweeps and tuning do not change a run."""
    paper = scenario_to_dict(load_scenario("sun2022"))
    mine = scenario_to_dict(sc)
    diffs: list[str] = []

    def walk(a, b, path):
        if isinstance(a, dict) and isinstance(b, dict):
            for k in sorted(set(a) | set(b)):
                walk(a.get(k), b.get(k), f"{path}.{k}" if path else k)
        elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b) and any(isinstance(x, dict) for x in a):
            for i, (x, y) in enumerate(zip(a, b, strict=True)):
                walk(x, y, f"{path}[{i}]")
        elif a != b:
            diffs.append(path)

    for key in ("simulation", "initial", "nominal", "plant", "reference"):
        walk(mine.get(key), paper.get(key), key)
    theirs = {c["id"]: c for c in paper["controllers"]}

    def run_relevant(c):
        return {k: v for k, v in c.items() if k not in ("label", "source", "paper")}

    for c in mine["controllers"]:
        if c["id"] in theirs:
            walk(run_relevant(c), run_relevant(theirs[c["id"]]), f"controllers.{c['id']}")
        else:
            diffs.append(f"controllers.{c['id']}")
    return diffs
