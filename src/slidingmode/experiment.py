"""Run a scenario's controllers and write the reproduction outputs.

``run_scenario`` simulates; ``write_outputs`` writes what the CLI promises (table, metrics,
resolved scenario, trajectories, figures) from the results alone, without re-running.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import threading
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

from slidingmode import metrics as mt
from slidingmode.errors import SimulationDivergedError
from slidingmode.io import write_text
from slidingmode.results import drawn_paths, figure_plan, scenario_file_text, write_html, write_trajectories
from slidingmode.scenario import Scenario, scenario_to_dict
from slidingmode.simulation import Job, SimulationResult, simulate_many


@dataclass
class ScenarioRun:
    """The results of a scenario's controllers, the extra runs the paper's bounds need (``theory``,
    see :func:`slidingmode.theory.theory_jobs`; empty if not made), the MuJoCo comparison
    (``engines``) and the controllers whose run diverged (``failed``: id -> the error, with its
    time, signal and value; ``"mujoco comparison"`` for a run of :func:`mujoco_comparison` that
    diverged, its error attributed to the compared controller)."""

    scenario: Scenario
    results: dict[str, SimulationResult]
    theory: dict[str, SimulationResult] = field(default_factory=dict)
    engines: dict[str, SimulationResult] = field(default_factory=dict)  # see mujoco_comparison
    failed: dict[str, SimulationDivergedError] = field(default_factory=dict)

    @cached_property
    def metrics(self) -> dict[str, dict]:
        """Every metric of every controller that ran to the end, computed once from the results."""
        m = self.scenario.metrics
        return {cid: mt.all_metrics(r, self.scenario.after, m.convergence_tol, m.reaching_tol)
                for cid, r in self.results.items()}


def scenario_jobs(sc: Scenario, specs=None) -> list[Job]:
    """One :class:`~slidingmode.simulation.Job` per controller spec (default: all of ``sc``)."""
    specs = sc.controllers if specs is None else specs
    return [Job(sc.plant, sc.nominal, s.controller, sc.reference, sc.q0, sc.qd0, sc.horizon, s.observer, sc.options)
            for s in specs]


def run_scenario(sc: Scenario, controllers: list[str] | None = None, theory: bool = False,
                 workers: int | None = None) -> ScenarioRun:
    """Simulate every controller of ``sc`` (or those listed) on the scenario's true plant; with
    ``theory``, also the runs the paper's bounds need (if the scenario has an NFTSMC ``rnftsmc``).
    The runs are independent and go through :func:`~slidingmode.simulation.simulate_many`
    (``workers`` processes, default one per core; results do not depend on the count). A run
    that diverges does not stop the others: it is in ``failed``."""
    specs = sc.controllers if controllers is None else [sc.controller(c) for c in controllers]
    jobs = scenario_jobs(sc, specs)
    extra = {}
    if theory and any(c.id == "rnftsmc" for c in sc.controllers):
        from slidingmode.theory import applies, theory_jobs

        if not applies(sc.controller("rnftsmc").controller):
            extra = theory_jobs(sc)
    outs = simulate_many([*jobs, *extra.values()], workers=workers, errors="return")
    config = scenario_to_dict(sc)
    results, failed = {}, {}
    for spec, r in zip(specs, outs, strict=False):
        if isinstance(r, SimulationDivergedError):
            failed[spec.id] = r.for_controller(spec.id)
            continue
        r.config = {"scenario": config, "controller": spec.id, "label": spec.label}
        results[spec.id] = r
    truns = {k: r for k, r in zip(extra, outs[len(jobs):], strict=True) if not isinstance(r, SimulationDivergedError)}
    return ScenarioRun(sc, results, truns, failed=failed)


def mujoco_comparison(sc: Scenario, cid: str = "rnftsmc", control_period: float = 1e-3,
                      refine: int | None = None) -> dict[str, SimulationResult]:
    """``cid`` with the true plant on MuJoCo and, for a like-for-like reference, on our loop, both
    with the control sampled at ``control_period`` (MuJoCo cannot run control at its inner
    stages); each result's ``stats["controller"]`` is ``cid``. Keys: ``analytic_sampled``,
    ``mujoco``; with ``refine`` > 1 (default: 5 when the scenario's dt exceeds 1e-4 s, else none)
    also ``analytic_fine`` and ``mujoco_fine``, the same pair at ``dt / refine``, which shows how
    much of the difference is the integration step (MuJoCo holds friction and the disturbance
    over its step). A run that diverges raises its
    :class:`~slidingmode.errors.SimulationDivergedError`, attributed to ``cid`` and saying which
    run of the comparison it was."""
    from dataclasses import replace

    from slidingmode.simulation import simulate
    from slidingmode.simulation.mujoco_sim import simulate_mujoco

    def attributed(what, fn, *args, **kw):
        try:
            return fn(*args, **kw)
        except SimulationDivergedError as exc:
            raise exc.for_controller(cid, f"MuJoCo comparison ({what})") from None

    spec = sc.controller(cid)
    # the run's own loop, with sampled control: not the scenario's (continuous) loop, since the
    # control mode is compiled in; on first use this compiles a one-law loop
    refine = (5 if sc.options.dt > 1e-4 else 1) if refine is None else refine
    out = {}
    for suffix, dt in (("sampled", sc.options.dt), ("fine", sc.options.dt / refine))[: 1 + (refine > 1)]:
        opts = replace(sc.options, dt=dt, control_period=control_period)
        kw = dict(q0=sc.q0, qd0=sc.qd0, horizon=sc.horizon, observer=spec.observer, options=opts)
        args = (sc.plant, sc.nominal, spec.controller, sc.reference)
        out[f"analytic_{suffix}"] = attributed(f"our loop, dt = {dt:g} s", simulate, *args, **kw)
        out["mujoco" if suffix == "sampled" else "mujoco_fine"] = attributed(
            f"MuJoCo, dt = {dt:g} s", simulate_mujoco, *args, **kw)
    for r in out.values():
        r.stats["controller"] = cid  # which controller the report's section compares
    return out


def _fmt(x) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.6g}"


def table1_rows(run: ScenarioRun) -> list[dict]:
    """IAE and ITAE per controller and joint, with the paper's Table 1 numbers where the row is
    compared with them (:func:`slidingmode.report.paper_compared`), else None."""
    from slidingmode.report import paper_compared

    rows = []
    allm = run.metrics
    compared = paper_compared(run.scenario)
    for spec in run.scenario.controllers:
        if spec.id not in run.results:
            continue
        m = allm[spec.id]
        for j in range(run.results[spec.id].n_joints):
            rows.append({
                "controller": spec.id, "label": spec.label, "joint": j + 1,
                "iae": float(m["iae"][j]), "itae": float(m["itae"][j]),
                "paper_iae": spec.paper_iae[j] if compared[spec.id] and spec.paper_iae else None,
                "paper_itae": spec.paper_itae[j] if compared[spec.id] and spec.paper_itae else None,
            })
    return rows


def _csv(rows: list[dict], columns: list[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([r[c] if isinstance(r[c], str | int) else _fmt(r[c]) for c in columns])
    return buf.getvalue()


def metrics_rows(run: ScenarioRun) -> list[dict]:
    rows = []
    for cid, m in run.metrics.items():
        n = run.results[cid].n_joints
        for j in range(n):
            row = {"controller": cid, "joint": j + 1}
            for k in mt.PER_JOINT:
                row[k] = float(m[k][j])
            for k in mt.SCALAR:
                row[k] = float(m[k])
            rows.append(row)
    return rows


def format_table(rows: list[dict]) -> str:
    """Table 1 as text, with the paper's numbers and the percent difference where a row has them
    (no such columns when none has: the run is not compared with the paper)."""
    with_paper = any(r["paper_iae"] is not None or r["paper_itae"] is not None for r in rows)
    if with_paper:
        lines = [f"{'controller':<16}{'joint':>6}{'IAE':>10}{'paper':>9}{'diff':>8}{'ITAE':>10}{'paper':>9}{'diff':>8}"]
    else:
        lines = [f"{'controller':<16}{'joint':>6}{'IAE':>10}{'ITAE':>10}"]

    def pct(a, b):
        return f"{100 * (a - b) / b:+.1f}%" if b else ""

    recon = []
    for r in rows:
        pi, pt = r["paper_iae"], r["paper_itae"]
        cid = r["controller"]
        if "(reconstruction)" in r["label"]:
            cid += "*"
            if r["controller"] not in recon:
                recon.append(r["controller"])
        if not with_paper:
            lines.append(f"{cid:<16}{r['joint']:>6}{r['iae']:>10.4f}{r['itae']:>10.4f}")
            continue
        lines.append(
            f"{cid:<16}{r['joint']:>6}{r['iae']:>10.4f}{_fmt(pi):>9}{pct(r['iae'], pi) if pi else '':>8}"
            f"{r['itae']:>10.4f}{_fmt(pt):>9}{pct(r['itae'], pt) if pt else '':>8}"
        )
    if recon:
        lines.append(f"* reconstruction (the paper's comparison controllers; see report.md): {', '.join(recon)}")
    return "\n".join(lines)


class _Stopped(Exception):
    """The tables' thread was told to stop (the figures failed or were interrupted)."""


def _join(thread: threading.Thread) -> None:
    """Wait for ``thread``; an interrupt (Ctrl-C, or the CLI's SIGTERM) meanwhile is raised once
    it has finished."""
    _wait(thread.join, thread.is_alive)


def _wait(wait, pending=None) -> None:
    """Call ``wait()`` until it returns (and ``pending()``, if given, is false); an interrupt
    meanwhile is raised once it has."""
    interrupted = None
    while True:
        try:
            wait()
        except BaseException as exc:  # noqa: BLE001  (raised again below)
            interrupted = exc
            continue
        if pending is None or not pending():
            break
    if interrupted is not None:
        raise interrupted


def write_outputs(run: ScenarioRun, out: str | Path, figures: bool = True, command: str = "",
                  workers: int | None = None) -> dict[str, Path]:
    """Write table1.csv, metrics.csv, scenario.toml, trajectories.nc, report.md, report.html and
    Figs 2-8 (png, pdf) of the scenario's figure controllers, and Figs 2-7 of all controllers in
    ``extended/`` (png only; Fig 8 when their observers differ from the main set's). The folder
    is all old or all new (:func:`slidingmode.io.staged`): a failure leaves an earlier run's
    files as they were. Returns the paths written (in ``out``)."""
    from slidingmode.io import staged

    out = Path(out)
    names = {"table1": "table1.csv", "metrics": "metrics.csv", "scenario": "scenario.toml",
             "trajectories": "trajectories.nc", "report": "report.md", "html": "report.html"}
    with staged(out) as tmp:
        paths = {k: tmp / v for k, v in names.items()}
        text = {}
        # the tables' thread writes into the folder only holding ``writing`` and not once
        # ``stopped`` (an interrupt or an error): the folder is then left to be cleaned up as soon
        # as a write under way is done, not when the thread's step under way (an import of
        # xarray, pandas and dask: seconds on a busy machine) is
        stopped = threading.Event()
        writing = threading.Lock()

        @contextlib.contextmanager
        def write():
            with writing:
                if stopped.is_set():
                    raise _Stopped()
                yield

        def tables() -> None:
            from slidingmode.report import render

            with write():
                write_text(paths["table1"], _csv(table1_rows(run), ["controller", "label", "joint", "iae", "itae",
                                                                    "paper_iae", "paper_itae"]))
            with write():
                write_text(paths["metrics"], _csv(metrics_rows(run),
                                                  ["controller", "joint", *mt.PER_JOINT, *mt.SCALAR]))
            text["scenario"] = scenario_file_text(run.scenario)  # with its folder: plot imports its modules from there
            with write():
                write_text(paths["scenario"], text["scenario"])
            if run.results:
                write_trajectories(run, paths["trajectories"], write)
            else:
                del paths["trajectories"]
            text["report"] = render(run, run.theory, command)
            with write():
                write_text(paths["report"], text["report"])

        drawn: list[dict] = [{}]
        if not figures or not run.results:
            tables()
        else:
            from slidingmode.plotting import figure_sets
            from slidingmode.simulation.batch import default_workers

            # the tables and the report are written by a thread while the figures draw in other
            # processes; both finish (or fail) before the folder is swapped in
            failed: list[BaseException] = []

            def tables_thread() -> None:
                try:
                    tables()
                except BaseException as exc:  # noqa: BLE001  (re-raised below, in this thread)
                    failed.append(exc)

            # a daemon: once stopped, the step it is in does not delay the exit
            writer = threading.Thread(target=tables_thread, name="slidingmode-tables", daemon=True)
            try:
                # the thread starts once the figures' workers are forked, not while they are
                drawn = figure_sets(run, figure_plan(run, tmp), workers=workers or default_workers(),
                                    started=writer.start)
            except BaseException:
                stopped.set()
                _wait(writing.acquire)  # a write under way ends; none starts after it (stopped)
                writing.release()
                raise
            _join(writer)
            if failed and not isinstance(failed[0], _Stopped):
                raise failed[0]
            paths.update(drawn_paths(drawn))
        write_html(paths["html"], run, text["report"], text["scenario"], command, drawn[0])
    return {k: out / Path(v).relative_to(tmp) for k, v in paths.items()}
