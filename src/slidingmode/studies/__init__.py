"""Studies over many runs: Monte Carlo robustness sweeps (:mod:`slidingmode.studies.sweep`)."""
