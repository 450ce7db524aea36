"""Real arms from URDF through Pinocchio: the manipulators that ``example-robot-data`` ships, and
any URDF file of a serial arm.

The URDFs come from the ``example-robot-data`` wheel (installed with the ``robots`` extra): its
files are found through the installed distribution, never downloaded. Pinocchio (``pin``) reads
a URDF without geometry (meshes and ``package://`` URIs play no part); every movable joint that
is not controlled is locked at a position with ``pin.buildReducedModel`` (its links merge into
the link that carries them); :func:`chain_from_pinocchio` turns the reduced model's joint
placements and inertias into a :class:`~slidingmode.plants.chain.SerialChain`, whose compiled
kernels are checked against Pinocchio in the tests. Revolute, continuous (an angle without
limits; Pinocchio's (cos, sin) configuration) and prismatic joints are supported, along any axis.

Built-in robots. The names are stable; ``list_robots()`` gives their joints and files and
``robot_info(name)`` the details. Every movable joint off the chain from the base to the tip link
is locked, at 0 clipped into its limits (R revolute, C continuous, P prismatic):

=================================  ====================================================  ==========
name                               arm (file of example-robot-data)                      joints
=================================  ====================================================  ==========
``panda``                          Franka Emika Panda, fingers locked (panda.urdf)       7 R
``ur3``, ``ur5``, ``ur10``         Universal Robots (urN_robot.urdf)                     6 R
``ur3_limited``, ``ur5_limited``,  the same with joint limits of +-pi                    6 R
``ur10_limited``                   (urN_joint_limited_robot.urdf)
``ur3_gripper``, ``ur5_gripper``   UR3 / UR5 with a fixed gripper (urN_gripper.urdf)     6 R
``kinova``                         Kinova Jaco 2 j2s6s200, fingers fixed (kinova.urdf)   C R R C R C
``xarm7``                          UFactory xArm 7 (xarm7.urdf)                          7 R
``z1``                             Unitree Z1, gripper locked (z1.urdf)                  6 R
``so100``, ``so101``               SO-ARM100 / SO-101 desk arms, jaw locked              5 R
``talos_arm``                      PAL Talos left arm, gripper locked                    6 R
``finger_edu``                     one TriFinger finger (finger_edu.urdf)                3 R
``baxter_left``, ``baxter_right``  one Baxter arm; head, other arm, grippers locked       7 R
``pr2_left``, ``pr2_right``        PR2 torso lift and one arm, base fixed                P + 7 (2 C)
``tiago``, ``tiago_no_hand``       TIAGo torso lift and arm; wheels, head, hand locked   P + 7 R
``tiago_dual_left``,               one arm of TIAGo++ (tiago_dual.urdf) with its torso   P + 7 R
``tiago_dual_right``               lift
``tiago_pro_left``,                one arm of TIAGo Pro (tiago_pro.urdf) with its torso  P + 7 R
``tiago_pro_right``                lift
``alex_left``, ``alex_right``      one arm of the Alex upper body (nub hands), spine     7 R
                                   locked
``double_pendulum``,               the double pendulums (double_pendulum*.urdf)          2 R, 2 C,
``double_pendulum_continuous``,                                                          2 R
``double_pendulum_simple``
``asr_twodof``                     a planar two-link arm (TwoDofs.urdf)                  2 R
=================================  ====================================================  ==========

Every other URDF file of the wheel is listed by ``list_robots(include_excluded=True)`` with the
reason it is left out: legged robots, humanoids and aerial manipulators have a floating base; the
Allegro hands are four fingers on one palm; ``ur3.urdf`` is an empty stub; ``panda_collision``
and two Alex variants duplicate an arm above. A tip is the link a payload rides on
(``payload_com`` is given in its frame); for every built-in robot it is the last controlled
joint's link (``panda_link7``, ``wrist_3_link``, ...): pass ``tip=`` for a tool frame.

A URDF file of your own: :func:`load_urdf` (``controlled``, ``locked``, ``lock_positions``,
``tip``; relative paths against ``base_dir``). Errors are one-line :class:`ParameterError`\\ s
that name the file and what is wrong (with a "did you mean" for a misspelt joint or link).
"""

from __future__ import annotations

import contextlib
import copy
import difflib
import math
import os
import re
import tempfile
import textwrap
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from functools import lru_cache
from importlib import metadata
from pathlib import Path

import numpy as np

from slidingmode._validate import ParameterError
from slidingmode.plants.chain import Link, SerialChain

_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0),
         "JointModelRUBX": (1.0, 0.0, 0.0), "JointModelRUBY": (0.0, 1.0, 0.0), "JointModelRUBZ": (0.0, 0.0, 1.0),
         "JointModelPX": (1.0, 0.0, 0.0), "JointModelPY": (0.0, 1.0, 0.0), "JointModelPZ": (0.0, 0.0, 1.0)}
_KINDS = {"JointModelRX": "revolute", "JointModelRY": "revolute", "JointModelRZ": "revolute",
          "JointModelRevoluteUnaligned": "revolute",
          "JointModelRUBX": "continuous", "JointModelRUBY": "continuous", "JointModelRUBZ": "continuous",
          "JointModelRevoluteUnboundedUnaligned": "continuous",
          "JointModelPX": "prismatic", "JointModelPY": "prismatic", "JointModelPZ": "prismatic",
          "JointModelPrismaticUnaligned": "prismatic"}
MOVABLE = ("revolute", "continuous", "prismatic")  # the URDF joint types a chain can have


@dataclass(frozen=True)
class BuiltinRobot:
    """A manipulator of example-robot-data: its URDF (relative to the wheel's ``robots/``
    folder), the joints locked by default, the tip link (``None``: the last controlled joint's
    link) and a one-line description."""

    name: str
    urdf: str
    locked: tuple[str, ...] = ()
    tip: str | None = None
    description: str = ""


def _b(name, urdf, description, locked=(), tip=None):
    return BuiltinRobot(name, urdf, tuple(locked), tip, description)


