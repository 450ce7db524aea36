"""slidingmode: robust sliding-mode tracking control of robot manipulators.

Reproduces and extends C. Sun, "Robust Finite Time Tracking Control for Robotic Manipulators
Based on Nonsingular Fast Terminal Sliding Mode", IJCAS 20(10), 2022.
"""

from slidingmode import _jit  # noqa: F401  (first: an LLVM setting for everything compiled below)
from slidingmode._validate import ParameterError
from slidingmode.control import NFTSMC, BoundaryLayerSat, Fraction, NFTSManifold, RobustSat, Sign, Tanh, ZeroTorque
from slidingmode.observers import NDOB, NoObserver
from slidingmode.plants import (
    ParameterEvent,
    SinusoidalDisturbance,
    SinusoidTerm,
    TruePlant,
    TwoLinkArm,
    ViscousCoulombFriction,
)
from slidingmode.reference import JointReference, Reference
from slidingmode.simulation import SimOptions, SimulationDivergedError, SimulationResult, simulate

__version__ = "0.1.0"

__all__ = [
    "NDOB",
    "NFTSMC",
    "BoundaryLayerSat",
    "Fraction",
    "JointReference",
    "NFTSManifold",
    "NoObserver",
    "ParameterError",
    "ParameterEvent",
    "Reference",
    "RobustSat",
    "Sign",
    "SimOptions",
    "SimulationDivergedError",
    "SimulationResult",
    "SinusoidTerm",
    "SinusoidalDisturbance",
    "Tanh",
    "TruePlant",
    "TwoLinkArm",
    "ViscousCoulombFriction",
    "ZeroTorque",
    "simulate",
]
