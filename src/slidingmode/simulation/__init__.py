"""The compiled closed loop, its entry point :func:`simulate` and batches :func:`simulate_many`."""

from slidingmode.simulation.batch import Job, simulate_many
from slidingmode.simulation.simulate import SimOptions, SimulationDivergedError, SimulationResult, simulate

__all__ = ["Job", "SimOptions", "SimulationDivergedError", "SimulationResult", "simulate", "simulate_many"]
