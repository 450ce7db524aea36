"""Time `slidingmode reproduce sun2022` as a new user meets it: on a fresh clone of this
repository's HEAD, with an empty compile cache (cold: every loop and cached kernel compiled),
then again (warm: loaded from the cache), then warm without figures.

The clone's own ``src`` goes first on ``PYTHONPATH`` (so nothing compiled for the working tree is
reused) and ``SLIDINGMODE_CACHE_DIR`` points at a new empty directory. Issue 2 asks for the cold
run under 30 s; issue 4 for the warm run under 5 s.

The host's speed moves these times by half or more on the shared 2-core machines, so the script
also times the hand-written monolith of the paper run (``_mono_sun2022.py``, minimum of 5, before
and after the reproduce runs) as a reading of the host: ``monolith_seconds`` beside the times it
was taken with (0.11 s at quiet moments here, up to 0.19 s under load).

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
sys.path.insert(0, str(Path(__file__).resolve().parent))


def host_reading(repeat: int = 5) -> float:
    """Minimum seconds of the monolithic paper run in this process (compiled on first use)."""
    from _mono_sun2022 import paper_run

    paper_run()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        paper_run()
        times.append(time.perf_counter() - t)
    return min(times)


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
        before = host_reading()
        cold = timed([*cmd, str(out / "cold")], env)
        warm = [timed([*cmd, str(out / f"warm{i}")], env) for i in range(args.warm)]
        nofig = timed([*cmd, str(out / "nofig"), "--no-figures"], env)
        after = host_reading()
    res = {"commit": head, "cold_seconds": cold, "warm_seconds_min": min(warm), "warm_seconds_all": warm,
           "warm_no_figures_seconds": nofig, "load_average": os.getloadavg()[0],
           "monolith_seconds": [before, after]}
    if args.json:
        print(json.dumps(res))
    else:
        print(f"reproduce sun2022 on a fresh clone of {head}: cold {cold:.1f} s, warm {min(warm):.1f} s "
              f"(all {', '.join(f'{w:.1f}' for w in warm)}), warm without figures {nofig:.1f} s; "
              f"1-min load average at the end {res['load_average']:.2f}; host reading (monolith paper run) "
              f"{before:.3f} s before, {after:.3f} s after")


if __name__ == "__main__":
    main()
