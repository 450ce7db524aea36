"""Property-based tests (hypothesis) over the scenario schema.

- Generated valid scenarios load, dump and load again to an equal object; a few of them run a
  short horizon to the end through the whole pipeline (runs, metrics, report), where a run that
  diverges is a reported outcome, never an exception.
- Generated invalid scenarios (wrong types, out-of-range values, unknown keys, wrong shapes, bytes)
  raise the package's own error, naming the field, and nothing else.

The structures the runs draw from are few (so they share compiled loops); the values are free.
"""

import copy
import math
import tomllib
from importlib import resources

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from slidingmode.errors import ParameterError, ScenarioError  # noqa: E402
from slidingmode.scenario import dump_toml, load_scenario, scenario_from_dict  # noqa: E402

BASE = tomllib.loads(resources.files("slidingmode.scenarios").joinpath("sun2022.toml").read_text())
LAW_KEYS = {c["id"]: c for c in BASE["controllers"]}

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
pos = st.floats(min_value=1e-3, max_value=1e3, allow_nan=False)


def _switching():
    return st.one_of(
        st.just({"type": "sign"}),
        st.builds(lambda e, w: {"type": "sat", "eps": e, "elementwise": w}, pos, st.booleans()),
        st.builds(lambda r, s, e, w: {"type": "robust_sat", "rho": r, "sigma": s, "eps": e, "elementwise": w},
                  st.floats(0.5, 3.0), pos, pos, st.booleans()),
        st.builds(lambda p: {"type": "tanh", "phi": p}, pos),
        st.builds(lambda d, w: {"type": "fraction", "delta": d, "elementwise": w}, pos, st.booleans()),
    )


def _observer():
    return st.one_of(
        st.just({"type": "none"}),
        st.builds(lambda a, b, s: {"type": "ndob", "Lambda": [a, b], "start": s}, pos, pos,
                  st.sampled_from(["zero", "no_estimate"])),
        st.builds(lambda w, v: {"type": "eso", "omega": w, "velocity": v}, st.floats(1.0, 200.0),
                  st.sampled_from(["measured", "estimate"])),
    )


@st.composite
def nftsm_gains(draw):
    beta = [draw(st.floats(1.01, 1.99)) for _ in range(2)]
    return {"K1": [draw(pos), draw(pos)], "K2": [draw(pos), draw(pos)],
            "alpha": [b + draw(st.floats(0.01, 2.0)) for b in beta], "beta": beta}


@st.composite
def controllers(draw):
    """One controller table of a built-in law, its gains drawn inside their declared constraints."""
    law = draw(st.sampled_from(["nftsmc", "tsmc", "smc", "yang2011", "boukattaya2018", "ctc_pd"]))
    t = {"id": draw(st.sampled_from(["a", "b", "c_1", "rnftsmc"])), "law": law}
    if law in ("nftsmc", "yang2011", "boukattaya2018"):
        t.update(draw(nftsm_gains()))
    if law == "tsmc":
        t.update({"K3": [draw(pos), draw(pos)], "beta1": [draw(st.floats(0.51, 0.99)) for _ in range(2)],
                  "e_floor": draw(st.floats(1e-9, 1e-3))})
    if law == "smc":
        t["Lambda"] = [draw(pos), draw(pos)]
    if law in ("nftsmc", "tsmc", "smc"):
        t.update({"K": [draw(pos), draw(pos)], "H": [draw(pos), draw(pos)], "switching": draw(_switching())})
    if law == "yang2011":
        t.update({"K": [draw(pos), draw(pos)], "eta": [draw(pos), draw(pos)],
                  "b": [draw(st.floats(0.0, 20.0)) for _ in range(3)], "switching": draw(_switching())})
    if law == "boukattaya2018":
        t.update({"K": [draw(pos), draw(pos)], "mu": [draw(pos) for _ in range(3)],
                  "variant": draw(st.sampled_from(["joint", "norm"])), "switching": draw(_switching())})
    if law == "ctc_pd":
        t.update({"Kp": [draw(pos), draw(pos)], "Kd": [draw(pos), draw(pos)]})
    t["observer"] = draw(_observer())
    return t


