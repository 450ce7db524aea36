"""Gain tuning with Optuna: a study continues where it stopped, is seeded, and its best gains
load back as a controller."""

import pytest

from tests.conftest import short_sun2022_dict

pytest.importorskip("optuna")

from slidingmode.scenario import scenario_from_dict  # noqa: E402
from slidingmode.simulation import simulate  # noqa: E402
from slidingmode.studies.tune import SPACES, merge_controllers, objective_value, run_tune, tuning_weights  # noqa: E402


@pytest.fixture(scope="module")
def short():
    d = short_sun2022_dict(1.0, ("rnftsmc", "ctc_pd"))
    d["tuning"] = {"itae": 1.0, "chattering": 1e-4, "torque": 1e-4}
    return scenario_from_dict(d, "short")


def test_study_continues_is_seeded_and_best_gains_load_back(short, tmp_path):
    a = run_tune(short, "ctc_pd", 3, tmp_path / "a", seed=5)
    assert a["trials"] == 3 and a["finite"]
    again = run_tune(short, "ctc_pd", 5, tmp_path / "a", seed=5)  # the same command, more trials: continues
    assert again["trials"] == 5
    assert again["best_value"] <= a["best_value"]
    b = run_tune(short, "ctc_pd", 3, tmp_path / "b", seed=5)  # a fresh study with the same seed
    assert b["best_params"] == a["best_params"] and b["best_value"] == a["best_value"]
    lo, hi, _ = SPACES["ctc_pd"]["Kp"]
    assert lo <= a["best_params"]["Kp"] <= hi
    sc = merge_controllers(short, again["paths"]["best"])
    spec = sc.controller("ctc_pd_tuned")
    assert spec.controller.Kp == (again["best_params"]["Kp"],) * 2
    # the stored best value is the objective of a run with those gains, recomputed here
    r = simulate(sc.plant, sc.nominal, spec.controller, sc.reference, q0=sc.q0, qd0=sc.qd0, horizon=sc.horizon,
                 observer=spec.observer, options=sc.options)
    assert objective_value(r, tuning_weights(sc)) == pytest.approx(again["best_value"], rel=1e-12)


def test_nftsmc_space_respects_the_manifold_constraints(short, tmp_path):
    res = run_tune(short, "rnftsmc", 3, tmp_path / "n", seed=1)
    p = res["best_params"]
    assert 1.0 < p["beta"] < 2.0 and p["alpha_minus_beta"] > 0  # alpha > beta by construction
