"""Time `slidingmode reproduce sun2022` as a new user meets it: on a fresh clone of this
repository's HEAD, with an empty compile cache (cold: every loop and cached kernel compiled),
then again (warm: loaded from the cache), then warm without figures.

The clone's own ``src`` goes first on ``PYTHONPATH`` (so nothing compiled for the working tree is
reused) and ``SLIDINGMODE_CACHE_DIR`` points at a new empty directory. Issue 2 asks for the cold
run under 30 s; issue 4 for the warm run under 5 s.

    python benchmarks/bench_reproduce.py [--warm 2] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(cmd: list[str], env: dict) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=env)
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--warm", type=int, default=2, help="warm runs after the cold one (minimum reported)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        clone, cache, out = Path(d) / "clone", Path(d) / "cache", Path(d) / "out"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        head = subprocess.run(["git", "-C", str(clone), "rev-parse", "--short", "HEAD"], check=True,
                              capture_output=True, text=True).stdout.strip()
        env = {**os.environ, "PYTHONPATH": str(clone / "src"), "SLIDINGMODE_CACHE_DIR": str(cache)}
        cmd = [sys.executable, "-m", "slidingmode.cli", "reproduce", "sun2022", "--out"]
        cold = timed([*cmd, str(out / "cold")], env)
        warm = [timed([*cmd, str(out / f"warm{i}")], env) for i in range(args.warm)]
        nofig = timed([*cmd, str(out / "nofig"), "--no-figures"], env)
    res = {"commit": head, "cold_seconds": cold, "warm_seconds_min": min(warm), "warm_seconds_all": warm,
           "warm_no_figures_seconds": nofig, "load_average": os.getloadavg()[0]}
    if args.json:
        print(json.dumps(res))
    else:
        print(f"reproduce sun2022 on a fresh clone of {head}: cold {cold:.1f} s, warm {min(warm):.1f} s "
              f"(all {', '.join(f'{w:.1f}' for w in warm)}), warm without figures {nofig:.1f} s; "
              f"1-min load average at the end {res['load_average']:.2f}")


if __name__ == "__main__":
    main()
