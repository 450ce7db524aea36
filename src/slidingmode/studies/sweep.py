"""Monte Carlo robustness sweeps: ``slidingmode sweep SCENARIO --samples N --seed S --out DIR``.

The scenario's ``[sweep]`` table declares the distributions (``uniform = [lo, hi]`` or
``normal = [mean, sd]``) of

- ``plant_scale``: a factor on every true-plant parameter (``TwoLinkArm.scaled``; a robot's
  ``inertia_scale``), applied after
- ``[sweep.plant]``: single true-plant parameters drawn as absolute values (``m1`` ... ``J2`` of
  the arm; ``payload_mass``, ``inertia_scale`` of a robot);
- ``q0``, ``qd0``: offsets added to each joint's initial position / velocity (one draw per joint);
- ``disturbance_scale``: a factor on every disturbance amplitude;
- ``load_value``: the value the first timed event sets (e.g. the load step's m2);
- ``load_time``: the first event's time, rounded to the integration grid.

Sample ``i`` draws from ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(i,)))``, so it
depends only on ``(seed, i)``: a run of N samples is the first N of any longer run, and results
do not depend on the worker count. Every controller of the scenario runs on every sample.

Outputs (all written atomically): ``runs.parquet`` (one row per sample and controller: every
metric per joint, the sampled values, the seed and sample index; a run that diverged is a row
flagged ``diverged``, with its ``error`` and ``diverged_t``, ``diverged_signal``,
``diverged_index``, ``diverged_value``, and no metrics), ``summary.csv`` (per controller and
metric: mean, sd, quantiles, a 95 % confidence interval of the mean, over the runs that did not
diverge; and per controller the count of ``diverged_runs``), figures (distributions of IAE,
ITAE and the chattering index; the |e| envelope over time; diverged runs left out) and
``envelopes.npz``.
Samples run as tasks of a :class:`~slidingmode.studies.cluster.TaskPool`: a local Dask cluster
(one worker per core) by default, this process with ``workers=1``, or an existing cluster with
``scheduler``; each task's outcome depends only on its sample, so the files are bit-identical
whichever ran them. Samples are saved in chunks under ``DIR/chunks/`` as each chunk completes; a sweep killed
at any moment and started again with the same arguments computes only the missing chunks, and its
final files equal those of an uninterrupted run. An interrupt (Ctrl-C, or SIGTERM turned into
``SystemExit``) ends it at once: the pool stops its workers, the chunks saved stay, and no file
is left half-written (each is written beside its target and renamed into place).
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from slidingmode import metrics as mt
from slidingmode._validate import ParameterError, integer
from slidingmode.io import atomic_path, check_out, write_text
from slidingmode.results import joint_units, units_text
from slidingmode.sampling import KNOBS, Distribution, check_load_time, parse_sweep  # noqa: F401  (re-exported)
from slidingmode.simulation import Job, SimulationDivergedError, compile_missing
from slidingmode.simulation.batch import shared_loops
from slidingmode.studies.cluster import TaskPool
from slidingmode.studies.progress import progress_bar

ENVELOPE_DT = 0.01  # s: grid of the stored |e| envelopes


def draw_sample(sc, seed: int, i: int) -> dict:
    """The sampled values of sample ``i`` (only the knobs the scenario declares)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
    n = sc.nominal.n_joints
    values = {}
    for name in KNOBS:  # fixed order: the draws do not depend on the table's order
        if name in sc.sweep:
            d = sc.sweep[name]
            values[name] = d.draw(rng, n) if name in ("q0", "qd0") else float(d.draw(rng))
    for name in sorted(k for k in sc.sweep if k.startswith("plant.")):  # then single parameters, by name
        values[name] = float(sc.sweep[name].draw(rng))
    if "load_time" in values:  # recorded as it is applied
        values["load_time"] = _load_time(sc, values["load_time"])
    if np.any(np.asarray(sc.options.q_noise) > 0):
        values["noise_seed"] = int(np.random.SeedSequence(seed, spawn_key=(i, 1)).generate_state(1)[0])
    return values


def _load_time(sc, t: float) -> float:
    """A drawn load time as the run applies it: on the step grid and within ``[0, horizon]`` (a
    normal's tail beyond the run is a load step at the start, or at the end: none)."""
    dt = sc.options.dt
    return min(max(round(t / dt) * dt, 0.0), sc.horizon)


