"""Figures 2-7 of the paper from results (never re-runs anything).

Long logs are drawn through a min/max envelope (:func:`envelope`): per bin of samples the
smallest and the largest value, in time order, so peaks and chattering bands look as in the
full log while a 20 s run at 1 ms draws ~4 000 points per line instead of 20 001.
"""

from __future__ import annotations

import multiprocessing
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from slidingmode.io import atomic_path  # noqa: E402

CLIP_AFTER = 0.5  # s: Fig 6's y range is that of the torques after this time

FIGURES = {
    "fig2": ("Position tracking", "q", "$q_{%d}$ (rad)", True),
    "fig3": ("Velocity tracking", "qd", r"$\dot q_{%d}$ (rad/s)", True),
    "fig4": ("Position tracking errors", "e", "$e_{%d}$ (rad)", False),
    "fig5": ("Velocity tracking errors", "edot", r"$\dot e_{%d}$ (rad/s)", False),
    "fig6": ("Control torques", "tau", r"$\tau_{%d}$ (N m)", False),
    "fig7": ("Sliding manifolds", "s", "$s_{%d}$", False),
}


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` reduced to at most ~``max_points`` points that keep each bin's min and max."""
    n = t.shape[0]
    bins = max_points // 2
    if n <= max_points:
        return t, y
    size = -(-n // bins)
    idx = np.arange(size * bins).reshape(bins, size)
    idx = np.minimum(idx, n - 1)  # the last bin repeats the final sample
    vals = y[idx]
    lo = idx[np.arange(bins), np.argmin(vals, axis=1)]
    hi = idx[np.arange(bins), np.argmax(vals, axis=1)]
    keep = np.unique(np.concatenate([lo, hi, [0, n - 1]]))
    return t[keep], y[keep]


def figure(run, key: str, controllers: list[str] | None = None):
    """Draw one of the paper's Figs 2-7; returns ``(fig, axes)``."""
    title, name, ylabel, with_ref = FIGURES[key]
    ids = controllers or list(run.results)
    first = run.results[ids[0]]
    n = first.n_joints
    events = [e.time for e in run.scenario.plant.events]
    fig, axes = plt.subplots(n, 1, figsize=(7.0, 2.6 * n), sharex=True)
    fig.subplots_adjust(left=0.11, right=0.98, top=0.94, bottom=0.09, hspace=0.12)
    axes = [axes] if n == 1 else list(axes)
    for j, ax in enumerate(axes):
        if with_ref:
            ref = first.q_ref if name == "q" else first.qd_ref
            ax.plot(*envelope(first.t, ref[:, j]), "k--", lw=1.2, label="reference")
        for cid in ids:
            r = run.results[cid]
            ax.plot(*envelope(r.t, getattr(r, name)[:, j]), lw=0.9, label=r.config.get("label", cid))
        for te in events:
            ax.axvline(te, color="0.5", ls=":", lw=1)
        if name == "tau":  # initial peaks (up to 1e3-1e4 N m for some laws) would flatten everything else
            late = [getattr(run.results[c], name)[run.results[c].t >= CLIP_AFTER, j] for c in ids]
            lo, hi = min(v.min() for v in late), max(v.max() for v in late)
            pad = 0.1 * (hi - lo) or 1.0
            ax.set_ylim(lo - pad, hi + pad)
            ax.text(0.01, 0.02, f"y range of t >= {CLIP_AFTER:g} s; peaks: max_abs_torque in metrics.csv",
                    transform=ax.transAxes, fontsize=6, color="0.4")
        ax.set_ylabel(ylabel % (j + 1))
        ax.grid(alpha=0.3)
        if events and not with_ref:
            # inset: the response to the first event (the load step), where the paper's detail is
            te = events[0]
            ins = ax.inset_axes([0.55, 0.45, 0.42, 0.5])
            for cid in ids:
                r = run.results[cid]
                m = (r.t >= te - 0.2) & (r.t <= te + 2.0)
                ins.plot(*envelope(r.t[m], getattr(r, name)[m, j]), lw=0.8)
            ins.axvline(te, color="0.5", ls=":", lw=1)
            ins.tick_params(labelsize=7)
            ins.set_title(f"after t = {te:g} s", fontsize=7, y=1.0)
    # y = 1.0: a fixed title position (nothing sits above the top panel); matplotlib's automatic
    # placement measures every tick label first, about 7 % of drawing a figure
    axes[0].set_title(f"{title} ({run.scenario.name})", y=1.0)
    axes[0].legend(fontsize=7, loc="upper left")
    axes[-1].set_xlabel("t (s)")
    return fig, axes


_JOB: tuple = ()


def _draw(task: tuple[int, str]) -> dict[str, Path]:
    run, sets = _JOB
    which, key = task
    out, controllers, formats = sets[which]
    fig, _ = figure(run, key, controllers)
    paths = {}
    for ext in formats:
        p = out / f"{key}.{ext}"
        with atomic_path(p) as tmp:
            fig.savefig(tmp, format=ext, dpi=150)
        paths[f"{key}.{ext}"] = p
    plt.close(fig)
    return paths


def figure_sets(run, sets, workers: int = 1) -> list[dict[str, Path]]:
    """Write Figs 2-7 once per ``(out, controllers, formats)`` in ``sets`` as ``out/figK.<ext>``,
    all in one pool of ``workers`` forked processes (one figure per task, so the sets share the
    cores); returns the paths written, one dict per set."""
    global _JOB
    sets = [(Path(out), controllers, tuple(formats)) for out, controllers, formats in sets]
    tasks = [(i, key) for i in range(len(sets)) for key in FIGURES]
    _JOB = (run, sets)
    try:
        if workers > 1:
            with multiprocessing.get_context("fork").Pool(workers) as pool:
                parts = pool.map(_draw, tasks)
        else:
            parts = [_draw(task) for task in tasks]
    finally:
        _JOB = ()
    out = [{} for _ in sets]
    for (i, _), part in zip(tasks, parts, strict=True):
        out[i].update(part)
    return out


def paper_figures(run, out: str | Path, controllers: list[str] | None = None, formats=("png", "pdf"),
                  workers: int = 1) -> dict[str, Path]:
    """Write Figs 2-7 as ``out/figK.{png,pdf}``; ``workers > 1`` draws them in forked processes."""
    return figure_sets(run, [(out, controllers, formats)], workers)[0]
