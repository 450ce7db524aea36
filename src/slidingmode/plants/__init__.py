"""Plants: the rigid arm models, friction, disturbances and timed parameter events."""

from slidingmode.plants.arm2 import TwoLinkArm
from slidingmode.plants.chain import Link, SerialChain
from slidingmode.plants.disturbance import SinusoidalDisturbance, SinusoidTerm
from slidingmode.plants.friction import ViscousCoulombFriction
from slidingmode.plants.true_plant import ParameterEvent, TruePlant

__all__ = [
    "Link",
    "SerialChain",
    "ParameterEvent",
    "SinusoidTerm",
    "SinusoidalDisturbance",
    "TruePlant",
    "TwoLinkArm",
    "ViscousCoulombFriction",
]