_UR = "ur_description/urdf/"
_BUILTIN = [
    _b("panda", "panda_description/urdf/panda.urdf", "Franka Emika Panda; fingers locked at 0 (part of link 7)",
       ("panda_finger_joint1", "panda_finger_joint2")),
    _b("ur3", _UR + "ur3_robot.urdf", "Universal Robots UR3"),
    _b("ur3_limited", _UR + "ur3_joint_limited_robot.urdf", "Universal Robots UR3, joint limits +-pi"),
    _b("ur3_gripper", _UR + "ur3_gripper.urdf", "Universal Robots UR3 with a fixed gripper"),
    _b("ur5", _UR + "ur5_robot.urdf", "Universal Robots UR5"),
    _b("ur5_limited", _UR + "ur5_joint_limited_robot.urdf", "Universal Robots UR5, joint limits +-pi"),
    _b("ur5_gripper", _UR + "ur5_gripper.urdf", "Universal Robots UR5 with a fixed gripper"),
    _b("ur10", _UR + "ur10_robot.urdf", "Universal Robots UR10"),
    _b("ur10_limited", _UR + "ur10_joint_limited_robot.urdf", "Universal Robots UR10, joint limits +-pi"),
    _b("kinova", "kinova_description/robots/kinova.urdf",
       "Kinova Jaco 2 (j2s6s200): joints 1, 4, 6 continuous; fingers fixed in the URDF"),
    _b("xarm7", "xarm_description/urdf/xarm7.urdf", "UFactory xArm 7"),
    _b("z1", "z1_description/urdf/z1.urdf", "Unitree Z1; gripper locked", ("jointGripper",)),
    _b("so100", "so_arm_description/urdf/so100.urdf", "SO-ARM100 desk arm on a fixed base; jaw locked", ("gripper",)),
    _b("so101", "so_arm_description/urdf/so101.urdf", "SO-101 desk arm on a fixed base; jaw locked", ("gripper",)),
    _b("talos_arm", "talos_data/robots/talos_left_arm.urdf", "PAL Talos left arm (6 joints); gripper locked",
       ("gripper_left_joint",)),
    _b("finger_edu", "finger_edu_description/robots/finger_edu.urdf", "a TriFinger (finger_edu) finger"),
    _b("baxter_left", "baxter_description/urdf/baxter.urdf",
       "Rethink Baxter, left arm; head, right arm and grippers locked", tip="left_wrist"),
    _b("baxter_right", "baxter_description/urdf/baxter.urdf",
       "Rethink Baxter, right arm; head, left arm and grippers locked", tip="right_wrist"),
    _b("pr2_left", "pr2_description/urdf/pr2.urdf",
       "Willow Garage PR2, torso lift (prismatic) and left arm on a fixed base; head, other arm, grippers locked",
       tip="l_wrist_roll_link"),
    _b("pr2_right", "pr2_description/urdf/pr2.urdf",
       "Willow Garage PR2, torso lift (prismatic) and right arm on a fixed base; head, other arm, grippers locked",
       tip="r_wrist_roll_link"),
    _b("tiago", "tiago_description/robots/tiago.urdf",
       "PAL TIAGo, torso lift (prismatic) and arm; wheels, head and hand locked", tip="arm_7_link"),
    _b("tiago_no_hand", "tiago_description/robots/tiago_no_hand.urdf",
       "PAL TIAGo without hand, torso lift (prismatic) and arm; wheels and head locked", tip="arm_7_link"),
    _b("tiago_dual_left", "tiago_description/robots/tiago_dual.urdf",
       "PAL TIAGo++, torso lift (prismatic) and left arm; all else locked", tip="arm_left_7_link"),
    _b("tiago_dual_right", "tiago_description/robots/tiago_dual.urdf",
       "PAL TIAGo++, torso lift (prismatic) and right arm; all else locked", tip="arm_right_7_link"),
    _b("tiago_pro_left", "tiago_pro_description/robots/tiago_pro.urdf",
       "PAL TIAGo Pro, torso lift (prismatic) and left arm; all else locked", tip="arm_left_7_link"),
    _b("tiago_pro_right", "tiago_pro_description/robots/tiago_pro.urdf",
       "PAL TIAGo Pro, torso lift (prismatic) and right arm; all else locked", tip="arm_right_7_link"),
    _b("alex_left", "alex_description/urdf/alex_nub_hands.urdf",
       "Boardwalk Alex upper body (nub hands), left arm; spine, neck and right arm locked",
       ("SpineYaw", "SpineRoll", "SpinePitch"), "LeftGripperYawLink"),
    _b("alex_right", "alex_description/urdf/alex_nub_hands.urdf",
       "Boardwalk Alex upper body (nub hands), right arm; spine, neck and left arm locked",
       ("SpineYaw", "SpineRoll", "SpinePitch"), "RightGripperYawLink"),
    _b("double_pendulum", "double_pendulum_description/urdf/double_pendulum.urdf", "a double pendulum"),
    _b("double_pendulum_continuous", "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
       "a double pendulum with continuous joints"),
    _b("double_pendulum_simple", "double_pendulum_description/urdf/double_pendulum_simple.urdf",
       "a double pendulum (simple geometry)"),
    _b("asr_twodof", "asr_twodof_description/urdf/TwoDofs.urdf", "a planar two-link arm"),
]
ROBOTS: dict[str, BuiltinRobot] = {r.name: r for r in _BUILTIN}
URDFS = {name: "robots/" + r.urdf for name, r in ROBOTS.items()}  # name -> path inside the wheel's data

_FLOATING = "floating base: example-robot-data loads it with a free-flyer root joint"
_LEGGED, _HUMANOID, _AERIAL = (f"{_FLOATING} (a legged robot)", f"{_FLOATING} (a humanoid)",
                               f"{_FLOATING} (an aerial robot)")