def perturbed_jobs(sc, values: dict) -> list[Job]:
    """One job per controller of ``sc`` with the sampled ``values`` applied (``noise_seed``, drawn
    when the scenario measures q with noise, seeds that sample's measurement noise)."""
    plant = sc.plant
    params = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("plant.")}
    if params:
        try:
            plant = replace(plant, model=plant.model.with_params(**params))
        except ParameterError as exc:
            raise ParameterError(f"sweep.plant drew {params}: {exc}") from None
    if "plant_scale" in values:
        if values["plant_scale"] <= 0:
            raise ParameterError(f"sweep.plant_scale drew {values['plant_scale']!r}; it must stay > 0")
        plant = replace(plant, model=plant.model.scaled(values["plant_scale"]))
    if "disturbance_scale" in values:
        k = values["disturbance_scale"]
        plant = replace(plant, disturbance=plant.disturbance.scaled(k))
    if "load_value" in values or "load_time" in values:
        if not plant.events:
            raise ParameterError("sweep.load_value/load_time need a timed event in the scenario's plant")
        ev = plant.events[0]
        changes = dict(ev.set)
        if "load_value" in values:
            if len(changes) != 1:
                raise ParameterError(f"sweep.load_value needs the first event to set one parameter, it sets {changes}")
            changes = {next(iter(changes)): values["load_value"]}
        time = ev.time
        if "load_time" in values:
            time = _load_time(sc, values["load_time"])
        try:
            plant = replace(plant, events=(replace(ev, time=time, set=changes), *plant.events[1:]))
        except ParameterError as exc:
            drew = {k: values[k] for k in ("load_value", "load_time") if k in values}
            raise ParameterError(f"sweep drew {drew}: plant.events[0].set.{exc}", "sweep.load_value",
                                 exc.constraint, exc.value) from None
    q0 = tuple(np.add(sc.q0, values.get("q0", 0.0)))
    qd0 = tuple(np.add(sc.qd0, values.get("qd0", 0.0)))
    options = sc.options if "noise_seed" not in values else replace(sc.options, seed=int(values["noise_seed"]))
    return [Job(plant, sc.nominal, s.controller, sc.reference, q0, qd0, sc.horizon, s.observer, options)
            for s in sc.controllers]


def _reduce(r, settings) -> dict:
    """What a worker returns per run: every metric and the |e| envelope on a coarse grid."""
    m = mt.all_metrics(r, *settings)
    stride = max(1, round(ENVELOPE_DT / float(r.t[1] - r.t[0])))
    env = np.abs(r.e[::stride]).max(axis=1)
    return {"metrics": m, "envelope": env}


def _put(row: dict, name: str, v) -> None:
    """A scalar as column ``name``, a per-joint value as ``name_1``, ``name_2``, ..."""
    if np.ndim(v):
        for j, x in enumerate(v):
            row[f"{name}_{j + 1}"] = float(x)
    else:
        row[name] = float(v)


DIVERGED_COLUMNS = ("diverged_t", "diverged_signal", "diverged_index", "diverged_value")


def _rows(ids: list[str], seed: int, i: int, values: dict, outs: list) -> list[dict]:
    """One row per controller; a diverged run is a row flagged ``diverged`` with its ``error``
    message and where it diverged (``diverged_t``, ``_signal``, ``_index``, ``_value``), its
    metrics left out (NaN in the table)."""
    rows = []
    for cid, out in zip(ids, outs, strict=True):
        row = {"sample": i, "seed": seed, "controller": cid}
        diverged = isinstance(out, Exception)
        row["diverged"] = diverged
        row["error"] = str(out) if diverged else ""
        row["diverged_t"] = _float(getattr(out, "t", None)) if diverged else math.nan
        row["diverged_signal"] = str(out.signal or "") if diverged else ""
        row["diverged_index"] = int(out.index) if diverged and out.index is not None else None
        row["diverged_value"] = _float(getattr(out, "value", None)) if diverged else math.nan
        if not diverged:
            for k, v in out["metrics"].items():
                _put(row, k, v)
        for k, v in values.items():
            _put(row, f"sampled_{k}", v)
        rows.append(row)
    return rows


def _float(v) -> float:
    return math.nan if v is None else float(v)


