"""Figures of a run, from its results alone (never re-runs anything): the paper's Figs 2-7 and a
Fig 8 that is not in the paper, the disturbance observer's estimate against the true lumped
disturbance; :func:`plot_result` draws one result for interactive exploration.

How a figure is made: :func:`plan` turns a run into a :class:`Plan`, plain data (the decimated
curves, their colours and stacking order, the limits and the layout in inches), and a
:class:`Canvas` renders plans of one layout. The pool of :func:`figure_sets` sends each worker
the plans it draws (pickled, a few MB), never the run, so it works under every start method
(:func:`pool_start_method`), and the pixels do not depend on it.

Conventions of every figure: each controller has one colour in every figure of a run (the
paper's method, the first of the scenario's figure controllers, in red), and the paper's method
is drawn on top of the other controllers (the reference, thin and dashed, above it). Legends sit
above the panels and zooms beside them, so neither covers data; a zoom's time window is shaded
on the main panels and its background has the same tint. Figure files are drawn in matplotlib's
default style plus :data:`STYLE` (Type 42 fonts in PDFs), set through ``rc_context`` around the
drawing only: importing this module changes no global state of matplotlib, and nothing here uses
pyplot, so the user's backend is neither used nor changed.

Long logs are drawn through a min/max envelope (:func:`envelope`): per bin of samples the
smallest and the largest value, in time order, with about one bin per pixel column of the panel,
so peaks and chattering bands look as in the full log with a tenth of the points.
"""

from __future__ import annotations

import contextlib
import io
import math
import multiprocessing
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FixedFormatter, FixedLocator, MaxNLocator

from slidingmode._workers import start_method, starting_workers, stop_pool, worker_signals
from slidingmode.io import atomic_path, cache_root, private_folder

CLIP_AFTER = 0.5  # s: Fig 6's y range is that of the torques after this time

# key: (title, signal, y label's symbol, with the reference); the label's unit is the signal's
# (results.SIGNALS, by joint type). Figs 2-7 are the paper's; fig8 is not.
FIGURES = {
    "fig2": ("Position tracking", "q", "$q_{%d}$", True),
    "fig3": ("Velocity tracking", "qd", r"$\dot q_{%d}$", True),
    "fig4": ("Position tracking errors", "e", "$e_{%d}$", False),
    "fig5": ("Velocity tracking errors", "edot", r"$\dot e_{%d}$", False),
    "fig6": ("Control torques", "tau", r"$\tau_{%d}$", False),
    "fig7": ("Sliding variables", "s", "$s_{%d}$", False),
    "fig8": ("Disturbance observer, not a figure of the paper: NDOB estimate and true lumped disturbance",
             "gamma_hat", r"$\Gamma_{%d}$", False),
}


def _shown(unit: str) -> str:
    """A unit of :data:`~slidingmode.results.SIGNALS` as an axis label shows it: ``rad s-1`` as
    ``rad/s``, ``1`` (none) as nothing."""
    if unit == "1":
        return ""
    return unit.replace(" s-1", "/s").replace(" s-2", "/s$^2$")


def axis_labels(signal: str, symbol: str, joint_types, n: int) -> list[str]:
    """The y label of each of ``n`` joints: ``symbol % joint`` and the signal's unit at a joint
    of its type (rad or m, N m or N; none for a signal without one)."""
    from slidingmode.results import SIGNALS, joint_units

    units = [_shown(u) for u in joint_units(SIGNALS.get(signal, ("", "1"))[1], joint_types, n)]
    return [symbol % (j + 1) + (f" ({u})" if u else "") for j, u in enumerate(units)]


PAPER_FIGURES = ("fig2", "fig3", "fig4", "fig5", "fig6", "fig7")

# Fig 6 overlays up to this many laws per joint; with more (extended/: eight, most of them
# chattering), one panel per law and joint, each law's band on the joint's common y range
OVERLAY_MAX = 3

DPI = 150
# PNG: zlib level 1 instead of PIL's 6: slightly larger files, much less encoding time. PDF: no creation date,
# so the same figure gives the same file.
_SAVE = {"png": {"dpi": DPI, "pil_kwargs": {"compress_level": 1}}, "pdf": {"metadata": {"CreationDate": None}}}

# on top of matplotlib's default style, around the drawing and saving of figure files only
STYLE = {
    "pdf.fonttype": 42,  # TrueType (Type 42) fonts in PDFs: selectable, searchable, journal-proof
    "font.size": 8.0,
    "axes.titlesize": 7.5,
    "axes.labelsize": 8.0,
    "axes.linewidth": 0.6,
    "xtick.labelsize": 7.0,
    "ytick.labelsize": 7.0,
    "xtick.major.size": 2.5,
    "ytick.major.size": 2.5,
    "xtick.major.width": 0.6,
    "ytick.major.width": 0.6,
    "xtick.major.pad": 2.0,
    "ytick.major.pad": 2.0,
    "legend.fontsize": 7.5,
    "grid.linewidth": 0.5,
    "grid.alpha": 0.35,
}

REF_STYLE = {"color": "black", "lw": 0.9, "ls": (0, (4.0, 2.5)), "z": 4.0}
TRUTH_COLOUR, TRUTH_LW = "0.45", 0.7  # Fig 8's true disturbance, under the estimate
ZOOM_MAX_SHARE = 0.8  # a zoom spanning this share of the run or more magnifies nothing: none is drawn
ZOOM_TINT = "#fbf1d5"  # the zoom window on the main panels, and the zooms' background
EVENT_STYLE = {"color": "0.45", "ls": ":", "lw": 0.8}
HIGHLIGHT_LW, OTHER_LW = 1.35, 0.9
# the paper's method first (red), then the scenario's other controllers in order
PALETTE = ("#d62728", "#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
           "#bcbd22", "#7f7f7f")

#: Fig 7's column titles per kind of sliding variable (the class name of a law's surface); any
#: other kind is titled by its declaration (``title``, ``equations``)
SURFACE_TITLES = {"NFTSMSurface": "NFTSM manifold, eq (4)", "LinearSurface": r"linear surface $S = \dot e + \Lambda e$",
                  "TSMSurface": "terminal sliding surface (TSMC, eq 21)"}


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
    rows = np.arange(bins)
    lo = idx[rows, np.argmin(vals, axis=1)]
    hi = idx[rows, np.argmax(vals, axis=1)]
    # the bins are consecutive: each bin's two indices in order, and the bins in order, are
    # already sorted, so dropping repeats gives np.unique's answer without its sort
    keep = np.empty(2 * bins + 2, dtype=idx.dtype)
    keep[0], keep[-1] = 0, n - 1
    keep[1:-1:2] = np.minimum(lo, hi)
    keep[2:-1:2] = np.maximum(lo, hi)
    keep = keep[np.concatenate(([True], keep[1:] != keep[:-1]))]
    return t[keep], y[keep]


# ---------------------------------------------------------------------------- the plan