EXCLUDED: dict[str, str] = {  # file of the wheel (relative to robots/) -> why it is not a built-in robot
    "a1_description/urdf/a1.urdf": _LEGGED,
    "alexander_description/urdf/alexander_v1.lowerBodyOnly.urdf": _LEGGED,
    "anymal_b_simple_description/robots/anymal.urdf": _LEGGED,
    "anymal_b_simple_description/robots/anymal-kinova.urdf": f"{_FLOATING} (a legged robot carrying an arm)",
    "anymal_c_simple_description/urdf/anymal.urdf": _LEGGED,
    "b1_description/urdf/b1.urdf": _LEGGED,
    "b1_description/urdf/b1-z1.urdf": f"{_FLOATING} (a legged robot carrying a Z1 arm: see z1)",
    "bolt_description/robots/bolt.urdf": _LEGGED,
    "go1_description/urdf/go1.urdf": _LEGGED,
    "go2_description/urdf/go2.urdf": _LEGGED,
    "hyq_description/robots/hyq_no_sensors.urdf": _LEGGED,
    "laikago_description/urdf/laikago.urdf": _LEGGED,
    "quadruped_description/urdf/quadruped.urdf": _LEGGED,
    "solo_description/robots/solo.urdf": _LEGGED,
    "solo_description/robots/solo12.urdf": _LEGGED,
    "centauro_description/urdf/centauro.urdf": f"{_FLOATING} (a legged robot with two arms)",
    "g1_description/urdf/g1_29dof_rev_1_0.urdf": _HUMANOID,
    "g1_description/urdf/g1_29dof_with_hand_rev_1_0.urdf": _HUMANOID,
    "human_description/robots/human.urdf": _HUMANOID,
    "icub_description/robots/icub.urdf": _HUMANOID,
    "icub_description/robots/icub_reduced.urdf": _HUMANOID,
    "romeo_description/urdf/romeo.urdf": _HUMANOID,
    "romeo_description/urdf/romeo_laas_small.urdf": _HUMANOID,
    "romeo_description/urdf/romeo_small.urdf": _HUMANOID,
    "simple_humanoid_description/urdf/simple_humanoid.urdf": _HUMANOID,
    "simple_humanoid_description/urdf/simple_humanoid_classical.urdf": _HUMANOID,
    "talos_data/robots/talos_full_v2.urdf": _HUMANOID,
    "talos_data/robots/talos_full_v2_box.urdf": _HUMANOID,
    "talos_data/robots/talos_reduced.urdf": _HUMANOID,
    "talos_data/robots/talos_reduced_box.urdf": _HUMANOID,
    "talos_data/robots/talos_reduced_corrected.urdf": _HUMANOID,
    "borinot_description/urdf/borinot_flying_arm_2.urdf": f"{_FLOATING} (an arm on a drone)",
    "hextilt_description/urdf/hextilt_flying_arm_5.urdf": f"{_FLOATING} (an arm on a drone)",
    "hector_description/robots/quadrotor_base.urdf": _AERIAL,
    "iris_description/robots/iris.urdf": _AERIAL,
    "iris_description/robots/iris_simple.urdf": _AERIAL,
    "allegro_hand_description/urdf/allegro_left_hand.urdf":
        "a hand: four fingers on one palm, not one arm (load_urdf(path, tip=...) picks one finger)",
    "allegro_hand_description/urdf/allegro_right_hand.urdf":
        "a hand: four fingers on one palm, not one arm (load_urdf(path, tip=...) picks one finger)",
    "ur_description/urdf/ur3.urdf": "an empty stub: a <robot> without name, links or joints (see ur3)",
    "panda_description/urdf/panda_collision.urdf": "the panda with extra collision geometry: the same dynamics as panda",
    "alex_description/urdf/alex_psyonic_hands.urdf":
        "the arms of alex_left/alex_right with multi-finger hands (load_urdf(path, tip=...) locks the fingers)",
    "alex_description/urdf/alex_sake_hands.urdf":
        "the arms of alex_left/alex_right with two-finger grippers (load_urdf(path, tip=...) locks them)",
}


# ---------------------------------------------------------------------------------------------
# finding files


def _pin():
    try:
        import pinocchio
    except ImportError:  # pragma: no cover - depends on the environment
        raise ParameterError("robot models need Pinocchio: pip install 'slidingmode[robots]'") from None
    return pinocchio


def _distribution():
    try:
        return metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise ParameterError("robot models need example-robot-data: pip install 'slidingmode[robots]'") from None


@lru_cache(maxsize=1)
def _shipped() -> dict[str, Path]:
    """Every URDF of the installed example-robot-data, by its path relative to ``robots/``."""
    dist = _distribution()
    out = {}
    for f in dist.files or ():
        s = str(f).replace("\\", "/")
        if s.endswith(".urdf") and "/robots/" in s:
            out[s.split("/robots/", 1)[1]] = Path(dist.locate_file(f))
    return out


def _unknown(kind: str, name: str, known) -> str:
    close = difflib.get_close_matches(name, list(known), n=3)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    return f"no {kind} {name!r}{hint}"


def _unknown_robot(name: str) -> str:
    close = difflib.get_close_matches(name, list(ROBOTS), n=3)
    hint = (f"did you mean {' or '.join(repr(c) for c in close)}?" if close
            else f"built-in robots: {', '.join(sorted(ROBOTS))}")
    return f"unknown robot {name!r} (not a built-in name, nor a .urdf file); {hint}"


def urdf_path(name: str) -> Path:
    """The installed URDF of a built-in robot (see the module docstring for the names)."""
    if name not in ROBOTS:
        raise ParameterError(_unknown_robot(name))
    files = _shipped()
    rel = ROBOTS[name].urdf
    if rel not in files:
        raise ParameterError(f"example-robot-data {_distribution().version} has no robots/{rel} (robot {name!r})")
    return files[rel]


# ---------------------------------------------------------------------------------------------
# reading a URDF


@dataclass(frozen=True)
class UrdfJoint:
    """A joint as the URDF states it: type, parent and child link, unit axis (in the joint frame),
    limits (``None`` where the URDF gives none or the type has none; position limits with
    ``lower == upper``, a placeholder some URDFs carry, count as none) and the joint it mimics."""

    name: str
    type: str
    parent: str
    child: str
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    lower: float | None = None
    upper: float | None = None
    velocity: float | None = None
    effort: float | None = None
    mimic: str | None = None


@dataclass(frozen=True)
class Urdf:
    """What a URDF file says about a kinematic tree (no geometry): its links (with their masses),
    joints by name, in file order, and the root link."""

    path: Path
    name: str
    links: dict[str, float]
    joints: dict[str, UrdfJoint]
    root: str
    parent_joint: dict[str, str] = field(default_factory=dict)  # link -> the joint whose child it is
    xml: ET.Element | None = field(default=None, repr=False, compare=False)

    @property
    def movable(self) -> list[str]:
        return [j.name for j in self.joints.values() if j.type in MOVABLE]

    def path_to(self, link: str) -> list[str]:
        """The joints (fixed ones too) from the root to ``link``, root first."""
        out = []
        while link in self.parent_joint:
            j = self.parent_joint[link]
            out.append(j)
            link = self.joints[j].parent
        return out[::-1]

    def movable_path_to(self, link: str) -> list[str]:
        return [j for j in self.path_to(link) if self.joints[j].type in MOVABLE]


def _float(path, where, text, default=None):
    if text is None:
        return default
    try:
        v = float(text)
    except ValueError:
        raise ParameterError(f"{path}: {where} is not a number: {text!r}") from None
    if not math.isfinite(v):  # float() takes "nan", "inf" and 1e400
        raise ParameterError(f"{path}: {where} must be a finite number, got {text!r}")
    return v


def _vector(path, where, text, default):
    if text is None:
        return default
    parts = text.split()
    try:
        v = tuple(float(x) for x in parts)
    except ValueError:
        v = ()
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise ParameterError(f"{path}: {where} must be three finite numbers, got {text!r}")
    return v


