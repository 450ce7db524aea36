"""The figures: the envelope that thins long logs, the reused canvases of figure_sets, the pool
under every start method, and what a reader of the paper needs of each figure (the paper's
method on top, nothing covering data, TrueType fonts, Fig 8)."""

import multiprocessing
import os
import re
import subprocess
import sys

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure

from slidingmode import plotting


def test_envelope_keeps_each_bins_extremes_in_time_order(rng):
    n, max_points = 20_001, 400
    t = np.linspace(0.0, 20.0, n)
    y = np.cumsum(rng.normal(size=n)) + 5.0 * np.sign(np.sin(300.0 * t))  # drift + chattering
    te, ye = plotting.envelope(t, y, max_points)
    assert len(te) <= max_points + 2 and np.all(np.diff(te) > 0)
    assert te[0] == t[0] and te[-1] == t[-1]
    idx = np.searchsorted(t, te)
    assert np.array_equal(y[idx], ye)  # samples of the log, not new values
    size = -(-n // (max_points // 2))
    for k in range(0, n, size):
        part = y[k:k + size]
        assert part.min() in ye and part.max() in ye
    assert y.min() == ye.min() and y.max() == ye.max()
    short_t, short_y = plotting.envelope(t[:300], y[:300], max_points)
    assert np.array_equal(short_t, t[:300])
    assert np.array_equal(short_y, y[:300])


def test_envelope_of_a_constant_log_is_its_ends():
    t = np.linspace(0.0, 1.0, 10_001)
    te, ye = plotting.envelope(t, np.ones_like(t), 100)
    assert np.all(np.diff(te) > 0) and np.all(ye == 1.0) and te[0] == 0.0 and te[-1] == 1.0


def _pixels(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGBA"))


def _sets(run, tmp_path, formats=("png",)):
    """reproduce's two sets: the paper's controllers, and all of them in extended/."""
    main, ext = tmp_path / "main", tmp_path / "extended"
    main.mkdir()
    ext.mkdir()
    return [(main, list(run.scenario.figure_controllers), formats), (ext, list(run.results), ("png",))]


def _alone(run, key, ids, path):
    fig, _ = plotting.figure(run, key, ids)
    plotting.save(fig, path, "png")
    return _pixels(path)


def test_a_reused_canvas_draws_every_figure_as_a_new_figure_would(sun2022_run, tmp_path):
    """figure_sets draws a worker's figures on one canvas per structure, one after the other
    (here all 13 of reproduce's figures in this process): each must come out pixel for pixel as
    the same figure drawn alone in a new one (nothing left over from the previous figure:
    lines, colours, limits, notes, titles, positions). Pool workers draw the same pixels:
    test_the_pixels_do_not_depend_on_the_start_method."""
    run = sun2022_run
    sets = _sets(run, tmp_path)
    drawn = plotting.figure_sets(run, sets, workers=1)
    assert sorted(drawn[0]) == [f"fig{k}.png" for k in range(2, 9)]
    assert sorted(drawn[1]) == [f"fig{k}.png" for k in range(2, 8)]  # fig8 once: the same observers
    for (out, ids, _), paths in zip(sets, drawn, strict=True):
        for name, path in paths.items():
            alone = _alone(run, name.split(".")[0], ids, tmp_path / "alone.png")
            assert np.array_equal(alone, _pixels(path)), (out.name, name)


def test_figure_sets_writes_each_set(sun2022_run, tmp_path):
    run = sun2022_run
    sets = _sets(run, tmp_path, ("png", "pdf"))
    drawn = plotting.figure_sets(run, sets, workers=2)
    assert sorted(drawn[0]) == sorted(f"fig{k}.{e}" for k in range(2, 9) for e in ("png", "pdf"))
    assert sorted(drawn[1]) == [f"fig{k}.png" for k in range(2, 8)]
    for part in drawn:
        for p in part.values():
            assert p.stat().st_size > 1000
    assert sorted(p.name for p in (tmp_path / "extended").iterdir()) == [f"fig{k}.png" for k in range(2, 8)]


def test_canvas_refuses_a_plan_of_another_structure(sun2022_run):
    p = plotting.plan(sun2022_run, "fig4")
    canvas = plotting.Canvas((3, 1, True, False))
    with pytest.raises(ValueError, match="this canvas has 3 x 1 panels with zooms, plan fig4 needs 2 x 1 panels"):
        canvas.draw(p)


def test_a_canvas_forgets_the_previous_figure(sun2022_run, tmp_path):
    """Fig 6 (torques: the y range note, the chattering) then Fig 4 on one canvas: Fig 4 as
    if drawn alone."""
    run = sun2022_run
    ids = list(run.scenario.figure_controllers)
    six, four = plotting.plan(run, "fig6", ids), plotting.plan(run, "fig4", ids)
    assert six.geometry.structure == four.geometry.structure
    canvas = plotting.Canvas(six.geometry.structure)
    canvas.draw(six)
    canvas.draw(four)
    canvas.save(tmp_path / "after.png", "png")
    assert np.array_equal(_pixels(tmp_path / "after.png"), _alone(run, "fig4", ids, tmp_path / "alone.png"))


def test_a_failing_table_while_the_figures_draw_leaves_the_earlier_folder(sun2022_run, tmp_path, monkeypatch):
    """The tables are written while the figures draw; one failing (a disk error in the report)
    is raised once the figures are done, and the earlier run's folder stays as it was."""
    from slidingmode import experiment, io, report

    out = tmp_path / "out"
    with io.staged(out) as d:
        io.write_text(d / "table1.csv", "an earlier run\n")

    def fail(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(report, "render", fail)
    with pytest.raises(OSError, match="No space left on device"):
        experiment.write_outputs(sun2022_run, out, workers=2)
    assert sorted(p.name for p in out.iterdir()) == [".slidingmode-run", "table1.csv"]
    assert (out / "table1.csv").read_text() == "an earlier run\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staged folder left beside it


def test_the_work_is_dealt_by_canvas_structure_and_cost(sun2022_run):
    """Each figure once; a task has one structure (one canvas); the workers' estimated loads
    within the largest task of each other; structure() tells a plan's structure without it."""
    run = sun2022_run
    main, ran = list(run.scenario.figure_controllers), list(run.results)
    items = [(k, main, ("png", "pdf")) for k in plotting.FIGURES] + [(k, ran, ("png",)) for k in plotting.PAPER_FIGURES]
    structures = [plotting.structure(run, k, ids) for k, ids, _ in items]
    assert structures == [plotting.plan(run, k, ids).geometry.structure for k, ids, _ in items]
    costs = [plotting._estimate(run, k, ids, f) for k, ids, f in items]
    assert costs[plotting.PAPER_FIGURES.index("fig4")] > costs[len(plotting.FIGURES) + 2]  # PNG + PDF > PNG
    for workers in (1, 2, 3):
        tasks = plotting._chunks(costs, structures, workers)
        assert sorted(i for t in tasks for i in t) == list(range(len(items)))
        assert all(len({structures[i] for i in t}) == 1 for t in tasks)
        dealt = plotting._deal(tasks, costs, structures, workers)
        assert len(dealt) == min(workers, len(tasks)) and sorted(map(tuple, sum(dealt, []))) == sorted(map(tuple, tasks))
        loads = [sum(costs[i] for t in b for i in t) for b in dealt]
        assert max(loads) - min(loads) <= max(sum(costs[i] for i in t) for t in tasks) + 1e-9


# ---------------------------------------------------------------------------- start methods


def _methods():
    """fork and spawn where the platform has them, and SLIDINGMODE_START_METHOD if set."""
    have = multiprocessing.get_all_start_methods()
    methods = [m for m in ("fork", "spawn") if m in have]
    env = os.environ.get("SLIDINGMODE_START_METHOD")
    if env and env not in methods:
        methods.append(env)
    return methods


@pytest.mark.parametrize("method", _methods())
def test_the_pixels_do_not_depend_on_the_start_method(sun2022_run, tmp_path, monkeypatch, method):
    """Under fork and spawn alike (the workers get their plans pickled, not the run), and with
    the caller's own rc settings, which fork passes on and spawn does not: every PNG is the one
    drawn in this process with matplotlib's defaults."""
    run = sun2022_run
    keys = ["fig2", "fig6", "fig7", "fig8"]
    monkeypatch.setenv("SLIDINGMODE_START_METHOD", method)
    assert plotting.pool_start_method() == method
    with matplotlib.rc_context({"lines.linewidth": 4.0, "font.size": 14.0, "axes.facecolor": "0.8"}):
        drawn = plotting.figure_sets(run, _sets(run, tmp_path), workers=2, keys=keys)
    (tmp_path / "here").mkdir()
    here = plotting.figure_sets(run, _sets(run, tmp_path / "here"), workers=1, keys=keys)
    assert [sorted(d) for d in drawn] == [sorted(d) for d in here] and len(drawn[0]) == 4
    for a, b in zip(drawn, here, strict=True):
        for name in a:
            assert np.array_equal(_pixels(a[name]), _pixels(b[name])), name


def test_pool_start_method_honours_the_environment(monkeypatch):
    """Figures and batches start their workers the same way (one definition)."""
    from slidingmode.simulation.batch import start_method

    monkeypatch.delenv("SLIDINGMODE_START_METHOD", raising=False)
    have = multiprocessing.get_all_start_methods()
    expected = "fork" if sys.platform.startswith("linux") else "spawn"
    assert plotting.pool_start_method() == expected == start_method()
    for m in have:
        monkeypatch.setenv("SLIDINGMODE_START_METHOD", f" {m.upper()} ")
        assert plotting.pool_start_method() == m
    monkeypatch.setenv("SLIDINGMODE_START_METHOD", "thread")
    with pytest.raises(ValueError, match="SLIDINGMODE_START_METHOD must be one of .*got 'thread'"):
        plotting.pool_start_method()


# ---------------------------------------------------------------------------- what a reader sees


def _lines_by_colour(ax):
    return {line.get_color(): line for line in ax.get_lines() if len(line.get_xdata()) > 2}


@pytest.mark.parametrize("which", ["paper", "all"])
def test_the_papers_method_is_on_top_in_one_colour_everywhere(sun2022_run, which):
    run = sun2022_run
    ids = list(run.scenario.figure_controllers) if which == "paper" else list(run.results)
    colours = plotting.colours(run)
    assert len(set(colours.values())) == len(colours)
    assert colours["rnftsmc"] == plotting.PALETTE[0]
    assert plotting.highlighted(run, ids) == "rnftsmc"
    for key in plotting.PAPER_FIGURES:
        fig, axes = plotting.figure(run, key, ids)
        for ax in fig.axes:
            lines = _lines_by_colour(ax)
            drawn = {c for c in ids if colours[c] in lines}
            others = [lines[colours[c]].get_zorder() for c in drawn - {"rnftsmc"}]
            if "rnftsmc" in drawn and others:
                top = lines[colours["rnftsmc"]]
                assert top.get_zorder() > max(others), (key, ax.get_ylabel())
                assert top.get_linewidth() > max(lines[colours[c]].get_linewidth() for c in drawn - {"rnftsmc"})
        legend = fig.legends[0] if fig.legends else None
        if legend is not None:  # the legend lists the paper's method first (after the reference), in its colour
            texts = [t.get_text() for t in legend.get_texts()]
            first = next(k for k, t in enumerate(texts) if t != "reference")
            assert texts[first] == run.results["rnftsmc"].config["label"]
            assert legend.legend_handles[first].get_color() == colours["rnftsmc"]


def _boxes(fig):
    """Display-space boxes of everything drawn: panels, legends, and every visible text."""
    from matplotlib.transforms import Bbox

    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    axes = [ax for ax in fig.axes if ax.get_visible()]
    texts = []  # (owner, what, bbox)
    def shown(axis, lim):  # the tick labels matplotlib draws: those of ticks inside the view
        lo, hi = sorted(lim)
        eps = 1e-9 * (hi - lo)
        return [label for tick in axis.get_major_ticks() if lo - eps <= tick.get_loc() <= hi + eps
                for label in (tick.label1, tick.label2) if label.get_visible()]

    for ax in axes:
        for t in [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label,
                  *shown(ax.xaxis, ax.get_xlim()), *shown(ax.yaxis, ax.get_ylim()), *ax.texts]:
            if t.get_visible() and t.get_text().strip():
                texts.append((ax, t.get_text(), t.get_window_extent(r)))
    for t in fig.texts:
        if t.get_visible() and t.get_text().strip():
            texts.append((None, t.get_text(), t.get_window_extent(r)))
    legends = [leg.get_window_extent(r) for leg in fig.legends]
    for ax in axes:
        if ax.get_legend() is not None:
            legends.append(ax.get_legend().get_window_extent(r))
    frame = Bbox.from_bounds(0, 0, fig.bbox.width, fig.bbox.height)
    return axes, texts, legends, frame


def _overlap(a, b) -> float:
    """Area (px^2) the two boxes share."""
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return max(w, 0.0) * max(h, 0.0)


def _points(ax):
    """The display coordinates of every data point drawn in ``ax`` (inside its limits)."""
    pts = []
    for line in ax.get_lines():
        x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
        if len(x) <= 2:  # event lines, legend handles
            continue
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        pts.append(ax.transData.transform(np.column_stack([x[inside], y[inside]])))
    return np.concatenate(pts) if pts else np.empty((0, 2))


def covered(fig) -> list[str]:
    """What hides what in ``fig``: panels that overlap, legends or texts over a panel's data or
    over another panel, texts over each other across panels, anything outside the figure."""
    axes, texts, legends, frame = _boxes(fig)
    found = []
    for i, a in enumerate(axes):
        for b in axes[i + 1:]:
            if _overlap(a.bbox, b.bbox) > 1.0:
                found.append(f"panels overlap: {a.get_ylabel()!r} / {b.get_ylabel()!r}")
    for ax in axes:
        pts = _points(ax)
        for k, leg in enumerate(legends):
            inside = (pts[:, 0] > leg.x0) & (pts[:, 0] < leg.x1) & (pts[:, 1] > leg.y0) & (pts[:, 1] < leg.y1)
            if inside.any():
                found.append(f"legend {k} over {inside.sum()} data points of {ax.get_ylabel()!r}")
            if _overlap(leg, ax.bbox) > 1.0:
                found.append(f"legend {k} over the panel {ax.get_ylabel()!r}")
        for other in axes:  # a zoom (or any panel) over another panel's data
            if other is ax:
                continue
            b = other.bbox
            inside = (pts[:, 0] > b.x0) & (pts[:, 0] < b.x1) & (pts[:, 1] > b.y0) & (pts[:, 1] < b.y1)
            if inside.any():
                found.append(f"a panel over {inside.sum()} data points of {ax.get_ylabel()!r}")
    for owner, what, box in texts:
        if box.x0 < frame.x0 - 0.5 or box.x1 > frame.x1 + 0.5 or box.y0 < frame.y0 - 0.5 or box.y1 > frame.y1 + 0.5:
            found.append(f"text {what!r} outside the figure")
        for ax in axes:
            if _overlap(box, ax.bbox) > 1.0 and ax is not owner:
                found.append(f"text {what!r} over another panel")
            elif ax is owner and what == ax.title.get_text() and _overlap(box, ax.bbox) > 1.0:
                found.append(f"title {what!r} on its own panel")
        for leg in legends:
            if _overlap(box, leg) > 1.0:
                found.append(f"text {what!r} under a legend")
    for i, (oa, wa, a) in enumerate(texts):
        for ob, wb, b in texts[i + 1:]:
            if oa is not ob and _overlap(a, b) > 1.0:
                found.append(f"texts {wa!r} and {wb!r} overlap")
    return found


@pytest.mark.parametrize("which", ["paper", "all"])
def test_no_legend_zoom_or_title_covers_data(sun2022_run, which):
    """The known defects: a legend fixed top-left over the transient, insets over curves
    (e.g. [28] on e2 in Fig 4, RNFTSMC's tau2 in Fig 6), inset titles on the main panel's
    border, a zoom's tick labels over the main panel, tick labels of side-by-side panels
    running into each other."""
    run = sun2022_run
    ids = list(run.scenario.figure_controllers) if which == "paper" else list(run.results)
    for key in plotting.FIGURES:
        fig, _ = plotting.figure(run, key, ids)
        assert covered(fig) == [], key


def test_the_zoom_is_marked_on_the_main_panels(sun2022_run):
    fig, axes = plotting.figure(sun2022_run, "fig4")
    te = sun2022_run.scenario.plant.events[0].time
    zooms = [ax for ax in fig.axes if ax not in axes]
    assert len(zooms) == len(axes) == 2
    for ax, zax in zip(axes, zooms, strict=True):
        x0, x1 = zax.get_xlim()
        assert x0 < te < x1
        spans = [p for p in ax.patches if np.allclose([p.get_x(), p.get_x() + p.get_width()], [x0, x1])]
        assert len(spans) == 1 and matplotlib.colors.same_color(spans[0].get_facecolor(), zax.get_facecolor())


def test_the_torques_of_many_laws_get_a_panel_each(sun2022_run):
    """extended/fig6: eight laws, most chattering, one panel per law and joint on the joint's
    common y range (the paper's method first), instead of eight bands over each other."""
    run = sun2022_run
    ids = list(run.results)
    fig, axes = plotting.figure(run, "fig6", ids)
    n = run.results["rnftsmc"].n_joints
    assert len(axes) == n * len(ids) and len(fig.axes) == len(axes)  # no zooms
    colours = plotting.colours(run)
    for j in range(n):
        row = axes[j * len(ids):(j + 1) * len(ids)]
        assert len({ax.get_ylim() for ax in row}) == 1
        assert [next(iter(_lines_by_colour(ax))) for ax in row] == [colours[c] for c in
                                                                   ["rnftsmc", *[c for c in ids if c != "rnftsmc"]]]
    paper, _ = plotting.figure(run, "fig6", list(run.scenario.figure_controllers))
    assert len(paper.axes) == 2 * n  # three laws: overlaid, with the zoom


def test_sliding_variables_of_another_kind_get_their_own_axis(sun2022_run):
    """extended/fig7: the linear surface of SMC (about +-5) does not share the axis of the
    NFTSM manifolds (about 1e-4); computed-torque PD has no sliding variable and is named."""
    run = sun2022_run
    p = plotting.plan(run, "fig7", list(run.results))
    colours = plotting.colours(run)
    columns = [{cv.color for cv in cell.curves} for cell in p.cells[0]]
    assert columns[0] == {colours[c] for c in ("rnftsmc", "nftsmc", "nftsmc_bl", "yang2011", "boukattaya2018")}
    assert {colours["smc"]} in columns and {colours["tsmc"]} in columns and len(columns) == 3
    assert "Computed-torque PD" in p.note
    assert p.cells[0][0].title.startswith("NFTSM manifold")
    for row in p.cells:  # each kind's own range
        nftsm, linear = row[0].y.lim, row[columns.index({colours["smc"]})].y.lim
        assert (linear[1] - linear[0]) > 10 * (nftsm[1] - nftsm[0])


def test_fig8_draws_the_observers_estimate_against_the_true_disturbance(sun2022_run):
    run = sun2022_run
    assert plotting.observers(run, list(run.results)) == ["rnftsmc"]
    fig, axes = plotting.figure(run, "fig8", list(run.results))
    assert "not a figure of the paper" in fig.texts[0].get_text()
    r = run.results["rnftsmc"]
    colour = plotting.colours(run)["rnftsmc"]
    for j, ax in enumerate(axes):
        lines = [line for line in ax.get_lines() if len(line.get_xdata()) > 2]
        assert len(lines) == 2  # the truth and the estimate, nothing of the laws without an observer
        truth, estimate = sorted(lines, key=lambda line: line.get_zorder())
        assert estimate.get_color() == colour
        for line, signal in ((truth, r.gamma[:, j]), (estimate, r.gamma_hat[:, j])):
            idx = np.searchsorted(r.t, line.get_xdata())
            assert np.array_equal(line.get_ydata(), signal[idx])  # samples of the logged signal
            assert line.get_ydata().max() == signal.max() and line.get_ydata().min() == signal.min()
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("true lumped disturbance" in t for t in texts) and any("NDOB estimate" in t for t in texts)
    with pytest.raises(ValueError, match="Fig 8 needs a controller with a disturbance observer"):
        plotting.figure(run, "fig8", ["nftsmc", "smc"])


@pytest.mark.parametrize("scale, shift", [(1e-16, 0.0), (1e-9, 0.0), (1e7, 0.0), (1e-5, 1e7), (1e-9, -1e-5)])
def test_tick_labels_of_tiny_huge_and_offset_signals_are_distinct_and_exact(sun2022_run, scale, shift):
    """An observer's estimate of a disturbance that is zero to rounding (1e-15 N: an exact model)
    was labelled 0.000000000000 at every tick; small changes on a large offset must stay apart too.
    Each label reads back within a thousandth of a step of its tick."""
    from dataclasses import replace

    from slidingmode.experiment import ScenarioRun

    run = ScenarioRun(sun2022_run.scenario, {c: replace(r, gamma=r.gamma * scale + shift,
                                                        gamma_hat=r.gamma_hat * scale + shift)
                                             for c, r in sun2022_run.results.items()})
    for row in plotting.plan(run, "fig8").cells:
        y = row[0].y
        assert len(set(y.labels)) == len(y.labels) >= 3, y.labels
        back = [float(t.replace("\u2212", "-")) for t in y.labels]
        np.testing.assert_allclose(back, y.ticks, rtol=0, atol=1e-3 * np.diff(y.ticks).min())
        assert all(len(t) <= 14 for t in y.labels), y.labels  # 10000000.0002: 12 digits, no offset above


def test_a_figure_set_without_a_sliding_variable_or_an_observer_skips_figs_7_and_8(sun2022_run, tmp_path):
    """Computed torque alone (`--only ctc_pd`): Figs 2-6 are drawn, 7 and 8 have nothing to show
    and are left out, not an error after the whole run."""
    drawn = plotting.figure_sets(sun2022_run, [(tmp_path, ["ctc_pd"], ("png",))], workers=1)[0]
    assert sorted(drawn) == [f"fig{k}.png" for k in range(2, 7)]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(drawn)


def test_pdfs_embed_truetype_fonts_not_type3(sun2022_run, tmp_path):
    """Type 42 (TrueType) fonts: journals refuse Type 3. Each PDF of a figure set, and a
    figure saved by save()."""
    run = sun2022_run
    drawn = plotting.figure_sets(run, [(tmp_path, None, ("pdf",))], workers=1, keys=["fig4", "fig8"])[0]
    fig, _ = plotting.figure(run, "fig7")
    plotting.save(fig, tmp_path / "saved.pdf")
    for path in [*drawn.values(), tmp_path / "saved.pdf"]:
        data = path.read_bytes()
        assert b"/Type3" not in data and not re.search(rb"/Subtype\s*/Type3", data), path.name
        assert b"/FontFile2" in data and b"/CIDFontType2" in data, path.name
        assert len(re.findall(rb"/FontFile2", data)) >= 2, path.name  # DejaVu Sans and its oblique (math)
    assert matplotlib.rcParams["pdf.fonttype"] == matplotlib.rcParamsDefault["pdf.fonttype"]


def test_pdf_font_subsets_are_made_once_per_process(sun2022_run, tmp_path):
    """Type 42 subsetting (fontTools) was 2-3x the time of a PDF: within style() each font is
    subset once per process for every figure, and the PDFs still carry every glyph they use."""
    run = sun2022_run
    plotting.prepare(2)
    calls = []
    pdfps = pytest.importorskip("matplotlib.backends._backend_pdf_ps")
    original = pdfps.get_glyphs_subset

    def counting(*args):
        calls.append(args)
        return original(*args)

    pdfps.get_glyphs_subset = counting
    try:
        for key in ("fig2", "fig5", "fig7"):
            fig, _ = plotting.figure(run, key)
            plotting.save(fig, tmp_path / f"{key}.pdf")
    finally:
        pdfps.get_glyphs_subset = original
    assert calls == []  # prepare() made the subsets this process needs
    assert pdfps.get_glyphs_subset is original


def test_pdf_font_subsets_are_kept_between_processes(sun2022_run, tmp_path, monkeypatch):
    """A warm process loads the subsets from font_cache_dir() instead of running fontTools."""
    monkeypatch.setenv("SLIDINGMODE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(plotting, "_SUBSETS", {})
    fig, _ = plotting.figure(sun2022_run, "fig4")
    plotting.save(fig, tmp_path / "cold.pdf")
    stored = sorted(p.suffix for p in plotting.font_cache_dir().iterdir())
    assert stored == [".json", ".json", ".ttf", ".ttf"]  # DejaVu Sans and its oblique
    monkeypatch.setattr(plotting, "_SUBSETS", {})
    pdfps = pytest.importorskip("matplotlib.backends._backend_pdf_ps")

    def refuse(*args):
        raise AssertionError("subset again")

    monkeypatch.setattr(pdfps, "get_glyphs_subset", refuse)
    plotting.save(fig, tmp_path / "warm.pdf")
    warm = (tmp_path / "warm.pdf").read_bytes()
    assert b"/FontFile2" in warm and b"/Type3" not in warm
    strip = re.compile(rb"/(CreationDate|ModDate) \(.*?\)")
    assert strip.sub(b"", warm) == strip.sub(b"", (tmp_path / "cold.pdf").read_bytes())


# ---------------------------------------------------------------------------- layouts of any size


def synthetic_run(n: int, controllers=("rnftsmc", "nftsmc", "smc"), steps: int = 4001, event: float | None = 2.0,
                  horizon: float = 4.0):
    """A ScenarioRun-like object with ``n`` joints from numpy arrays alone (no simulation): the
    first controller has an observer; no scenario specs (surface kinds unknown)."""
    from types import SimpleNamespace

    from slidingmode.simulation import SimulationResult

    t = np.linspace(0.0, horizon, steps)
    rng = np.random.default_rng(n)
    results = {}
    for k, cid in enumerate(controllers):
        wave = np.sin(np.outer(t, 1.0 + np.arange(n)) + k)
        q_ref = 0.5 * wave
        q = q_ref + 0.05 * (k + 1) * np.exp(-t)[:, None] * wave
        tau = 10.0 * wave + (k > 0) * 3.0 * np.sign(rng.normal(size=(steps, n)))  # chattering laws
        gamma = 2.0 * np.cos(np.outer(t, 1.0 + np.arange(n)))
        z = np.zeros((steps, n))
        results[cid] = SimulationResult(t=t, q=q, qd=np.gradient(q, t, axis=0), qdd=np.zeros((steps, n)), q_ref=q_ref,
                                        qd_ref=np.gradient(q_ref, t, axis=0), qdd_ref=np.zeros((steps, n)), tau=tau,
                                        s=(q - q_ref) * (10.0 ** -k), gamma_hat=gamma * (1 - np.exp(-5 * t))[:, None]
                                        if k == 0 else z, gamma=gamma, z=z, xc=np.zeros((steps, 0)),
                                        config={"label": f"{cid.upper()} controller {k}"})
    events = (SimpleNamespace(time=event, set={"m2": 3.5}),) if event is not None else ()
    scenario = SimpleNamespace(name=f"synthetic{n}", figure_controllers=tuple(controllers),
                               plant=SimpleNamespace(events=events))
    return SimpleNamespace(scenario=scenario, results=results)


@pytest.mark.parametrize(("n", "controllers"), [(1, 3), (2, 3), (7, 4)])
def test_the_panels_fill_the_figure_whatever_the_number_of_joints(n, controllers):
    """Tight margins: the panels take most of the figure for 2 joints and for 7 (the wide
    blank margins of panda's figures), and everything drawn is inside it, close to its edges;
    with 7 joints and 4 laws (panda's figures), Fig 6 has a panel per law."""
    run = synthetic_run(n, ("rnftsmc", "nftsmc", "smc", "ctc_pd")[:controllers])
    for key in plotting.FIGURES if n > 1 else ("fig4", "fig8"):
        fig, axes = plotting.figure(run, key)
        assert covered(fig) == [], (n, key)
        w, h = fig.get_size_inches()
        boxes = [ax.get_position() for ax in fig.axes]
        span_w = max(b.x1 for b in boxes) - min(b.x0 for b in boxes)
        span_h = max(b.y1 for b in boxes) - min(b.y0 for b in boxes)
        assert span_w > 0.85 and span_h > (0.5 if n == 1 else 0.65 if n == 2 else 0.8), (n, key, span_w, span_h)
        tight = fig.get_tightbbox(fig.canvas.get_renderer())  # inches
        margins = [tight.x0, tight.y0, w - tight.x1, h - tight.y1]
        assert min(margins) > -0.01 and max(margins) < 0.15, (n, key, margins)
        assert min(b.height for b in boxes) * h >= 1.0  # inches: legible panels for 7 joints too


def test_without_events_there_is_no_zoom():
    fig, axes = plotting.figure(synthetic_run(2, event=None), "fig4")
    assert len(fig.axes) == len(axes) == 2
    assert covered(fig) == []


def test_a_run_about_as_long_as_the_zoom_window_gets_no_zoom():
    """A 0.4 s run with its event at 0.2 s: the window (0-0.4 s) would be the whole run, drawn
    twice; the 4 s run keeps its zoom (1.8-4 s)."""
    fig, axes = plotting.figure(synthetic_run(2, event=0.2, horizon=0.4), "fig4")
    assert len(fig.axes) == len(axes) == 2
    assert covered(fig) == []
    fig, axes = plotting.figure(synthetic_run(2), "fig4")
    assert len(fig.axes) == 4


# ---------------------------------------------------------------------------- no global state, plot_result


@pytest.mark.parametrize("backend", ["svg", None])
def test_importing_and_drawing_leave_matplotlib_as_the_user_set_it(tmp_path, backend):
    """No matplotlib.use, no rcParams change, no pyplot: not on import, not while drawing; a
    backend the user chose stays, and one not chosen yet stays unresolved (None)."""
    code = f"""
import sys
import matplotlib
if {backend!r} is not None:
    matplotlib.use({backend!r})
matplotlib.rcParams["lines.linewidth"] = 3.0
def state():  # without resolving the backend (reading rcParams["backend"] would)
    return {{k: repr(matplotlib.rcParams._get(k)) for k in matplotlib.rcParams.keys()}}
before = state()
import slidingmode.plotting as plotting
assert matplotlib.rcParams._get_backend_or_none() == {backend!r}
assert state() == before
sys.path.insert(0, {os.path.dirname(__file__)!r})
from test_plotting import synthetic_run
run = synthetic_run(2)
fig, _ = plotting.figure(run, "fig4")
plotting.save(fig, {str(tmp_path / "a.pdf")!r})
plotting.figure_sets(run, [({str(tmp_path)!r}, None, ("png", "pdf"))], keys=["fig2", "fig8"])
plotting.prepare(2)
plotting.plot_result(run.results["rnftsmc"]).savefig({str(tmp_path / "r.png")!r})
assert state() == before
assert matplotlib.rcParams._get_backend_or_none() == {backend!r}
assert "matplotlib.pyplot" not in sys.modules
if {backend!r} is not None:
    assert matplotlib.get_backend() == {backend!r}
print("ok")
"""
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr


def test_plot_result_draws_one_result(sun2022_run):
    r = sun2022_run.results["rnftsmc"]
    fig = plotting.plot_result(r)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 4 * r.n_joints
    q1 = fig.axes[0]  # row-major: joint 1's q, e, tau, s
    xs = [line.get_xdata() for line in q1.get_lines()]
    assert len(xs) == 2 and {line.get_label() for line in q1.get_lines()} == {"q", "q_ref"}
    e2 = fig.axes[4 + 1].get_lines()[0]
    idx = np.searchsorted(r.t, e2.get_xdata())
    assert np.array_equal(e2.get_ydata(), r.e[idx, 1]) and e2.get_ydata().max() == r.e[:, 1].max()
    assert fig.axes[0].get_ylabel() == "q[1] (rad)" and fig.axes[-1].get_ylabel() == "s[2]"
    assert r.config["label"] in fig.get_suptitle()
    fig.canvas.draw()


def test_plot_result_options(sun2022_run):
    pd_ = sun2022_run.results["ctc_pd"]
    fig = plotting.plot_result(pd_, signals=("tau", "s", "gamma_hat"), joints=[1])
    assert len(fig.axes) == 3
    assert [t.get_text() for t in fig.axes[1].texts] == ["no s"]  # computed torque: no sliding variable
    assert {line.get_label() for line in fig.axes[2].get_lines()} == {"gamma_hat", "gamma"}
    mine = Figure()
    assert plotting.plot_result(pd_, signals=("q",), fig=mine) is mine and len(mine.axes) == pd_.n_joints
    with pytest.raises(ValueError, match="'velocity' is not a logged per-joint signal"):
        plotting.plot_result(pd_, signals=("velocity",))
    with pytest.raises(ValueError, match="at least one signal"):
        plotting.plot_result(pd_, signals=())


@pytest.mark.parametrize("horizon", [1e-4, 0.3])
def test_a_run_shorter_than_the_torque_clip_draws_every_figure(tmp_path, horizon):
    """One step, or less than Fig 6's clip window: every figure is drawn from what there is (a
    0.3 s run once failed with 'zero-size array' because the torques after 0.5 s were empty)."""
    import tomllib
    from importlib import resources

    from slidingmode.experiment import run_scenario, write_outputs
    from slidingmode.scenario import scenario_from_dict

    d = tomllib.loads(resources.files("slidingmode.scenarios").joinpath("sun2022.toml").read_text())
    d["simulation"]["horizon"] = horizon
    d["plant"]["events"] = []
    d.pop("metrics", None)  # its "after the load step" window starts at 10 s
    d["controllers"] = [c for c in d["controllers"] if c["id"] == "rnftsmc"]
    d["figures"] = {"controllers": ["rnftsmc"]}
    run = run_scenario(scenario_from_dict(d, "short"), workers=1)
    paths = write_outputs(run, tmp_path / "out", figures=True)
    pngs = sorted(p.name for p in map(type(tmp_path), paths) if p.suffix == ".png")
    assert pngs == [f"fig{k}.png" for k in range(2, 9)]
    assert all((tmp_path / "out" / name).stat().st_size > 10_000 for name in pngs)


def test_a_prismatic_joint_is_in_m_and_n_in_the_figures_and_the_file(sun2022_run, tmp_path):
    """The units follow the joint's type: a prismatic joint's position in m, velocity in m/s and
    effort in N, in the figures' and plot_result's axis labels and in trajectories.nc (with the
    type as a coordinate, read back); an all-revolute run keeps rad and N m everywhere."""
    from dataclasses import replace

    from slidingmode.experiment import ScenarioRun
    from slidingmode.results import _read_trajectories, run_dataset, write_trajectories

    assert {r.joint_types for r in sun2022_run.results.values()} == {("revolute", "revolute")}
    ds = run_dataset(sun2022_run)
    assert ds.q.attrs["units"] == "rad" and ds.tau.attrs["units"] == "N m" and list(ds.joint_type.values) == [
        "revolute", "revolute"]
    mixed = ScenarioRun(sun2022_run.scenario, {c: replace(r, joint_types=("prismatic", "revolute"))
                                               for c, r in sun2022_run.results.items()})

    def ylabels(key):
        return [row[0].ylabel for row in plotting.plan(mixed, key).cells]

    assert ylabels("fig2") == ["$q_{1}$ (m)", "$q_{2}$ (rad)"]
    assert ylabels("fig3") == [r"$\dot q_{1}$ (m/s)", r"$\dot q_{2}$ (rad/s)"]
    assert ylabels("fig6") == [r"$\tau_{1}$ (N)", r"$\tau_{2}$ (N m)"]
    assert ylabels("fig7") == ["$s_{1}$", "$s_{2}$"]
    assert [row[0].ylabel for row in plotting.plan(sun2022_run, "fig4").cells] == ["$e_{1}$ (rad)", "$e_{2}$ (rad)"]
    fig = plotting.plot_result(mixed.results["rnftsmc"], signals=("q", "qdd", "tau"))
    assert [ax.get_ylabel() for ax in fig.axes] == ["q[1] (m)", "qdd[1] (m/s$^2$)", "tau[1] (N)",
                                                    "q[2] (rad)", "qdd[2] (rad/s$^2$)", "tau[2] (N m)"]
    ds = run_dataset(mixed)
    assert ds.q.attrs["units"] == "m, rad" and ds.qd.attrs["units"] == "m s-1, rad s-1"
    assert ds.gamma.attrs["units"] == "N, N m" and ds.s.attrs["units"] == "1"
    write_trajectories(mixed, tmp_path / "t.nc")
    back = _read_trajectories(tmp_path / "t.nc")
    assert back["rnftsmc"].joint_types == ("prismatic", "revolute")
    r = mixed.results["rnftsmc"]
    wide = replace(r, z=np.zeros((r.t.shape[0], 3 * r.n_joints)))  # an ESO's state: 3 per joint, no unit
    fig = plotting.plot_result(wide, signals=("z",), joints=range(6))
    assert [ax.get_ylabel() for ax in fig.axes] == [f"z[{k + 1}]" for k in range(6)]
    with pytest.raises(ValueError, match="joint_types has 1 entries for 2 joints"):
        replace(r, joint_types=("prismatic",))
    # report.md's units too: the theory section's eq (15) table, per joint where they differ
    from slidingmode.report import render
    from slidingmode.results import units_text
    from slidingmode.theory import theory_jobs

    nominal = theory_jobs(sun2022_run.scenario)["nominal"].run()  # the scenario's loop, 20 s on the nominal plant
    assert "e_i(t_r) (rad)" in render(sun2022_run, {"nominal": nominal})
    text = render(mixed, {"nominal": replace(nominal, joint_types=("prismatic", "revolute"))})
    assert "e_i(t_r) (m; rad for joint 2)" in text and "< 0.0001 m; rad for joint 2 (eq 15" in text  # a tie: joint 1 first
    assert units_text("N m s-1", ("prismatic", "revolute", "prismatic")) == "N/s; N m/s for joint 2"
    assert units_text("rad s-2", ("prismatic",) * 3) == "m/s^2"


def test_a_chains_joint_types_reach_its_plant():
    pytest.importorskip("pinocchio")
    import slidingmode as sm
    from slidingmode.robots import load_robot

    chain = load_robot("pr2_left")
    assert chain.joint_types[0] == "prismatic" and sm.TruePlant(chain).joint_types == chain.joint_types
    assert sm.TruePlant(sm.TwoLinkArm()).joint_types == ("revolute", "revolute")


def test_plot_result_and_figure_name_a_bad_signal_joint_or_controller(sun2022_run):
    """One ValueError line, not an IndexError or KeyError from inside matplotlib or a dict."""
    from slidingmode import metrics

    r = sun2022_run.results["nftsmc"]  # no observer: an empty z
    with pytest.raises(ValueError, match=r"'z' is empty in this result"):
        plotting.plot_result(r, signals=("z",))
    with pytest.raises(ValueError, match=r"joints must be 0-based indices below 2 \(the entries of q\), got 5"):
        plotting.plot_result(r, signals=("q",), joints=[5])
    with pytest.raises(ValueError, match="plot_result needs at least one joint"):
        plotting.plot_result(r, joints=[])
    with pytest.raises(ValueError, match=r"no results for controller 'rnftmsc' \(did you mean 'rnftsmc'\?\)"):
        plotting.figure(sun2022_run, "fig2", ["rnftmsc"])
    with pytest.raises(ValueError, match=r"grid_hz must be a finite number > 0, got 0"):
        metrics.chattering_index(r, grid_hz=0)
    assert np.all(np.isfinite(metrics.chattering_index(r, grid_hz=np.float64(500.0))))
