"""``slidingmode bench``: time one run of a scenario's controller, once compiled."""

from __future__ import annotations

import statistics
import time

from slidingmode._validate import integer
from slidingmode.errors import SimulationDivergedError
from slidingmode.scenario import Scenario
from slidingmode.simulation import simulate


def bench(sc: Scenario, controller: str | None = None, repeat: int = 10) -> dict:
    """Run the scenario's ``controller`` (default: ``rnftsmc`` if present, else the first) once
    to warm up (compile or load from the disk cache), then ``repeat`` times; the time is the
    compiled loop's own (``stats["wall_seconds"]``), the minimum is the figure to quote."""
    integer("repeat", repeat, 1)
    ids = [c.id for c in sc.controllers]
    cid = controller or ("rnftsmc" if "rnftsmc" in ids else ids[0])
    spec = sc.controller(cid)

    def once():
        try:
            return simulate(sc.plant, sc.nominal, spec.controller, sc.reference, q0=sc.q0, qd0=sc.qd0,
                            horizon=sc.horizon, observer=spec.observer, options=sc.options)
        except SimulationDivergedError as exc:
            raise exc.for_controller(cid) from None

    t0 = time.perf_counter()
    warm = once()
    warmup = time.perf_counter() - t0
    times = [once().stats["wall_seconds"] for _ in range(repeat)]
    tmin, tmed = min(times), statistics.median(times)
    steps = warm.stats["steps"]
    return {
        "scenario": sc.name, "controller": cid, "repeat": repeat,
        "seconds_min": tmin, "seconds_median": tmed, "seconds_all": times,
        "steps": steps, "sim_seconds": sc.horizon, "dt": sc.options.dt, "method": sc.options.method,
        "steps_per_second": steps / tmin, "realtime_factor": sc.horizon / tmin,
        "warmup_seconds": warmup, "warmup_compiled": warm.stats["compiled"],
    }


def format_bench(b: dict) -> str:
    return (f"{b['scenario']} / {b['controller']}: {b['sim_seconds']:g} s simulated, {b['steps']} {b['method']} steps "
            f"(dt = {b['dt']:g} s), {b['repeat']} run{'s' if b['repeat'] != 1 else ''} after a warm-up of "
            f"{b['warmup_seconds']:.2f} s"
            f"{' (compiled)' if b['warmup_compiled'] else ''}\n"
            f"  min {b['seconds_min']:.4f} s   median {b['seconds_median']:.4f} s   "
            f"{b['steps_per_second']:.3g} steps/s   {b['realtime_factor']:.1f}x real time")
