"""A user's component that breaks the contract is the user's input: one line naming its
``module:Class`` and what is wrong, exit 2 from the command line, before compiling where the
declaration alone shows it (a plain function as kernel, another number of arguments, negative
state sizes, params that are not Params, a module that exits), and numba's reason with the line
of the user's file where only compiling shows it. Never numba's 100 lines or an internal error."""

import subprocess
import sys

import pytest

from slidingmode.errors import ParameterError
from slidingmode.scenario import scenario_from_dict
from tests.conftest import short_sun2022_dict

HEAD = """
import math
import numpy as np
from slidingmode import ControlLaw, Param, kernel


@kernel
def pd(t, x, g, state, out):
    for i in range(x.q.shape[0]):
        out.u[i] = x.qddr[i] - g.k[i] * (x.q[i] - x.qr[i]) - 2.0 * math.sqrt(g.k[i]) * (x.qd[i] - x.qdr[i])
        out.s[i] = math.nan
"""

CASES = {
    "plain": ("""
def plain(t, x, g, state, out):
    out.u[0] = 0.0


class Law(ControlLaw):
    kernel = plain
    params = (Param("k", "gain", constraint="> 0", tune=False),)
""", "its kernel plain is a plain function: decorate it with @slidingmode.kernel"),
    "arity": ("""
@kernel
def short(t, x, g):
    pass


class Law(ControlLaw):
    kernel = short
    params = (Param("k", "gain", constraint="> 0", tune=False),)
""", "its kernel short(t, x, g) takes 3 arguments; the loop calls it with 5: (t, x, g, state, out)"),
    "nokernel": ("""
class Law(ControlLaw):
    params = (Param("k", "gain", constraint="> 0", tune=False),)
""", "its kernel is not set"),
    "negstate": ("""
class Law(ControlLaw):
    kernel = pd
    state_per_joint = -1
    params = (Param("k", "gain", constraint="> 0", tune=False),)
""", "Law.state_per_joint must be an integer >= 0, got -1"),
    "params": ("""
class Law(ControlLaw):
    kernel = pd
    params = "k"
""", "Law.params must be a tuple of slidingmode.Param, got 'k'"),
    "output": ("""
class Law(ControlLaw):
    kernel = pd
    output = "Torque"
    params = (Param("k", "gain", constraint="> 0", tune=False),)
""", "Law.output must be 'acceleration' or 'torque', got 'Torque'"),
    "initstate": ("""
class Law(ControlLaw):
    kernel = pd
    state_per_joint = 1
    params = (Param("k", "gain", constraint="> 0", tune=False),)

    def initial_state(self, q0, qd0, qr0, qdr0):
        return np.ones(5)
""", "ulaw_initstate:Law.initial_state() must return 2 numbers (its state's size), got shape (5,)"),
    "derive": ("""
class Law(ControlLaw):
    kernel = pd
    derived = ("inv",)
    params = (Param("k", "gain", constraint="> 0", tune=False),)

    def derive(self, n):
        return {"inverse": 1.0}
""", "ulaw_derive:Law.derive() must return a dict with inv (its derived values), got ['inverse']"),
    "assign": ("""
@kernel
def assigns(t, x, g, state, out):
    out.u = x.qddr


class Law(ControlLaw):
    kernel = assigns
    params = (Param("k", "gain", constraint="> 0", tune=False),)
""", "a kernel does not compile with numba: No definition for lowering LawOutput(array x 3).u = array"),
    "check": ("""
class Law(ControlLaw):
    kernel = pd
    params = (Param("k", "gain", constraint="> 0", tune=False),)

    def check(self):
        raise RuntimeError("boom")
""", "Law.check() raised RuntimeError: boom"),
    "exits": ("""
import sys
sys.exit(3)
""", "called sys.exit(3)"),
    "typing": ("""
@kernel
def typo(t, x, g, state, out):
    for i in range(x.q.shape[0]):
        out.u[i] = -g.k[i] * (x.q[i] - x.qr[i]) + x.nonexistent
        out.s[i] = math.nan


class Law(ControlLaw):
    kernel = typo
    params = (Param("k", "gain", constraint="> 0", tune=False),)
""", "a kernel does not compile with numba: Unknown attribute 'nonexistent' of type Signals(...) (ulaw_typing.py, line 16)"),
    # numba's NameError names no line (at most the call of the helper): the line that uses the name
    "nameerror": ("""
@kernel
def scale(e):
    return e * missing_scale


@kernel
def named(t, x, g, state, out):
    for i in range(x.q.shape[0]):
        out.u[i] = -g.k[i] * scale(x.q[i] - x.qr[i])


class Law(ControlLaw):
    kernel = named
    params = (Param("k", "gain", constraint="> 0", tune=False),)
""", "NameError: name 'missing_scale' is not defined (ulaw_nameerror.py, line 15)"),
    # a gain used without its "g.": the line of the bare name, not the one before it with g.k
    "nameattr": ("""
@kernel
def forgot(t, x, g, state, out):
    for i in range(x.q.shape[0]):
        out.s[i] = g.k[i] * (x.q[i] - x.qr[i])
        out.u[i] = -k[i] * (x.q[i] - x.qr[i])


class Law(ControlLaw):
    kernel = forgot
    params = (Param("k", "gain", constraint="> 0", tune=False),)
""", "NameError: name 'k' is not defined (ulaw_nameattr.py, line 17)"),
    # the module is found; an import inside it fails: not "it must be importable from the folder"
    "importinside": ("""
import nonexistent_pkg_xyz
""", "controllers.u.law: importing 'ulaw_importinside' failed at ulaw_importinside.py, line 13: "
        "ModuleNotFoundError: No module named 'nonexistent_pkg_xyz'"),
}