def _frame(rows: list[dict]):
    """The rows as a table with the same column types whatever diverged (the index of a
    divergence is a nullable integer: missing where the run finished)."""
    import pandas as pd

    df = pd.DataFrame(rows)
    df["diverged_index"] = df["diverged_index"].astype("Int64")
    df["diverged_signal"] = df["diverged_signal"].astype(str)
    return df


def _fingerprint(sc, seed: int, chunk: int) -> str:
    """What the saved chunks depend on: the scenario, the seed, the chunking, the compiled loops
    (their keys cover every kernel's source, a user's modules included) and the Python code that
    turns a run into rows (the metrics and this module). Chunks of another fingerprint are not
    reused."""
    from slidingmode.scenario import dump_toml

    key = code_key(perturbed_jobs(sc, draw_sample(sc, seed, 0)), sys.modules[__name__])
    return hashlib.sha256(repr((dump_toml(sc), seed, chunk, *key)).encode()).hexdigest()[:16]


def code_key(jobs, module) -> tuple:
    """What a study's results depend on besides its scenario and settings: the keys of the loops
    ``jobs`` compile (they cover every kernel's source, a user's modules included) and the source
    of the code that turns a run into numbers (the metrics and the study's ``module``)."""
    from slidingmode.simulation.compose import loop_source

    loops = sorted({loop_source(lp)[0] for lp in shared_loops(jobs)})
    return loops, [hashlib.sha256(Path(m.__file__).read_bytes()).hexdigest() for m in (mt, module)]


def sample_task(jobs: list[Job], ids: list[str], seed: int, i: int, values: dict, settings: tuple):
    """Run sample ``i`` (every controller, here, in order): its table rows and |e| envelopes.
    A module-level function, so any :class:`~slidingmode.studies.cluster.TaskPool` can run it."""
    outs = []
    for job, loop in zip(jobs, shared_loops(jobs), strict=True):  # the loop compile_missing compiled
        try:
            outs.append(_reduce(job.run(loop), settings))
        except SimulationDivergedError as exc:
            outs.append(exc)
    envs = {f"{cid}/{i}": o["envelope"] for cid, o in zip(ids, outs, strict=True) if not isinstance(o, Exception)}
    return _rows(ids, seed, i, values, outs), envs


