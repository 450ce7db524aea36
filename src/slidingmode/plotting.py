"""Figures 2-7 of the paper from results (never re-runs anything).

Long logs are drawn through a min/max envelope (:func:`envelope`): per bin of samples the
smallest and the largest value, in time order, so peaks and chattering bands look as in the
full log while a 20 s run at 1 ms draws ~4 000 points per line instead of 20 001.
"""

from __future__ import annotations

import io
import multiprocessing
from collections.abc import Callable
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


class Canvas:
    """One figure laid out for Figs 2-7 of an ``n``-joint run: a panel per joint (shared time
    axis) and, where a figure has one, an inset per panel. :meth:`draw` fills it with one of the
    figures and can be called again for the next: the axes and their ticks are built once, which
    is about a fifth of drawing a figure."""

    def __init__(self, n: int):
        self.fig, axes = plt.subplots(n, 1, figsize=(7.0, 2.6 * n), sharex=True)
        self.fig.subplots_adjust(left=0.11, right=0.98, top=0.94, bottom=0.09, hspace=0.12)
        self.axes = [axes] if n == 1 else list(axes)
        self.insets: list = []  # made on first use (Figs 2-3 have none)

    @classmethod
    def of(cls, run, controllers: list[str] | None = None) -> Canvas:
        """A canvas for ``run`` (its joint count)."""
        return cls(run.results[_ids(run, controllers)[0]].n_joints)

    def _clear(self) -> None:
        for ax in self.axes + self.insets:  # (a new legend replaces the old one)
            for artist in [*ax.lines, *ax.texts]:
                artist.remove()
            ax.set_autoscale_on(True)
            ax.set_prop_cycle(None)  # each figure's controllers start at the first colour
        for ins in self.insets:
            ins.set_visible(False)

    def draw(self, run, key: str, controllers: list[str] | None = None):
        """Draw Fig ``key`` (``"fig2"`` ... ``"fig7"``) of ``run``'s ``controllers`` (default: all)."""
        title, name, ylabel, with_ref = FIGURES[key]
        ids = _ids(run, controllers)
        first = run.results[ids[0]]
        if first.n_joints != len(self.axes):
            raise ValueError(f"this canvas has {len(self.axes)} panels, the run has {first.n_joints} joints")
        self._clear()
        events = [e.time for e in run.scenario.plant.events]
        inset = bool(events) and not with_ref
        if inset and not self.insets:
            self.insets = [ax.inset_axes([0.55, 0.45, 0.42, 0.5]) for ax in self.axes]
            for ins in self.insets:
                ins.tick_params(labelsize=7)
        for j, ax in enumerate(self.axes):
            if with_ref:
                ref = first.q_ref if name == "q" else first.qd_ref
                ax.plot(*envelope(first.t, ref[:, j]), "k--", lw=1.2, label="reference")
            for cid in ids:
                r = run.results[cid]
                ax.plot(*envelope(r.t, getattr(r, name)[:, j]), lw=0.9, label=r.config.get("label", cid))
            for te in events:
                ax.axvline(te, color="0.5", ls=":", lw=1)
            ax.relim()
            ax.autoscale_view()
            if name == "tau":  # initial peaks (up to 1e3-1e4 N m for some laws) would flatten everything else
                late = [getattr(run.results[c], name)[run.results[c].t >= CLIP_AFTER, j] for c in ids]
                lo, hi = min(v.min() for v in late), max(v.max() for v in late)
                pad = 0.1 * (hi - lo) or 1.0
                ax.set_ylim(lo - pad, hi + pad)
                ax.text(0.01, 0.02, f"y range of t >= {CLIP_AFTER:g} s; peaks: max_abs_torque in metrics.csv",
                        transform=ax.transAxes, fontsize=6, color="0.4")
            ax.set_ylabel(ylabel % (j + 1))
            ax.grid(True, alpha=0.3)
            if inset:
                # the response to the first event (the load step), where the paper's detail is
                te = events[0]
                ins = self.insets[j]
                ins.set_visible(True)
                for cid in ids:
                    r = run.results[cid]
                    m = (r.t >= te - 0.2) & (r.t <= te + 2.0)
                    ins.plot(*envelope(r.t[m], getattr(r, name)[m, j]), lw=0.8)
                ins.axvline(te, color="0.5", ls=":", lw=1)
                ins.relim()
                ins.autoscale_view()
                ins.set_title(f"after t = {te:g} s", fontsize=7, y=1.0)
        # y = 1.0: a fixed title position (nothing sits above the top panel); matplotlib's automatic
        # placement measures every tick label first, about 7 % of drawing a figure
        self.axes[0].set_title(f"{title} ({run.scenario.name})", y=1.0)
        self.axes[0].legend(fontsize=7, loc="upper left")
        self.axes[-1].set_xlabel("t (s)")
        return self.fig, self.axes

    def close(self) -> None:
        plt.close(self.fig)


