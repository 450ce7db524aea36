"""Divergence in studies: a sweep records each diverged run as a flagged row with where it
diverged, counts them per controller and finishes (figures too); a tuning trial that diverges
scores the penalty and records it; the ranking report says how many runs diverged."""

import math

import numpy as np
import pandas as pd
import pytest

from slidingmode.errors import SimulationDivergedError
from slidingmode.scenario import scenario_from_dict
from slidingmode.studies.sweep import draw_sample, perturbed_jobs, summary
from tests.conftest import short_sun2022_dict, short_sun2022_file

MAX_ABS = 1.643  # rad, rad/s: between the peaks of rnftsmc's runs (1.588 .. 1.647 rad); nftsmc below peaks above 2


def _diverging_sweep():
    """test_sweep's short scenario (the same compiled loop), with a bound on |q|, |qd| that
    nftsmc, given sharp surface gains, exceeds on every sample and rnftsmc on some."""
    d = short_sun2022_dict(2.0, ("rnftsmc", "nftsmc"))
    d["sweep"]["load_time"] = {"uniform": [0.5, 1.5]}
    d["simulation"]["max_abs"] = MAX_ABS
    nftsmc = next(c for c in d["controllers"] if c["id"] == "nftsmc")
    nftsmc["K1"] = [20.0, 20.0]
    return scenario_from_dict(d, "diverging")


def test_sweep_records_divergences_counts_them_and_finishes(tmp_path):
    from slidingmode.studies.sweep import run_sweep

    sc = _diverging_sweep()
    paths = run_sweep(sc, 4, 11, tmp_path, workers=1, chunk=2, progress=False)
    runs = pd.read_parquet(paths["runs"])
    assert len(runs) == 8
    by = runs.groupby("controller")["diverged"]
    assert by.sum()["nftsmc"] == 4, "every nftsmc run diverges"
    assert 0 < by.sum()["rnftsmc"] < 4, "some rnftsmc runs diverge, some do not"
    bad, good = runs[runs.diverged], runs[~runs.diverged]
    # a flagged row says where; its metrics are missing; finished rows have no divergence fields
    assert bad["diverged_signal"].isin(["position", "velocity"]).all()
    assert (bad["diverged_value"].abs() > MAX_ABS).all()
    assert bad["diverged_t"].between(0.0, sc.horizon).all() and bad["diverged_index"].isin([1, 2]).all()
    assert bad["error"].str.contains("simulation diverged at t = ").all() and bad["iae_1"].isna().all()
    assert (good["error"] == "").all() and good["diverged_t"].isna().all() and good["diverged_index"].isna().all()
    assert (good["diverged_signal"] == "").all() and good["iae_1"].notna().all()
    # the row of a diverged run is what the run raises, rerun here
    row = bad.iloc[0]
    jobs = perturbed_jobs(sc, draw_sample(sc, 11, int(row["sample"])))
    job = jobs[[s.id for s in sc.controllers].index(row["controller"])]
    with pytest.raises(SimulationDivergedError) as exc:
        job.run()
    e = exc.value
    assert (e.t, e.signal, e.index, e.value) == (pytest.approx(row["diverged_t"]), row["diverged_signal"],
                                                  row["diverged_index"], row["diverged_value"])
    # the summary counts them, has no metrics of a controller whose every run diverged
    summ = pd.read_csv(paths["summary"])
    count = summ[summ.metric == "diverged_runs"].set_index("controller")
    assert count.loc["nftsmc", "mean"] == 4 and count.loc["nftsmc", "n"] == 4
    assert count.loc["rnftsmc", "mean"] == by.sum()["rnftsmc"] and count.loc["rnftsmc", "n"] == 4
    assert set(summ[summ.controller == "nftsmc"].metric) == {"diverged_runs"}
    iae = summ[(summ.controller == "rnftsmc") & (summ.metric == "iae_1")].iloc[0]
    assert iae["n"] == len(good) and iae["mean"] == pytest.approx(good["iae_1"].mean(), rel=1e-5)
    assert not any(m.startswith("diverged_") and m != "diverged_runs" for m in summ.metric)
    # envelopes of finished runs only; every figure written
    with np.load(paths["envelopes"]) as z:
        assert sorted(z.files) == sorted(f"rnftsmc/{i}" for i in good["sample"])
    for name in ("sweep_iae.png", "sweep_itae.png", "sweep_chattering_index.png", "sweep_envelope.png"):
        assert paths[name].stat().st_size > 1000
    assert not list(tmp_path.rglob("*.tmp"))


