"""Real arms from URDF through Pinocchio: the Franka Panda (7 joints) and the UR5 (6).

The URDFs come from the ``example-robot-data`` wheel (installed with the ``robots`` extra): its
files are found through the installed distribution, never downloaded. Pinocchio (``pin``) reads
the URDF; :func:`chain_from_pinocchio` turns the model's joint placements and inertias into a
:class:`~slidingmode.plants.chain.SerialChain`, whose compiled kernel is checked against
Pinocchio in the tests. The Panda's two finger joints are locked at 0 (the hand and fingers
become part of link 7), as ``shared/specs/robots.md`` describes.
"""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

import numpy as np

from slidingmode._validate import ParameterError
from slidingmode.plants.chain import Link, SerialChain

URDFS = {
    "panda": "robots/panda_description/urdf/panda.urdf",
    "ur5": "robots/ur_description/urdf/ur5_robot.urdf",
}
_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}


def _pin():
    try:
        import pinocchio
    except ImportError:  # pragma: no cover - depends on the environment
        raise ParameterError("robot models need Pinocchio: pip install 'slidingmode[robots]'") from None
    return pinocchio


def urdf_path(name: str) -> Path:
    """The installed URDF of a built-in robot (``panda`` or ``ur5``)."""
    if name not in URDFS:
        raise ParameterError(f"robot must be one of {sorted(URDFS)}, got {name!r}")
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise ParameterError("robot models need example-robot-data: pip install 'slidingmode[robots]'") from None
    for f in dist.files or ():
        if str(f).endswith(URDFS[name]):
            return Path(dist.locate_file(f))
    raise ParameterError(f"example-robot-data {dist.version} has no {URDFS[name]}")


def pinocchio_model(name: str):
    """The Pinocchio model of a built-in robot (Panda fingers locked at 0)."""
    pin = _pin()
    model = pin.buildModelFromUrdf(str(urdf_path(name)))
    if name == "panda":
        lock = [model.getJointId(j) for j in ("panda_finger_joint1", "panda_finger_joint2")]
        model = pin.buildReducedModel(model, lock, pin.neutral(model))
    return model


def chain_from_pinocchio(model, name: str = "robot") -> SerialChain:
    """A :class:`SerialChain` with the joint placements, axes and inertias of a Pinocchio model
    of a serial chain of revolute joints (anything else is rejected)."""
    links = []
    for i in range(1, model.njoints):
        if model.parents[i] != i - 1:
            raise ParameterError(f"{name}: joint {model.names[i]!r} is not a serial-chain joint (parent "
                                 f"{model.parents[i]}, expected {i - 1})")
        j = model.joints[i]
        kind = j.shortname()
        if kind in _AXES:
            axis = _AXES[kind]
        elif kind == "JointModelRevoluteUnaligned":
            axis = tuple(float(a) for a in j.extract().axis)
        else:
            raise ParameterError(f"{name}: joint {model.names[i]!r} is a {kind}; only revolute joints are supported")
        X = model.jointPlacements[i]
        I = model.inertias[i]
        links.append(Link(model.names[i], tuple(np.ravel(X.rotation)), tuple(X.translation), axis,
                          float(I.mass), tuple(I.lever), tuple(np.ravel(I.inertia)), float(model.armature[i - 1])))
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


def load_robot(name: str) -> SerialChain:
    """A built-in robot as a :class:`SerialChain` (``panda``: 7 joints, ``ur5``: 6)."""
    return chain_from_pinocchio(pinocchio_model(name), name)