def resolve_path(path, base_dir=None) -> Path:
    """``path`` as given, or relative to ``base_dir`` (a scenario file's folder) when it is
    relative and ``base_dir`` is given; ``~`` expands."""
    p = Path(os.path.expanduser(str(path)))
    if not p.is_absolute() and base_dir is not None:
        p = Path(base_dir) / p
    return p


def read_urdf(path, base_dir=None) -> Urdf:
    """Parse a URDF file's links and joints (no geometry), with one-line errors for a missing or
    malformed file, a floating base, an unsupported joint type and a tree that is not one."""
    p = resolve_path(path, base_dir)
    if not p.exists():
        where = ""
        if not Path(os.path.expanduser(str(path))).is_absolute():
            where = f" (relative to {base_dir if base_dir is not None else f'the current folder {Path.cwd()}'})"
        raise ParameterError(f"{p}: no such URDF file{where}")
    if p.is_dir():
        raise ParameterError(f"{p}: is a folder, not a URDF file")
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as e:
        line, col = e.position
        raise ParameterError(f"{p}: malformed URDF (XML error at line {line}, column {col + 1}: "
                             f"{str(e).split(':')[0]})") from None
    except OSError as e:
        raise ParameterError(f"{p}: cannot read the URDF file: {e.strerror or e}") from None
    if root.tag != "robot":
        raise ParameterError(f"{p}: not a URDF: the root element is <{root.tag}>, not <robot>")
    xacro = next((el.tag.partition("}")[2] for el in root.iter() if "xacro" in el.tag.partition("}")[0]), None)
    if xacro is not None:  # the URDF parser skips them: an <xacro:include>'s links would be silently missing
        out = p.name.removesuffix(".xacro") if p.name.endswith(".xacro") else f"{p.stem}_expanded.urdf"
        out = out if out.endswith(".urdf") else f"{out}.urdf"
        raise ParameterError(f"{p}: a xacro file, not a URDF (it has <xacro:{xacro}>): expand it first, e.g. "
                             f"xacro {p.name} > {out}")
    if not root.get("name"):
        raise ParameterError(f"{p}: <robot> has no name attribute (the URDF parser Pinocchio uses requires one)")
    links = {}
    for el in root.findall("link"):
        name = el.get("name")
        if not name:
            raise ParameterError(f"{p}: a <link> without a name")
        if name in links:
            raise ParameterError(f"{p}: link {name!r} is defined twice; link names must be unique")
        mass = el.find("inertial/mass")
        inertial = el.find("inertial")
        # the URDF parser Pinocchio uses drops an <inertial> it cannot read with a message and no
        # error (the link then weighs nothing): everything in one is checked here
        if inertial is not None and (mass is None or mass.get("value") is None):
            raise ParameterError(f"{p}: link {name!r}: <inertial> needs <mass value=...>")
        links[name] = _float(p, f"link {name!r} mass", mass.get("value") if mass is not None else None, 0.0)
        if not links[name] >= 0.0:
            raise ParameterError(f"{p}: link {name!r} has mass {links[name]}; a mass must be finite and >= 0")
        inertia = el.find("inertial/inertia")
        if inertial is not None:
            missing = [k for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz") if inertia is None or inertia.get(k) is None]
            if missing:
                raise ParameterError(f"{p}: link {name!r}: <inertial> needs <inertia> with ixx, ixy, ixz, iyy, iyz "
                                     f"and izz (missing {', '.join(missing)})")
            for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                _float(p, f"link {name!r} inertia {k}", inertia.get(k))
            origin = inertial.find("origin")
            if origin is not None:
                for k in ("xyz", "rpy"):
                    _vector(p, f"link {name!r} inertial origin {k}", origin.get(k), None)
    if not links:
        raise ParameterError(f"{p}: the URDF has no links")
    joints, parent_joint = {}, {}
    for el in root.findall("joint"):
        name, kind = el.get("name"), el.get("type")
        if not name:
            raise ParameterError(f"{p}: a <joint> without a name")
        if name in joints:
            raise ParameterError(f"{p}: joint {name!r} is defined twice; joint names must be unique")
        par, chi = el.find("parent"), el.find("child")
        if par is None or chi is None or not par.get("link") or not chi.get("link"):
            raise ParameterError(f"{p}: joint {name!r} needs <parent link=...> and <child link=...>")
        parent, child = par.get("link"), chi.get("link")
        for end in (parent, child):
            if end not in links:
                raise ParameterError(f"{p}: joint {name!r} refers to {_unknown('link', end, links)}")
        if kind == "floating":
            raise ParameterError(f"{p}: joint {name!r} is floating: a floating base is not a manipulator "
                                 "(only fixed-base arms are supported)")
        if kind is None:
            raise ParameterError(f"{p}: joint {name!r} has no type attribute (revolute, continuous, prismatic or "
                                 "fixed)")
        if kind not in (*MOVABLE, "fixed"):
            from slidingmode.params import did_you_mean

            raise ParameterError(f"{p}: joint {name!r} is of type {kind!r}{did_you_mean(kind, (*MOVABLE, 'fixed'))}; "
                                 "supported: revolute, continuous, prismatic and fixed (lock it by making it fixed)")
        if parent == child:
            raise ParameterError(f"{p}: joint {name!r} has link {child!r} as both its parent and its child: a "
                                 "closed loop, not a tree")
        if child in parent_joint:
            raise ParameterError(f"{p}: link {child!r} is the child of two joints ({parent_joint[child]!r} and "
                                 f"{name!r}): a closed loop, not a tree")
        axis = _vector(p, f"joint {name!r} axis", el.find("axis").get("xyz") if el.find("axis") is not None else None,
                       (1.0, 0.0, 0.0))
        norm = math.sqrt(sum(a * a for a in axis))
        if kind in MOVABLE and norm == 0.0:
            raise ParameterError(f"{p}: joint {name!r} has a zero axis")
        axis = tuple(a / norm for a in axis) if norm > 0 else axis
        lim = el.find("limit")
        lo = hi = vel = eff = None
        if lim is not None:
            lo = _float(p, f"joint {name!r} lower limit", lim.get("lower"), 0.0)
            hi = _float(p, f"joint {name!r} upper limit", lim.get("upper"), 0.0)
            vel = _float(p, f"joint {name!r} velocity limit", lim.get("velocity"))
            eff = _float(p, f"joint {name!r} effort limit", lim.get("effort"))
        if kind in ("revolute", "prismatic") and lim is None:
            raise ParameterError(f"{p}: {kind} joint {name!r} has no <limit> (a URDF needs one; for a revolute "
                                 "joint without limits use type=\"continuous\")")
        if kind not in ("revolute", "prismatic") or lo == hi:  # lower == upper: a placeholder (MuJoCo ignores it too)
            lo = hi = None
        elif lo > hi:
            raise ParameterError(f"{p}: joint {name!r} has lower limit {lo} > upper limit {hi}")
        mim = el.find("mimic")
        joints[name] = UrdfJoint(name, kind, parent, child, axis, lo, hi, vel, eff,
                                 mim.get("joint") if mim is not None else None)
        parent_joint[child] = name
    roots = [name for name in links if name not in parent_joint]
    if not roots:
        raise ParameterError(f"{p}: every link is some joint's child: the joints form a closed loop, not a tree")
    if len(roots) != 1:
        raise ParameterError(f"{p}: the links form {len(roots)} trees (roots {', '.join(map(repr, roots[:4]))}), "
                             "not one")
    below = {}
    for j in joints.values():
        below.setdefault(j.parent, []).append(j.child)
    reached, todo = {roots[0]}, [roots[0]]
    while todo:
        for c in below.get(todo.pop(), ()):
            if c not in reached:
                reached.add(c)
                todo.append(c)
    apart = [name for name in links if name not in reached]  # one root, and links it does not reach: a loop
    if apart:
        raise ParameterError(f"{p}: joint {parent_joint[apart[0]]!r} is on a closed loop of joints that the root "
                             f"link {roots[0]!r} does not reach (links {', '.join(map(repr, apart[:4]))}): not a tree")
    return Urdf(p, root.get("name") or p.stem, links, joints, roots[0], parent_joint, root)


@contextlib.contextmanager
def _captured_stderr():
    """Collect what C++ code writes to the process's stderr (urdfdom prints its errors there) so
    that it reaches the user only inside our one-line message."""
    out = {"text": ""}
    try:
        fd = os.dup(2)
    except OSError:  # pragma: no cover - no stderr to redirect
        yield out
        return
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(fd, 2)
            os.close(fd)
            tmp.seek(0)
            out["text"] = tmp.read().decode("utf-8", "replace")


def _first_line(text: str) -> str:
    for line in text.splitlines():
        line = line.strip()
        if line and not line.lower().startswith("at line"):
            return line.removeprefix("Error:").strip()
    return ""


def _pin_model(urdf: Urdf):
    """Pinocchio's model of the URDF, without geometry (meshes and ``package://`` play no part),
    and the joints it knows under another name: ``pin.buildReducedModel`` fails on a joint named
    like a link (the SO-ARM100's ``gripper``), so such joints are renamed ``NAME__joint`` here."""
    pin = _pin()
    renamed = {}
    text = None
    clash = [j for j in urdf.joints if j in urdf.links]
    if clash and urdf.xml is not None:
        taken = set(urdf.joints) | set(urdf.links)
        for j in clash:
            new = f"{j}__joint"
            while new in taken:
                new += "_"
            renamed[j] = new
            taken.add(new)
        root = copy.deepcopy(urdf.xml)
        for el in root.iter("joint"):  # the robot's joints, mimic references inside them, transmissions
            if el.get("name") in renamed:
                el.set("name", renamed[el.get("name")])
        for el in root.iter("mimic"):
            if el.get("joint") in renamed:
                el.set("joint", renamed[el.get("joint")])
        text = ET.tostring(root, encoding="unicode")
    failure = None
    with _captured_stderr() as err:
        try:
            model = pin.buildModelFromXML(text) if text is not None else pin.buildModelFromUrdf(str(urdf.path))
        except Exception as e:  # pinocchio raises ValueError/RuntimeError with urdfdom's message
            failure = e
    if failure is not None:
        problem = _first_line(err["text"]) or _first_line(str(failure)) or type(failure).__name__
        raise ParameterError(f"{urdf.path}: Pinocchio cannot read the URDF: {problem}")
    # urdfdom skips a part it cannot read with a message and goes on: an <inertial> (the link then
    # weighs nothing) is refused; a visual or collision geometry plays no part in the dynamics
    dropped = [ln.strip() for ln in err["text"].splitlines() if re.match(r"\s*Error.*inertia", ln, re.I)]
    if dropped:
        raise ParameterError(f"{urdf.path}: Pinocchio's URDF parser could not read a link's inertia: "
                             f"{_first_line(dropped[0])}")
    return model, renamed


# ---------------------------------------------------------------------------------------------
# choosing the chain


def _serial_order(urdf: Urdf, joints, path) -> list[str]:
    """``joints`` ordered from the base, or a ParameterError naming where they branch."""
    chosen = set(joints)
    depth = {j: len(urdf.movable_path_to(urdf.joints[j].child)) for j in chosen}
    carried: dict[str | None, list[str]] = {}  # nearest chosen ancestor (None: the base) -> chosen joints
    for j in chosen:
        up = [a for a in urdf.movable_path_to(urdf.joints[j].parent) if a in chosen]
        carried.setdefault(up[-1] if up else None, []).append(j)
    for at, below in sorted(carried.items(), key=lambda kv: -1 if kv[0] is None else depth[kv[0]]):
        if len(below) > 1:
            below = sorted(below, key=lambda j: list(urdf.joints).index(j))
            where = f"joint {at!r} carries" if at else "the base carries"
            tips = [_leaf(urdf, j) for j in below]
            beyond = [j for j in chosen if any(b in urdf.movable_path_to(urdf.joints[j].child) for b in below)]
            beyond.sort(key=list(urdf.joints).index)
            lock = repr(beyond) if len(beyond) <= 4 else "[...]"
            raise ParameterError(
                f"{path}: not a serial chain: {where} {len(below)} movable branches (starting at "
                f"{', '.join(map(repr, below))}); lock them (locked={lock}) or choose the tip link "
                f"(tip={tips[0]!r}, say)")
    return sorted(chosen, key=depth.get)


def _leaf(urdf: Urdf, joint: str) -> str:
    """The deepest link below ``joint`` along its first movable branch (a tip to suggest)."""
    link = urdf.joints[joint].child
    while True:
        nxt = [j for j in urdf.joints.values() if j.parent == link]
        if not nxt:
            return link
        movable = [j for j in nxt if j.type in MOVABLE]
        link = (movable or nxt)[0].child


@dataclass(frozen=True)
class RobotModel:
    """A robot resolved from its URDF: the chain, the reduced Pinocchio model it was built from
    (``model``, nq may exceed nv for continuous joints), the controlled joints (chain order), the
    locked joints with their positions, the tip link and where it all came from."""

    chain: SerialChain
    model: object
    urdf: Urdf
    controlled: tuple[str, ...]
    locked: dict[str, float]
    tip: str
    source: str


def _clip(j: UrdfJoint, value: float) -> float:
    if j.lower is not None and j.upper is not None:
        return float(min(max(value, j.lower), j.upper))
    return float(value)


def _as_names(path, what, value) -> tuple[str, ...] | None:
    if value is None:
        return None
    if isinstance(value, str):
        value = [value]
    try:
        names = tuple(value)
    except TypeError:
        raise ParameterError(f"{path}: {what} must be a list of joint names, got {value!r}") from None
    for v in names:
        if not isinstance(v, str):
            raise ParameterError(f"{path}: {what} must be a list of joint names, got {v!r}", what, "joint names", v)
    twice = next((v for i, v in enumerate(names) if v in names[:i]), None)
    if twice is not None:  # it was dropped silently
        raise ParameterError(f"{path}: {what} names joint {twice!r} twice", what, "each joint once", twice)
    return names


def _resolve(name_or_path, base_dir=None, **options):
    """``(urdf file, options with a built-in robot's defaults filled in, source)``: a built-in name
    first, else a file (a name that is neither is an error with the near misses)."""
    s = str(name_or_path)
    if isinstance(name_or_path, str) and s in ROBOTS:
        spec = ROBOTS[s]  # its defaults where an option is not given (no default locks beside chosen joints)
        defaults = {"locked": () if options.get("controlled") is not None else spec.locked, "tip": spec.tip,
                    "name": spec.name}
        for k, v in defaults.items():
            if options.get(k) is None:
                options[k] = v
        return urdf_path(s), options, f"example-robot-data {_distribution().version}"
    looks_like_file = (not isinstance(name_or_path, str) or s.endswith((".urdf", ".xml")) or "/" in s
                       or os.sep in s or resolve_path(s, base_dir).exists())
    if not looks_like_file:
        raise ParameterError(_unknown_robot(s))
    return resolve_path(s, base_dir), options, "file"


def robot_model(name_or_path, *, controlled=None, locked=None, lock_positions=None, tip=None, name=None,
                base_dir=None) -> RobotModel:
    """Resolve a built-in robot or a URDF file into a :class:`RobotModel` (see :func:`load_urdf`
    for the options; a built-in robot's defaults for ``locked`` and ``tip`` apply where an option
    is not given)."""
    path, opts, source = _resolve(name_or_path, base_dir, controlled=controlled, locked=locked,
                                  lock_positions=lock_positions, tip=tip, name=name)
    urdf = read_urdf(path)
    return _build(urdf, source, **opts)


def _build(urdf: Urdf, source, *, controlled, locked, lock_positions, tip, name) -> RobotModel:
    path = urdf.path
    movable = urdf.movable
    if not movable:
        raise ParameterError(f"{path}: no movable joint (revolute, continuous or prismatic): nothing to control")
    controlled = given = _as_names(path, "controlled", controlled)  # given: as the user listed them
    locked = _as_names(path, "locked", locked) or ()
    for what, names in (("controlled", controlled or ()), ("locked", locked)):
        for j in names:
            if j not in urdf.joints:
                raise ParameterError(f"{path}: {what} names {_unknown('joint', j, movable)}")
            if urdf.joints[j].type == "fixed":
                raise ParameterError(f"{path}: {what} names joint {j!r}, which is fixed (nothing to control or lock)")
    both = [j for j in (controlled or ()) if j in locked]
    if both:
        raise ParameterError(f"{path}: joint {both[0]!r} is both controlled and locked")
    if tip is not None and tip not in urdf.links:
        raise ParameterError(f"{path}: tip names {_unknown('link', tip, urdf.links)}")

    if tip is not None:
        on_path = urdf.movable_path_to(tip)
        if controlled is None:
            controlled = [j for j in on_path if j not in locked]
        else:
            off = [j for j in controlled if j not in on_path]
            if off:
                raise ParameterError(f"{path}: controlled joint {off[0]!r} is not between the base and the tip link "
                                     f"{tip!r}")
        if not controlled:
            raise ParameterError(f"{path}: no controlled joint between the base and the tip link {tip!r}")
        order = _serial_order(urdf, controlled, path)
    else:
        if controlled is None:
            controlled = [j for j in movable if j not in locked]
            if not controlled:
                raise ParameterError(f"{path}: every movable joint is locked: nothing to control")
        order = _serial_order(urdf, controlled, path)
        tip = urdf.joints[order[-1]].child
    if given is not None and list(given) != list(order):  # every per-joint value follows the chain's order
        raise ParameterError(f"{path}: controlled lists {list(given)}, but the chain runs {list(order)} from the base; "
                             "list them in that order (the initial state, gains and limits are per joint in it)")
    for j in order:  # a mimic joint moves with its leader: as a joint of its own the dynamics would be another arm's
        if urdf.joints[j].mimic is not None:
            raise ParameterError(f"{path}: joint {j!r} mimics joint {urdf.joints[j].mimic!r} (it is coupled to it, "
                                 f"not actuated): lock it (locked = [{j!r}]) or remove its <mimic>")
    last = order[-1]
    if last not in urdf.movable_path_to(tip):
        raise ParameterError(f"{path}: the tip link {tip!r} is not carried by the last controlled joint {last!r}")

    lock_positions = dict(lock_positions or {})
    locked_at = {}
    for j in movable:
        if j in order:
            continue
        uj = urdf.joints[j]
        if j in lock_positions:
            v = lock_positions.pop(j)
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating) or not math.isfinite(v):
                raise ParameterError(f"{path}: lock_positions[{j!r}] must be a finite number, got {v!r}")
            if _clip(uj, v) != v:
                raise ParameterError(f"{path}: lock_positions[{j!r}] = {v} is outside the joint's limits "
                                     f"[{uj.lower}, {uj.upper}]")
            locked_at[j] = float(v)
        else:
            locked_at[j] = _clip(uj, 0.0)
    for j in lock_positions:
        if j in order:
            raise ParameterError(f"{path}: lock_positions names joint {j!r}, which is controlled")
        raise ParameterError(f"{path}: lock_positions names {_unknown('joint', j, movable)}")

    pin = _pin()
    model, renamed = _pin_model(urdf)
    pin_name = {j: renamed.get(j, j) for j in urdf.joints}
    if model.nv != len(movable):  # pragma: no cover - our reading and Pinocchio's should agree
        raise ParameterError(f"{path}: Pinocchio finds {model.nv} degrees of freedom, the URDF {len(movable)} joints")
    if locked_at:
        q_ref = pin.neutral(model)
        for j, v in locked_at.items():
            jm = model.joints[model.getJointId(pin_name[j])]
            if jm.nq == 2:
                q_ref[jm.idx_q], q_ref[jm.idx_q + 1] = math.cos(v), math.sin(v)
            else:
                q_ref[jm.idx_q] = v
        with _captured_stderr():
            model = pin.buildReducedModel(model, [model.getJointId(pin_name[j]) for j in locked_at], q_ref)
    names = list(model.names)[1:]
    if names != [pin_name[j] for j in order]:  # pragma: no cover - Pinocchio orders a chain from the base
        raise ParameterError(f"{path}: Pinocchio orders the chain {names}, expected {order}")
    try:
        chain = chain_from_pinocchio(model, name or urdf.name)
    except ParameterError as exc:  # a link's inertia that no body has (with the links merged into it)
        raise ParameterError(f"{path}: {exc} (the moving body: the joint's link and the links fixed to it, about "
                             "their centre of mass)") from None
    if renamed:  # the chain's joints under their URDF names
        chain = replace(chain, links=tuple(replace(lk, name=j) for lk, j in zip(chain.links, order, strict=True)))
    fid = model.getFrameId(tip, pin.FrameType.BODY)
    frame = model.frames[fid]
    if frame.parentJoint != model.njoints - 1:  # pragma: no cover - checked on the URDF above
        raise ParameterError(f"{path}: the tip link {tip!r} does not ride on the last joint {last!r}")
    X = frame.placement
    chain = SerialChain(chain.name, chain.links, chain.gravity, tip=tip, tip_rotation=tuple(np.ravel(X.rotation)),
                        tip_translation=tuple(X.translation))
    _check_mass_matrix(model, urdf, order)
    return RobotModel(chain, model, urdf, tuple(order), locked_at, tip, source)


