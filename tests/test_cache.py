"""The compiled loop is cached on disk: a second process hits the cache, and an edited
component is recompiled (not served stale)."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

PROBE = """
import json, slidingmode as sm
arm = sm.TwoLinkArm()
plant = sm.TruePlant(arm.scaled(1.2), sm.ViscousCoulombFriction((5.0, 5.0), (0.0, 0.0)))
r = sm.simulate(plant, arm, sm.NFTSMC.sun2022(), sm.Reference.sun2022(), q0=[0.8, 1.5], qd0=[-1, 1],
                horizon=0.5, observer=sm.NDOB((20.0, 20.0)))
print(json.dumps({"compiled": r.stats["compiled"], "cache_hit": r.stats["cache_hit"], "q": r.q[-1].tolist()}))
"""


def _probe(src: Path, cache: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "SLIDINGMODE_CACHE_DIR": str(cache)}
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    edited = text.replace(old, new)
    assert edited != text, f"{old!r} not found in {path.name}"
    path.write_text(edited)


def test_cache_hits_in_new_process_and_edits_recompile(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(SRC / "slidingmode", src / "slidingmode", ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "cache"
    first = _probe(src, cache)
    assert first["compiled"] and not first["cache_hit"]
    second = _probe(src, cache)
    assert second["cache_hit"] and not second["compiled"]
    assert second["q"] == first["q"]
    # edit a component in another file than the loop: double the viscous friction
    _edit(src / "slidingmode" / "plants" / "friction.py", "F[i] = p[i] * v + p[n + i] * s",
          "F[i] = 2.0 * p[i] * v + p[n + i] * s")
    third = _probe(src, cache)
    assert third["compiled"] and not third["cache_hit"]
    assert third["q"] != first["q"]
    # edit a kernel that a component only reaches through another file (nftsmc -> linalg):
    # numba's own per-function cache would keep serving the old inlined code here
    _edit(src / "slidingmode" / "linalg.py", "tau[i] += h0[i] - gh[i]", "tau[i] += 1.5 * h0[i] - gh[i]")
    fourth = _probe(src, cache)
    assert fourth["compiled"] and not fourth["cache_hit"]
    assert fourth["q"] != third["q"]