TICK = (2.5 + 2.0) / 72.0  # in: tick length + pad (STYLE)
TICK_SIZE, LABEL_SIZE, LEGEND_SIZE, TITLE_SIZE, NOTE_SIZE = 7.0, 8.0, 7.5, 9.5, 6.5
PAGE = 7.0  # in: a figure of one column of panels is a page wide


@dataclass
class Curve:
    """One line: decimated samples and how it is drawn (``z``: stacking order)."""

    t: np.ndarray
    y: np.ndarray
    color: str
    lw: float
    z: float
    ls: object = "-"


@dataclass
class Axis:
    """A panel's range on one axis and its ticks (values and labels: fixed by the plan, which
    measures the labels for the margins)."""

    lim: tuple[float, float]
    ticks: tuple[float, ...]
    labels: tuple[str, ...]


@dataclass
class Cell:
    """One panel and, when the figure has a zoom, the zoom beside it."""

    curves: list[Curve]
    y: Axis
    zoom: list[Curve] = field(default_factory=list)
    zoom_y: Axis | None = None
    ylabel: str = ""
    title: str = ""  # above the panel (top row only)
    title_color: str = "black"


@dataclass(frozen=True)
class Geometry:
    """Where everything goes, in inches: ``rows`` x ``cols`` panels (left edges ``xs``, width
    ``main_w``), each with a zoom beside it when ``zoom`` (left edges ``zxs``, width ``zoom_w``);
    ``shared_y``: the panels of a row share one y range (tick labels on the first column).
    ``ylabel_x``: per column, how far left of the panel the y label's right edge sits."""

    rows: int
    cols: int
    zoom: bool
    shared_y: bool
    width: float
    height: float
    xs: tuple[float, ...]
    main_w: float
    zxs: tuple[float, ...]
    zoom_w: float
    top: float
    bottom: float
    row_h: float
    row_gap: float
    ylabel_x: tuple[float, ...]

    @property
    def structure(self) -> tuple[int, int, bool, bool]:
        """What a :class:`Canvas` builds once: the panels and how they share axes."""
        return self.rows, self.cols, self.zoom, self.shared_y

    def y0(self, r: int) -> float:
        return self.bottom + (self.rows - 1 - r) * (self.row_h + self.row_gap)

    def rect(self, r: int, c: int, zoom: bool = False) -> list[float]:
        """Figure-fraction rectangle of panel ``(r, c)`` or of its zoom."""
        x, w = (self.zxs[c], self.zoom_w) if zoom else (self.xs[c], self.main_w)
        return [x / self.width, self.y0(r) / self.height, w / self.width, self.row_h / self.height]


@dataclass
class Plan:
    """Everything a figure draws, as plain data (pickles small: the curves are decimated)."""

    key: str
    title: str
    geometry: Geometry
    cells: list[list[Cell]]  # rows x cols
    x: Axis  # the main panels' time axis
    zoom: tuple[float, float] | None = None  # the zoom's time window (s)
    zoom_x: Axis | None = None
    zoom_title: str = ""
    events: tuple[float, ...] = ()
    legend: list[tuple[str, str, float, object]] = field(default_factory=list)  # label, colour, lw, ls
    legend_cols: int = 1
    note: str = ""
    xlabel: str = "t (s)"


def _ids(run, controllers: list[str] | None) -> list[str]:
    """``controllers`` (default, and for an empty list: every controller of ``run``), each one
    ``run`` has."""
    ids = list(controllers) if controllers else list(run.results)
    for cid in ids:
        if cid not in run.results:
            from slidingmode.params import did_you_mean

            raise ValueError(f"no results for controller {cid!r}{did_you_mean(cid, list(run.results))}; the run has "
                             f"{', '.join(run.results)}")
    return ids


def highlighted(run, ids: Sequence[str]) -> str:
    """The paper's method among ``ids``: the first of the scenario's figure controllers that is
    drawn, else the first of ``ids``."""
    for cid in getattr(run.scenario, "figure_controllers", ()) or ():
        if cid in ids:
            return cid
    return ids[0]


def colours(run) -> dict[str, str]:
    """One colour per controller of ``run``, the same in every figure and figure set: the
    scenario's figure controllers first (the paper's method red), then the others in order."""
    order = [c for c in getattr(run.scenario, "figure_controllers", ()) or () if c in run.results]
    order += [c for c in run.results if c not in order]
    return {cid: PALETTE[k % len(PALETTE)] for k, cid in enumerate(order)}


def _label(run, cid: str) -> str:
    return run.results[cid].config.get("label", cid)


def _tick_labels(ticks: Sequence[float]) -> tuple[str, ...]:
    """Labels with the digits the ticks need (the same for all: distinct, and each within a
    thousandth of a step of its tick), a true minus sign, and no offset or multiplier above the
    panel (where the titles are): plain decimals, or scientific notation where that is shorter
    (an observer's estimate of a disturbance that is zero to rounding, 1e-15 N; 2.5e6)."""
    ticks = [float(v) for v in ticks]
    if not ticks:
        return ()
    steps = [b - a for a, b in zip(ticks, ticks[1:], strict=False) if b > a]
    tol = 1e-3 * (min(steps) if steps else max(abs(v) for v in ticks) or 1.0)

    def fits(labels):
        return len(set(labels)) == len(labels) and all(abs(float(t) - v) <= tol for t, v in zip(labels, ticks,
                                                                                                 strict=True))

    def first(make):
        for digits in range(16):
            labels = [make(v, digits) for v in ticks]
            if fits(labels):
                return labels
        return labels

    def plain(v, d):
        t = f"{v:.{d}f}"
        return t.lstrip("-") if float(t) == 0.0 else t

    def sci(v, d):
        if v == 0.0:
            return "0"
        mantissa, exponent = f"{v:.{d}e}".split("e")
        return f"{mantissa}e{int(exponent)}"

    labels = first(plain)
    if max(map(len, labels)) > 7:  # e.g. 0.00000002 or 12000000
        other = first(sci)
        if fits(other) and max(map(len, other)) < max(map(len, labels)):
            labels = other
    return tuple(t.replace("-", "\u2212") for t in labels)


def _axis(values: Sequence[np.ndarray], nbins: int, margin: float = 0.05) -> Axis:
    """A y range around the finite ``values`` (``margin`` of it on each side) and its ticks; a
    range around 0 if there are none (a one-step run, a diverged signal)."""
    finite = [v[np.isfinite(v)] for v in map(np.asarray, values)]
    finite = [v for v in finite if v.size]
    lo = min((float(v.min()) for v in finite), default=0.0)
    hi = max((float(v.max()) for v in finite), default=0.0)
    pad = margin * (hi - lo)
    if pad == 0.0 or not math.isfinite(pad):
        pad = 0.05 * abs(hi) or 1.0
    lo, hi = lo - pad, hi + pad
    ticks = [float(v) for v in MaxNLocator(nbins=nbins, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)
             if lo - 1e-9 * (hi - lo) <= v <= hi + 1e-9 * (hi - lo)]
    return Axis((lo, hi), tuple(ticks), _tick_labels(ticks))


