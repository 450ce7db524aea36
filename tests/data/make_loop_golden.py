"""Log a few runs at full precision, for the regression test of the optimised loop (tests/test_loop_regression.py).

Made with commit 9325cfa (before the LLVM-inlining and fixed-shape changes):
    PYTHONPATH=<checkout of 9325cfa>/src python tests/data/make_loop_golden.py tests/data/loop_9325cfa.npz
"""
import sys

import numpy as np

from slidingmode.scenario import load_scenario
from slidingmode.simulation import SimOptions, simulate

sc = load_scenario("sun2022")
out = {}
for cid in ("rnftsmc", "nftsmc"):
    spec = sc.controller(cid)
    for mode, opts in (("continuous", SimOptions()), ("sampled", SimOptions(control_period=1e-3))):
        r = simulate(sc.plant, sc.nominal, spec.controller, sc.reference, q0=sc.q0, qd0=sc.qd0, horizon=12.0,
                     observer=spec.observer, options=opts)
        for f in ("q", "qd", "tau", "s", "gamma_hat", "gamma"):
            out[f"{cid}/{mode}/{f}"] = getattr(r, f)[::50]
np.savez_compressed(sys.argv[1], **out)
print(len(out))
