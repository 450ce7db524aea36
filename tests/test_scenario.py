"""Scenario files: round trip, and errors that name the field."""

import tomllib

import pytest

from slidingmode.errors import ParameterError
from slidingmode.scenario import ScenarioError, dump_toml, load_scenario, scenario_from_dict
from tests.conftest import short_sun2022_dict


def test_resolved_toml_round_trips(sun2022, tmp_path):
    text = dump_toml(sun2022)
    p = tmp_path / "s.toml"
    p.write_text(text)
    again = load_scenario(p)
    assert dump_toml(again) == text
    assert again.plant.model.m1 == pytest.approx(0.6) and again.plant.events[0].set == {"m2": 3.5}
    assert again.controller("rnftsmc").observer.Lambda == (20.0, 20.0)


def _base():
    from importlib import resources

    return tomllib.loads(resources.files("slidingmode.scenarios").joinpath("sun2022.toml").read_text())


def test_unknown_key_is_named():
    d = _base()
    d["plant"]["friction"]["viscus"] = [1.0, 1.0]
    with pytest.raises(ScenarioError, match=r"plant.friction: unknown key 'viscus' \(did you mean 'viscous'\?\); "
                                            r"known keys: coulomb, viscous"):
        scenario_from_dict(d)
    d = _base()
    d["controllers"][0]["Kk"] = 3
    with pytest.raises(ScenarioError, match=r"controllers.rnftsmc: unknown key 'Kk'"):
        scenario_from_dict(d)


def test_bad_value_is_named():
    d = _base()
    d["controllers"][1]["K2"] = [1.0, -1.0]
    with pytest.raises(ScenarioError, match=r"^controllers.nftsmc.K2\[1\] must be > 0, got -1.0$"):
        scenario_from_dict(d)
    d = _base()
    d["controllers"][0]["switching"]["sigma"] = 0
    with pytest.raises(ScenarioError, match=r"^controllers.rnftsmc.switching.sigma must be > 0, got 0.0$"):
        scenario_from_dict(d)
    d = _base()
    d["plant"]["events"][0]["time"] = 10.00005
    with pytest.raises(ScenarioError, match=r"events\[0\].time must be a whole multiple of dt"):
        scenario_from_dict(d)
    d = _base()
    d["initial"]["q"] = [0.8]
    with pytest.raises(ScenarioError, match=r"initial.q must have 2 entries"):
        scenario_from_dict(d)
    d = _base()
    d["controllers"][0]["K1"] = [1.0, 1.0, 1.0]  # the arm's joints decide, not the first list read
    with pytest.raises(ScenarioError, match=r"^controllers.rnftsmc.K1 must have 2 entries \(one per joint of the arm\), "
                                            r"got 3$"):
        scenario_from_dict(d)
    for name in ("../../escaped", "", " ", "..", "a/b"):  # the default output folder is results/<name>
        d = _base()
        d["name"] = name
        with pytest.raises(ScenarioError, match=r"^name must be a non-empty name without a path separator"):
            scenario_from_dict(d)
    d = _base()
    d["simulation"]["horizon"] = 1e12  # a log of 1e15 instants: refused before it is allocated
    with pytest.raises(ScenarioError, match=r"^simulation.horizon: a log of 1e\+15 instants would take about .* GiB"):
        scenario_from_dict(d)


def test_a_users_class_with_a_builtins_id_does_not_replace_the_builtin():
    """A class outside the package is named ``module:Class``; its ``id`` never takes a
    built-in's place in the registry (which would change every scenario in the process)."""
    from slidingmode.control import NFTSMC
    from slidingmode.params import kind_name, registry
    from slidingmode.scenario import load_scenario

    class Mine(NFTSMC):
        id = "nftsmc"

    assert registry("law")["nftsmc"] is NFTSMC
    assert type(load_scenario("sun2022").controller("rnftsmc").controller) is NFTSMC
    assert kind_name(Mine) == f"{__name__}:{Mine.__qualname__}"