def _time_axis(lo: float, hi: float, nbins: int, prune_end: bool = False) -> Axis:
    """A time axis from ``lo`` to ``hi`` with about ``nbins`` round ticks (0, 5, ..., 20 s); with
    ``prune_end`` none at ``hi``, where a panel to the right has its first."""
    eps = 1e-9 * (hi - lo)
    ticks = [float(v) for v in MaxNLocator(nbins=nbins, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)
             if lo - eps <= v <= hi + eps and not (prune_end and v >= hi - eps)]
    return Axis((lo, hi), tuple(ticks), _tick_labels(ticks))


def _end_overhang(axis: Axis) -> float:
    """How far (in) the label of a tick at the axis's end reaches past the panel's right edge."""
    lo, hi = axis.lim
    if not axis.ticks or axis.ticks[-1] < hi - 1e-9 * (hi - lo):
        return 0.0
    return 0.5 * _text_width(axis.labels[-1], TICK_SIZE)


def _surface(run, cid: str) -> tuple[str, str] | None:
    """``(kind, title)`` of ``cid``'s sliding variable, None if its law has none. Laws on the same
    manifold share a kind (and an axis in Fig 7); a linear surface does not share the axis of a
    terminal manifold: their sizes differ by orders of magnitude, and so do their units."""
    r = run.results[cid]
    if np.all(np.isnan(r.s)):
        return None
    try:
        law = run.scenario.controller(cid).controller
    except Exception:  # a run without its scenario's specs (e.g. built by hand)
        return ("s", "")
    if not getattr(law, "has_surface", True):
        return None
    part = getattr(law, "surface", None) or law  # a surface-and-reaching law's surface, else the law itself
    kind = type(part).__name__
    title = getattr(part, "title", "") or kind
    eqs = getattr(part, "equations", "")
    return kind, SURFACE_TITLES.get(kind, f"{title}, eq ({eqs})" if eqs else title)


def observers(run, ids: Sequence[str]) -> list[str]:
    """The controllers of ``ids`` with a disturbance observer (a ``gamma_hat`` not all zero)."""
    return [cid for cid in ids if np.any(run.results[cid].gamma_hat != 0.0)]


_TEXT_WIDTH: dict[tuple[str, float], float] = {}


def _text_width(s: str, size: float) -> float:
    """Width in inches of the widest line of ``s`` in the default font at ``size`` points."""
    key = (s, size)
    if key not in _TEXT_WIDTH:
        from matplotlib.font_manager import FontProperties
        from matplotlib.textpath import text_to_path

        prop = FontProperties(family="DejaVu Sans", size=size)
        _TEXT_WIDTH[key] = max(text_to_path.get_text_width_height_descent(line, prop, ismath="$" in line)[0]
                               for line in s.split("\n")) / 72.0
    return _TEXT_WIDTH[key]


def _wrap(s: str, width: float, size: float) -> str:
    """``s`` broken at spaces into lines no wider than ``width`` inches (mathtext kept whole)."""
    if "$" in s or _text_width(s, size) <= width:
        return s
    words, lines = s.split(" "), [""]
    for w in words:
        trial = f"{lines[-1]} {w}".strip()
        if lines[-1] and _text_width(trial, size) > width:
            lines.append(w)
        else:
            lines[-1] = trial
    return "\n".join(lines)