def _ids(run, controllers: list[str] | None) -> list[str]:
    return controllers or list(run.results)


def figure(run, key: str, controllers: list[str] | None = None):
    """Draw one of the paper's Figs 2-7 in a new figure; returns ``(fig, axes)``."""
    return Canvas.of(run, controllers).draw(run, key, controllers)


# PNG: zlib level 1 instead of PIL's 6 writes the same pixels 7-13 % larger, in two thirds of
# the encoding time (the encoder is about a fifth of saving a figure)
_SAVE = {"png": {"dpi": 150, "pil_kwargs": {"compress_level": 1}}, "pdf": {}}


def prepare(n_joints: int = 2) -> None:
    """Load in this process what drawing Figs 2-7 needs on first use: the PDF backend, the fonts
    and the parsed mathtext of every axis label, at the resolutions of both formats (about a
    third of a second). Processes forked afterwards (:func:`figure_sets`' workers) inherit it
    instead of each loading it again; ``reproduce`` runs this while its loop compiles or its
    simulations run."""
    import matplotlib.backends.backend_pdf  # noqa: F401  (imported by the first PDF savefig)

    fig = plt.figure(figsize=(2.0, 2.0))
    ax = fig.add_subplot()
    ax.set_title("t", fontsize=7)
    ax.tick_params(labelsize=7)
    for k, (_, _, label, _) in enumerate(FIGURES.values()):
        for j in range(n_joints):
            ax.text(0.0, k / len(FIGURES), label % (j + 1))
    for ext in _SAVE:
        fig.savefig(io.BytesIO(), format=ext, **_SAVE[ext])
    plt.close(fig)


# relative time to draw each figure (PNG + PDF of the paper's three controllers, measured here):
# the torques' chattering and the insets of Figs 4-7 cost most. Only used to balance the workers.
_COST = {"fig2": 0.29, "fig3": 0.29, "fig4": 0.39, "fig5": 0.43, "fig6": 0.55, "fig7": 0.37}


def _split(parts: int) -> list[tuple[str, ...]]:
    """Figs 2-7 in ``parts`` groups of about equal drawing time (longest first, each to the
    least loaded group), each in figure order."""
    groups: list[list[str]] = [[] for _ in range(min(parts, len(FIGURES)))]
    load = [0.0] * len(groups)
    for key in sorted(FIGURES, key=lambda k: -_COST[k]):
        g = load.index(min(load))
        groups[g].append(key)
        load[g] += _COST[key]
    order = list(FIGURES)
    return [tuple(sorted(g, key=order.index)) for g in groups]


_JOB: tuple = ()


def _draw(task: tuple[int, tuple[str, ...]]) -> dict[str, Path]:
    """Draw the figures ``keys`` of set ``which`` on one reused :class:`Canvas`."""
    run, sets = _JOB
    which, keys = task
    out, controllers, formats = sets[which]
    canvas = Canvas.of(run, controllers)
    paths = {}
    try:
        for key in keys:
            canvas.draw(run, key, controllers)
            for ext in formats:
                p = out / f"{key}.{ext}"
                with atomic_path(p) as tmp:
                    canvas.fig.savefig(tmp, format=ext, **_SAVE.get(ext, {"dpi": 150}))
                paths[f"{key}.{ext}"] = p
    finally:
        canvas.close()
    return paths


def figure_sets(run, sets, workers: int = 1, alongside: Callable[[], object] | None = None) -> list[dict[str, Path]]:
    """Write Figs 2-7 once per ``(out, controllers, formats)`` in ``sets`` as ``out/figK.<ext>``,
    in one pool of ``workers`` forked processes. Each task draws on one reused canvas: when the
    sets divide evenly among the workers a task is a whole set (a canvas costs about a fifth of
    a figure; ``reproduce``'s two sets on two workers: 0.6 CPU-seconds less than splitting both),
    else each set is split into ``workers`` tasks of about equal drawing time.
    ``alongside``: work for this process meanwhile (with one worker: before the figures); if it
    fails, the figures under way are finished before its error is raised, so no partial file
    is left. Returns the paths written, one dict per set."""
    global _JOB
    sets = [(Path(out), controllers, tuple(formats)) for out, controllers, formats in sets]
    per_set = 1 if len(sets) % max(workers, 1) == 0 else max(workers, 1)
    tasks = [(i, keys) for i in range(len(sets)) for keys in _split(per_set)]
    _JOB = (run, sets)
    try:
        if workers > 1:
            with multiprocessing.get_context("fork").Pool(workers) as pool:
                pending = pool.map_async(_draw, tasks, chunksize=1)
                try:
                    if alongside is not None:
                        alongside()
                finally:
                    pending.wait()  # leaving the pool terminates its workers, mid-write if still drawing
                parts = pending.get()
        else:
            if alongside is not None:
                alongside()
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