@st.composite
def valid_scenarios(draw):
    d = copy.deepcopy(BASE)
    dt = draw(st.sampled_from([1e-4, 2e-4, 5e-4, 1e-3]))
    steps = draw(st.integers(1, 5000))
    d["simulation"].update({"dt": dt, "horizon": steps * dt, "log_interval": dt * draw(st.integers(1, 20)),
                            "method": draw(st.sampled_from(["rk4", "euler"]))})
    if draw(st.booleans()):
        d["simulation"]["control_period"] = dt * draw(st.integers(1, 10))
    d["initial"] = {"q": [draw(st.floats(-3, 3)), draw(st.floats(-3, 3))],
                    "qd": [draw(st.floats(-3, 3)), draw(st.floats(-3, 3))]}
    d["plant"]["scale"] = draw(st.floats(0.2, 5.0))
    d["plant"]["friction"] = {"viscous": [draw(st.floats(0, 20)) for _ in range(2)],
                              "coulomb": [draw(st.floats(0, 20)) for _ in range(2)]}
    for term in d["plant"]["disturbance"]:
        term["amplitude"] = draw(st.floats(-10, 10))
    d["plant"]["events"] = [{"time": dt * draw(st.integers(0, steps)), "set": {"m2": draw(st.floats(0.1, 10.0))}}
                            for _ in range(draw(st.integers(0, 2)))]
    d["metrics"] = {"convergence_tol": draw(st.floats(1e-6, 1.0)), "reaching_tol": draw(st.floats(1e-6, 1.0))}
    ctrls = draw(st.lists(controllers(), min_size=1, max_size=3, unique_by=lambda c: c["id"]))
    d["controllers"] = ctrls
    d["figures"] = {"controllers": [ctrls[0]["id"]]}
    d.pop("sweep")
    return d


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid_scenarios())
def test_valid_scenarios_load_dump_and_load_again_equal(d):
    sc = scenario_from_dict(d, "generated")
    again = scenario_from_dict(tomllib.loads(dump_toml(sc)), "generated")
    assert again == sc
    assert dump_toml(again) == dump_toml(sc)


# ------------------------------------------------------------------ invalid scenarios

def _paths(d, prefix=()):
    """Every (path, value) of a nested dict/list."""
    if isinstance(d, dict):
        for k, v in d.items():
            yield (*prefix, k), v
            yield from _paths(v, (*prefix, k))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield (*prefix, i), v
            yield from _paths(v, (*prefix, i))


LEAVES = [p for p, v in _paths(BASE) if not isinstance(v, dict | list)]
TABLES = [p for p, v in _paths(BASE) if isinstance(v, dict)] + [()]
BAD_VALUES = st.one_of(st.just(None), st.just(-1.0), st.just(0.0), st.just(float("nan")), st.just(float("inf")),
                       st.just("text"), st.just([]), st.just([1.0, 2.0, 3.0, 4.0]), st.just({"x": 1}),
                       st.just(True), st.just(10**30), st.just([[1.0]]), st.just(-1e300))


def _set(d, path, value):
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(LEAVES), BAD_VALUES)
def test_a_bad_value_is_the_packages_error_or_accepted(path, value):
    """Any leaf set to a wrong type or an out-of-range number: either it is still valid (e.g. 0.0
    where 0 is allowed) or the package's own error, never another exception."""
    d = copy.deepcopy(BASE)
    _set(d, path, value)
    try:
        scenario_from_dict(d, "mutated")
    except ScenarioError as exc:
        assert "\n" not in str(exc) and exc.field  # one line, with the field's path
    except ParameterError as exc:  # pragma: no cover - every scenario error is a ScenarioError
        pytest.fail(f"{path}: a ParameterError escaped as such: {exc}")


#: per table of the file, every key the resolved form (defaults written out) has there
KNOWN = {p: set(v) for p, v in _paths(tomllib.loads(dump_toml(load_scenario("sun2022")))) if isinstance(v, dict)}


#: identifiers drawn directly (a filter over arbitrary text discarded most draws and failed
#: Hypothesis's filter_too_much health check now and then); the filter drops the ~10 % that
#: ``\w`` admits but ``str.isidentifier`` does not
IDENTIFIERS = st.from_regex(r"[^\W\d]\w{0,11}", fullmatch=True).filter(str.isidentifier)


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(TABLES), IDENTIFIERS)
def test_an_unknown_key_is_named(path, key):
    d = copy.deepcopy(BASE)
    table = d
    for k in path:
        table = table[k]
    if key in table or key in KNOWN.get(path, ()):  # a real key the file leaves at its default
        return
    table[key] = 1.0
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(d, "mutated")
    assert repr(key) in str(info.value) or key in str(info.value)


