"""Compare, in one run, slidingmode's compiled loop with the ways a Python user could simulate the same task.

    SLIDINGMODE_CACHE_DIR=/tmp/sm_cache python benchmarks/bench_compare.py [--repeat 5] [--json out.json] [--quick]

What it measures (sun2022 scenario, RNFTSMC + NDOB, RK4, dt = 1e-4 s, i.e. 10 000 steps per simulated second):

1. ours: the 20 s paper run, minimum over ``--repeat`` runs after a warm-up (which compiles or loads the
   numba cache); the compiled loop's own time (``stats["wall_seconds"]``) and the whole ``simulate()`` call.
2. numpy: ``numpy_loop`` of ``bench_paper_run.py`` (the same closed loop as plain Python + NumPy) on a short
   horizon, scaled per step.
3. scipy: ``solve_ivp`` (RK45, adaptive, rtol 1e-6, atol 1e-8) of the same closed loop, right-hand side written
   with the package's Python-level model methods: runs from t = 0 (0.2 s, 1 s) and 0.5 s windows started from our
   run's logged state at 5 s and 15 s (after the load step), each under a wall-clock cap; RHS evaluations, accepted
   steps, cost per simulated second, counters of what forces small steps (the discontinuous sign branch of the
   switching law, Coulomb sign(qd) flips), and a piecewise *estimate* for the 20 s run (labelled as such).
4. opensmc: the OpenSMC package (PyPI) simulating a 2-DOF arm tracking the same reference with its own
   ``TwoLinkArm``, ``NFTSMC`` (one per joint, computed-torque wrapper in ``_opensmc_arm.py``) and ``Simulator``
   (fixed-step RK4 at the same dt). Its model and controller are not identical to ours: see ``_opensmc_arm.py``.
   If opensmc is not installed (``pip install opensmc``) the script says so and goes on.
5. growth: ours at 3 horizons (seconds per simulated second should stay constant: linear in the horizon) and
   3 batch sizes (N independent runs with different initial states in a serial Python loop; seconds per run
   should stay constant). If ``slidingmode.simulation`` has a batch API (``simulate_many``) the same jobs go
   through it too, with 1 worker and with the default worker count.

Timings are minima over repeats (the slow baselines are repeated at most 3 times, the 1 s scipy run and capped
runs once; growth repeats go round-robin over the sizes). Measured on the project's machine type: a noisy 2-core
x86-64 box, 24 GiB; the default run takes about 3-4 minutes there (the 15 s scipy window may run into its 60 s cap),
``--quick`` about 10-30 s. Every number is measured in the run; nothing is stored.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import slidingmode
import slidingmode.simulation as sm_simulation
from slidingmode.scenario import load_scenario
from slidingmode.simulation import simulate

HERE = Path(__file__).resolve().parent
LINEAR_TOL = 0.15  # spread (max/min - 1) of the per-unit cost below which the table calls the growth linear
TRACK_TOL = 0.05  # rad: max |e| over the last 20 % of the horizon below which the OpenSMC check says "tracks"
BATCH_NAMES = ("simulate_batch", "simulate_many", "batch_simulate", "simulate_parallel")


def _sibling(name):
    """Import ``benchmarks/<name>.py`` whether this file runs as a script or is imported."""
    spec = importlib.util.spec_from_file_location(f"_bench_{name}", HERE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


_paper_run = _sibling("bench_paper_run")
numpy_loop = _paper_run.numpy_loop


# ----------------------------------------------------------------------------- helpers

def fmt(v, spec=".4g"):
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    return format(v, spec)


def table(title, header, rows, notes=()):
    cols = [header] + [[fmt(c) for c in r] for r in rows]
    w = [max(len(str(r[i])) for r in cols) for i in range(len(header))]
    print(f"\n== {title}")
    print("  " + "  ".join(str(h).rjust(w[i]) for i, h in enumerate(header)))
    print("  " + "  ".join("-" * w[i] for i in range(len(header))))
    for r in cols[1:]:
        print("  " + "  ".join(str(c).rjust(w[i]) for i, c in enumerate(r)))
    for n in notes:
        print(f"  note: {n}")


def loadavg():
    try:
        return list(os.getloadavg())
    except OSError:
        return None


def linear_verdict(spread):
    if spread <= LINEAR_TOL:
        return f"within {LINEAR_TOL:.0%}: linear growth"
    return f"above {LINEAR_TOL:.0%}: not constant in this run (machine noise or real non-linearity; rerun to tell)"


def best_of(fn, repeat):
    """Minimum wall time of ``fn()`` over ``repeat`` calls, and the last return value."""
    best, out = math.inf, None
    for _ in range(max(1, repeat)):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


# ----------------------------------------------------------------------------- ours

def run_ours(sc, spec, horizon, q0=None, qd0=None):
    return simulate(sc.plant, sc.nominal, spec.controller, sc.reference, q0=sc.q0 if q0 is None else q0,
                    qd0=sc.qd0 if qd0 is None else qd0, horizon=horizon, observer=spec.observer, options=sc.options)


def time_ours(sc, spec, horizon, repeat):
    """``(kernel_min, call_min, kernel_median, steps, result)`` over ``repeat`` runs."""
    kern, call, r = [], [], None
    for _ in range(max(1, repeat)):
        t = time.perf_counter()
        r = run_ours(sc, spec, horizon)
        call.append(time.perf_counter() - t)
        kern.append(r.stats["wall_seconds"])
    return min(kern), min(call), float(np.median(kern)), r.stats["steps"], r


def bench_ours(sc, spec, repeat):
    t = time.perf_counter()
    first = run_ours(sc, spec, 0.01)
    warm = time.perf_counter() - t
    kmin, cmin, kmed, steps, r = time_ours(sc, spec, sc.horizon, repeat)
    return {
        "horizon": sc.horizon, "steps": steps, "repeat": repeat,
        "warmup_seconds": warm, "warmup_compiled": bool(first.stats["compiled"]),
        "warmup_cache_hit": bool(first.stats["cache_hit"]),
        "kernel_seconds_min": kmin, "kernel_seconds_median": kmed, "call_seconds_min": cmin,
        "steps_per_second": steps / kmin, "steps_per_second_call": steps / cmin,
        "seconds_per_step": kmin / steps, "seconds_per_sim_second": kmin / sc.horizon,
        "real_time_factor": sc.horizon / kmin,
    }


# ----------------------------------------------------------------------------- numpy loop

def bench_numpy(sc, spec, horizon, repeat):
    wall, steps = best_of(lambda: numpy_loop(sc, spec, horizon), repeat)
    return {"horizon": horizon, "steps": steps, "repeat": repeat, "seconds_min": wall,
            "seconds_per_step": wall / steps, "steps_per_second": steps / wall,
            "seconds_per_sim_second": wall / horizon}


# ----------------------------------------------------------------------------- scipy

class _WallCap(Exception):
    pass


def closed_loop_rhs(sc, spec, arm, counts):
    """``f(t, x)`` of the closed loop on the true ``arm``, x = (q, qd, z): the RHS handed to solve_ivp.

    The closed loop is ``bench_paper_run.closed_loop``, the one ``numpy_loop`` integrates. ``counts``
    gets the number of evaluations, those on the discontinuous ``sign`` branch of the switching
    function (``||S|| > eps``) and the sign flips of ``qd`` between consecutive evaluations (where
    the Coulomb friction term jumps).
    """
    rhs = _paper_run.closed_loop(sc, spec)
    eps = float(getattr(spec.controller.switching, "eps", 0.0))
    counts.update(nfev=0, sign_branch=0, qd_sign_flips=0, t_max=-math.inf)
    last = {"sqd": None}

    def f(t, x):
        dx, S = rhs(t, x, arm)
        qd = x[sc.plant.n_joints:2 * sc.plant.n_joints]
        counts["nfev"] += 1
        counts["t_max"] = max(counts["t_max"], t)
        counts["sign_branch"] += bool(np.sqrt(S @ S) > eps)
        sqd = np.sign(qd)
        counts["qd_sign_flips"] += last["sqd"] is not None and bool(np.any(sqd != last["sqd"]))
        last["sqd"] = sqd
        return dx

    return f


def scipy_segment(sc, spec, t0, x0, horizon, rtol, atol, cap):
    """One solve_ivp RK45 run over ``[t0, t0 + horizon]`` from ``x0``, stopped after ``cap`` wall seconds."""
    from scipy.integrate import solve_ivp

    models = sc.plant.models()
    arm = models[sum(e.time <= t0 for e in sc.plant.events)]
    counts = {}
    f = closed_loop_rhs(sc, spec, arm, counts)
    start = time.perf_counter()
    deadline = start + cap

    def rhs(t, x):
        if time.perf_counter() > deadline:
            raise _WallCap
        return f(t, x)

    out = {"t0": t0, "horizon": horizon}
    try:
        sol = solve_ivp(rhs, (t0, t0 + horizon), x0, method="RK45", rtol=rtol, atol=atol)
    except _WallCap:
        out.update(completed=False, reached=max(counts["t_max"] - t0, 0.0), accepted_steps=None, x_end=None)
    else:
        out.update(completed=bool(sol.success), reached=float(sol.t[-1]) - t0, accepted_steps=len(sol.t) - 1,
                   min_step=float(np.min(np.diff(sol.t))), x_end=sol.y[:, -1].tolist())
    out.update(wall_seconds=time.perf_counter() - start, nfev=counts["nfev"], sign_branch_evals=counts["sign_branch"],
               qd_sign_flips=counts["qd_sign_flips"])
    if out["accepted_steps"]:
        out["mean_step"] = out["reached"] / out["accepted_steps"]
        out["steps_per_second"] = out["accepted_steps"] / out["wall_seconds"]
    out["seconds_per_sim_second"] = out["wall_seconds"] / out["reached"] if out["reached"] > 0 else None
    return out


def bench_scipy(sc, spec, from_zero, windows, window_len, repeat, rtol, atol, cap, ours_per_sim_s):
    """Runs from t = 0 on short horizons, plus windows later in the run started from our logged state."""
    n = sc.plant.n_joints
    ref = run_ours(sc, spec, sc.horizon)
    log_dt = sc.options.log_interval

    def ours_x(t):
        i = int(round(t / log_dt))
        if not math.isclose(ref.t[i], t, abs_tol=1e-9):
            raise ValueError(f"t = {t} is not on the log grid")
        return np.concatenate([ref.q[i], ref.qd[i], ref.z[i]]), i

    plan = [(0.0, h, min(repeat, 2) if k == 0 else 1, "from t = 0") for k, h in enumerate(from_zero)]
    plan += [(t0, window_len, min(repeat, 3), "window, from our state" +
              (", after the load step" if any(e.time <= t0 for e in sc.plant.events) else "")) for t0 in windows]
    runs = []
    for t0, h, reps, kind in plan:
        x0, _ = ours_x(t0) if t0 > 0 else (np.concatenate([sc.q0, sc.qd0, np.zeros(n)]), 0)
        best, done = None, 0
        while done < reps:
            r = scipy_segment(sc, spec, t0, x0, h, rtol, atol, cap)
            done += 1
            if best is None or (r["completed"] and r["wall_seconds"] < best["wall_seconds"]):
                best = r
            if not r["completed"]:
                break
        reps = done
        r = best
        r.update(repeat=reps, kind=kind, max_abs_qd_start=float(np.max(np.abs(x0[n:2 * n]))))
        if r["seconds_per_sim_second"] is not None:
            r["ratio_vs_ours_per_sim_second"] = r["seconds_per_sim_second"] / ours_per_sim_s
        if r["completed"] and t0 + h <= sc.horizon:
            _, j = ours_x(t0 + h)
            r["max_abs_q_diff_vs_ours"] = float(np.max(np.abs(np.array(r["x_end"][:n]) - ref.q[j])))
        runs.append(r)
    for r in runs:
        r["regime"] = regime(r, sc.options.dt)
    out = {"rtol": rtol, "atol": atol, "cap_seconds": cap, "runs": runs}
    done0 = [r for r in runs if r["t0"] == 0.0 and r["completed"]]
    wins = sorted((r for r in runs if r["t0"] > 0.0 and r["reached"] > 0), key=lambda r: r["t0"])
    if done0 and wins:
        head = max(done0, key=lambda r: r["horizon"])
        events = [e.time for e in sc.plant.events]
        bounds = [head["horizon"]]
        for w0, w1 in zip(wins, wins[1:], strict=False):
            between = [te for te in events if w0["t0"] < te <= w1["t0"]]
            bounds.append(between[0] if between else 0.5 * (w0["t0"] + w1["t0"]))
        bounds.append(sc.horizon)
        parts = [(lo, hi, w["seconds_per_sim_second"], w["completed"], w["t0"])
                 for lo, hi, w in zip(bounds[:-1], bounds[1:], wins, strict=True) if hi > lo]
        est = head["wall_seconds"] + sum((hi - lo) * rate for lo, hi, rate, _, _ in parts)
        what = f"measured 0-{head['horizon']:g} s run" + "".join(
            f" + {hi - lo:.3g} s x {rate:.3g} s/sim-s (window at {t0:g} s"
            + ("" if ok else ", CAPPED: its rate over the part it reached") + ")" for lo, hi, rate, ok, t0 in parts)
        out["estimate"] = {"what": what, "seconds_20s": est, "ratio_vs_ours": est / (ours_per_sim_s * sc.horizon),
                           "uses_capped_window": not all(p[3] for p in parts),
                           "parts": [{"from": lo, "to": hi, "seconds_per_sim_second": rate, "window_t0": t0}
                                     for lo, hi, rate, _, t0 in parts]}
    return out


def regime(r, dt):
    """What limits RK45's step in a run, from its own counters (a label for the table, not a measurement)."""
    nfev = max(r["nfev"], 1)
    if r["sign_branch_evals"] / nfev > 0.5:
        return "sign(S) switching"
    if r["qd_sign_flips"] / nfev > 0.1:
        return "Coulomb sign(qd)"
    mean = r.get("mean_step")
    if mean is not None and mean > dt:
        return "smooth (step > dt)"
    return "small steps"