def _check_mass_matrix(model, urdf: Urdf, order) -> None:
    """A joint that moves nothing (no mass or inertia beyond it along its motion) leaves M
    singular and the forward dynamics undefined: refuse it by name. (Pinocchio's CRBA at the
    neutral configuration: no compiled kernel is needed to load or list a robot.)"""
    pin = _pin()
    M = pin.crba(model, model.createData(), pin.neutral(model))
    for i, j in enumerate(order):
        if not M[i, i] > 1e-12 * max(1.0, float(np.abs(np.diag(M)).max())):
            raise ParameterError(f"{urdf.path}: joint {j!r} moves no mass or inertia (M[{i}, {i}] = {M[i, i]:.3g}): "
                                 "give its links an <inertial> or lock it")


def load_urdf(path, *, controlled=None, locked=None, lock_positions=None, tip=None, name=None,
              base_dir=None) -> SerialChain:
    """A URDF file as a :class:`~slidingmode.plants.chain.SerialChain`.

    - ``controlled``: the joints of the chain, base first (default: every movable joint from the
      base to ``tip`` that is not in ``locked``; without ``tip``, every movable joint not in
      ``locked``, which must then form one serial chain).
    - ``locked``: joints held fixed; every movable joint that is not controlled is locked.
    - ``lock_positions``: ``{joint: value}`` for locked joints (rad or m; default 0 clipped
      into the joint's limits; a value outside them is refused).
    - ``tip``: the link a payload rides on (``payload_com`` is in its frame); the fixed
      transform from the last controlled joint's link to it is kept in the chain (default: that
      link itself).
    - ``name``: the chain's name (default: the URDF's robot name); ``base_dir``: the folder a
      relative ``path`` is taken from (a scenario file's folder).

    Errors (a missing or malformed file, a floating base, an unsupported joint type, no movable
    joint, an unknown joint or link, a tree that does not reduce to one chain) are one-line
    :class:`ParameterError`\\ s naming the file.
    """
    urdf = read_urdf(path, base_dir)
    return _build(urdf, "file", controlled=controlled, locked=locked, lock_positions=lock_positions, tip=tip,
                  name=name).chain


