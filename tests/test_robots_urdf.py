"""Robots from any URDF: every manipulator example-robot-data ships and a hand-written arm with
prismatic, continuous and locked joints, checked against Pinocchio (and MuJoCo); the loader's
options; its one-line errors; ``robot_info``."""

from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from slidingmode.errors import ParameterError  # noqa: E402
from slidingmode.robots import (  # noqa: E402
    EXCLUDED,
    ROBOTS,
    URDFS,
    chain_from_pinocchio,
    format_robot_info,
    list_robots,
    load_robot,
    load_urdf,
    pinocchio_configuration,
    robot_info,
    robot_model,
    urdf_path,
)

DATA = Path(__file__).parent / "data" / "urdf"
ARM = DATA / "slider_arm.urdf"  # lift (P) - shoulder (R) - elbow (R, unaligned) - extend (P, unaligned) - wrist (C)
FINGERS = ["finger_left", "finger_right"]
FINGERS_PANDA = ("panda_finger_joint1", "panda_finger_joint2")


def _rel(a, b):
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)


def _pin_dynamics(model, data, q, qd, tau):
    """Pinocchio's ``M``, ``h = C qd + G`` and ``aba`` at our joint positions ``q``."""
    qp = pinocchio_configuration(model, q)
    M = pin.crba(model, data, qp)
    M = np.triu(M) + np.triu(M, 1).T
    return M, pin.nonLinearEffects(model, data, qp, qd), pin.aba(model, data, qp, qd, tau)


def worst_errors(r, states, rng) -> dict:
    """The largest relative errors of a robot's kernels against Pinocchio over ``states`` random
    states: ``M`` (crba), ``h`` (nonLinearEffects), ``rnea`` (our ``M a + h``), ``aba`` and ``crba``
    (our two forward routes against Pinocchio's aba)."""
    model, chain = r.model, r.chain
    data, n = model.createData(), chain.n_joints
    aba, crba = chain.with_params(forward_algorithm="aba"), chain.with_params(forward_algorithm="crba")
    worst = dict.fromkeys(("M", "h", "rnea", "aba", "crba"), 0.0)
    for _ in range(states):
        q, qd, tau, a = (rng.uniform(-np.pi, np.pi, n), rng.uniform(-3, 3, n), rng.uniform(-20, 20, n),
                         rng.uniform(-5, 5, n))
        M, h, qdd = _pin_dynamics(model, data, q, qd, tau)
        Mk, hk = chain.mass_matrix(q), chain.bias(q, qd)
        errors = {"M": _rel(Mk, M), "h": _rel(hk, h),
                  "rnea": _rel(Mk @ a + hk, pin.rnea(model, data, pinocchio_configuration(model, q), qd, a)),
                  "aba": _rel(aba.forward(q, qd, tau), qdd), "crba": _rel(crba.forward(q, qd, tau), qdd)}
        worst = {k: max(v, errors[k]) for k, v in worst.items()}
    return worst


def _cases():
    cases = [(name, robot_model(name)) for name in ROBOTS]
    return cases + [("slider_arm", robot_model(str(ARM), locked=FINGERS))]


def test_every_robot_matches_pinocchio():
    """Each built-in robot's compiled kernels (CRBA, RNEA, ABA, CRBA + Cholesky) against Pinocchio
    (crba, nonLinearEffects, rnea, aba) on the same reduced model at 20 random states, and the
    hand-written arm with its fingers locked (prismatic and continuous joints on unaligned axes).
    The worst error over 100 states per robot was 5.7e-14 (``python tests/test_robots_urdf.py``
    prints them); 1e-12 leaves room for other hosts."""
    rng = np.random.default_rng(2024)
    seen = set()
    for name, r in _cases():
        chain, model = r.chain, r.model
        assert chain.n_joints == model.nv and model.nq == model.nv + sum(lk.kind == "continuous" for lk in chain.links)
        seen.update(lk.kind for lk in chain.links)
        worst = worst_errors(r, 20, rng)
        assert max(worst.values()) < 1e-12, (name, worst)
    assert seen == {"revolute", "continuous", "prismatic"}


