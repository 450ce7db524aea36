"""The serial-chain true plant's two forward-dynamics routes, ABA and CRBA + Cholesky, in one run.

For the Panda (7 joints) and the UR5 (6): the time of one kernel call (a compiled loop of 40 000
calls at drifting states, so nothing is hoisted) and of a whole `slidingmode bench` run of the
scenario (10 s at dt = 1 ms) with each route as the true plant's kernel. Interleaved, repeated,
minimum taken; the ratio ABA / CRBA is what to read (the machine's speed drifts).

    python benchmarks/bench_chain.py [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np
from numba import njit

from slidingmode.bench import bench
from slidingmode.plants.chain import FORWARD
from slidingmode.plants.joints import joint_trig
from slidingmode.scenario import load_scenario


def _make_caller(kernel):
    @njit
    def calls(q, cs, qd, tau, fr, p, M, h, qdd, k):
        for _ in range(k):
            q[0] += 1e-9  # a new state each call
            joint_trig(q, cs)  # as the loop does, once per stage for both models
            kernel(q, cs, qd, tau, fr, p, M, h, qdd)
        return qdd[0]

    return calls


def kernel_seconds(chain, route: str, calls: int = 40_000) -> float:
    n = chain.n_joints
    rng = np.random.default_rng(0)
    q, qd, tau = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-5, 5, n)
    args = (q, np.empty(2 * n), qd, tau, np.zeros(n), chain.pack(), np.empty((n, n)), np.empty(n), np.empty(n))
    f = _make_caller(FORWARD[route])
    f(*args, 10)
    t0 = time.perf_counter()
    f(*args, calls)
    return (time.perf_counter() - t0) / calls


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    out = {}
    for name in ("panda", "ur5"):
        sc = load_scenario(name)
        res = {r: {"kernel_us": [], "run_s": []} for r in FORWARD}
        for _ in range(args.repeat):
            for route in FORWARD:
                chain = sc.plant.model.with_params(forward_algorithm=route)
                res[route]["kernel_us"].append(1e6 * kernel_seconds(chain, route))
                s2 = replace(sc, plant=replace(sc.plant, model=chain))
                res[route]["run_s"].append(bench(s2, None, 3)["seconds_min"])
        best = {r: {k: min(v) for k, v in d.items()} for r, d in res.items()}
        out[name] = {**best, "aba_over_crba_kernel": best["aba"]["kernel_us"] / best["crba"]["kernel_us"],
                     "aba_over_crba_run": best["aba"]["run_s"] / best["crba"]["run_s"]}
    if args.json:
        print(json.dumps(out))
        return
    for name, d in out.items():
        print(f"{name}: kernel ABA {d['aba']['kernel_us']:.2f} us, CRBA + Cholesky {d['crba']['kernel_us']:.2f} us "
              f"(ABA / CRBA {d['aba_over_crba_kernel']:.2f}); 10 s run ABA {d['aba']['run_s']:.3f} s, "
              f"CRBA {d['crba']['run_s']:.3f} s (ABA / CRBA {d['aba_over_crba_run']:.2f})")


if __name__ == "__main__":
    main()