def load_robot(name: str, **options) -> SerialChain:
    """A built-in robot as a :class:`SerialChain` (names in the module docstring), or a URDF file
    (a path ending in ``.urdf``); ``options`` as for :func:`load_urdf`, replacing the robot's
    defaults where given."""
    return robot_model(name, **options).chain


def pinocchio_model(name: str, **options):
    """The reduced Pinocchio model of a built-in robot (or URDF file) that :func:`load_robot`
    builds its chain from (for ``panda``: the fingers locked at 0)."""
    return robot_model(name, **options).model


def pinocchio_configuration(model, q) -> np.ndarray:
    """Pinocchio's configuration vector for joint positions ``q`` (one per joint of a chain):
    a continuous joint's angle becomes its ``(cos, sin)``."""
    q = np.asarray(q, float)
    out = np.empty(model.nq)
    for i in range(1, model.njoints):
        j = model.joints[i]
        if j.nq == 2:
            out[j.idx_q], out[j.idx_q + 1] = math.cos(q[j.idx_v]), math.sin(q[j.idx_v])
        else:
            out[j.idx_q] = q[j.idx_v]
    return out


def chain_from_pinocchio(model, name: str = "robot") -> SerialChain:
    """A :class:`SerialChain` with the joint placements, axes, types and inertias of a Pinocchio
    model of a serial chain of revolute, continuous and prismatic joints (anything else is
    rejected)."""
    links = []
    data = None
    for i in range(1, model.njoints):
        if model.parents[i] != i - 1:
            raise ParameterError(f"{name}: joint {model.names[i]!r} is not a serial-chain joint (parent "
                                 f"{model.parents[i]}, expected {i - 1})")
        j = model.joints[i]
        kind = j.shortname()
        if kind not in _KINDS:
            raise ParameterError(f"{name}: joint {model.names[i]!r} is a {kind}; only revolute, continuous and "
                                 "prismatic joints are supported")
        if kind in _AXES:
            axis = _AXES[kind]
        elif kind in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
            axis = tuple(float(a) for a in j.extract().axis)
        else:  # the unbounded unaligned revolute joint does not expose its axis: read it off S
            if data is None:
                data = model.createData()
                _pin().computeJointJacobians(model, data, _pin().neutral(model))
            axis = tuple(float(a) for a in np.asarray(data.joints[i].S).ravel()[3:6])
        X = model.jointPlacements[i]
        I = model.inertias[i]
        links.append(Link(model.names[i], tuple(np.ravel(X.rotation)), tuple(X.translation), axis,
                          float(I.mass), tuple(I.lever), tuple(np.ravel(I.inertia)), float(model.armature[i - 1]),
                          _KINDS[kind]))
    return SerialChain(name, tuple(links), tuple(float(g) for g in model.gravity.linear))


