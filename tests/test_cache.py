"""The compiled loop is cached on disk: a second process hits the cache; an edited component, a
kernel it reaches through another file, or a user's own law is recompiled (never served stale);
an edit to a file whose code the loop does not compile keeps the hit."""

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

PROBE = """
import json, sys, slidingmode as sm
sys.path.insert(0, sys.argv[1])
import mylaw
arm = sm.TwoLinkArm()
plant = sm.TruePlant(arm.scaled(1.2), sm.ViscousCoulombFriction((5.0, 5.0), (0.0, 0.0)))
ctrl = mylaw.MyPD(Kp=100.0, Kd=20.0) if sys.argv[2] == "user" else sm.NFTSMC.sun2022()
r = sm.simulate(plant, arm, ctrl, sm.Reference.sun2022(), q0=[0.8, 1.5], qd0=[-1, 1], horizon=0.5,
                observer=sm.NDOB((20.0, 20.0)))
print(json.dumps({"compiled": r.stats["compiled"], "cache_hit": r.stats["cache_hit"], "q": r.q[-1].tolist()}))
"""

USER_LAW = '''
from slidingmode import ControlLaw, Param, kernel


@kernel
def my_pd(t, x, g, state, out):
    for i in range(x.q.shape[0]):
        out.u[i] = x.qddr[i] - g.Kd[i] * (x.qd[i] - x.qdr[i]) - g.Kp[i] * (x.q[i] - x.qr[i])
        out.s[i] = 0.0


class MyPD(ControlLaw):
    id = "my_pd"
    kernel = my_pd
    has_surface = False
    params = (Param("Kp", "position gain", constraint="> 0", tune=(1.0, 1e3, "log")),
              Param("Kd", "velocity gain", constraint="> 0", tune=(1.0, 1e2, "log")))
'''


def _probe(src: Path, cache: Path, user: Path, which: str = "builtin") -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "SLIDINGMODE_CACHE_DIR": str(cache)}
    out = subprocess.run([sys.executable, "-c", PROBE, str(user), which], env=env, capture_output=True, text=True,
                         timeout=600)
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
    user = tmp_path / "user"
    user.mkdir()
    (user / "mylaw.py").write_text(USER_LAW)
    cache = tmp_path / "cache"
    first = _probe(src, cache, user)
    assert first["compiled"] and not first["cache_hit"]
    second = _probe(src, cache, user)
    assert second["cache_hit"] and not second["compiled"]
    assert second["q"] == first["q"]
    # an edit the loop does not compile (the command line's help) keeps the hit
    _edit(src / "slidingmode" / "cli.py", "Robust sliding-mode tracking control", "Robust sliding-mode control")
    _edit(src / "slidingmode" / "report.py", '"""``report.md``', '"""The report, ``report.md``')
    assert _probe(src, cache, user)["cache_hit"]
    # edit a component in another file than the loop: double the viscous friction
    _edit(src / "slidingmode" / "plants" / "friction.py", "F[i] = g.viscous[i] * v + g.coulomb[i] * s",
          "F[i] = 2.0 * g.viscous[i] * v + g.coulomb[i] * s")
    third = _probe(src, cache, user)
    assert third["compiled"] and not third["cache_hit"]
    assert third["q"] != first["q"]
    # edit a kernel that components only reach through another file (the NDOB and the arm -> linalg):
    # numba's own per-function cache would keep serving the old inlined code here
    _edit(src / "slidingmode" / "linalg.py", "x0 = (M[1, 1] * b[0] - M[0, 1] * b[1]) / det",
          "x0 = (M[1, 1] * b[0] - M[0, 1] * b[1]) / det * 1.001")
    fourth = _probe(src, cache, user)
    assert fourth["compiled"] and not fourth["cache_hit"]
    assert fourth["q"] != third["q"]
    # a user's own law, from their own file: cached, then recompiled when the file changes
    u1 = _probe(src, cache, user, "user")
    assert u1["compiled"]
    u2 = _probe(src, cache, user, "user")
    assert u2["cache_hit"] and u2["q"] == u1["q"]
    _edit(user / "mylaw.py", "- g.Kp[i] * (x.q[i] - x.qr[i])", "- 2.0 * g.Kp[i] * (x.q[i] - x.qr[i])")
    u3 = _probe(src, cache, user, "user")
    assert u3["compiled"] and u3["q"] != u1["q"]


def test_a_cache_folder_others_can_write_is_refused(tmp_path, monkeypatch):
    from slidingmode.errors import OutputError
    from slidingmode.simulation.compose import cache_dir

    d = tmp_path / "shared-cache"
    d.mkdir()
    os.chmod(d, 0o777)
    monkeypatch.setenv("SLIDINGMODE_CACHE_DIR", str(d))
    with pytest.raises(OutputError, match=r"refusing the cache folder .*other users can write to it \(mode 777\)"):
        cache_dir()
    fresh = tmp_path / "fresh"
    monkeypatch.setenv("SLIDINGMODE_CACHE_DIR", str(fresh))
    made = cache_dir()
    for folder in (fresh, made, made / "__pycache__"):  # created private, whatever the umask
        assert stat.S_IMODE(folder.stat().st_mode) & 0o077 == 0, oct(folder.stat().st_mode)


def test_pdf_font_subsets_are_kept_privately_and_never_taken_from_a_folder_others_can_write(tmp_path, monkeypatch):
    from slidingmode import plotting
    from slidingmode.errors import OutputError

    monkeypatch.setenv("SLIDINGMODE_CACHE_DIR", str(tmp_path / "mine"))
    fonts = plotting.font_cache_dir()
    assert fonts == tmp_path / "mine" / "pdf-fonts"
    for folder in (fonts.parent, fonts):
        assert stat.S_IMODE(folder.stat().st_mode) & 0o077 == 0, oct(folder.stat().st_mode)
    os.chmod(fonts, 0o777)  # a font subset planted there would be embedded in the user's PDFs
    with pytest.raises(OutputError, match=r"other users can write to it \(mode 777\)"):
        plotting.font_cache_dir()


def test_processes_that_need_one_loop_at_once_compile_it_once(tmp_path):
    """Two processes start the same cold loop at the same moment (a pool's spawned workers, two
    commands): one compiles it, the other waits for it and loads the machine code from the cache
    (without the per-loop lock both compiled it, each on its own core)."""
    user = tmp_path / "user"
    user.mkdir()
    (user / "mylaw.py").write_text(USER_LAW)
    env = {**os.environ, "PYTHONPATH": str(SRC), "SLIDINGMODE_CACHE_DIR": str(tmp_path / "cache")}
    procs = [subprocess.Popen([sys.executable, "-c", PROBE, str(user), "user"], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert all(p.returncode == 0 for p in procs), [err for _, err in outs]
    runs = [json.loads(out.strip().splitlines()[-1]) for out, _ in outs]
    assert sorted(r["compiled"] for r in runs) == [False, True], runs
    assert [r["cache_hit"] for r in runs if not r["compiled"]] == [True]
    assert runs[0]["q"] == runs[1]["q"]