def run_sweep(sc, samples: int, seed: int, out: str | Path, workers: int | None = None, chunk: int = 8,
              figures: bool = True, progress: bool | None = None, scheduler: str | None = None,
              pool: TaskPool | None = None) -> dict[str, Path]:
    """Run (or resume) the sweep; returns the paths written.

    ``workers``/``scheduler`` choose the :class:`~slidingmode.studies.cluster.TaskPool` (default:
    a local Dask cluster, one worker per core; ``workers=1``: this process). ``progress``: a
    progress bar on stderr (``None``: only on a terminal)."""
    import pandas as pd

    if not sc.sweep:
        raise ParameterError(f"scenario {sc.name!r} has no [sweep] table of distributions")
    samples, chunk, seed = integer("samples", samples, 1), integer("chunk", chunk, 1), integer("seed", seed)
    check_load_time(sc.sweep, sc.horizon)
    out = check_out(out, "sweep")  # before any work: not a run's or a study's folder (a sweep's resumes)
    pool = pool or TaskPool(workers, scheduler)  # a pool passed in (a study's) overrides workers/scheduler
    cdir = out / "chunks"  # made by the first chunk saved: a sweep that fails before leaves nothing
    fp = _fingerprint(sc, seed, chunk)
    settings = (sc.after, sc.metrics.convergence_tol, sc.metrics.reaching_tol)
    ids = [s.id for s in sc.controllers]
    nchunks = math.ceil(samples / chunk)
    chunk_path = [cdir / f"chunk_{fp}_{c:05d}" for c in range(nchunks)]
    todo = {}  # chunk -> its sample indices
    for c in range(nchunks):
        pq, npz = chunk_path[c].with_suffix(".parquet"), chunk_path[c].with_suffix(".npz")
        lo, hi = c * chunk, min((c + 1) * chunk, samples)
        if not (pq.exists() and npz.exists() and pd.read_parquet(pq)["sample"].nunique() == hi - lo):
            todo[c] = list(range(lo, hi))
    draws = {i: draw_sample(sc, seed, i) for idx in todo.values() for i in idx}
    jobs = {i: perturbed_jobs(sc, v) for i, v in draws.items()}  # every draw is validated before any run
    if jobs:
        compile_missing([j for js in jobs.values() for j in js], pool.workers)
    order = sorted(jobs)
    pending = {c: len(idx) for c, idx in todo.items()}
    done: dict[int, tuple] = {}
    with pool, progress_bar(samples, f"sweep {sc.name}", progress) as advance:
        advance(samples - len(order))
        tasks = [(jobs[i], ids, seed, i, draws[i], settings) for i in order]
        for k, outcome in pool.run(sample_task, tasks):
            i = order[k]
            done[i] = outcome
            c = i // chunk
            pending[c] -= 1
            if pending[c] == 0:  # the chunk is complete: save it, and forget its outcomes
                rows, envs = [], {}
                for j in todo[c]:
                    r, e = done.pop(j)
                    rows += r
                    envs.update(e)
                with atomic_path(chunk_path[c].with_suffix(".npz")) as tmp:
                    with open(tmp, "wb") as f:
                        np.savez(f, **envs)
                with atomic_path(chunk_path[c].with_suffix(".parquet")) as tmp:
                    _frame(rows).to_parquet(tmp, index=False)
            advance(1)
    parts = [pd.read_parquet(p.with_suffix(".parquet")) for p in chunk_path]
    runs = pd.concat(parts, ignore_index=True).sort_values(["sample", "controller"], kind="stable")
    runs = runs[runs["sample"] < samples].reset_index(drop=True)
    paths = {"runs": out / "runs.parquet", "summary": out / "summary.csv", "envelopes": out / "envelopes.npz",
             "manifest": out / "sweep.json"}
    with atomic_path(paths["runs"]) as tmp:
        runs.to_parquet(tmp, index=False)
    summ = summary(runs)
    write_text(paths["summary"], summ.to_csv(index=False, float_format="%.6g"))
    envs = {}
    for p in chunk_path:
        with np.load(p.with_suffix(".npz")) as z:
            envs.update({k: z[k] for k in z.files if int(k.split("/")[1]) < samples})
    with atomic_path(paths["envelopes"]) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **dict(sorted(envs.items())))
    write_text(paths["manifest"], json.dumps({"scenario": sc.name, "samples": samples, "seed": seed, "chunk": chunk,
                                              "knobs": {k: d.to_dict() for k, d in sc.sweep.items()}}, indent=2) + "\n")
    if figures:
        paths.update(sweep_figures(runs, envs, sc, out))
    return paths


def every_sample_diverged(runs) -> list[str]:
    """One line per controller whose every sample diverged (``runs``: the ``runs.parquet`` table
    or its path), saying where the first one did: what ``slidingmode sweep`` reports (and exits 1
    on); a controller with some samples finished is not named (its diverged rows are data)."""
    import pandas as pd

    if not isinstance(runs, pd.DataFrame):
        runs = pd.read_parquet(runs)
    lines = []
    for cid, g in runs.groupby("controller", sort=False):
        if len(g) and g["diverged"].all():
            first = g.sort_values("sample", kind="stable").iloc[0]
            lines.append(f"every sample of controller {cid!r} diverged ({len(g)} of {len(g)}); the first, sample "
                         f"{int(first['sample'])}: {first['error']}")
    return lines


def ci95_half(x: np.ndarray) -> float:
    """The half-width of the 95 % Student t interval of the mean of ``x`` (NaN below 2 values)."""
    from scipy.stats import t

    n = x.size
    return float(t.ppf(0.975, n - 1)) * float(x.std(ddof=1)) / math.sqrt(n) if n > 1 else math.nan