def test_panda_and_ur5_are_the_models_they_were():
    """The built-in names of before: the same files, and the same packed chain as the old loader
    built (the URDF read by Pinocchio, the Panda's fingers locked at 0, revolute joints only)."""
    assert URDFS["panda"] == "robots/panda_description/urdf/panda.urdf"
    assert URDFS["ur5"] == "robots/ur_description/urdf/ur5_robot.urdf"
    for name in ("panda", "ur5"):
        model = pin.buildModelFromUrdf(str(urdf_path(name)))
        if name == "panda":
            lock = [model.getJointId(j) for j in FINGERS_PANDA]
            model = pin.buildReducedModel(model, lock, pin.neutral(model))
        old = chain_from_pinocchio(model, name)
        new = load_robot(name)
        assert new.links == old.links and new.gravity == old.gravity and new.name == name
        assert np.array_equal(new.pack(), old.pack())
        assert new.tip == {"panda": "panda_link7", "ur5": "wrist_3_link"}[name]
        assert new.tip_translation == (0.0, 0.0, 0.0) and new.tip_rotation == (1, 0, 0, 0, 1, 0, 0, 0, 1)


def test_list_robots_covers_every_shipped_urdf():
    """Every URDF of the installed example-robot-data is a built-in robot or excluded with a
    recorded reason, and every built-in name is documented in the module's docstring."""
    import slidingmode.robots as robots

    rows = list_robots(include_excluded=True)
    usable = [r for r in rows if r["usable"]]
    assert [r["name"] for r in usable] == list(ROBOTS)
    assert {r["name"]: r["joints"] for r in usable if r["name"] in ("panda", "ur5", "kinova", "pr2_left")} == {
        "panda": 7, "ur5": 6, "kinova": 6, "pr2_left": 8}
    byname = {r["name"]: r for r in usable}
    assert byname["kinova"]["joint_types"] == ("continuous", "revolute", "revolute", "continuous", "revolute",
                                               "continuous")
    assert byname["pr2_left"]["joint_types"][0] == "prismatic"
    assert byname["panda"]["locked"] == FINGERS_PANDA
    for r in usable:
        assert Path(r["urdf"]).is_file() and r["source"].startswith("example-robot-data")
        assert len(r["joint_types"]) == r["joints"] > 0
        assert f"``{r['name']}``" in robots.__doc__, r["name"]
    excluded = [r for r in rows if not r["usable"]]
    for r in excluded:
        assert r["name"] is None and r["reason"] and not r["reason"].startswith("not reviewed"), r["urdf"]
    # each shipped file once among the excluded, or behind one or more built-in names (baxter_left/_right)
    assert {str(p) for p in robots._shipped().values()} == {r["urdf"] for r in rows}
    assert len(excluded) == len({r["urdf"] for r in excluded}) == len(EXCLUDED)
    assert set(EXCLUDED) | {b.urdf for b in ROBOTS.values()} == set(robots._shipped())
    assert not set(EXCLUDED) & {b.urdf for b in ROBOTS.values()}