@pytest.mark.parametrize("key,value,message", [
    ("q_noise", -1.0, "simulation.q_noise must be >= 0, got -1.0"),
    ("seed", 2**32, "simulation.seed must be an integer in [0, 4294967295], got 4294967296"),
    ("max_abs", 0.0, "simulation.max_abs must be > 0, got 0.0"),
    ("torque_limit", [1.0, -2.0], "simulation.torque_limit[1] must be > 0, got -2.0"),
])
def test_simulation_options_name_their_dotted_path(key, value, message):
    """The shared checks carry their field, so every message gives the dotted path (it was
    ``simulation: q_noise must ...``), with the constraint and the value in the error's fields."""
    from tests.conftest import short_sun2022_dict

    d = short_sun2022_dict(0.1, ("rnftsmc",))
    d["simulation"][key] = value
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(d)
    assert str(info.value) == message
    assert info.value.field == message.split(" must")[0]
    assert info.value.value == (value[1] if isinstance(value, list) else value)


def _set(d, path, value):
    *head, last = path
    for k in head:
        d = d[k]
    d[last] = value


@pytest.mark.parametrize("path, value, message", [
    (("simulation", "method"), ["rk4"], "simulation.method must be one of ['euler', 'rk4'], got ['rk4']"),
    (("simulation", "q_noise"), [[0.001], [0.001]], "simulation.q_noise[0] must be a number, got [0.001]"),
    (("simulation", "torque_limit"), [1.0, 2.0, 3.0], "simulation.torque_limit must have 2 entries (one per joint)"),
    (("simulation", "torque_limit"), "big", "simulation.torque_limit must be a number, got 'big'"),
    (("plant", "scale"), -1.0, "plant.scale must be > 0, got -1.0"),
    (("plant", "disturbance", 0, "joint"), 0, "plant.disturbance[0].joint must be an integer >= 1, got 0"),
    (("plant", "events", 0, "set"), {"M2": 3.5}, "unknown parameter 'M2' of TwoLinkArm (did you mean 'm2'?)"),
    (("controllers", 0, "beta"), [2.5, 2.5], "controllers.rnftsmc.beta[0] must satisfy 1 < beta < 2, got 2.5"),
])
def test_messages_name_the_value_that_is_wrong_by_its_dotted_path(path, value, message):
    """Seen off the path: 'simulation: unhashable type', 'plant.scale.scale', a nested q_noise
    flattened or failing in float(), and beta = 2.5 reported as alpha < beta."""
    d = short_sun2022_dict(0.1, ("rnftsmc",))
    d["plant"]["disturbance"] = d["plant"].get("disturbance") or [{"joint": 1, "amplitude": 0.5, "omega": 1.0}]
    _set(d, path, value)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(d)
    assert message in str(info.value) and "\n" not in str(info.value), str(info.value)


@pytest.mark.parametrize("where, value, message", [
    ("event", [0.1, 0.2], "plant.events[0].set.payload_com must have 3 entries (x, y, z in m), got 2: [0.1, 0.2]"),
    ("event", 0.1, "plant.events[0].set.payload_com must be a list of 3 numbers (x, y, z in m), got 0.1"),
    ("nominal", [0.0, 0.0, float("nan")], "nominal.payload_com[2] must be finite, got nan"),
])
def test_a_payload_com_is_a_point(where, value, message):
    """A two-entry payload_com in an event was numpy's broadcast error, as an internal error."""
    import tomllib

    from slidingmode.scenario import dump_toml

    d = tomllib.loads(dump_toml(load_scenario("panda")))
    if where == "event":
        d["plant"]["events"][0]["set"]["payload_com"] = value
    else:
        d["nominal"]["payload_com"] = value
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(d)
    assert str(info.value) == message


def test_a_joint_vector_is_flat():
    from slidingmode._validate import joint_vector

    with pytest.raises(ParameterError, match=r"q0 must have 2 entries \(one per joint\), got 1"):
        joint_vector("q0", [[0.8, 1.5]], 2)  # it was flattened to (0.8, 1.5)
    with pytest.raises(ParameterError, match=r"q0\[0\] must be a number, got \[0.8\]"):
        joint_vector("q0", [[0.8], [1.5]], 2)
    import numpy as np

    with pytest.raises(ParameterError, match="must be a flat list of numbers"):
        joint_vector("q0", np.zeros((1, 2)), 2)
    assert joint_vector("q0", np.array([0.8, 1.5]), 2) == (0.8, 1.5)


def test_a_byte_order_mark_is_read_as_the_text_it_starts(tmp_path):
    """Windows editors may start a UTF-8 file with a BOM: tomllib said 'Invalid statement (at
    line 1, column 1)' without naming it."""
    text = load_scenario("sun2022").text
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert load_scenario(tmp_path / "bom.toml").controllers == load_scenario("sun2022").controllers
