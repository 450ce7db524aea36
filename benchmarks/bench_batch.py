"""Throughput of batches: N paper runs (20 s, RK4, dt = 1e-4, RNFTSMC + NDOB) with perturbed
initial states through ``simulate_many``, on 1 worker and on every core, in the same run.

Checks that the metrics are bit-identical for both worker counts and reports runs per second
and the ratio (the issue asks >= 1.8x on 2 cores for 100+ runs). Each configuration is timed
``--repeat`` times, interleaved; the minimum counts.

    python benchmarks/bench_batch.py [--runs 100] [--repeat 2] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from slidingmode import metrics
from slidingmode.scenario import load_scenario
from slidingmode.simulation import Job, simulate_many
from slidingmode.simulation.batch import default_workers


def jobs(n: int) -> list[Job]:
    sc = load_scenario("sun2022")
    spec = sc.controller("rnftsmc")
    rng = np.random.default_rng(2022)
    return [Job(sc.plant, sc.nominal, spec.controller, sc.reference, tuple(np.add(sc.q0, rng.uniform(-0.1, 0.1, 2))),
                sc.qd0, sc.horizon, spec.observer, sc.options) for _ in range(n)]


def itae_and_wall(r):
    """What each worker sends back: the ITAE (for the identity check) and its loop's own time."""
    return metrics.itae(r), r.stats["wall_seconds"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    js = jobs(args.runs)
    simulate_many(js[:2], workers=1)  # compile / load the loop outside the timing
    cores = default_workers()
    best = {1: np.inf, cores: np.inf}
    loop = {1: np.inf, cores: np.inf}
    out = {}
    for _ in range(args.repeat):
        for w in best:
            t = time.perf_counter()
            res = simulate_many(js, workers=w, reduce=itae_and_wall)
            best[w] = min(best[w], time.perf_counter() - t)
            loop[w] = min(loop[w], float(np.mean([x[1] for x in res])))
            out[w] = np.array([x[0] for x in res])
    identical = bool(np.array_equal(out[1], out[cores]))
    r = {"runs": args.runs, "cores": cores, "seconds_1_worker": best[1], f"seconds_{cores}_workers": best[cores],
         "runs_per_second_1": args.runs / best[1], f"runs_per_second_{cores}": args.runs / best[cores],
         "throughput_ratio": best[1] / best[cores], "bit_identical": identical,
         # if a run's own loop time grows with the worker count, the cores slow each other down
         # (shared hardware), which no pool can fix
         "loop_seconds_per_run_1": loop[1], f"loop_seconds_per_run_{cores}": loop[cores]}
    if args.json:
        print(json.dumps(r))
    else:
        for k, v in r.items():
            print(f"{k:>22}: {v:.4g}" if isinstance(v, float) else f"{k:>22}: {v}")


if __name__ == "__main__":
    main()
