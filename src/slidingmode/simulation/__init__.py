"""The compiled closed loop, its entry point :func:`simulate` and batches :func:`simulate_many`."""

from slidingmode.simulation.batch import Job, compile_missing, simulate_many
from slidingmode.simulation.simulate import SimOptions, SimulationDivergedError, SimulationResult, simulate

__all__ = ["Job", "SimOptions", "SimulationDivergedError", "SimulationResult", "compile_missing", "simulate",
           "simulate_many"]
