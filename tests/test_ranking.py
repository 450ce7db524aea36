"""The ranking study: its statistics against scipy, its ranks against the runs, and a small
end-to-end run that resumes to the same table."""

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from tests.conftest import short_sun2022_dict

pytest.importorskip("optuna")

from slidingmode.scenario import scenario_from_dict  # noqa: E402
from slidingmode.studies.ranking import METRICS, paired, rank_table, run_ranking  # noqa: E402


def _runs(rng, n=9):
    rows = []
    for i in range(n):
        base = rng.uniform(0.2, 0.4)
        for cid, shift in (("a", 0.0), ("b", 0.05), ("c", 0.0005)):
            rows.append({"sample": i, "controller": cid, "diverged": False,
                         **{m: base + shift + rng.normal(0, 0.01) for m in METRICS}})
    return pd.DataFrame(rows)


def test_paired_difference_matches_scipy_ttest_rel(rng):
    runs = _runs(rng)
    for b in ("b", "c"):
        p = paired(runs, "a", b, "iae_1")
        x = runs[runs.controller == "a"]["iae_1"].to_numpy()
        y = runs[runs.controller == b]["iae_1"].to_numpy()
        ci = stats.ttest_rel(x, y).confidence_interval(0.95)
        assert p["mean"] - p["ci95"] == pytest.approx(ci.low, rel=1e-12)
        assert p["mean"] + p["ci95"] == pytest.approx(ci.high, rel=1e-12)
    assert paired(runs, "a", "b", "iae_1")["verdict"] == "lower"  # b is 0.05 worse on every sample
    assert paired(runs, "b", "a", "iae_1")["verdict"] == "higher"


def test_ranks_follow_means_and_divergence_ranks_last(rng):
    runs = _runs(rng)
    t = rank_table(runs, "x")
    for m in METRICS:
        sub = t[t.metric == m].set_index("controller")
        means = runs.groupby("controller")[m].mean()
        assert list(sub["rank"].sort_values().index) == list(means.sort_values().index)
    runs.loc[(runs.controller == "a") & (runs["sample"] == 0), "diverged"] = True
    t = rank_table(runs, "x")
    assert (t[t.controller == "a"]["rank"] == 3).all()
    assert (t[t.controller == "a"]["n"] == len(runs["sample"].unique()) - 1).all()


@pytest.mark.slow
def test_small_ranking_study_runs_and_resumes(tmp_path):
    sc = scenario_from_dict(short_sun2022_dict(1.0, ("rnftsmc", "yang2011", "boukattaya2018", "ctc_pd")), "short")
    kw = dict(trials=2, samples=3, batch=2, workers=1, conditions=("continuous", "sensors"), scenario=sc)
    a = run_ranking(tmp_path, **kw)
    text = a["report"]
    assert "## The paper's claim" in text and "| continuous | tuned |" in text and "| sensors | paper |" in text
    table = pd.read_csv(a["paths"]["csv"])
    assert set(table.controller) == {"rnftsmc", "yang2011", "boukattaya2018", "ctc_pd", "rnftsmc_paper",
                                     "yang2011_paper", "boukattaya2018_paper"}
    # the means are those of the sweep's runs, recomputed here
    runs = pd.read_parquet(tmp_path / "sweep" / "sensors" / "runs.parquet")
    got = table[(table.condition == "sensors") & (table.metric == "itae_2")].set_index("controller")["mean"]
    want = runs[~runs.diverged].groupby("controller")["itae_2"].mean()
    np.testing.assert_allclose(got.sort_index(), want.sort_index(), rtol=1e-5)
    assert all(math.isfinite(v) for v in got)
    b = run_ranking(tmp_path, **kw)  # everything is on disk: nothing is recomputed, the table is the same
    assert b["paths"]["csv"].read_bytes() == a["paths"]["csv"].read_bytes()
    assert b["seconds"] < a["seconds"]


def test_diverged_runs_rank_after_all_others_and_by_mean_among_themselves(rng):
    runs = _runs(rng)
    for cid in ("b", "c"):  # both diverge once; b has the larger mean, c the smaller
        runs.loc[(runs.controller == cid) & (runs["sample"] == 0), "diverged"] = True
    t = rank_table(runs, "x").set_index(["metric", "controller"])["rank"]
    assert (t.loc["iae_1", "a"], t.loc["iae_1", "c"], t.loc["iae_1", "b"]) == (1, 2, 3)