def test_the_loader_locks_chooses_the_chain_and_the_tip():
    # fingers locked by name: 5 joints, the fingers' positions at 0 clipped into their limits
    r = robot_model(str(ARM), locked=FINGERS)
    assert r.controlled == ("lift", "shoulder", "elbow", "extend", "wrist")
    assert [lk.kind for lk in r.chain.links] == ["prismatic", "revolute", "revolute", "prismatic", "continuous"]
    assert r.locked == {"finger_left": 0.2, "finger_right": 0.0} and r.tip == "hand"
    np.testing.assert_allclose(r.chain.links[3].axis, np.array([1.0, 1.0, 0.0]) / np.sqrt(2), rtol=1e-15)
    # a tip link beyond the last joint: the same chain, the fingers locked because they are off the path
    t = robot_model(str(ARM), tip="tool")
    assert t.controlled == r.controlled and t.locked == r.locked and t.chain.tip == "tool"
    np.testing.assert_allclose(t.chain.tip_translation, (0.0, 0.0, 0.08), atol=1e-15)
    np.testing.assert_allclose(np.reshape(t.chain.tip_rotation, (3, 3)),
                               pin.rpy.rpyToMatrix(0.0, 0.0, 0.5), atol=1e-15)
    # a payload in the tip's frame is a point mass at the tip placement on the last link: Pinocchio agrees
    c, m = np.array([0.01, -0.02, 0.03]), 1.5
    loaded = t.chain.with_params(payload_mass=m, payload_com=tuple(c))
    ref = t.model.copy()
    X = ref.frames[ref.getFrameId("tool", pin.FrameType.BODY)].placement
    ref.inertias[ref.njoints - 1] = ref.inertias[ref.njoints - 1] + pin.Inertia(m, X.act(c), np.zeros((3, 3)))
    data = ref.createData()
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, qd, tau = rng.uniform(-1, 1, 5), rng.uniform(-2, 2, 5), rng.uniform(-5, 5, 5)
        M, h, qdd = _pin_dynamics(ref, data, q, qd, tau)
        assert _rel(loaded.mass_matrix(q), M) < 1e-12 and _rel(loaded.bias(q, qd), h) < 1e-12
        assert _rel(loaded.forward(q, qd, tau), qdd) < 1e-12
    # a tip on a finger: the finger joint becomes part of the chain, the other finger stays locked
    f = robot_model(str(ARM), tip="finger_left_link")
    assert f.controlled[-1] == "finger_left" and f.locked == {"finger_right": 0.0}
    # chosen joints; a lock position; the locked joints' links merge into the links that carry them
    s = robot_model(str(ARM), controlled=["shoulder", "elbow"], tip="tool", lock_positions={"lift": 0.3, "wrist": 1.0})
    assert s.controlled == ("shoulder", "elbow")
    assert s.locked == {"lift": 0.3, "extend": 0.0, "wrist": 1.0, "finger_left": 0.2, "finger_right": 0.0}
    assert s.model.inertias[0].mass == pytest.approx(7.0)  # base 5 kg + the locked carriage 2 kg
    assert s.chain.links[1].mass == pytest.approx(1.0 + 0.6 + 0.4 + 0.1 + 0.05 + 0.05)
    # the reduced model at the locked positions is the full model's block at that configuration
    full = pin.buildModelFromUrdf(str(ARM))
    fd = full.createData()
    qf = pin.neutral(full)
    for j, v in s.locked.items():
        jm = full.joints[full.getJointId(j)]
        qf[jm.idx_q:jm.idx_q + jm.nq] = (np.cos(v), np.sin(v)) if jm.nq == 2 else v
    idx = [full.joints[full.getJointId(j)].idx_v for j in s.controlled]
    for _ in range(5):
        q = rng.uniform(-1, 1, 2)
        qq = qf.copy()
        for j, v in zip(s.controlled, q, strict=True):
            qq[full.joints[full.getJointId(j)].idx_q] = v
        Mf = pin.crba(full, fd, qq)
        Mf = np.triu(Mf) + np.triu(Mf, 1).T
        assert _rel(s.chain.mass_matrix(q), Mf[np.ix_(idx, idx)]) < 1e-12
        assert _rel(s.chain.bias(q, np.zeros(2)), pin.computeGeneralizedGravity(full, fd, qq)[idx]) < 1e-12
    # a relative path against a base folder, and a name
    rel = load_urdf("slider_arm.urdf", base_dir=DATA, locked=FINGERS, name="my_arm")
    assert rel.name == "my_arm" and rel.n_joints == 5
    assert load_robot(str(ARM), locked=FINGERS).pack().tobytes() == rel.pack().tobytes()
    # a built-in robot with an option replaced: the UR5 up to its elbow, the wrist locked
    ur = robot_model("ur5", tip="forearm_link")
    assert ur.controlled == ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint") and len(ur.locked) == 3