def _legend_cols(labels: Sequence[str], width: float) -> int:
    """The most legend columns (filled down, as matplotlib fills them) that fit in ``width`` in."""
    handle = (2.0 + 0.5) * LEGEND_SIZE / 72.0  # handlelength + handletextpad, in font sizes
    gap = 1.2 * LEGEND_SIZE / 72.0  # columnspacing
    widths = [_text_width(s, LEGEND_SIZE) for s in labels]
    for ncol in range(len(labels), 1, -1):
        rows = -(-len(labels) // ncol)
        cols = [widths[k:k + rows] for k in range(0, len(labels), rows)]
        if len(cols) == ncol and sum(handle + max(c) for c in cols) + gap * (ncol - 1) <= width:
            return ncol
    return 1


def _row_height(rows: int) -> float:
    """Panel height: rows of about 4.8 in together, 1.05-2.3 in each."""
    return max(1.05, min(2.3, 4.8 / rows))


def _nbins(height: float) -> int:
    """Y ticks for a panel ``height`` inches high: 3-6 (every tick label costs drawing time)."""
    return max(3, min(6, int(height / 0.38)))


def _px(inches: float) -> int:
    """Envelope points for a panel ``inches`` wide: about one min/max pair per pixel column."""
    return 2 * int(math.ceil(1.25 * inches * DPI))


def _window(run, first, key: str) -> tuple[tuple[float, float], float] | None:
    """The zoom's time window (the response to the first event, the load step, where the paper's
    detail is) and the event's time; None without an event inside the run, or when the window
    would span most of the run (a short run: there is nothing to magnify)."""
    t0, t1 = float(first.t[0]), float(first.t[-1])
    events = [e.time for e in run.scenario.plant.events if t0 < e.time < t1]
    if not events:
        return None
    te = events[0]
    lo, hi = max(te - 0.2, t0), min(te + 2.0, t1)
    if hi - lo >= ZOOM_MAX_SHARE * (t1 - t0):
        return None
    return (lo, hi), te


def _event_set(run, te: float) -> dict:
    for e in run.scenario.plant.events:
        if e.time == te:
            return {k: v for k, v in getattr(e, "set", {}).items() if isinstance(v, int | float)}
    return {}


def _labels_width(axes: Sequence[Axis | None]) -> float:
    return max([_text_width(s, TICK_SIZE) for a in axes if a is not None for s in a.labels] + [0.0])


def plan(run, key: str, controllers: list[str] | None = None) -> Plan:
    """What Fig ``key`` (``"fig2"`` ... ``"fig8"``) of ``run``'s ``controllers`` (default: all)
    draws, ready for :meth:`Canvas.draw`: one row per joint; a zoom beside each panel in Figs 4-8
    when the run has an event; Fig 6 with more than :data:`OVERLAY_MAX` laws one column per law;
    Fig 7 one column per kind of sliding variable (:func:`_surface`); Fig 8 (the NDOB's estimate
    and the true lumped disturbance) one column per controller with an observer, and a
    ValueError if there is none."""
    if key not in FIGURES:
        raise ValueError(f"no figure {key!r}; the figures are {list(FIGURES)}")
    title, name, symbol, with_ref = FIGURES[key]
    ids = _ids(run, controllers)
    first = run.results[ids[0]]
    n = first.n_joints
    ylabels = axis_labels(name, symbol, first.joint_types, n)
    top = highlighted(run, ids)
    others = [c for c in ids if c != top]
    col = colours(run)
    # stacking: the paper's method on top, then the others in the order given
    z = {top: 3.0, **{c: 2.9 - 0.8 * k / max(len(others), 1) for k, c in enumerate(others)}}
    lw = {c: HIGHLIGHT_LW if c == top else OTHER_LW for c in ids}
    events = tuple(e.time for e in run.scenario.plant.events if first.t[0] < e.time < first.t[-1])
    found = None if with_ref else _window(run, first, key)
    note = ""
    grid = key == "fig6" and len(ids) > OVERLAY_MAX
    legend: list[tuple[str, str, float, object]] = []
    if key == "fig8":
        obs = observers(run, [top, *others])
        if not obs:
            raise ValueError(f"Fig 8 needs a controller with a disturbance observer (a gamma_hat not all zero); "
                             f"none of {ids} has one")
        columns = [("" if len(obs) == 1 else _label(run, c), [c]) for c in obs]
        legend.append(("true lumped disturbance $\\Gamma$ (eq 3)", TRUTH_COLOUR, TRUTH_LW, "-"))
        legend += [(f"NDOB estimate $\\hat\\Gamma$, {_label(run, c)}", col[c], lw[c], "-") for c in obs]
    elif key == "fig7":
        kinds: dict[str, tuple[str, list[str]]] = {}
        none = []
        for cid in [top, *others]:
            kind = _surface(run, cid)
            if kind is None:
                none.append(cid)
            else:
                kinds.setdefault(kind[0], (kind[1], []))[1].append(cid)
        if not kinds:
            raise ValueError(f"Fig 7 needs a controller with a sliding variable; none of {ids} has one")
        columns = list(kinds.values())
        legend += [(_label(run, c), col[c], lw[c], "-") for c in [top, *others] if c not in none]
        if none:
            note = "no sliding variable, not drawn: " + ", ".join(_label(run, c) for c in none)
    elif grid:
        columns = [(_label(run, c), [c]) for c in [top, *others]]
    else:
        columns = [("", ids)]
        if with_ref:
            legend.append(("reference", REF_STYLE["color"], REF_STYLE["lw"], REF_STYLE["ls"]))
        legend += [(_label(run, c), col[c], lw[c], "-") for c in [top, *others]]
    # the torques' y range leaves out the initial peaks (up to 1e3-1e4 N m for some laws, which would
    # flatten everything else) when the run is long enough to have an "after"
    clip = name == "tau" and all(run.results[c].t[-1] > 2 * CLIP_AFTER for c in ids)
    if clip:
        note = f"y range: the torques after t = {CLIP_AFTER:g} s (the peaks before it: max_abs_torque in metrics.csv)"
    zoom = found is not None and not grid
    window = found[0] if zoom else None
    zoom_title = ""
    if zoom:
        zoom_title = f"zoom: {window[0]:g}-{window[1]:g} s\n(event at {found[1]:g} s)"
    if events:
        told = []
        for te in events:
            what = ", ".join(f"{k} = {v:g}" for k, v in _event_set(run, te).items())
            told.append(f"t = {te:g} s" + (f" ({what})" if what else ""))
        note = "; ".join([*([note] if note else []), "dotted: event at " + ", ".join(told)])

    # widths first: each column's panel (and zoom) width sets the envelope's resolution
    k = len(columns)
    if k == 1:
        main_w, zoom_w = (4.3, 1.3) if zoom else (6.1, 0.0)
    elif grid:
        main_w, zoom_w = 1.6, 0.0
    else:
        main_w, zoom_w = 2.8, 1.15
    row_h = _row_height(n)
    nbins = _nbins(row_h)
    main_pts, zoom_pts = _px(main_w), _px(zoom_w)

    def draw(cids, j, sel, pts):
        out = []
        for cid in sorted(cids, key=lambda c: z[c]):
            r = run.results[cid]
            t = r.t[sel(r)]
            if key == "fig8":
                out.append(Curve(*envelope(t, r.gamma[sel(r), j], pts), TRUTH_COLOUR, TRUTH_LW, 2.0))
            out.append(Curve(*envelope(t, getattr(r, name)[sel(r), j], pts), col[cid], lw[cid], z[cid]))
        if with_ref:
            ref = (first.q_ref if name == "q" else first.qd_ref)[sel(first), j]
            out.append(Curve(*envelope(first.t[sel(first)], ref, pts), REF_STYLE["color"], REF_STYLE["lw"],
                             REF_STYLE["z"], REF_STYLE["ls"]))
        return out

    def everything(r):
        return slice(None)

    def in_window(r):
        return (r.t >= window[0]) & (r.t <= window[1])

    cells = []
    for j in range(n):
        row_y = None
        if clip:
            row_y = _axis([run.results[c].tau[run.results[c].t >= CLIP_AFTER, j] for c in ids], nbins, 0.08)
        row = []
        for c, (header, cids) in enumerate(columns):
            cs = draw(cids, j, everything, main_pts)
            cell = Cell(cs, row_y or _axis([cv.y for cv in cs], nbins), ylabel=ylabels[j] if c == 0 else "",
                        title=header if j == 0 else "", title_color=col[cids[0]] if grid else "black")
            if zoom:
                cell.zoom = draw(cids, j, in_window, zoom_pts)
                cell.zoom_y = _axis([cv.y for cv in cell.zoom], min(nbins, 5))
            row.append(cell)
        cells.append(row)

    # then the margins: just around the tick labels, y labels, legend and titles
    label_h = 0.2  # in: a y label's line (8 pt, with sub- and superscripts)
    xs, zxs, ylabel_x = [], [], []
    x_main = _time_axis(float(first.t[0]), float(first.t[-1]), 4 if grid else 6, prune_end=grid)
    x_zoom = _time_axis(*window, 3) if zoom else None
    x = 0.04
    for c in range(k):
        ticks_w = TICK + _labels_width([cells[j][c].y for j in range(n)]) if c == 0 or not grid else 0.0
        ylabel_x.append(ticks_w + 0.03)
        x += ticks_w + (label_h + 0.03 if c == 0 else 0.0) + (0.12 if c > 0 else 0.0)
        xs.append(x)
        x += main_w
        if zoom:
            # the zoom's tick labels, clear of the main panel's last time label (half of it past its edge)
            x += TICK + _labels_width([cells[j][c].zoom_y for j in range(n)]) + max(0.05, _end_overhang(x_main)) + 0.06
            zxs.append(x)
            x += zoom_w
    right = max(0.04, _end_overhang(x_zoom if zoom else x_main)) + 0.04  # the last time label's half
    if k == 1:  # a page wide: the main panel takes what the margins leave
        grow = PAGE - (x + right)
        main_w += grow
        zxs = [v + grow for v in zxs]
        width = PAGE
    else:
        width = x + right
    inner = width - xs[0] - right
    title = _wrap(f"{title} ({run.scenario.name})", inner, TITLE_SIZE)
    ncol = _legend_cols([e[0] for e in legend], inner) if legend else 1
    legend_rows = -(-len(legend) // ncol) if legend else 0
    headers = [_wrap(h, main_w + 0.1, STYLE["axes.titlesize"]) for h, _ in columns]
    for c, h in enumerate(headers):
        cells[0][c].title = h
    header_lines = max([h.count("\n") + 1 for h in headers if h] + [zoom_title.count("\n") + 1 if zoom else 0])
    top_in = 0.08 + (title.count("\n") + 1) * 0.165 + 0.06  # title, legend, column titles
    if legend_rows:
        top_in += legend_rows * 0.148 + 0.03
    top_in += header_lines * 0.13 + 0.05
    bottom = TICK + 0.11 + 0.05 + 0.14 + 0.04 + (0.15 if note else 0.0)
    row_gap = 0.09
    height = top_in + n * row_h + (n - 1) * row_gap + bottom
    geom = Geometry(rows=n, cols=k, zoom=zoom, shared_y=grid, width=round(width, 4), height=round(height, 4),
                    xs=tuple(round(v, 4) for v in xs), main_w=round(main_w, 4), zxs=tuple(round(v, 4) for v in zxs),
                    zoom_w=zoom_w, top=round(top_in, 4), bottom=round(bottom, 4), row_h=row_h, row_gap=row_gap,
                    ylabel_x=tuple(round(v, 4) for v in ylabel_x))
    return Plan(key=key, title=title, geometry=geom, cells=cells, x=x_main, zoom=window, zoom_x=x_zoom,
                zoom_title=zoom_title, events=events, legend=legend, legend_cols=ncol, note=note)


# ---------------------------------------------------------------------------- drawing


@contextlib.contextmanager
def style():
    """Matplotlib's default style plus :data:`STYLE`, restored on exit (``rc_context``), and, in
    PDFs, each font subset once per process (:func:`_subset_once`): the figure files look the
    same whatever the user's settings, and those settings are untouched."""
    global _STYLED
    if _STYLED:  # already inside (entering validates every rcParam again)
        yield
        return
    import matplotlib.style

    with matplotlib.style.context(["default", STYLE]), _subset_once():
        _STYLED = True
        try:
            yield
        finally:
            _STYLED = False


_STYLED = False


_SUBSETS: dict = {}  # font file -> (glyphs, subset font bytes, glyph index map)
# subset with every figure's text so that one subset per font and process serves every PDF
_SEED = ("".join(chr(c) for c in range(32, 127)) + "\u2212\u00b1\u00d7\u00b7\u2013\u2014\u0393\u039b\u03b3\u03bb"
         "\u03c4\u03c3\u03b1\u03b2\u0394\u02d9\u02c6\u0302\u0307\ufb01\ufb02")  # with the ligatures fi, fl


@contextlib.contextmanager
def _subset_once():
    """Within: matplotlib's PDF backend subsets each TrueType font once per process, for the
    glyphs of :data:`_SEED` and every glyph asked for so far, instead of once per font and file.

    Type 42 embedding subsets each font with fontTools for every PDF, about 0.15-0.4 s per font
    here, which made the PDFs 2-3x slower to write than with Type 3 fonts. The subset is a
    valid TrueType font with a few dozen more glyphs than the figure uses (about 10 KB per PDF).
    It replaces ``matplotlib.backends._backend_pdf_ps.get_glyphs_subset`` for the duration only,
    and only where that function has the interface this code knows (matplotlib 3.10+); elsewhere
    the PDFs are the same, subset per file."""
    try:
        from fontTools.ttLib import TTFont
        from matplotlib.backends import _backend_pdf_ps as pdfps
        from matplotlib.font_manager import get_font
    except ImportError:
        yield
        return
    original = getattr(pdfps, "get_glyphs_subset", None)
    results = getattr(pdfps, "SubsetResults", None)
    if original is None or results is None or getattr(original, "_slidingmode", False):
        yield
        return

    def subset(fontfile, glyphs):
        key = (os.fspath(fontfile), getattr(fontfile, "face_index", 0))
        glyphs = set(glyphs)
        hit = _SUBSETS.get(key)
        if hit is None or not glyphs <= hit[0]:
            font = get_font(fontfile)
            want = glyphs | (hit[0] if hit else set()) | {font.get_char_index(ord(c)) for c in _SEED} - {0}
            data, index_map = _stored_subset(original, pdfps, fontfile, want)
            hit = _SUBSETS[key] = (frozenset(want), data, index_map)

        @contextlib.contextmanager
        def opened():
            with TTFont(io.BytesIO(hit[1]), recalcTimestamp=False) as f:  # the same bytes every time
                yield results(f, hit[2])

        return opened()

    subset._slidingmode = True
    pdfps.get_glyphs_subset = subset
    try:
        yield
    finally:
        pdfps.get_glyphs_subset = original


def font_cache_dir() -> Path:
    """Where font subsets for PDFs are kept between processes: ``pdf-fonts`` in the cache folder
    (:func:`slidingmode.io.cache_root`, beside the compiled loops), private like it (a subset
    found there is embedded in the user's PDFs)."""
    return private_folder(private_folder(cache_root()) / "pdf-fonts")


def _stored_subset(original, pdfps, fontfile, glyphs: set) -> tuple[bytes, dict]:
    """``(font bytes, glyph index map)`` of ``fontfile`` subset to ``glyphs`` by matplotlib's
    ``original`` subsetter, kept in :func:`font_cache_dir` under a key of the font file (path,
    size, time), the glyphs and the versions of matplotlib and fontTools: a warm process loads
    it instead of subsetting again. Any error of the cache is ignored."""
    import hashlib
    import json

    import fontTools

    stored = None
    try:
        path = os.fspath(fontfile)
        st = os.stat(path)
        key = hashlib.sha256(json.dumps([matplotlib.__version__, fontTools.version, path,
                                         getattr(fontfile, "face_index", 0), st.st_size, st.st_mtime_ns,
                                         sorted(int(g) for g in glyphs)]).encode()).hexdigest()[:40]
        stored = font_cache_dir() / key
        data = stored.with_suffix(".ttf").read_bytes()
        index_map = {int(a): int(b) for a, b in json.loads(stored.with_suffix(".json").read_text())}
        if set(index_map) >= set(int(g) for g in glyphs):
            return data, index_map
    except (OSError, ValueError, TypeError):
        pass
    with original(fontfile, glyphs) as res:
        data = pdfps.font_as_file(res.font).getvalue()
        index_map = {int(a): int(b) for a, b in res.glyph_index_map.items()}
    if stored is not None:
        try:
            with atomic_path(stored.with_suffix(".json")) as tmp:
                tmp.write_text(json.dumps(sorted(index_map.items())))
            with atomic_path(stored.with_suffix(".ttf")) as tmp:
                tmp.write_bytes(data)
        except OSError:
            pass
    return data, index_map


class Canvas:
    """A figure with the panels (and zooms) of one :attr:`Geometry.structure`, built once;
    :meth:`draw` fills it with a plan, again and again, placing the panels where the plan's
    geometry says (building the axes and their ticks is about a fifth of drawing a figure).
    Object-oriented matplotlib only (no pyplot): an Agg canvas, saved to any format by
    :meth:`save`."""

    def __init__(self, structure: tuple[int, int, bool, bool]):
        self.structure = rows, cols, zoom, shared_y = structure
        with style():
            self.fig = Figure(figsize=(PAGE, 5.0), dpi=DPI)
            FigureCanvasAgg(self.fig)
            self.axes: list = []  # main panels, row-major
            self.zooms: list = []
            main_x = zoom_x = None
            for r in range(rows):
                for c in range(cols):
                    ax = self.fig.add_axes((0.1, 0.1, 0.5, 0.5), sharex=main_x)
                    main_x = main_x or ax
                    self._ticks(ax, bottom=r == rows - 1, left=not (shared_y and c > 0))
                    self.axes.append(ax)
                    if zoom:
                        zax = self.fig.add_axes((0.7, 0.1, 0.2, 0.5), sharex=zoom_x)
                        zoom_x = zoom_x or zax
                        self._ticks(zax, bottom=r == rows - 1, left=True)
                        self.zooms.append(zax)

    @staticmethod
    def _ticks(ax, bottom: bool, left: bool) -> None:
        ax.set_autoscale_on(False)  # every limit comes from the plan
        ax.grid(True)
        ax.tick_params(labelbottom=bottom, labelleft=left)

    @classmethod
    def of(cls, run, key: str = "fig4", controllers: list[str] | None = None) -> Canvas:
        """A canvas for Fig ``key`` of ``run``."""
        return cls(plan(run, key, controllers).geometry.structure)

    def _clear(self) -> None:
        for ax in self.axes + self.zooms:
            for artist in [*ax.lines, *ax.patches, *ax.texts, *ax.collections]:
                artist.remove()
            ax.set_title("")
            ax.set_ylabel("")
            ax.set_xlabel("")
        for artist in [*self.fig.texts, *self.fig.legends]:
            artist.remove()

    def draw(self, p: Plan) -> Figure:
        """Draw plan ``p`` (of this canvas's structure) on the figure; returns it."""
        g = p.geometry
        if g.structure != self.structure:
            raise ValueError(f"this canvas has {self._describe(self.structure)}, plan {p.key} needs "
                             f"{self._describe(g.structure)}")
        with style():
            self._clear()
            fig = self.fig
            if tuple(fig.get_size_inches()) != (g.width, g.height):
                fig.set_size_inches(g.width, g.height)
            for k, ax in enumerate(self.axes):
                r, c = divmod(k, g.cols)
                cell = p.cells[r][c]
                ax.set_position(g.rect(r, c))
                self._fill(ax, cell.curves, p.x, cell.y, p.events)
                if p.zoom is not None:
                    ax.axvspan(*p.zoom, color=ZOOM_TINT, lw=0, zorder=0.5)
                if cell.ylabel:
                    ax.set_ylabel(cell.ylabel)
                    ax.yaxis.set_label_coords(-g.ylabel_x[c] / g.main_w, 0.5)  # fixed: no measuring of ticks
                if cell.title:
                    ax.set_title(cell.title, y=1.0, pad=3, color=cell.title_color)
                if r == g.rows - 1:
                    ax.set_xlabel(p.xlabel)
                    ax.xaxis.set_label_coords(0.5, -(TICK + 0.11 + 0.04) / g.row_h)
                if g.zoom:
                    zax = self.zooms[k]
                    zax.set_position(g.rect(r, c, zoom=True))
                    zax.set_facecolor(ZOOM_TINT)
                    self._fill(zax, cell.zoom, p.zoom_x, cell.zoom_y, p.events)
                    if r == 0:
                        zax.set_title(p.zoom_title, y=1.0, pad=3)
            h, w = g.height, g.width
            x0 = g.xs[0] / w
            fig.text(x0, 1.0 - 0.08 / h, p.title, ha="left", va="top", fontsize=TITLE_SIZE)
            if p.legend:
                handles = [Line2D([], [], color=c, lw=lw, ls=ls) for _, c, lw, ls in p.legend]
                below = 0.08 + (p.title.count("\n") + 1) * 0.165 + 0.06
                fig.legend(handles, [e[0] for e in p.legend], ncol=p.legend_cols, loc="upper left",
                           bbox_to_anchor=(x0, 1.0 - below / h), frameon=False, borderpad=0.0, borderaxespad=0.0,
                           handlelength=2.0, handletextpad=0.5, columnspacing=1.2, labelspacing=0.3,
                           fontsize=LEGEND_SIZE)
            if p.note:
                fig.text(x0, 0.05 / h, p.note, ha="left", va="bottom", fontsize=NOTE_SIZE, color="0.35")
        return fig

    @staticmethod
    def _describe(structure) -> str:
        rows, cols, zoom, _ = structure
        return f"{rows} x {cols} panels" + (" with zooms" if zoom else "")

    @staticmethod
    def _fill(ax, curves: list[Curve], x: Axis, y: Axis, events) -> None:
        for cv in curves:
            ax.add_line(Line2D(cv.t, cv.y, color=cv.color, lw=cv.lw, ls=cv.ls, zorder=cv.z))
        for te in events:
            if x.lim[0] < te < x.lim[1]:
                ax.axvline(te, zorder=1.8, **EVENT_STYLE)
        ax.set_xlim(x.lim)
        ax.xaxis.set_major_locator(FixedLocator(x.ticks))
        ax.xaxis.set_major_formatter(FixedFormatter(x.labels))
        ax.set_ylim(y.lim)
        ax.yaxis.set_major_locator(FixedLocator(y.ticks))
        ax.yaxis.set_major_formatter(FixedFormatter(y.labels))

    def save(self, path, fmt: str) -> None:
        save(self.fig, path, fmt)

    def close(self) -> None:
        """Let the figure go (nothing registers it anywhere: no pyplot; clearing it first would
        only cost time, about a tenth of drawing it)."""
        self.fig = None


def save(fig: Figure, path, fmt: str | None = None) -> None:
    """Save a figure of this module in its style (Type 42 fonts in PDFs) as ``fmt`` (default: the
    path's suffix)."""
    fmt = fmt or Path(path).suffix.lstrip(".")
    with style():
        fig.savefig(path, format=fmt, **_SAVE.get(fmt, {"dpi": DPI}))


def figure(run, key: str, controllers: list[str] | None = None):
    """Draw Fig ``key`` of ``run`` in a new figure; returns ``(fig, axes)`` (the main panels,
    row-major). Save it with :func:`save` for the figure files' fonts."""
    p = plan(run, key, controllers)
    canvas = Canvas(p.geometry.structure)
    return canvas.draw(p), canvas.axes


def prepare(n_joints: int = 2) -> None:
    """Load in this process what drawing the figures needs on first use: the PDF backend, the
    fonts and their PDF subsets, the parsed mathtext of every axis label, at the resolutions of
    both formats (about half a second). Processes forked afterwards (:func:`figure_sets`'
    workers under ``fork``) inherit it instead of each loading it again; ``reproduce`` runs this
    while its loop compiles or its simulations run."""
    import matplotlib.backends.backend_pdf  # noqa: F401  (imported by the first PDF savefig)

    with style():
        fig = Figure(figsize=(2.0, 2.0), dpi=DPI)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        ax.set_title("t", fontsize=7)
        labels = [lb for _, name, symbol, _ in FIGURES.values() for lb in axis_labels(name, symbol, (), n_joints)]
        labels += ["$\\Gamma$ $\\hat\\Gamma$", SURFACE_TITLES["LinearSurface"]]
        for k, label in enumerate(labels):
            ax.text(0.0, k / len(labels), label)
        for ext in _SAVE:
            fig.savefig(io.BytesIO(), format=ext, **_SAVE[ext])


def plot_result(result, signals: Sequence[str] = ("q", "e", "tau", "s"), joints: Sequence[int] | None = None,
                fig: Figure | None = None, max_points: int = 3000) -> Figure:
    """One :class:`~slidingmode.simulation.SimulationResult` for interactive exploration: a
    column per signal (any logged array or ``e``, ``edot``), a row per joint (``joints``,
    0-based; default all), shared time axes. ``q``/``qd``/``qdd`` come with their reference
    (dashed), ``gamma_hat`` with the true ``gamma``. Drawn in the user's own matplotlib style
    on ``fig`` (default: a new :class:`matplotlib.figure.Figure`, not registered with pyplot;
    Jupyter shows it; pass ``plt.figure()`` to get a window) and returned."""
    signals = list(signals)
    if not signals:
        raise ValueError("plot_result needs at least one signal")
    for s in signals:
        a = getattr(result, s, None)
        if not isinstance(a, np.ndarray) or a.ndim != 2 or a.shape[0] != result.t.shape[0]:
            raise ValueError(f"{s!r} is not a logged per-joint signal of the result")
        if a.shape[1] == 0:
            raise ValueError(f"{s!r} is empty in this result (its components have no such state)")
    joints = list(range(result.n_joints)) if joints is None else list(joints)
    if not joints:
        raise ValueError("plot_result needs at least one joint")
    widest = min(getattr(result, s).shape[1] for s in signals)
    bad = [j for j in joints if isinstance(j, bool) or not isinstance(j, int | np.integer) or not 0 <= j < widest]
    if bad:
        raise ValueError(f"joints must be 0-based indices below {widest} (the entries of {', '.join(signals)}), got "
                         f"{bad[0]!r}")
    partner = {"q": "q_ref", "qd": "qd_ref", "qdd": "qdd_ref", "gamma_hat": "gamma"}
    if fig is None:
        fig = Figure(figsize=(2.9 * len(signals) + 0.4, 1.45 * len(joints) + 0.7), layout="constrained")
    axes = fig.subplots(len(joints), len(signals), sharex=True, squeeze=False)
    label = result.config.get("label", result.config.get("controller", ""))
    for c, s in enumerate(signals):
        width = getattr(result, s).shape[1]  # the joints, or a state's entries (z, xc: no unit)
        ylabels = axis_labels(s, f"{s}[%d]", result.joint_types if width == result.n_joints else (), width)
        for r, j in enumerate(joints):
            ax = axes[r, c]
            y = getattr(result, s)[:, j]
            if s in partner:  # a reference dashed on top; the true disturbance under its estimate
                truth = s == "gamma_hat"
                ax.plot(*envelope(result.t, getattr(result, partner[s])[:, j], max_points), lw=0.8, label=partner[s],
                        color="0.55" if truth else "k", ls="-" if truth else "--", zorder=1.5 if truth else 3)
            if np.all(np.isnan(y)):
                ax.text(0.5, 0.5, f"no {s}", transform=ax.transAxes, ha="center", va="center", color="0.4")
            else:
                ax.plot(*envelope(result.t, y, max_points), lw=0.9, label=s)
            ax.set_ylabel(ylabels[j])
            ax.grid(True, alpha=0.3)
            if r == len(joints) - 1:
                ax.set_xlabel("t (s)")
            if r == 0 and s in partner:
                ax.legend(fontsize="x-small", loc="best")
    if label:
        fig.suptitle(label)
    return fig


# ---------------------------------------------------------------------------- figure files


def pool_start_method() -> str:
    """How :func:`figure_sets` starts its workers: :func:`slidingmode._workers.start_method`, as
    batches do. Fork is fastest (the workers inherit :func:`prepare`'s fonts); the figures are the
    same under every method."""
    return start_method()


def structure(run, key: str, controllers: list[str] | None = None) -> tuple[int, int, bool, bool]:
    """The :attr:`Geometry.structure` of Fig ``key``'s plan, without making it: rows (joints),
    columns, zooms, shared y ranges (see :func:`plan`)."""
    ids = _ids(run, controllers)
    first = run.results[ids[0]]
    grid = key == "fig6" and len(ids) > OVERLAY_MAX
    columns = {"fig6": len(ids) if grid else 1,
               "fig7": len({k[0] for k in (_surface(run, c) for c in ids) if k is not None}),
               "fig8": len(observers(run, ids))}.get(key, 1)
    zoom = not FIGURES[key][3] and not grid and _window(run, first, key) is not None
    return first.n_joints, max(columns, 1), zoom, grid


def _estimate(run, key: str, ids: list[str], formats: tuple[str, ...]) -> float:
    """Estimated CPU seconds to draw Fig ``key`` of ``ids`` and write it in ``formats``, before
    its plan is made (a linear model in panels and curves, a PDF four fifths of a PNG, fitted
    to timings of the figure set); only used to share the figures among the workers."""
    rows, cols, zoom, grid = structure(run, key, ids)
    curves = rows * (1 if grid else 1 + zoom) * (len(ids) + FIGURES[key][3] + (key == "fig8"))
    png = 0.12 + 0.04 * rows * cols * (1 + zoom) + 0.006 * curves
    return sum(png if f == "png" else 0.8 * png for f in formats)


def _chunks(costs: list[float], structures: list[tuple], workers: int) -> list[list[int]]:
    """The figures (indices) in tasks of one structure each, so that a worker builds a canvas
    once for several figures (building one is a fifth of a figure or more), split where a
    structure's figures would take more than a worker's share; the longest tasks first."""
    share = sum(costs) / max(workers, 1)
    groups: dict[tuple, list[int]] = {}
    for i, s in enumerate(structures):
        groups.setdefault(s, []).append(i)
    chunks = []
    for idx in groups.values():
        total = sum(costs[i] for i in idx)
        parts = max(1, min(len(idx), math.ceil(total / share - 1e-9))) if share > 0 else 1
        # longest first, each to the lightest part
        split: list[list[int]] = [[] for _ in range(parts)]
        load = [0.0] * parts
        for i in sorted(idx, key=lambda i: -costs[i]):
            k = load.index(min(load))
            split[k].append(i)
            load[k] += costs[i]
        chunks += [sorted(c) for c in split if c]
    return sorted(chunks, key=lambda c: -sum(costs[i] for i in c))


CANVAS_COST = 0.03  # CPU seconds per panel to build a canvas and draw on it the first time (measured here)


def _deal(chunks: list[list[int]], costs: list[float], structures: list[tuple], workers: int) -> list[list[list[int]]]:
    """The tasks ``chunks`` dealt to ``workers`` workers so that the last one finishes as early
    as it can: a worker pays each structure's canvas once (:data:`CANVAS_COST`). The longest
    first, each to the worker it delays least, then single moves and swaps between the most and
    the least loaded workers while they help."""
    def load(tasks):
        drawn = [i for c in tasks for i in c]
        return sum(costs[i] for i in drawn) + sum(CANVAS_COST * _axes(s) for s in {structures[i] for i in drawn})

    bins: list[list[list[int]]] = [[] for _ in range(max(1, min(workers, len(chunks))))]
    for c in sorted(chunks, key=lambda c: -sum(costs[i] for i in c)):
        best = min(range(len(bins)), key=lambda b: load(bins[b] + [c]))
        bins[best].append(c)
    for _ in range(4 * len(chunks)):
        loads = [load(b) for b in bins]
        hi, lo = loads.index(max(loads)), loads.index(min(loads))
        if hi == lo:
            break
        best, move = max(loads), None
        for a in range(len(bins[hi])):  # move one task, or swap one for one
            for b in [None, *range(len(bins[lo]))]:
                h = bins[hi][:a] + bins[hi][a + 1:] + ([] if b is None else [bins[lo][b]])
                low = [x for k, x in enumerate(bins[lo]) if k != b] + [bins[hi][a]]
                worst = max(load(h), load(low))
                if worst < best - 1e-9:
                    best, move = worst, (h, low)
        if move is None:
            break
        bins[hi], bins[lo] = move
    return [b for b in bins if b]


def _axes(structure: tuple[int, int, bool, bool]) -> int:
    rows, cols, zoom, _ = structure
    return rows * cols * (1 + zoom)


_CANVASES: dict[tuple, Canvas] = {}  # a pool worker's canvases, one per structure, kept between its tasks


def _draw(items: list[tuple[Path, Plan, tuple[str, ...]]], canvases: dict | None = None) -> list[dict[str, Path]]:
    """Draw each plan ``p`` of ``items = [(out, p, formats), ...]`` and write it as
    ``out/<key>.<ext>``, on the canvas of its structure in ``canvases`` (default: this worker
    process's)."""
    canvases = _CANVASES if canvases is None else canvases
    written = []
    with style():
        for out, p, formats in items:
            s = p.geometry.structure
            canvas = canvases.get(s) or canvases.setdefault(s, Canvas(s))
            canvas.draw(p)
            paths = {}
            for ext in formats:
                path = Path(out) / f"{p.key}.{ext}"
                with atomic_path(path) as tmp:
                    canvas.save(tmp, ext)
                paths[f"{p.key}.{ext}"] = path
            written.append(paths)
    return written


def figure_sets(run, sets, workers: int = 1, keys: Sequence[str] | None = None,
                started: Callable[[], None] | None = None) -> list[dict[str, Path]]:
    """Write the figures ``keys`` (default: all of :data:`FIGURES`) once per
    ``(out, controllers, formats)`` in ``sets`` as ``out/<key>.<ext>``, with ``workers``
    processes (:func:`pool_start_method`). Fig 8 is written for a set whose controllers include
    one with an observer, and only once for the same observers (reproduce's ``extended/`` would
    repeat the main set's); Fig 7 for a set with a sliding variable.

    The figures are grouped by canvas structure (:func:`_chunks`) and dealt to the workers so
    that the last one finishes first (:func:`_deal`): each worker, a single-process pool of its
    own, draws its groups on one canvas per structure. This process makes the plans (decimated
    data, a few hundred KB per figure) one by one and hands each to its worker at once, so the
    workers draw while it plans the next. An error or an interrupt here stops the workers at
    once; each removes the file it was writing before it exits, so no partial file is left.
    ``started()`` is called once the workers have started (at once if there are none): a
    thread of the caller's started there does not run while a worker is forked (a lock it
    holds, HDF5's or an import's, would stay held in the worker for ever). Returns the paths
    written, one dict per set."""
    sets = [(Path(out), controllers, tuple(formats)) for out, controllers, formats in sets]
    keys = list(FIGURES if keys is None else keys)
    items: list[tuple[int, str, list[str]]] = []
    seen_observers = set()
    for i, (_, controllers, _) in enumerate(sets):
        ids = _ids(run, controllers)
        for key in keys:
            if key == "fig8":
                obs = tuple(observers(run, ids))
                if not obs or obs in seen_observers:
                    continue
                seen_observers.add(obs)
            if key == "fig7" and all(_surface(run, c) is None for c in ids):
                continue  # no sliding variable to draw (e.g. computed torque alone)
            items.append((i, key, ids))
    costs = [_estimate(run, key, ids, sets[i][2]) for i, key, ids in items]
    tasks = _chunks(costs, [structure(run, key, ids) for _, key, ids in items], max(workers, 1))
    out: list[dict[str, Path]] = [{} for _ in sets]

    def planned(task):
        with style():  # the plans measure the legends' text in the figures' fonts
            return [(sets[items[k][0]][0], plan(run, items[k][1], items[k][2]), sets[items[k][0]][2]) for k in task]

    def collect(task, written):
        for k, paths in zip(task, written, strict=True):
            out[items[k][0]].update(paths)

    if workers > 1 and len(tasks) > 1:
        structures = [structure(run, key, ids) for _, key, ids in items]
        dealt = _deal(tasks, costs, structures, workers)
        ctx = multiprocessing.get_context(pool_start_method())
        # one single-process pool per worker: each draws its own figures (on its own canvases),
        # handed over one by one as soon as each plan is made, the workers' first ones first
        queues = [[k for task in tasks for k in task] for tasks in dealt]
        order = [(w, q[k]) for k in range(max(map(len, queues))) for w, q in enumerate(queues) if k < len(q)]
        with contextlib.ExitStack() as stack:
            with starting_workers():  # an interrupt meanwhile: raised once every pool can be stopped
                pools = []
                for _ in dealt:
                    pools.append(ctx.Pool(1, initializer=worker_signals))
                    stack.callback(stop_pool, pools[-1])
            if started is not None:
                started()
            pending = []
            for w, k in order:
                pending.append(([k], pools[w].apply_async(_draw, (planned([k]),))))
            # an interrupt or an error (here or while waiting) leaves the pools at once: their
            # workers are stopped (SIGTERM), a figure being written is removed by its worker
            # (atomic_path) before it exits, and the pools wait for that
            for task, r in pending:
                collect(task, r.get())
    else:
        if started is not None:
            started()
        canvases: dict[tuple, Canvas] = {}
        for task in tasks:
            collect(task, _draw(planned(task), canvases))
    return out


def paper_figures(run, out: str | Path, controllers: list[str] | None = None, formats=("png", "pdf"),
                  workers: int = 1) -> dict[str, Path]:
    """Write the figures as ``out/figK.{png,pdf}``; ``workers > 1`` draws them in other processes."""
    return figure_sets(run, [(out, controllers, formats)], workers)[0]