# ----------------------------------------------------------------------------- opensmc

def bench_opensmc(sc, spec, horizon, repeat, ours_kernel_per_step, ours_per_sim_s):
    try:
        import opensmc
    except ImportError as exc:
        return {"available": False, "missing": f"opensmc is not installed ({exc}); pip install opensmc"}
    version = getattr(opensmc, "__version__", "?")
    try:
        arm = _sibling("_opensmc_arm")
    except (ImportError, AttributeError) as exc:
        return {"available": False, "version": version,
                "missing": f"opensmc {version} lacks a piece this benchmark needs (TwoLinkArm, NFTSMC, Simulator): {exc}"}
    dt = sc.options.dt
    run = arm.build(sc, horizon, dt)
    wall, res = best_of(run, repeat)
    steps = len(res["t"]) - 1
    sim_s = steps * dt
    e = np.asarray(res["e"])[:, [0, 2]]
    tail = max(1, len(e) // 5)
    ours = run_ours(sc, spec, horizon)
    return {
        "available": True, "version": version, "horizon": horizon, "dt": dt, "steps": steps, "repeat": repeat,
        "api": "opensmc.plants.TwoLinkArm, opensmc.controllers.NFTSMC (x2, per joint), opensmc.simulator.Simulator(rk4)",
        "seconds_min": wall, "seconds_per_step": wall / steps, "steps_per_second": steps / wall,
        "seconds_per_sim_second": wall / sim_s, "estimate_20s_seconds": wall / sim_s * sc.horizon,
        "ratio_vs_ours_per_step": (wall / steps) / ours_kernel_per_step,
        "ratio_vs_ours_per_sim_second": (wall / sim_s) / ours_per_sim_s,
        "tail_max_abs_error": np.abs(e[-tail:]).max(axis=0).tolist(),
        "ours_tail_max_abs_error": np.abs(ours.e[-max(1, len(ours.e) // 5):]).max(axis=0).tolist(),
        "finite": bool(np.all(np.isfinite(res["x"]))),
    }


# ----------------------------------------------------------------------------- growth

def bench_horizons(sc, spec, horizons, repeat):
    """Ours at each horizon; the repeats go round-robin over the horizons so that load on a shared machine
    hits every horizon alike; minimum per horizon."""
    kern = {h: math.inf for h in horizons}
    call = {h: math.inf for h in horizons}
    steps = {}
    for _ in range(max(1, repeat)):
        for h in horizons:
            t = time.perf_counter()
            r = run_ours(sc, spec, h)
            call[h] = min(call[h], time.perf_counter() - t)
            kern[h] = min(kern[h], r.stats["wall_seconds"])
            steps[h] = r.stats["steps"]
    rows = [{"horizon": h, "steps": steps[h], "kernel_seconds_min": kern[h], "call_seconds_min": call[h],
             "seconds_per_sim_second": kern[h] / h, "steps_per_second": steps[h] / kern[h]} for h in horizons]
    per = [r["seconds_per_sim_second"] for r in rows]
    slope, intercept = np.polyfit(np.array(horizons, float), np.array([kern[h] for h in horizons]), 1)
    return {"rows": rows, "per_sim_second_spread": max(per) / min(per) - 1.0,
            "fit_seconds_per_sim_second": float(slope), "fit_intercept_seconds": float(intercept)}


def initial_states(sc, n_runs, seed=0):
    rng = np.random.default_rng(seed)
    q0 = np.asarray(sc.q0) + rng.uniform(-0.1, 0.1, (n_runs, len(sc.q0)))
    qd0 = np.asarray(sc.qd0) + rng.uniform(-0.1, 0.1, (n_runs, len(sc.qd0)))
    return q0, qd0


def find_batch_api():
    """``(name, fn)`` of slidingmode's batch entry point if this checkout has one, else ``(None, None)``."""
    for name in BATCH_NAMES:
        fn = getattr(sm_simulation, name, None)
        if callable(fn):
            return name, fn
    return None, None


def _stats(r):
    """``reduce`` for the batch API: keep only the run's stats (what crosses the process boundary)."""
    return r.stats


def bench_batches(sc, spec, sizes, horizon, repeat):
    """N independent runs (serial loop, then the batch API if any); repeats round-robin, minimum kept."""
    states = {n_runs: initial_states(sc, n_runs) for n_runs in sizes}
    best_call = {n_runs: math.inf for n_runs in sizes}
    best_kern = {n_runs: math.inf for n_runs in sizes}
    for _ in range(max(1, repeat)):
        for n_runs in sizes:
            q0, qd0 = states[n_runs]
            t = time.perf_counter()
            kern = sum(run_ours(sc, spec, horizon, q0[i], qd0[i]).stats["wall_seconds"] for i in range(n_runs))
            best_call[n_runs] = min(best_call[n_runs], time.perf_counter() - t)
            best_kern[n_runs] = min(best_kern[n_runs], kern)
    rows = [{"n_runs": n, "horizon": horizon, "total_seconds_min": best_call[n], "seconds_per_run": best_call[n] / n,
             "kernel_seconds_per_run": best_kern[n] / n, "runs_per_second": n / best_call[n]} for n in sizes]
    per = [r["seconds_per_run"] for r in rows]
    out = {"mode": "serial Python loop over simulate()", "rows": rows, "per_run_spread": max(per) / min(per) - 1.0}
    name, fn = find_batch_api()
    out["batch_api"] = name
    if fn is None:
        return out
    job_cls = getattr(sm_simulation, "Job", None)
    workers_default = getattr(getattr(sm_simulation, "batch", None), "default_workers", os.cpu_count)() or 1
    out["batch_api_default_workers"] = workers_default
    cases = [(w, n) for w in sorted({1, workers_default}) for n in sizes]
    best = {c: (math.inf, None) for c in cases}
    errors = {}
    for _ in range(max(1, repeat)):
        for workers, n_runs in cases:
            if (workers, n_runs) in errors:
                continue
            q0, qd0 = states[n_runs]
            try:
                jobs = [job_cls(sc.plant, sc.nominal, spec.controller, sc.reference, tuple(q0[i]), tuple(qd0[i]),
                                horizon, spec.observer, sc.options) for i in range(n_runs)]
                t = time.perf_counter()
                stats = fn(jobs, workers=workers, reduce=_stats)
                wall = time.perf_counter() - t
                if wall < best[(workers, n_runs)][0]:
                    best[(workers, n_runs)] = (wall, sum(st["wall_seconds"] for st in stats))
            except Exception as exc:  # an API in flux: report what it did, do not crash the benchmark
                errors[(workers, n_runs)] = f"{type(exc).__name__}: {exc}"
    brow = []
    for workers, n_runs in cases:
        if (workers, n_runs) in errors:
            brow.append({"workers": workers, "n_runs": n_runs, "error": errors[(workers, n_runs)]})
            continue
        wall, kern = best[(workers, n_runs)]
        brow.append({"workers": workers, "n_runs": n_runs, "total_seconds_min": wall, "seconds_per_run": wall / n_runs,
                     "kernel_seconds_per_run": kern / n_runs, "runs_per_second": n_runs / wall,
                     "speedup_vs_serial_loop": best_call[n_runs] / wall})
    out["batch_api_rows"] = brow
    return out


# ----------------------------------------------------------------------------- main

def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="repeats of each timing of ours (minimum taken); default 5")
    ap.add_argument("--json", metavar="PATH", help="also write every number as one JSON object to PATH")
    ap.add_argument("--quick", action="store_true", help="small sizes, for a smoke test")
    ap.add_argument("--scipy-cap", type=float, default=None,
                    help="wall-clock cap (s) per solve_ivp run (default 60, quick 5)")
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--atol", type=float, default=1e-8)
    args = ap.parse_args(argv)
    if args.quick:
        sizes = {"numpy_h": 0.01, "scipy_h": [0.01, 0.03], "scipy_windows": [5.0, 15.0], "scipy_window_len": 0.02,
                 "opensmc_h": 0.1, "horizons": [0.5, 1.0, 2.0], "batches": [1, 2, 4], "batch_h": 0.5, "cap": 5.0}
    else:
        sizes = {"numpy_h": 0.05, "scipy_h": [0.2, 1.0], "scipy_windows": [5.0, 15.0], "scipy_window_len": 0.5,
                 "opensmc_h": 2.0, "horizons": [5.0, 10.0, 20.0], "batches": [1, 4, 16], "batch_h": 5.0, "cap": 60.0}
    cap = args.scipy_cap if args.scipy_cap is not None else sizes["cap"]
    slow_rep = min(args.repeat, 3)
    t_start = time.perf_counter()

    sc = load_scenario("sun2022")
    spec = sc.controller("rnftsmc")
    res = {"meta": {
        "python": sys.version.split()[0], "numpy": np.__version__, "platform": platform.platform(),
        "machine": platform.machine(), "cpu_count": os.cpu_count(), "slidingmode": getattr(slidingmode, "__version__", "?"),
        "scenario": sc.name, "controller": spec.id, "dt": sc.options.dt, "method": sc.options.method,
        "repeat": args.repeat, "quick": args.quick, "scipy_rtol": args.rtol, "scipy_atol": args.atol,
        "scipy_cap_seconds": cap, "cache_dir": os.environ.get("SLIDINGMODE_CACHE_DIR"), "loadavg_start": loadavg(),
    }}
    try:
        import numba
        import scipy
        res["meta"].update(numba=numba.__version__, scipy=scipy.__version__)
    except ImportError:
        pass
    print(f"bench_compare: sun2022 / {spec.id} + {spec.observer.id}, RK4 dt = {sc.options.dt:g} s "
          f"({round(1 / sc.options.dt)} steps per simulated second); {platform.machine()}, {os.cpu_count()} cores, "
          f"python {res['meta']['python']}, numpy {np.__version__}, load average at start "
          f"{'/'.join(f'{x:.2f}' for x in res['meta']['loadavg_start'] or [])}" + (" [--quick]" if args.quick else ""))

    ours = res["ours"] = bench_ours(sc, spec, args.repeat)
    per_step, per_sim = ours["seconds_per_step"], ours["seconds_per_sim_second"]
    table(f"1. ours: paper run, {ours['horizon']:g} s = {ours['steps']} steps, min of {args.repeat} after a warm-up",
          ["what", "seconds", "steps/s", "real-time x"],
          [["compiled loop (min)", ours["kernel_seconds_min"], ours["steps_per_second"], ours["real_time_factor"]],
           ["compiled loop (median)", ours["kernel_seconds_median"], ours["steps"] / ours["kernel_seconds_median"],
            ours["horizon"] / ours["kernel_seconds_median"]],
           ["whole simulate() call", ours["call_seconds_min"], ours["steps_per_second_call"],
            ours["horizon"] / ours["call_seconds_min"]]],
          [f"warm-up call {ours['warmup_seconds']:.3g} s (compiled now: {ours['warmup_compiled']}, "
           f"cache hit: {ours['warmup_cache_hit']})"])

    npl = res["numpy"] = bench_numpy(sc, spec, sizes["numpy_h"], slow_rep)
    npl["ratio_vs_ours_per_step"] = npl["seconds_per_step"] / per_step
    table(f"2. plain NumPy loop (bench_paper_run.numpy_loop), {npl['horizon']:g} s = {npl['steps']} steps, "
          f"min of {slow_rep}",
          ["what", "s/step", "steps/s", "20 s run (est.)", "ours is x faster"],
          [["numpy loop", npl["seconds_per_step"], npl["steps_per_second"], npl["seconds_per_step"] * ours["steps"],
            npl["ratio_vs_ours_per_step"]]],
          ["same RK4 at the same dt, scaled per step (the 20 s figure is steps x s/step, not run)"])

    sp = res["scipy"] = bench_scipy(sc, spec, sizes["scipy_h"], sizes["scipy_windows"], sizes["scipy_window_len"],
                                     args.repeat, args.rtol, args.atol, cap, per_sim)
    rows = []
    for r in sp["runs"]:
        span = f"{r['t0']:g}-{r['t0'] + r['horizon']:g} s"
        status = "" if r["completed"] else f" (capped at +{r['reached']:.3g} s)"
        rows.append([span + status, f"{r['kind']}; |qd| {r['max_abs_qd_start']:.2g}", r["regime"], r["repeat"],
                     r["wall_seconds"],
                     r["nfev"],
                     f"{r['sign_branch_evals'] / max(r['nfev'], 1):.0%}", r["qd_sign_flips"], r.get("accepted_steps"),
                     r.get("mean_step"), r.get("min_step"), r["seconds_per_sim_second"],
                     r.get("ratio_vs_ours_per_sim_second"), r.get("max_abs_q_diff_vs_ours")])
    notes = ["'sign br.': RHS evaluations with ||S|| > eps, where the switching function (eq 26) is the discontinuous "
             "sign(S); 'qd flips': sign changes of qd between evaluations, where the Coulomb term 5 sign(qd) jumps",
             "windows start from our compiled run's logged state (q, qd, z) and are integrated by scipy alone; "
             "'|q - ours|' compares the end state with our RK4 run; '|qd|': max joint speed at the start"]
    if "estimate" in sp:
        e = sp["estimate"]
        notes.append(f"20 s ESTIMATE (not a run): {e['what']} = {e['seconds_20s']:.4g} s "
                     f"({e['seconds_20s'] / 3600:.2g} h), i.e. ours about {e['ratio_vs_ours']:.3g}x faster over the "
                     f"paper run" + (" (rough: uses a capped window)" if e["uses_capped_window"] else ""))
    notes.append("'limited by' reads the counters: the sign branch of the switching law while reaching, the Coulomb "
                 "term once qd hovers at 0 (reference settled), else smooth; the 100 Hz disturbance alone lets RK45 "
                 "step above dt where the row says 'smooth'")
    table(f"3. scipy solve_ivp RK45 (rtol {args.rtol:g}, atol {args.atol:g}), same closed loop, wall cap {cap:g} s",
          ["span", "kind", "limited by", "reps", "wall s", "RHS evals", "sign br.", "qd flips", "steps", "mean step s",
           "min step s", "s per sim s", "ours x faster", "|q - ours|"], rows, notes)

    osm = res["opensmc"] = bench_opensmc(sc, spec, sizes["opensmc_h"], slow_rep, per_step, per_sim)
    if osm["available"]:
        table(f"4. OpenSMC {osm['version']}: its TwoLinkArm + NFTSMC (per joint) + Simulator(rk4), "
              f"{osm['steps'] * osm['dt']:g} s = {osm['steps']} steps, min of {slow_rep}",
              ["what", "seconds", "s/step", "steps/s", "20 s (est.)", "ours x faster/step", "ours x faster/sim s"],
              [["opensmc", osm["seconds_min"], osm["seconds_per_step"], osm["steps_per_second"],
                osm["estimate_20s_seconds"], osm["ratio_vs_ours_per_step"], osm["ratio_vs_ours_per_sim_second"]]],
              ["not the same computation: OpenSMC evaluates the controller and disturbance once per RK4 step "
               "(ours: every stage), has no NDOB, no Coulomb friction, no load step, and its arm puts I2 in M11/M12",
               f"sanity: max |e| over the last 20 % of the horizon, opensmc "
               f"{', '.join(f'{v:.2g}' for v in osm['tail_max_abs_error'])} rad, ours "
               f"{', '.join(f'{v:.2g}' for v in osm['ours_tail_max_abs_error'])} rad; "
               + ("both below" if max(osm["tail_max_abs_error"] + osm["ours_tail_max_abs_error"]) < TRACK_TOL
                  else "NOT both below") + f" {TRACK_TOL:g} rad"])
    else:
        print(f"\n== 4. OpenSMC: NOT MEASURED: {osm['missing']}")

    gh = res["growth_horizon"] = bench_horizons(sc, spec, sizes["horizons"], args.repeat)
    table(f"5a. growth with the horizon (ours, min of {args.repeat})",
          ["horizon s", "steps", "loop s", "s per sim s", "steps/s"],
          [[r["horizon"], r["steps"], r["kernel_seconds_min"], r["seconds_per_sim_second"], r["steps_per_second"]]
           for r in gh["rows"]],
          [f"seconds per simulated second spread (max/min - 1): {gh['per_sim_second_spread']:.1%}; least-squares "
           f"fit loop s = {gh['fit_seconds_per_sim_second']:.4g} x horizon + {gh['fit_intercept_seconds']:.2g} s; "
           f"spread {linear_verdict(gh['per_sim_second_spread'])}"])

    gb = res["growth_batch"] = bench_batches(sc, spec, sizes["batches"], sizes["batch_h"], args.repeat)
    notes = [f"N independent {sizes['batch_h']:g} s runs, initial states perturbed by U(-0.1, 0.1); "
             f"seconds per run (cost linear in N if constant) spread {gb['per_run_spread']:.1%}, "
             f"{linear_verdict(gb['per_run_spread'])}"]
    if gb["batch_api"] is None:
        notes.append(f"slidingmode.simulation has no batch API ({' / '.join(BATCH_NAMES)}) in this checkout: serial "
                     "loop only; a parallel batch API, once it exists, is measured there")
    else:
        notes.append(f"the batch API slidingmode.simulation.{gb['batch_api']} is timed below (5c)")
    table(f"5b. growth with the batch size (ours, serial loop, min of {args.repeat})",
          ["N runs", "total s", "s per run", "loop s per run", "runs/s"],
          [[r["n_runs"], r["total_seconds_min"], r["seconds_per_run"], r["kernel_seconds_per_run"], r["runs_per_second"]]
           for r in gb["rows"]], notes)
    if gb["batch_api"] is not None:
        rows = []
        for r in gb["batch_api_rows"]:
            if "error" in r:
                rows.append([r["workers"], r["n_runs"], "-", "-", "-", "-", r["error"]])
            else:
                rows.append([r["workers"], r["n_runs"], r["total_seconds_min"], r["seconds_per_run"],
                             r["kernel_seconds_per_run"], r["runs_per_second"], r["speedup_vs_serial_loop"]])
        table(f"5c. batch API slidingmode.simulation.{gb['batch_api']} (reduce = stats only), min of {args.repeat}",
              ["workers", "N runs", "total s", "s per run", "loop s per run", "runs/s", "x vs serial loop"], rows,
              [f"the same N jobs as 5b; workers = {gb['batch_api_default_workers']} is the default (the cores this "
               f"process may use); a pool of forked workers is started per call and its start-up is included"])

    summary = [["ours (compiled loop)", ours["steps_per_second"], ours["seconds_per_sim_second"], 1.0],
               ["plain NumPy loop", npl["steps_per_second"], npl["seconds_per_step"] * 1 / sc.options.dt,
                npl["ratio_vs_ours_per_step"]]]
    for r in sp["runs"]:
        if r["seconds_per_sim_second"] is not None:
            span = (f"{r['t0']:g}-{r['t0'] + r['horizon']:g} s" if r["completed"]
                    else f"{r['t0']:g} s + {r['reached']:.3g} s, capped")
            summary.append([f"scipy RK45 ({span})", r.get("steps_per_second", "-"),
                            r["seconds_per_sim_second"], r["ratio_vs_ours_per_sim_second"]])
    if "estimate" in sp:
        e = sp["estimate"]
        summary.append(["scipy RK45, 20 s ESTIMATE", "-", e["seconds_20s"] / sc.horizon, e["ratio_vs_ours"]])
    if osm["available"]:
        summary.append(["OpenSMC (own arm + NFTSMC)", osm["steps_per_second"], osm["seconds_per_sim_second"],
                        osm["ratio_vs_ours_per_sim_second"]])
    res["total_seconds"] = time.perf_counter() - t_start
    res["meta"]["loadavg_end"] = loadavg()
    table("summary", ["simulator", "steps/s", "wall s per sim s", "ours is x faster"], summary,
          [f"scipy steps are adaptive RK45 steps, the others fixed RK4 steps of {sc.options.dt:g} s",
           f"whole benchmark: {res['total_seconds']:.0f} s; load average at the end "
           f"{'/'.join(f'{x:.2f}' for x in res['meta']['loadavg_end'] or [])} (other processes on the 2 cores "
           f"slow every timing, and the parallel batch most)"])
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
        print(f"\nwrote {args.json}")
    return res


if __name__ == "__main__":
    main()