def test_a_continuous_joint_is_an_unbounded_angle():
    chain = load_robot("double_pendulum_continuous")
    assert [lk.kind for lk in chain.links] == ["continuous", "continuous"]
    q, qd = np.array([0.4, -2.9]), np.array([1.0, -0.5])
    for turns in (1, -3):
        qq = q + 2 * np.pi * turns
        assert _rel(chain.mass_matrix(qq), chain.mass_matrix(q)) < 1e-12
        assert _rel(chain.bias(qq, qd), chain.bias(q, qd)) < 1e-12
    model = robot_model("double_pendulum_continuous").model
    np.testing.assert_allclose(pinocchio_configuration(model, q), [np.cos(0.4), np.sin(0.4), np.cos(-2.9), np.sin(-2.9)])


def test_robot_info():
    info = robot_info("panda")
    assert info["name"] == "panda" and info["n_joints"] == 7 and info["source"] == "example-robot-data 6.0.0"
    j4 = info["joints"][3]
    assert j4["name"] == "panda_joint4" and j4["type"] == "revolute" and j4["axis"] == (0.0, 0.0, 1.0)
    assert (j4["lower"], j4["upper"], j4["velocity"], j4["effort"]) == (-3.0718, -0.0698, 2.175, 87.0)
    assert info["home"][3] == -0.0698 and info["home"][0] == 0.0  # 0 clipped into the limits
    assert [lk["name"] for lk in info["locked"]] == list(FINGERS_PANDA)
    assert {"panda_hand", "panda_leftfinger", "panda_rightfinger"} <= set(info["links"][-1]["merged"])
    assert info["total_mass"] == pytest.approx(sum(lk["mass"] for lk in info["links"]))
    assert info["gravity"] == (0.0, 0.0, -9.81) and info["tip"]["link"] == "panda_link7"
    text = format_robot_info(info)
    assert "panda_joint4" in text and "locked  panda_finger_joint1=0, panda_finger_joint2=0" in text and "\n" in text
    info = robot_info("slider_arm.urdf", base_dir=DATA, tip="tool")
    wrist = info["joints"][-1]
    assert wrist["type"] == "continuous" and wrist["lower"] is None and wrist["velocity"] == 5.0
    assert info["joints"][0]["type"] == "prismatic" and info["source"] == "file"
    assert info["base_mass"] == pytest.approx(5.0) and info["total_mass"] == pytest.approx(5.7)
    assert "tool at (0, 0, 0.08) m" in format_robot_info(info)
    assert format_robot_info(info).splitlines()[0] == "slider_arm: 5 joints, 5.7 kg moving (5 kg on the base)"
    # a base without mass is not "0 kg on the base"; one joint is "1 joint"
    one = info | {"base_mass": 0.0, "n_joints": 1}
    assert format_robot_info(one).splitlines()[0] == "slider_arm: 1 joint, 5.7 kg moving"
    assert info["links"][-1]["merged"] == ["tool", "finger_left_link", "finger_right_link"]
    # the table as docs/tutorials/robot.md shows it: each column as wide as its widest entry (a name
    # shorter than "joint", or an axis of 22 characters, shifted the columns after it)
    docs = (Path(__file__).resolve().parents[1] / "docs" / "tutorials" / "robot.md").read_text()
    shown = format_robot_info(robot_info("slider_arm.urdf", base_dir=DATA, locked=FINGERS)).splitlines()
    lines = docs.splitlines()
    at = next(i for i, ln in enumerate(lines) if ln.startswith("  joint "))
    assert shown[2:8] == lines[at:at + 6]
    # limits with lower == upper (the double pendulum's 0, 0) are a placeholder: no limits
    assert [(j["lower"], j["upper"]) for j in robot_info("double_pendulum")["joints"]] == [(None, None)] * 2


