"""Compile time: what a user waits for before the first run.

Each case is timed in a fresh Python process with an empty cache folder (cold: the loop is
generated and compiled by numba, its machine code written to the cache) and then in another
fresh process with that cache (warm: the loop loaded from disk). The baseline, measured in the
same run, is the cold compile of the hand-written monolith of the paper run
(``_mono_sun2022.py``, numba's ``cache=False``: it always compiles), so a table taken on a busy
host keeps its ratios.

Cases (each compiles every distinct loop it needs, as the first run would, with a one-step run):

- ``snippet``: the README's Python snippet, one law (RNFTSMC + NDOB);
- ``reproduce``: every controller of ``reproduce sun2022``, sharing one loop;
- ``panda``: every controller of ``reproduce panda`` (7 joints, Pinocchio's chain kernels);
- ``user``: a law from a user's module (``examples/user_rnftsmc.py``, RNFTSMC written again as
  one kernel) with the NDOB on the paper's plant.

Times are the interpreter's whole process minus its start-up (an empty ``python -c pass``), so
they include importing the package. Repeat and take the minimum: the machines are shared.

``--against TREE`` compares this tree's cold compiles with another checkout's (``TREE/src`` first
on the path; ``git worktree add /tmp/before HEAD~1`` makes one), case by case, the two run one
after the other in every round, with the child processes' CPU seconds beside the wall time: a
change's effect on compile time when the host's speed moves by more than the change.

    python benchmarks/bench_compile.py [--repeat 3] [--only snippet,user] [--against TREE] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

_SNIPPET = """
import math
import slidingmode as sm
nominal = sm.TwoLinkArm()
w = 200 * math.pi
disturbance = sm.SinusoidalDisturbance((sm.SinusoidTerm(1, 0.5, w), sm.SinusoidTerm(1, 2.0, 1.0),
                                        sm.SinusoidTerm(2, 0.5, w), sm.SinusoidTerm(2, 1.0, 2.0, math.pi / 2)))
plant = sm.TruePlant(nominal.scaled(1.2), sm.ViscousCoulombFriction((5, 5), (5, 5)), disturbance,
                     events=(sm.ParameterEvent(10.0, {"m2": 3.5}),))
sm.simulate(plant, nominal, sm.NFTSMC.sun2022(), sm.Reference.sun2022(), q0=[0.8, 1.5], qd0=[-1, 1],
            horizon=1e-4, observer=sm.NDOB((20.0, 20.0)))
"""

_SCENARIO = """
from slidingmode.experiment import scenario_jobs
from slidingmode.scenario import load_scenario
from slidingmode.simulation.batch import _distinct_loops
for job, loop, _ in _distinct_loops(scenario_jobs(load_scenario({name!r}))):
    job.run(loop)
"""

_USER = """
import sys
sys.path.insert(0, {examples!r})
from dataclasses import replace
from slidingmode.experiment import scenario_jobs
from slidingmode.scenario import load_scenario
from user_rnftsmc import UserRNFTSMC
sc = load_scenario("sun2022")
job = scenario_jobs(sc, [sc.controller("rnftsmc")])[0]
law = UserRNFTSMC(K1=1.0, K2=1.0, alpha=2.0, beta=5 / 3, K=100.0, H=2.0)  # the built-in's gains
replace(job, controller=law, horizon=1e-4).run()
"""

_MONO = """
import sys
sys.path.insert(0, {bench!r})
from _mono_sun2022 import mono_run
mono_run(1e-4, 1, 0.8, 1.5, -1.0, 1.0)
"""

CASES = {
    "snippet": _SNIPPET,
    "reproduce": _SCENARIO.format(name="sun2022"),
    "panda": _SCENARIO.format(name="panda"),
    "user": _USER.format(examples=str(ROOT / "examples")),
}


def _env(cache: str, src: Path = ROOT / "src") -> dict:
    env = dict(os.environ, SLIDINGMODE_CACHE_DIR=cache)
    env["PYTHONPATH"] = os.pathsep.join([str(src), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(code: str, env: dict, cpu: list | None = None) -> float:
    """Wall seconds of ``python -c code``; its CPU seconds appended to ``cpu`` if given."""
    t, c = time.perf_counter(), _cpu()
    subprocess.run([sys.executable, "-c", code], check=True, env=env, stdout=subprocess.DEVNULL)
    if cpu is not None:
        cpu.append(_cpu() - c)
    return time.perf_counter() - t


def measure(name: str, startup: float, src: Path = ROOT / "src") -> dict:
    """Cold and warm seconds of case ``name`` (each in a fresh process; cold with an empty cache),
    and the cold compile's CPU seconds, with the package from ``src``."""
    with tempfile.TemporaryDirectory(prefix="bench-compile-") as cache:
        env = _env(cache, src)
        if name == "monolith":  # numba's cache for it goes to the empty folder too: always cold
            return {"cold": _timed(_MONO.format(bench=str(HERE)), dict(env, NUMBA_CACHE_DIR=cache)) - startup}
        cpu: list[float] = []
        cold = _timed(CASES[name], env, cpu) - startup
        warm = _timed(CASES[name], env) - startup
    return {"cold": cold, "warm": warm, "cold_cpu": cpu[0]}