@settings(max_examples=150, deadline=None)
@given(st.binary(min_size=1, max_size=400))
def test_bytes_are_the_packages_error(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("bytes") / "s.toml"
    p.write_bytes(data)
    try:
        load_scenario(p)
    except ScenarioError as exc:
        assert "\n" not in str(exc)


def test_a_scenario_file_that_is_not_one_is_one_line(tmp_path):
    cases = {
        "missing": (tmp_path / "nope.toml", r"is neither a built-in scenario"),
        "folder": (tmp_path, r"is a folder, not a TOML file"),
    }
    (tmp_path / "bin.toml").write_bytes(b"name = 'x'\x00\x01")
    cases["binary"] = (tmp_path / "bin.toml", r"is a binary file, not TOML text \(a NUL byte at offset 10\)")
    (tmp_path / "latin.toml").write_bytes("name = 'caf\xe9'".encode("latin-1"))
    cases["latin-1"] = (tmp_path / "latin.toml", r"is not UTF-8 text \(byte 0xe9 at offset 11, line 1\)")
    big = tmp_path / "big.toml"
    with open(big, "wb") as f:
        f.truncate(2 << 20)
    cases["big"] = (big, r"is 2.0 MiB; a scenario file is at most 1 MiB")
    for name, (path, pattern) in cases.items():
        with pytest.raises(ScenarioError, match=pattern):
            load_scenario(path)
        assert name


def test_near_misses_are_suggested():
    d = copy.deepcopy(BASE)
    d["controllers"][0]["switching"]["type"] = "sgn"
    with pytest.raises(ScenarioError, match=r"controllers.rnftsmc.switching.type must be one of .*got 'sgn' "
                                            r"\(did you mean 'sign'\?\)"):
        scenario_from_dict(d)
    d = copy.deepcopy(BASE)
    d["controllers"][0]["law"] = "nftmsc"
    with pytest.raises(ScenarioError, match=r"did you mean 'nftsmc'"):
        scenario_from_dict(d)
    d = copy.deepcopy(BASE)
    d["figures"]["controllers"] = ["rnftmsc"]
    with pytest.raises(ScenarioError, match=r"did you mean 'rnftsmc'"):
        scenario_from_dict(d)
    d = copy.deepcopy(BASE)
    d["controllers"][0]["observer"]["type"] = "ndbo"
    with pytest.raises(ScenarioError, match=r"controllers.rnftsmc.observer.type .*did you mean 'ndob'"):
        scenario_from_dict(d)


def test_events_are_checked_against_the_horizon_and_the_plant():
    d = copy.deepcopy(BASE)
    d["plant"]["events"][0]["time"] = 25.0
    with pytest.raises(ScenarioError, match=r"plant.events\[0\].time must be within the horizon \[0, 20\] s, got 25"):
        scenario_from_dict(d)
    d = copy.deepcopy(BASE)
    d["plant"]["events"][0]["set"] = {"m2": 0.0}
    with pytest.raises(ScenarioError, match=r"^plant.events\[0\].set.m2 must be > 0, got 0.0$"):
        scenario_from_dict(d)
    d = copy.deepcopy(BASE)
    d["plant"]["events"][0]["set"] = {"mass2": 3.0}
    with pytest.raises(ScenarioError, match=r"plant.events\[0\].set: unknown parameter 'mass2'"):
        scenario_from_dict(d)


# ------------------------------------------------------------------ generated scenarios run to the end

RUN_STRUCTURES = [  # few structures, so the generated runs share compiled loops
    ("nftsmc", {"type": "robust_sat", "rho": 1.0, "sigma": 1e-3, "eps": 1e-3}, {"type": "ndob", "Lambda": [20.0, 20.0]}),
    ("tsmc", {"type": "sign"}, {"type": "none"}),
]


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.integers(1, 400), st.floats(0.5, 2.0), st.floats(-0.5, 0.5), st.floats(1.0, 300.0), st.floats(0.1, 20.0),
       st.booleans())
def test_generated_valid_scenarios_run_to_the_end(tmp_path_factory, steps, scale, dq, K, H, with_event):
    """A short horizon (down to one step), an event or none, gains anywhere in their range: the
    pipeline ends with results (or a reported divergence), metrics and a report."""
    from slidingmode.experiment import run_scenario, write_outputs

    d = copy.deepcopy(BASE)
    horizon = steps * 1e-4
    d["simulation"]["horizon"] = horizon
    d["plant"]["scale"] = scale
    d["initial"]["q"] = [0.8 + dq, 1.5 - dq]
    d["plant"]["events"] = [{"time": round(horizon / 2 / 1e-4) * 1e-4, "set": {"m2": 3.5}}] if with_event else []
    d.pop("metrics")
    ctrls = []
    for i, (law, sw, obs) in enumerate(RUN_STRUCTURES):
        t = copy.deepcopy(LAW_KEYS["rnftsmc" if law == "nftsmc" else law])
        t.pop("paper", None)
        t.update({"id": ["rnftsmc", "other"][i], "K": [K, K], "H": [H, H], "switching": sw, "observer": obs})
        ctrls.append(t)
    d["controllers"] = ctrls
    d["figures"] = {"controllers": ["rnftsmc"]}
    sc = scenario_from_dict(d, "generated")
    run = run_scenario(sc, theory=True, workers=1)
    assert set(run.results) | set(run.failed) == {"rnftsmc", "other"}
    for r in run.results.values():
        assert r.t[-1] == pytest.approx(horizon) and np.all(np.isfinite(r.q))
    out = tmp_path_factory.mktemp("run") / "out"
    paths = write_outputs(run, out, figures=False)
    report = paths["report"].read_text()
    assert report.startswith("# ")
    if not with_event:
        assert math.isnan(run.metrics.get("rnftsmc", {"max_abs_error_after": [math.nan]})["max_abs_error_after"][0])