def _write(tmp_path, name, body):
    p = tmp_path / name
    p.write_text(body)
    return p


_ONE = ('<link name="a"/><link name="b"><inertial><mass value="1"/>'
        '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>')


@pytest.mark.parametrize("case, body, options, expected", [
    ("malformed", '<robot name="x">\n  <link name="a"/>\n  <link name="b">\n</robot>\n', {},
     r"malformed URDF \(XML error at line 4, column 3: mismatched tag\)"),
    ("no_movable", f'<robot name="x">{_ONE}<joint name="j" type="fixed"><parent link="a"/><child link="b"/>'
     '</joint></robot>', {}, r"no movable joint"),
    ("floating", f'<robot name="x">{_ONE}<joint name="j" type="floating"><parent link="a"/><child link="b"/>'
     '</joint></robot>', {}, r"joint 'j' is floating: a floating base"),
    ("planar", f'<robot name="x">{_ONE}<joint name="j" type="planar"><parent link="a"/><child link="b"/>'
     '</joint></robot>', {}, r"joint 'j' is of type 'planar'; supported: revolute, continuous, prismatic and fixed"),
    ("typo_type", f'<robot name="x">{_ONE}<joint name="j" type="revolut"><parent link="a"/><child link="b"/>'
     '</joint></robot>', {}, r"joint 'j' is of type 'revolut' \(did you mean 'revolute'\?\); supported"),
    ("no_type", f'<robot name="x">{_ONE}<joint name="j"><parent link="a"/><child link="b"/></joint></robot>', {},
     r"joint 'j' has no type attribute"),
    ("xacro", f'<robot name="x" xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:include filename="arm.xacro"/>'
     f'{_ONE}<joint name="j" type="continuous"><parent link="a"/><child link="b"/></joint></robot>', {},
     r"a xacro file, not a URDF \(it has <xacro:include>\): expand it first, e.g. xacro xacro.urdf > xacro_expanded.urdf"),
    ("nameless", f'<robot>{_ONE}<joint name="j" type="continuous"><parent link="a"/><child link="b"/>'
     '</joint></robot>', {}, r"<robot> has no name attribute"),
    ("urdfdom", f'<robot name="x">{_ONE}<joint name="j" type="continuous"><origin xyz="1 2"/><parent link="a"/>'
     '<child link="b"/></joint></robot>', {}, r"Pinocchio cannot read the URDF: Parser found 2 elements but 3 expected"),
    ("inertia", '<robot name="x"><link name="a"/><link name="b"><inertial><mass value="1"/><inertia ixx="1"/>'
     '</inertial></link><joint name="j" type="continuous"><parent link="a"/><child link="b"/></joint></robot>', {},
     r"link 'b': <inertial> needs <inertia> with ixx, .* \(missing ixy, ixz, iyy, iyz, izz\)"),
    ("loop", '<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="continuous"><parent link="a"/>'
     '<child link="b"/></joint><joint name="k" type="continuous"><parent link="b"/><child link="a"/></joint></robot>',
     {}, r"the joints form a closed loop"),
    ("not_urdf", '<sdf version="1.6"><model name="x"/></sdf>', {}, r"not a URDF: the root element is <sdf>"),
    ("massless", '<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="continuous">'
     '<parent link="a"/><child link="b"/></joint></robot>', {}, r"joint 'j' moves no mass or inertia"),
    ("tip", None, {"locked": FINGERS, "tip": "tol"}, r"tip names no link 'tol'; did you mean 'tool'\?"),
    ("controlled", None, {"controlled": ["lift", "elbw"]}, r"controlled names no joint 'elbw'; did you mean 'elbow'\?"),
    ("locked", None, {"locked": ["finger_lft"]}, r"locked names no joint 'finger_lft'; did you mean 'finger_left'"),
    ("fixed", None, {"locked": ["tool_joint"]}, r"joint 'tool_joint', which is fixed"),
    ("both", None, {"locked": ["lift"], "controlled": ["lift"]}, r"joint 'lift' is both controlled and locked"),
    ("twice", None, {"controlled": ["lift", "lift"]}, r"controlled names joint 'lift' twice"),
    ("order", None, {"controlled": ["elbow", "lift"], "locked": FINGERS},
     r"controlled lists \['elbow', 'lift'\], but the chain runs \['lift', 'elbow'\] from the base; list them in "
     r"that order"),
    ("limits", None, {"tip": "tool", "lock_positions": {"finger_left": 0.9}},
     r"lock_positions\['finger_left'\] = 0.9 is outside the joint's limits \[0.2, 0.8\]"),
    ("branching", None, {}, r"not a serial chain: joint 'wrist' carries 2 movable branches \(starting at "
     r"'finger_left', 'finger_right'\); lock them \(locked=\['finger_left', 'finger_right'\]\) or choose the tip "
     r"link \(tip='finger_left_link', say\)"),
    ("off_path", None, {"tip": "upper_arm", "controlled": ["lift", "elbow"]},
     r"controlled joint 'elbow' is not between the base and the tip link 'upper_arm'"),
    ("missing", "", {}, r"no such URDF file \(relative to "),
    # found off the path: the first two looped for ever (memory without end), the next ones loaded
    # with the link's mass dropped or its inertia made up
    ("dup_joint", f'<robot name="x">{_ONE}<link name="c"/><joint name="j" type="continuous"><parent link="a"/>'
     '<child link="b"/></joint><joint name="j" type="continuous"><parent link="b"/><child link="c"/></joint></robot>',
     {}, r"joint 'j' is defined twice; joint names must be unique"),
    ("self_loop", f'<robot name="x">{_ONE}<link name="c"/><joint name="j" type="continuous"><parent link="a"/>'
     '<child link="b"/></joint><joint name="k" type="continuous"><parent link="c"/><child link="c"/></joint>'
     '</robot>', {}, r"joint 'k' has link 'c' as both its parent and its child: a closed loop"),
    ("island_loop", f'<robot name="x">{_ONE}<link name="c"/><link name="d"/><joint name="j" type="continuous">'
     '<parent link="a"/><child link="b"/></joint><joint name="k" type="continuous"><parent link="c"/><child link="d"/>'
     '</joint><joint name="m" type="continuous"><parent link="d"/><child link="c"/></joint></robot>', {},
     r"joint '[km]' is on a closed loop of joints that the root link 'a' does not reach \(links 'c', 'd'\)"),
    ("nan_com", '<robot name="x"><link name="a"/><link name="b"><inertial><origin xyz="0.1 nan 0"/><mass value="1"/>'
     '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link><joint name="j" type="continuous">'
     '<parent link="a"/><child link="b"/></joint></robot>', {},
     r"link 'b' inertial origin xyz must be three finite numbers, got '0.1 nan 0'"),
    ("no_mass", '<robot name="x"><link name="a"/><link name="b"><inertial><mass/><inertia ixx="1" iyy="1" izz="1" '
     'ixy="0" ixz="0" iyz="0"/></inertial></link><joint name="j" type="continuous"><parent link="a"/><child link="b"/>'
     '</joint></robot>', {}, r"link 'b': <inertial> needs <mass value=...>"),
    ("inf_inertia", '<robot name="x"><link name="a"/><link name="b"><inertial><mass value="1"/><inertia ixx="1e400" '
     'iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link><joint name="j" type="continuous"><parent link="a"/>'
     '<child link="b"/></joint></robot>', {}, r"link 'b' inertia ixx must be a finite number, got '1e400'"),
    ("neg_inertia", '<robot name="x"><link name="a"/><link name="b"><inertial><mass value="1"/><inertia ixx="-0.03" '
     'iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link><joint name="j" type="continuous"><parent link="a"/>'
     '<child link="b"/></joint></robot>', {},
     r"joint 'j': the link's rotational inertia has a negative principal moment \(principal moments -0.03, 1, 1\)"),
    ("mimic", f'<robot name="x">{_ONE}<link name="c"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" '
     'ixy="0" ixz="0" iyz="0"/></inertial></link><joint name="j" type="continuous"><parent link="a"/><child link="b"/>'
     '</joint><joint name="k" type="continuous"><parent link="b"/><child link="c"/><mimic joint="j" multiplier="2"/>'
     '</joint></robot>', {}, r"joint 'k' mimics joint 'j' \(it is coupled to it, not actuated\): lock it"),
])
def test_loader_errors_are_one_line_and_name_the_file(tmp_path, capfd, case, body, options, expected):
    if case == "missing":
        path, base = "missing_arm.urdf", tmp_path
    elif body is None:
        path, base = str(ARM), None
    else:
        path, base = _write(tmp_path, f"{case}.urdf", body).name, tmp_path
    with pytest.raises(ParameterError, match=expected) as err:
        load_urdf(path, base_dir=base, **options)
    message = str(err.value)
    assert "\n" not in message and Path(path).name in message
    assert capfd.readouterr().err == ""  # nothing from Pinocchio or urdfdom on stderr