def summary(runs) -> pd.DataFrame:  # noqa: F821
    """Per controller and metric: n, mean, sd, 5/25/50/75/95 % quantiles, 95 % CI of the mean
    (Student t), over the runs that did not diverge; then per controller a ``diverged_runs``
    row: ``n`` its runs, ``mean`` how many of them diverged (0 when none did; a controller all
    of whose runs diverged has this row only)."""
    import pandas as pd

    ok = runs[~runs["diverged"]]
    cols = [c for c in ok.columns if c not in ("sample", "seed", "controller", "error")
            and not c.startswith(("sampled_", "diverged"))]
    out = []
    for cid, g in ok.groupby("controller", sort=False):
        for c in cols:
            x = g[c].to_numpy(float)
            x = x[np.isfinite(x)]
            if x.size == 0:
                continue
            sd = float(x.std(ddof=1)) if x.size > 1 else math.nan
            half = ci95_half(x)
            q = np.quantile(x, [0.05, 0.25, 0.5, 0.75, 0.95])
            out.append({"controller": cid, "metric": c, "n": int(x.size), "mean": float(x.mean()), "sd": sd,
                        "q05": q[0], "q25": q[1], "median": q[2], "q75": q[3], "q95": q[4],
                        "ci95_low": float(x.mean()) - half, "ci95_high": float(x.mean()) + half})
    for cid, g in runs.groupby("controller", sort=False):
        out.append({"controller": cid, "metric": "diverged_runs", "n": len(g), "mean": float(g["diverged"].sum())})
    return pd.DataFrame(out)


def sweep_figures(runs, envs: dict, sc, out: Path) -> dict[str, Path]:
    """Box plots of IAE, ITAE and the chattering index per joint and the |e| envelope, over the
    runs that did not diverge (a controller all of whose runs diverged has an empty box and no
    envelope; the titles say how many runs were left out)."""
    from matplotlib.figure import Figure  # the object-oriented API: no pyplot, the user's backend untouched

    paths = {}
    ids = [s.id for s in sc.controllers]
    ok = runs[~runs["diverged"]]
    nd = int(runs["diverged"].sum())
    left_out = f"; {nd} diverged runs left out" if nd else ""
    n = sc.nominal.n_joints
    types = sc.plant.joint_types
    rad, nm = joint_units("rad", types, n), [units_text("N m s-1", (k,)) for k in types]
    for key, name in (("iae", "IAE"), ("itae", "ITAE"), ("chattering_index", "chattering")):
        labels = [f"{name} ({nm[j] if key == 'chattering_index' else rad[j] + (' s' if key == 'iae' else ' s^2')})"
                  for j in range(n)]
        label = labels[0] if len(set(labels)) == 1 else name
        fig = Figure(figsize=(3.2 * n, 3.4), layout="constrained")  # room for the labels, none wasted
        axes = fig.subplots(1, n, squeeze=False)
        for j in range(n):
            if j == 0 or labels[j] != labels[0]:  # the first joint's, and another where its unit differs
                axes[0, j].set_ylabel(labels[j])
            col = f"{key}_{j + 1}"
            data = [ok.loc[ok["controller"] == c, col].to_numpy(float) if col in ok else np.zeros(0) for c in ids]
            data = [x[np.isfinite(x)] for x in data]
            axes[0, j].boxplot(data, tick_labels=ids, showfliers=True)
            axes[0, j].set_title(f"joint {j + 1}", fontsize=8)
            axes[0, j].tick_params(axis="x", labelrotation=60, labelsize=6)
            if any(np.any(x > 0) for x in data):
                axes[0, j].set_yscale("log")
        fig.suptitle(f"{sc.name}: {label} over {runs['sample'].nunique()} samples{left_out}", fontsize=9)
        p = out / f"sweep_{key}.png"
        with atomic_path(p) as tmp:
            fig.savefig(tmp, format="png", dpi=120)
        paths[f"sweep_{key}.png"] = p
    fig = Figure(figsize=(7, 3.5), layout="constrained")
    ax = fig.subplots()
    drawn = False
    for c in ids:
        curves = [v for k, v in envs.items() if k.split("/")[0] == c]
        if not curves:
            continue
        m = min(len(v) for v in curves)
        arr = np.stack([v[:m] for v in curves])
        t = np.arange(m) * ENVELOPE_DT
        line, = ax.plot(t, np.median(arr, axis=0), lw=0.9, label=c)
        ax.fill_between(t, np.quantile(arr, 0.05, axis=0), np.quantile(arr, 0.95, axis=0), color=line.get_color(),
                        alpha=0.15)
        drawn = True
    if drawn:
        ax.set_yscale("log")
        ax.legend(fontsize=6)
    ax.set_title(f"{sc.name}: |e| envelope{left_out}", fontsize=9)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"max_i |e_i| ({' or '.join(dict.fromkeys(rad))}): median, 5-95 %")
    p = out / "sweep_envelope.png"
    with atomic_path(p) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    paths["sweep_envelope.png"] = p
    return paths
