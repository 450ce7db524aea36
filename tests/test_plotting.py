"""Figures 2-7: the envelope that thins long logs, and the reused canvas of figure_sets."""

import numpy as np
import pytest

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


def _pixels(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGBA"))


@pytest.mark.parametrize(("which", "workers"), [("paper", 1), ("all", 2)])
def test_a_reused_canvas_draws_every_figure_as_a_new_figure_would(sun2022_run, tmp_path, which, workers):
    """figure_sets draws a set's figures on one canvas per task, one after the other (all six
    on one, as reproduce draws each of its two sets; one set split in two groups on two
    workers): each must come out pixel for
    pixel as the same figure drawn alone in a new one (nothing left over from the previous
    figure: lines, colours, limits, the torque note, the insets of Figs 4-7)."""
    run = sun2022_run
    ids = list(run.scenario.figure_controllers) if which == "paper" else list(run.results)
    (tmp_path / "reused").mkdir()
    reused = plotting.figure_sets(run, [(tmp_path / "reused", ids, ("png",))], workers=workers)[0]
    assert sorted(reused) == [f"fig{k}.png" for k in range(2, 8)]
    for key in plotting.FIGURES:
        fig, _ = plotting.figure(run, key, ids)
        fig.savefig(tmp_path / "alone.png", format="png", **plotting._SAVE["png"])
        plotting.plt.close(fig)
        a, b = _pixels(tmp_path / "alone.png"), _pixels(reused[f"{key}.png"])
        assert a.shape == b.shape and np.array_equal(a, b), key


def test_figure_sets_splits_the_work_and_runs_the_alongside_work(sun2022_run, tmp_path):
    run = sun2022_run
    calls = []
    sets = [(tmp_path / "a", list(run.scenario.figure_controllers), ("png", "pdf")),
            (tmp_path / "b", list(run.results), ("png",))]
    for out, _, _ in sets:
        out.mkdir()
    drawn = plotting.figure_sets(run, sets, workers=2, alongside=lambda: calls.append(1))
    assert calls == [1]
    assert sorted(drawn[0]) == sorted(f"fig{k}.{e}" for k in range(2, 8) for e in ("png", "pdf"))
    assert sorted(drawn[1]) == [f"fig{k}.png" for k in range(2, 8)]
    for part in drawn:
        for p in part.values():
            assert p.stat().st_size > 1000
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == [f"fig{k}.png" for k in range(2, 8)]  # no temp files


def test_canvas_refuses_a_run_with_another_joint_count(sun2022_run):
    canvas = plotting.Canvas(3)
    try:
        with pytest.raises(ValueError, match="this canvas has 3 panels, the run has 2 joints"):
            canvas.draw(sun2022_run, "fig2")
    finally:
        canvas.close()


@pytest.mark.parametrize("parts", [1, 2, 3, 6, 9])
def test_split_deals_every_figure_once_in_balanced_groups(parts):
    groups = plotting._split(parts)
    assert len(groups) == min(parts, 6)
    assert sorted(k for g in groups for k in g) == sorted(plotting.FIGURES)
    loads = [sum(plotting._COST[k] for k in g) for g in groups]
    assert max(loads) - min(loads) <= max(plotting._COST.values())  # the greedy bound


def test_canvas_out_of_order_hides_the_insets_of_the_previous_figure(sun2022_run, tmp_path):
    run = sun2022_run
    canvas = plotting.Canvas.of(run)
    try:
        canvas.draw(run, "fig6")  # with insets and the torque note
        canvas.draw(run, "fig2")
        canvas.fig.savefig(tmp_path / "after.png", format="png", **plotting._SAVE["png"])
    finally:
        canvas.close()
    fig, _ = plotting.figure(run, "fig2")
    fig.savefig(tmp_path / "alone.png", format="png", **plotting._SAVE["png"])
    plotting.plt.close(fig)
    assert np.array_equal(_pixels(tmp_path / "after.png"), _pixels(tmp_path / "alone.png"))


def test_failing_alongside_work_leaves_only_whole_figures(sun2022_run, tmp_path):
    """An error in the alongside work (reproduce's tables) is raised after the figures under
    way are finished: no temporary file is left beside them."""
    def fail():
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        plotting.figure_sets(sun2022_run, [(tmp_path, None, ("png",))], workers=2, alongside=fail)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [f"fig{k}.png" for k in range(2, 8)]


def test_with_one_worker_the_alongside_work_comes_first(sun2022_run, tmp_path):
    """With one worker the alongside work (reproduce's tables and report) runs before any
    figure, so a failing figure cannot cost them."""
    seen = []
    plotting.figure_sets(sun2022_run, [(tmp_path, list(sun2022_run.scenario.figure_controllers), ("png",))],
                         workers=1, alongside=lambda: seen.append(sorted(tmp_path.iterdir())))
    assert seen == [[]]