def test_a_placeholder_inertia_that_no_body_has_still_loads(tmp_path):
    """Principal moments that break the triangle inequality (0.001, 0.001, 0.05: common placeholders
    in hand-written URDFs) leave the mass matrix positive definite: accepted, unlike a negative one."""
    body = ('<robot name="x"><link name="a"/><link name="b"><inertial><mass value="1"/><inertia ixx="0.001" '
            'iyy="0.001" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial></link><joint name="j" type="continuous">'
            '<parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint></robot>')
    chain = load_urdf(_write(tmp_path, "placeholder.urdf", body))
    assert chain.mass_matrix([0.3])[0, 0] == pytest.approx(0.05)
    # an empty inertia written with rounding noise (example-robot-data's icub has -5.4e-20) is the
    # zero it means; a moment negative beyond rounding is not
    from slidingmode.plants.chain import Link

    eye = (1, 0, 0, 0, 1, 0, 0, 0, 1)
    Link("j", eye, (0, 0, 0), (0, 0, 1), 0.0, (0, 0, 0), (-5.42101e-20, 0, 0, 0, -5.42101e-20, 0, 0, 0, 0))
    with pytest.raises(ParameterError, match="negative principal moment"):
        Link("j", eye, (0, 0, 0), (0, 0, 1), 1.0, (0, 0, 0), (-0.0027, 0, 0, 0, 0.01, 0, 0, 0, 0.01))


