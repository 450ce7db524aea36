"""Sliding manifolds, switching functions and control laws."""

from slidingmode.control.base import ControlLaw
from slidingmode.control.boukattaya2018 import Boukattaya2018
from slidingmode.control.classical import ClassicalSMC, ComputedTorquePD
from slidingmode.control.nftsmc import NFTSMC, NFTSManifold
from slidingmode.control.passive import ZeroTorque
from slidingmode.control.switching import (
    SWITCHING_TYPES,
    BoundaryLayerSat,
    Fraction,
    RobustSat,
    Sign,
    SwitchingFunction,
    Tanh,
)
from slidingmode.control.tsmc import TSMC
from slidingmode.control.yang2011 import Yang2011

LAWS: dict[str, type[ControlLaw]] = {
    cls.law: cls for cls in (NFTSMC, TSMC, Yang2011, Boukattaya2018, ComputedTorquePD, ClassicalSMC)
}

__all__ = [
    "LAWS",
    "NFTSMC",
    "SWITCHING_TYPES",
    "TSMC",
    "BoundaryLayerSat",
    "Boukattaya2018",
    "ClassicalSMC",
    "ComputedTorquePD",
    "ControlLaw",
    "Fraction",
    "NFTSManifold",
    "RobustSat",
    "Sign",
    "SwitchingFunction",
    "Tanh",
    "Yang2011",
    "ZeroTorque",
]