def compare(names: list[str], other: Path, repeat: int, startup: float, as_json: bool) -> None:
    """Cold compiles of this tree and of ``other`` (a checkout), alternating within every round."""
    src = other / "src"
    if not (src / "slidingmode").is_dir():
        raise SystemExit(f"--against: {other} has no src/slidingmode (give a checkout's root)")
    rows: dict[tuple[str, str], list[dict]] = {(n, t): [] for n in names for t in ("this", "against")}
    for _ in range(repeat):
        for n in names:
            rows[n, "this"].append(measure(n, startup))
            rows[n, "against"].append(measure(n, startup, src))
    best = {k: {m: min(r[m] for r in rs) for m in ("cold", "cold_cpu")} for k, rs in rows.items()}
    if as_json:
        print(json.dumps({"repeat": repeat, "against": str(other),
                          "seconds": {f"{n}/{t}": b for (n, t), b in best.items()}}, indent=2))
        return
    print(f"cold compile, this tree against {other} (minimum of {repeat}, alternating; wall with the "
          "interpreter's start-up subtracted, and CPU)")
    print(f"{'case':<10} {'this':>7} {'against':>8} {'ratio':>6} {'cpu this':>9} {'cpu against':>12} {'ratio':>6}")
    for n in names:
        a, b = best[n, "this"], best[n, "against"]
        print(f"{n:<10} {a['cold']:7.2f} {b['cold']:8.2f} {a['cold'] / b['cold']:6.2f} {a['cold_cpu']:9.2f} "
              f"{b['cold_cpu']:12.2f} {a['cold_cpu'] / b['cold_cpu']:6.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="rounds (the minimum of each is reported)")
    ap.add_argument("--only", default=",".join(CASES), help="comma-separated cases (default: all)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--against", type=Path, metavar="TREE",
                    help="compare with another checkout's cold compiles instead of the monolith")
    args = ap.parse_args()
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = sorted(set(names) - set(CASES))
    if unknown:
        ap.error(f"unknown case(s) {', '.join(unknown)}; choose from {', '.join(CASES)}")
    startup = min(_timed("pass", dict(os.environ)) for _ in range(3))
    if args.against is not None:
        compare(names, args.against.resolve(), args.repeat, startup, args.json)
        return
    rows: dict[str, list[dict]] = {n: [] for n in ["monolith", *names]}
    for _ in range(args.repeat):  # rounds interleave the cases, so a busy minute hits them all
        for n in rows:
            rows[n].append(measure(n, startup))
    best = {n: {k: min(r[k] for r in rs) for k in ("cold", "warm") if k in rs[0]} for n, rs in rows.items()}
    mono = best["monolith"]["cold"]
    if args.json:
        print(json.dumps({"repeat": args.repeat, "seconds": best, "cold_over_monolith":
                          {n: b["cold"] / mono for n, b in best.items()}}, indent=2))
        return
    print(f"cold compile and warm load, seconds (minimum of {args.repeat}, fresh process each, "
          "interpreter start-up subtracted)")
    print(f"{'case':<10} {'cold':>7} {'warm':>7} {'cold / monolith':>16}")
    for n, b in best.items():
        warm = f"{b['warm']:7.2f}" if "warm" in b else f"{'-':>7}"
        print(f"{n:<10} {b['cold']:7.2f} {warm} {b['cold'] / mono:16.2f}")


if __name__ == "__main__":
    main()
