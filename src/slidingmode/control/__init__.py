"""Sliding manifolds, switching functions and control laws."""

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

__all__ = [
    "NFTSMC",
    "SWITCHING_TYPES",
    "BoundaryLayerSat",
    "Fraction",
    "NFTSManifold",
    "RobustSat",
    "Sign",
    "SwitchingFunction",
    "Tanh",
    "ZeroTorque",
]