def test_unknown_robot_names_suggest_near_misses(capfd):
    with pytest.raises(ParameterError, match=r"unknown robot 'pnda' .*; did you mean 'panda'\?"):
        load_robot("pnda")
    with pytest.raises(ParameterError, match=r"unknown robot 'kuka' .*; built-in robots: alex_left, "):
        robot_info("kuka")
    with pytest.raises(ParameterError, match="every movable joint is locked"):
        load_robot("double_pendulum", locked=["joint1", "joint2"])
    # a built-in robot's default locks replaced: the Panda's fingers branch off joint 7
    with pytest.raises(ParameterError, match=r"joint 'panda_joint7' carries 2 movable branches"):
        load_robot("panda", locked=[])
    assert capfd.readouterr().err == ""


def test_a_joint_named_like_a_link_is_loaded():
    """The SO-ARM100 names its jaw joint and a link 'gripper'; Pinocchio's buildReducedModel fails
    on that, so the joint is renamed for Pinocchio and the chain keeps the URDF's names."""
    r = robot_model("so100")
    assert [lk.name for lk in r.chain.links] == ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex",
                                                 "wrist_roll"]
    assert r.locked == {"gripper": 0.0} and r.tip == "gripper"


mujoco = pytest.importorskip("mujoco")


def test_mujoco_slide_and_hinge_joints_match_pinocchio():
    """Our MJCF of chains with prismatic (slide) and continuous (unlimited hinge) joints against
    Pinocchio, and scaled with a payload against our kernel."""
    from slidingmode.plants.mujoco_plant import chain_mjcf, mass_and_bias

    rng = np.random.default_rng(8)
    for r in (robot_model(str(ARM), tip="tool"), robot_model("pr2_left"), robot_model("kinova")):
        model, chain = r.model, r.chain
        data, n = model.createData(), chain.n_joints
        text = chain_mjcf(chain)
        assert text.count('type="slide"') == sum(lk.kind == "prismatic" for lk in chain.links)
        perturbed = chain.with_params(inertia_scale=1.2, payload_mass=2.0, payload_com=(0.0, 0.01, 0.05))
        for c, check in ((chain, "pinocchio"), (perturbed, "kernel")):
            mm = mujoco.MjModel.from_xml_string(chain_mjcf(c))
            dd = mujoco.MjData(mm)
            for _ in range(20):
                q, qd = rng.uniform(-np.pi, np.pi, n), rng.uniform(-3, 3, n)
                M, h = mass_and_bias(mm, dd, q, qd)
                if check == "pinocchio":
                    Mp, hp, _ = _pin_dynamics(model, data, q, qd, np.zeros(n))
                else:
                    Mp, hp = c.mass_matrix(q), c.bias(q, qd)
                assert _rel(M, Mp) < 1e-12, (chain.name, check)
                assert _rel(h, hp) < 1e-12, (chain.name, check)


