"""The compiled closed loop and its entry point :func:`simulate`."""

from slidingmode.simulation.simulate import SimOptions, SimulationDivergedError, SimulationResult, simulate

__all__ = ["SimOptions", "SimulationDivergedError", "SimulationResult", "simulate"]