def _scenario(tmp_path, case: str) -> dict:
    (tmp_path / f"ulaw_{case}.py").write_text(HEAD + CASES[case][0])
    d = short_sun2022_dict(0.002, ("rnftsmc",))
    d["controllers"] = [{"id": "u", "law": f"ulaw_{case}:Law", "k": [1.0, 1.0]}]
    d["figures"]["controllers"] = ["u"]
    return d


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_broken_user_component_is_one_line_naming_it(case, tmp_path):
    from slidingmode.experiment import run_scenario

    d = _scenario(tmp_path, case)
    with pytest.raises(ParameterError) as info:
        sc = scenario_from_dict(d, folder=tmp_path)
        run_scenario(sc, theory=False)
    msg = str(info.value)
    assert "\n" not in msg and CASES[case][1] in msg, msg
    if case not in ("exits", "negstate", "params", "output", "importinside"):  # the class exists: the message names it
        assert f"ulaw_{case}:Law" in msg, msg


def test_the_command_line_says_it_in_one_line_with_exit_2(tmp_path):
    from slidingmode.scenario import dump_toml

    d = _scenario(tmp_path, "arity")
    (tmp_path / "s.toml").write_text(dump_toml(scenario_from_dict(d, folder=tmp_path)))
    res = subprocess.run([sys.executable, "-m", "slidingmode.cli", "run", str(tmp_path / "s.toml"), "--no-figures",
                          "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().count("\n") == 0, res.stderr
    assert res.stderr.startswith("slidingmode: error: ulaw_arity:Law: its kernel short(t, x, g) takes 3 arguments")
    assert not (tmp_path / "out").exists()


def test_a_builtin_that_fails_to_compile_is_still_a_bug_with_its_traceback():
    """Only a user's component turns numba's error into a one-line input error."""
    from numba.core.errors import TypingError

    from slidingmode.scenario import load_scenario
    from slidingmode.simulation.compose import Loop, compile_error

    sc = load_scenario("sun2022")
    spec = sc.controller("rnftsmc")
    loop = Loop.of(sc.plant, sc.nominal, spec.controller, sc.reference, spec.observer)
    exc = TypingError("Failed in nopython mode pipeline")
    assert compile_error(exc, loop) is exc


def test_an_observer_that_misnames_its_estimate_is_refused_where_it_is_declared():
    """``estimate = "accel"`` ran as a torque estimate, silently (the loop tests for the two names)."""
    import slidingmode as sm

    with pytest.raises(TypeError, match=r"^Obs.estimate must be 'torque' or 'acceleration', got 'accel'$"):
        type("Obs", (sm.NDOB,), {"estimate": "accel"})
    with pytest.raises(TypeError, match=r"^Obs.velocity must be True or False, got 'yes'$"):
        type("Obs", (sm.NDOB,), {"velocity": "yes"})
    assert type("Obs", (sm.NDOB,), {"estimate": "acceleration"}).estimate == "acceleration"


def test_two_modules_of_one_name_in_two_folders_are_refused_not_mixed_up(tmp_path):
    """v1/twin_law.py and v2/twin_law.py in one process: Python imports the name once, so v2's
    scenario silently ran v1's law. The second is refused, naming both files; v1 again, or a copy
    of it elsewhere, is fine."""
    body = HEAD + """
class Law(ControlLaw):
    kernel = pd
    params = (Param("k", "gain", constraint="> 0", tune=False),)
"""
    dicts = {}
    for v in ("v1", "v2", "copy"):
        (tmp_path / v).mkdir()
        (tmp_path / v / "twin_law.py").write_text(body.replace("x.q[i] - x.qr[i]", "x.qr[i] - x.q[i]") if v == "v2"
                                                  else body)
        d = short_sun2022_dict(0.002, ("rnftsmc",))
        d["controllers"] = [{"id": "u", "law": "twin_law:Law", "k": [1.0, 1.0]}]
        d["figures"]["controllers"] = ["u"]
        dicts[v] = d
    try:
        scenario_from_dict(dicts["v1"], folder=tmp_path / "v1")
        with pytest.raises(ParameterError, match=r"^controllers.u.law: module 'twin_law' is already imported from "
                                                 r".*v1/twin_law.py; the scenario's folder has another, .*v2/twin_law.py"):
            scenario_from_dict(dicts["v2"], folder=tmp_path / "v2")
        scenario_from_dict(dicts["v1"], folder=tmp_path / "v1")
        scenario_from_dict(dicts["copy"], folder=tmp_path / "copy")  # the same file elsewhere: the same module
    finally:
        sys.modules.pop("twin_law", None)


def test_an_observer_kernel_of_another_arity_is_named_with_the_contracts_arguments(tmp_path, monkeypatch):
    """The loop calls an observer's deriv with (t, x, g, z, dz): the message said (t, x, g, z, z)."""
    import slidingmode as sm
    from slidingmode.simulation.compose import Loop, loop_source

    (tmp_path / "short_obs.py").write_text("import slidingmode as sm\n\n\n@sm.kernel\ndef short_deriv(t, x, g, z):\n"
                                           "    pass\n\n\nclass Obs(sm.NDOB):\n    deriv = short_deriv\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        from short_obs import Obs

        arm = sm.TwoLinkArm()
        loop = Loop.of(sm.TruePlant(arm), arm, sm.NFTSMC.sun2022(), sm.Reference.sun2022(), Obs((1.0, 1.0)))
        with pytest.raises(ParameterError, match=r"its kernel short_deriv\(t, x, g, z\) takes 4 arguments; the loop "
                                                 r"calls it with 5: \(t, x, g, z, dz\)"):
            loop_source(loop)
    finally:
        sys.modules.pop("short_obs", None)