if __name__ == "__main__":  # the table of worst errors: python tests/test_robots_urdf.py [states]
    import sys
    import time

    states = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    rng = np.random.default_rng(1)
    cases = _cases()
    worst_errors(cases[0][1], 1, rng)  # compile
    t0 = time.perf_counter()
    print(f"{'robot':28s} {'joints':10s} " + " ".join(f"{k:>8s}" for k in ("M", "h", "rnea", "aba", "crba")))
    for name, r in cases:
        kinds = "".join({"revolute": "R", "continuous": "C", "prismatic": "P"}[lk.kind] for lk in r.chain.links)
        print(f"{name:28s} {kinds:10s} " + " ".join(f"{v:8.1e}" for v in worst_errors(r, states, rng).values()))
    print(f"{len(cases)} robots x {states} states in {time.perf_counter() - t0:.1f} s (after compiling)")


def test_mujoco_urdf_import_of_built_in_robots():
    """MuJoCo's own import of a built-in robot's URDF, its locked joints fixed, against Pinocchio;
    a URDF whose base carries an inertia MuJoCo refuses is one line; a lock away from 0 too."""
    from slidingmode.plants.mujoco_plant import mass_and_bias, robot_mujoco_model

    rng = np.random.default_rng(9)
    r = robot_model("z1")
    mm = robot_mujoco_model("z1")
    dd, data = mujoco.MjData(mm), r.model.createData()
    assert mm.nv == r.chain.n_joints == 6
    for _ in range(10):
        q, qd = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-3, 3, 6)
        M, h = mass_and_bias(mm, dd, q, qd)
        Mp, hp, _ = _pin_dynamics(r.model, data, q, qd, np.zeros(6))
        assert _rel(M, Mp) < 1e-12 and _rel(h, hp) < 1e-12
    with pytest.raises(ParameterError, match=r"tiago.urdf: MuJoCo cannot compile the URDF: .*base_antenna_left_link"):
        robot_mujoco_model("tiago")
    with pytest.raises(ParameterError, match=r"can lock a joint only at 0; 'finger_left' is locked at 0.2"):
        robot_mujoco_model(str(ARM), tip="tool")