def arm2_pinocchio(arm):
    """The paper's arm (eq 47) as a Pinocchio model: two z-axis revolute joints, point masses m1
    at l1 and m2 at l2 along each link's x axis, rotor inertias J1, J2 as armature, gravity
    along -y (angles from the horizontal, as in the paper)."""
    pin = _pin()
    model = pin.Model()
    model.gravity.linear = np.array([0.0, -arm.g, 0.0])
    parent = 0
    for k, (m, l, placement) in enumerate(((arm.m1, arm.l1, 0.0), (arm.m2, arm.l2, arm.l1))):
        X = pin.SE3(np.eye(3), np.array([placement, 0.0, 0.0]))
        parent = model.addJoint(parent, pin.JointModelRZ(), X, f"joint{k + 1}")
        model.appendBodyToJoint(parent, pin.Inertia(m, np.array([l, 0.0, 0.0]), np.zeros((3, 3))), pin.SE3.Identity())
    model.armature = np.array([arm.J1, arm.J2])
    return model


# ---------------------------------------------------------------------------------------------
# listing and describing


def list_robots(include_excluded: bool = False) -> list[dict]:
    """The built-in robots: ``name``, ``joints`` (count), ``joint_types`` (one per joint),
    ``urdf`` (installed path), ``source``, ``locked``, ``tip``, ``description``. With
    ``include_excluded``, also every other URDF file the installed example-robot-data ships,
    with ``name = None``, ``usable = False`` and the ``reason``."""
    out = []
    for name in ROBOTS:
        r = robot_model(name)
        out.append({"name": name, "joints": r.chain.n_joints, "joint_types": r.chain.joint_types,
                    "urdf": str(r.urdf.path), "source": r.source, "locked": tuple(r.locked), "tip": r.tip,
                    "description": ROBOTS[name].description, "usable": True, "reason": ""})
    if include_excluded:
        used = {r.urdf for r in ROBOTS.values()}
        version = _distribution().version
        for rel, p in sorted(_shipped().items()):
            if rel in used:
                continue
            reason = EXCLUDED.get(rel, "not reviewed (new in this example-robot-data): load_urdf() it to try")
            out.append({"name": None, "joints": None, "joint_types": (), "urdf": str(p),
                        "source": f"example-robot-data {version}", "locked": (), "tip": None, "description": "",
                        "usable": False, "reason": reason})
    return out