def test_summary_counts_divergences_when_none_or_all_diverge():
    rows = []
    for i in range(3):
        rows.append({"sample": i, "seed": 0, "controller": "calm", "diverged": False, "error": "", "iae_1": 0.1 + i,
                     "diverged_t": math.nan, "diverged_signal": "", "diverged_index": None,
                     "diverged_value": math.nan})
        rows.append({"sample": i, "seed": 0, "controller": "wild", "diverged": True, "error": "diverged",
                     "diverged_t": 0.1, "diverged_signal": "velocity", "diverged_index": 2, "diverged_value": 9.0})
    s = summary(pd.DataFrame(rows)).set_index(["controller", "metric"])
    assert s.loc[("calm", "diverged_runs"), "mean"] == 0 and s.loc[("calm", "diverged_runs"), "n"] == 3
    assert s.loc[("wild", "diverged_runs"), "mean"] == 3 and s.loc[("wild", "diverged_runs"), "n"] == 3
    assert s.loc[("calm", "iae_1"), "mean"] == pytest.approx(1.1)
    assert list(s.loc["wild"].index) == ["diverged_runs"]
    only_wild = summary(pd.DataFrame([r for r in rows if r["controller"] == "wild"]))  # no metric columns at all
    assert list(only_wild.metric) == ["diverged_runs"] and only_wild["mean"].tolist() == [3.0]


def test_a_diverging_trial_scores_the_penalty_and_records_the_divergence(tmp_path):
    pytest.importorskip("optuna")
    import optuna

    from slidingmode.studies.tune import objective_jobs, run_tune, suggest_table, tuning_weights
    from tests.test_tune import _short_dict

    d = _short_dict()
    d["simulation"]["max_abs"] = 1.7  # rad, rad/s: stiff gains overshoot it, soft ones do not
    sc = scenario_from_dict(d, "diverging")
    res = run_tune(sc, "ctc_pd", 6, tmp_path, seed=1, batch=2, workers=1, samples=2, progress=False)
    penalty = tuning_weights(sc)["penalty"]
    table = pd.read_csv(res["paths"]["trials"])
    assert (table.diverged_runs == 2).sum() >= 2 and (table.diverged_runs == 0).sum() >= 1
    bad = table[table.diverged_runs > 0]
    assert (bad.value == penalty).all()
    assert bad.diverged_signal.isin(["position", "velocity"]).all() and bad.diverged_t.between(0, sc.horizon).all()
    assert table[table.diverged_runs == 0].diverged_signal.isna().all()
    import csv

    raw = [r["diverged_index"] for r in csv.DictReader(res["paths"]["trials"].open())]
    assert all(x in ("1", "2") for x, n in zip(raw, table.diverged_runs, strict=True) if n) and "" in raw  # 2, not 2.0
    assert res["finite"] and res["best_diverged_runs"] == 0 and res["best_value"] < penalty
    assert not res["all_diverged"] and res["paths"]["best"].is_file()  # some diverged: the best gains are a result
    study = optuna.load_study(study_name=f"{sc.name}-ctc_pd", storage=res["storage"])
    trials = {t.user_attrs["index"]: t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE}
    for row in bad.itertuples():
        attrs = trials[row.trial].user_attrs
        assert (attrs["diverged_runs"], attrs["diverged_signal"]) == (2, row.diverged_signal)
        assert attrs["diverged_t"] == pytest.approx(row.diverged_t)
        # the first of the trial's runs, rerun here, diverges there
        params = trials[row.trial].params
        job = objective_jobs(sc, "ctc_pd", suggest_table(optuna.trial.FixedTrial(params), sc.controller("ctc_pd"), 2),
                             2, 1)[0]
        with pytest.raises(SimulationDivergedError) as exc:
            job.run()
        assert (exc.value.signal, exc.value.t, exc.value.index) == (row.diverged_signal, pytest.approx(row.diverged_t),
                                                                    row.diverged_index)