def robot_info(name_or_path, **loader_options) -> dict:
    """What :func:`load_robot` makes of a built-in robot or URDF file, for ``robot show``:
    ``name``, ``source``, ``urdf``, ``joints`` (name, type, axis, limits, parent and child link,
    mimic), ``locked`` (name, type, position), ``links`` (each chain link's mass after locking
    and merging, and the URDF links merged into it), ``base_mass`` (what stays on the fixed
    base), ``total_mass`` (the moving links), ``home`` (0 clipped into each joint's limits),
    ``tip`` (link and its placement on the last link) and ``gravity``."""
    r = robot_model(name_or_path, **loader_options)
    urdf, chain = r.urdf, r.chain
    joints = []
    for j in r.controlled:
        u = urdf.joints[j]
        joints.append({"name": j, "type": u.type, "axis": u.axis, "lower": u.lower, "upper": u.upper,
                       "velocity": u.velocity, "effort": u.effort, "parent": u.parent, "child": u.child,
                       "mimic": u.mimic})
    carrier = {}  # URDF link -> the controlled joint that carries it (None: the base)
    controlled = set(r.controlled)
    for link in urdf.links:
        up = [a for a in urdf.movable_path_to(link) if a in controlled]
        carrier[link] = up[-1] if up else None
    links = []
    for j, lk in zip(r.controlled, chain.links, strict=True):
        links.append({"link": urdf.joints[j].child, "joint": j, "mass": lk.mass,
                      "merged": [n for n, c in carrier.items() if c == j and n != urdf.joints[j].child]})
    base_mass = float(r.model.inertias[0].mass)
    return {
        "name": chain.name, "source": r.source, "urdf": str(urdf.path), "robot": urdf.name,
        "n_joints": chain.n_joints, "joints": joints,
        "locked": [{"name": j, "type": urdf.joints[j].type, "position": v} for j, v in r.locked.items()],
        "links": links, "base_mass": base_mass, "total_mass": float(sum(lk.mass for lk in chain.links)),
        "home": [_clip(urdf.joints[j], 0.0) for j in r.controlled],
        "tip": {"link": r.tip, "translation": chain.tip_translation, "rotation": chain.tip_rotation},
        "gravity": chain.gravity,
    }


def _num(v, unit=""):
    return "-" if v is None else f"{v:.6g}{unit}"


def format_robot_info(info: dict) -> str:
    """:func:`robot_info` as text for a terminal."""
    base = f" ({info['base_mass']:.4g} kg on the base)" if info["base_mass"] else ""  # none: say nothing
    joints = f"{info['n_joints']} joint{'s' if info['n_joints'] != 1 else ''}"
    lines = [f"{info['name']}: {joints}, {info['total_mass']:.4g} kg moving{base}",
             f"  urdf    {info['urdf']} ({info['source']})"]
    rows = [[j["name"], j["type"], "(" + ", ".join(f"{a:.3g}" for a in j["axis"]) + ")", _num(j["lower"]),
             _num(j["upper"]), _num(j["velocity"]), _num(j["effort"]), f"{lk['mass']:.4g}",
             f"{home:.4g}" + (" m" if j["type"] == "prismatic" else "")]
            for j, lk, home in zip(info["joints"], info["links"], info["home"], strict=True)]
    head = ["joint", "type", "axis", "lower", "upper", "velocity", "effort", "mass (kg)", "home"]
    widths = [max(len(r[c]) for r in [head, *rows]) for c in range(len(head))]
    for r in [head, *rows]:  # text columns to the left, numbers to the right, each as wide as its widest
        cells = [v.ljust(w) if c < 3 or c == 8 else v.rjust(w) for c, (v, w) in enumerate(zip(r, widths, strict=True))]
        lines.append(("  " + "  ".join(cells)).rstrip())
    if info["locked"]:
        locked = ", ".join(f"{lk['name']}={lk['position']:.4g}" for lk in info["locked"])
        lines += textwrap.wrap(locked, 100, initial_indent="  locked  ", subsequent_indent="          ")
    t = info["tip"]
    tr = [x if abs(x) > 1e-12 else 0.0 for x in t["translation"]]
    offset = " at (" + ", ".join(f"{x:.4g}" for x in tr) + ") m on the last link" if any(tr) else ""
    lines.append(f"  tip     {t['link']}{offset}")
    lines.append("  gravity (" + ", ".join(f"{g:.4g}" for g in info["gravity"]) + ") m/s^2")
    return "\n".join(lines)