def test_ranking_report_says_how_many_runs_diverged():
    from slidingmode.studies.ranking import METRICS, PAPER, claim, rank_table, report

    rng = np.random.default_rng(3)
    rows = []
    ids = [*PAPER, *(f"{c}_paper" for c in PAPER)]
    for i in range(6):
        for cid in ids:
            bad = cid == "yang2011" and i < 2
            rows.append({"sample": i, "controller": cid, "diverged": bad, "diverged_signal": "velocity" if bad else "",
                         "diverged_t": 0.25 + i if bad else math.nan,
                         **{m: math.nan if bad else rng.uniform(0.1, 0.2) for m in METRICS}})
    runs = {"continuous": pd.DataFrame(rows)}
    tables = rank_table(runs["continuous"], "continuous")
    claims = {("continuous", g): claim(runs["continuous"], s) for g, s in (("tuned", ""), ("paper", "_paper"))}
    tuned = {cid: {"best_params": {"K": 1.0}, "best_value": 0.5, "best_trial": 0} for cid in PAPER}
    text = report(tables, claims, tuned, runs, dict(name="x", trials=1, samples=6, seed=0, batch=1, tune_samples=0,
                                                    where="here", seconds=1.0))
    assert "Diverged runs (ranked after every controller without one; their metrics left out of the means): " \
           "yang2011 2 of 6 (velocity; first at t = 0.25 s)." in text
    assert (tables[tables.controller == "yang2011"]["rank"] == len(ids)).all()
    calm = {"continuous": runs["continuous"].assign(diverged=False)}
    text = report(rank_table(calm["continuous"], "continuous"), claims, tuned, calm,
                  dict(name="x", trials=1, samples=6, seed=0, batch=1, tune_samples=0, where="here", seconds=1.0))
    assert "No run diverged." in text


def _cli(*args, cwd=None):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "slidingmode", *args], capture_output=True, text=True, timeout=600,
                          cwd=cwd)


def test_a_sweep_where_a_controller_diverged_on_every_sample_says_so_and_exits_1(tmp_path):
    """Peak torques over samples 0-3 of seed 0: rnftsmc 234, 314, 285, 243 N m; nftsmc 214, 294,
    265, 223. A bound of 230 fails rnftsmc on every sample and nftsmc on two; 240 fails both on
    some only (then the flagged rows are data, and the exit is 0)."""
    f = short_sun2022_file(tmp_path, "s230", max_torque=230.0)
    res = _cli("sweep", str(f), "--samples", "4", "--workers", "1", "--no-figures", "-q", "--out", str(tmp_path / "a"))
    assert res.returncode == 1, res.stderr
    assert res.stderr.strip().splitlines() == [
        "slidingmode: every sample of controller 'rnftsmc' diverged (4 of 4); the first, sample 0: simulation "
        "diverged at t = 0 s: torque of joint 2 exceeded max_torque = 230 (value -234.17278517331272)"]
    summ = pd.read_csv(tmp_path / "a" / "summary.csv")  # the files are written all the same
    count = summ[summ.metric == "diverged_runs"].set_index("controller")["mean"]
    assert count.to_dict() == {"nftsmc": 2.0, "rnftsmc": 4.0}
    f = short_sun2022_file(tmp_path, "s240", max_torque=240.0)
    res = _cli("sweep", str(f), "--samples", "4", "--workers", "1", "--no-figures", "-q", "--out", str(tmp_path / "b"))
    assert res.returncode == 0 and res.stderr == "", res.stderr
    runs = pd.read_parquet(tmp_path / "b" / "runs.parquet")
    assert runs.groupby("controller")["diverged"].sum().to_dict() == {"nftsmc": 2, "rnftsmc": 3}


def test_tuning_where_every_trial_diverged_writes_no_best_gains_and_exits_1(tmp_path):
    pytest.importorskip("optuna")
    f = short_sun2022_file(tmp_path, "t", ("rnftsmc", "ctc_pd"), max_abs=0.5)  # q1 starts at 0.8: beyond, whatever the gains
    out = tmp_path / "t-tune"
    res = _cli("tune", str(f), "--controller", "ctc_pd", "--trials", "2", "--batch", "2", "--workers", "1", "-q",
               "--out", str(out))
    assert res.returncode == 1 and res.stdout == "", (res.stdout, res.stderr)
    assert res.stderr.strip().splitlines() == [
        f"slidingmode: every trial of controller 'ctc_pd' diverged (2 of 2; trial 0 at t = 0 s, position of joint 1): "
        f"no best gains, no best.toml written; the trials are in {out / 'trials.csv'}"]
    assert not (out / "best.toml").exists()
    assert (pd.read_csv(out / "trials.csv").diverged_runs == 1).all()
    assert (pd.read_csv(out / "trials.csv").diverged_index == 1).all()  # q1 = 0.8 > max_abs
