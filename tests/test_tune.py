"""Gain tuning with Optuna: a study continues where it stopped, is seeded, does not depend on the
worker count, resumes after SIGKILL to the same files, runs on PostgreSQL, and its best gains
load back as a controller."""

import os
import signal
import sqlite3
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest

from tests.conftest import short_sun2022_dict

pytest.importorskip("optuna")

from slidingmode.control import ComputedTorquePD  # noqa: E402
from slidingmode.scenario import scenario_from_dict  # noqa: E402
from slidingmode.simulation import simulate  # noqa: E402
from slidingmode.studies.tune import (  # noqa: E402
    merge_controllers,
    objective_value,
    run_tune,
    search_space,
    tuning_weights,
)


def _short_dict():
    d = short_sun2022_dict(1.0, ("rnftsmc", "ctc_pd"))
    d["tuning"] = {"itae": 1.0, "chattering": 1e-4, "torque": 1e-4}
    d["sweep"] = {"plant_scale": {"uniform": [1.0, 1.4]}, "q0": {"normal": [0.0, 0.05]}}
    return d


@pytest.fixture(scope="module")
def short():
    return scenario_from_dict(_short_dict(), "short")


def _run(sc, spec):
    return simulate(sc.plant, sc.nominal, spec.controller, sc.reference, q0=sc.q0, qd0=sc.qd0, horizon=sc.horizon,
                    observer=spec.observer, options=sc.options)


def test_study_continues_is_seeded_and_best_gains_load_back(short, tmp_path):
    a = run_tune(short, "ctc_pd", 3, tmp_path / "a", seed=5, batch=2)
    assert a["trials"] == 3 and a["finite"]
    again = run_tune(short, "ctc_pd", 5, tmp_path / "a", seed=5, batch=2)  # the same command, more trials
    assert again["trials"] == 5
    assert again["best_value"] <= a["best_value"]
    b = run_tune(short, "ctc_pd", 3, tmp_path / "b", seed=5, batch=2)  # a fresh study with the same seed
    assert b["best_params"] == a["best_params"] and b["best_value"] == a["best_value"]
    c = run_tune(short, "ctc_pd", 3, tmp_path / "c", seed=6, batch=2)
    assert c["best_params"] != a["best_params"]
    _, tune = search_space(ComputedTorquePD(Kp=(1.0, 1.0), Kd=(1.0, 1.0)))["Kp"]  # the range the law declares
    assert tune.lo <= a["best_params"]["Kp"] <= tune.hi
    sc = merge_controllers(short, again["paths"]["best"])
    spec = sc.controller("ctc_pd_tuned")
    assert spec.controller.Kp == (again["best_params"]["Kp"],) * 2
    # the stored best value is the objective of a run with those gains, recomputed here
    assert objective_value(_run(sc, spec), tuning_weights(sc)) == pytest.approx(again["best_value"], rel=1e-12)


def test_trials_do_not_depend_on_the_workers(short, tmp_path):
    one = run_tune(short, "ctc_pd", 4, tmp_path / "one", seed=2, batch=2, workers=1)
    two = run_tune(short, "ctc_pd", 4, tmp_path / "two", seed=2, batch=2, workers=2)  # a local Dask cluster
    assert one["paths"]["trials"].read_bytes() == two["paths"]["trials"].read_bytes()
    assert one["paths"]["best"].read_bytes() == two["paths"]["best"].read_bytes()


def test_trials_on_a_real_dask_cluster_equal_the_in_process_ones(short, tmp_path, dask_scheduler):
    one = run_tune(short, "ctc_pd", 4, tmp_path / "one", seed=3, batch=2, workers=1)
    remote = run_tune(short, "ctc_pd", 4, tmp_path / "remote", seed=3, batch=2, scheduler=dask_scheduler)
    assert one["paths"]["trials"].read_bytes() == remote["paths"]["trials"].read_bytes()


def test_objective_over_monte_carlo_samples_is_the_mean_of_the_perturbed_runs(short, tmp_path):
    res = run_tune(short, "ctc_pd", 1, tmp_path / "mc", seed=3, samples=2, workers=1)
    assert res["samples"] == 2
    sc = merge_controllers(short, res["paths"]["best"])
    spec = sc.controller("ctc_pd_tuned")
    # independently: rebuild the two perturbed plants from the sweep's documented draw
    values = []
    for i in range(2):
        rng = np.random.default_rng(np.random.SeedSequence(3, spawn_key=(i,)))
        scale = rng.uniform(1.0, 1.4)  # plant_scale, then q0: the documented order of the draws
        q0 = np.add(sc.q0, rng.normal(0.0, 0.05, 2))
        plant = replace(sc.plant, model=sc.plant.model.scaled(scale))
        r = simulate(plant, sc.nominal, spec.controller, sc.reference, q0=tuple(q0), qd0=sc.qd0, horizon=sc.horizon,
                     observer=spec.observer, options=sc.options)
        values.append(objective_value(r, tuning_weights(sc)))
    assert res["best_value"] == pytest.approx(np.mean(values), rel=1e-12)
    assert values[0] != values[1]


def test_nftsmc_space_respects_the_manifold_constraints(short, tmp_path):
    res = run_tune(short, "rnftsmc", 3, tmp_path / "n", seed=1, workers=1)
    p = res["best_params"]
    assert 1.0 < p["beta"] < 2.0 and p["alpha_minus_beta"] > 0  # alpha > beta by construction


def _tune_cmd(path, out, *extra, trials="8"):
    return [sys.executable, "-m", "slidingmode.cli", "tune", str(path), "--controller", "ctc_pd", "--trials", trials,
            "--batch", "4", "--seed", "4", "--workers", "1", "--out", str(out), *extra]


def _told(db):
    """Completed trials in the study file; 0 while the file or its tables do not exist yet."""
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(db, timeout=5) as con:
            return con.execute("select count(*) from trials where state = 'COMPLETE'").fetchone()[0]
    except sqlite3.OperationalError as exc:
        if "no such table" in str(exc):
            return 0
        raise


def test_killed_tuning_resumes_to_the_same_files(tmp_path):
    import tomli_w

    path = tmp_path / "short.toml"
    path.write_text(tomli_w.dumps(_short_dict()))
    full = tmp_path / "full"
    res = subprocess.run(_tune_cmd(path, full), capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    killed = tmp_path / "killed"
    p = subprocess.Popen(_tune_cmd(path, killed), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and _told(killed / "study.db") < 1:
        time.sleep(0.002)
    os.kill(p.pid, signal.SIGKILL)  # within the first batch: trials asked, some not yet told
    p.wait()
    assert 1 <= _told(killed / "study.db") < 8
    assert not (killed / "best.toml").exists()
    res = subprocess.run(_tune_cmd(path, killed), capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    for name in ("trials.csv", "best.toml"):
        assert (killed / name).read_bytes() == (full / name).read_bytes(), name


def test_tuning_on_a_real_postgresql_server(short, tmp_path, postgres_url):
    a = run_tune(short, "ctc_pd", 2, tmp_path / "pg", storage=postgres_url, seed=8, batch=2, workers=1)
    assert a["storage"] == postgres_url and a["trials"] == 2
    # a second process elsewhere continues the same study through the database
    b = run_tune(short, "ctc_pd", 4, tmp_path / "elsewhere", storage=postgres_url, seed=8, batch=2, workers=1)
    assert b["trials"] == 4
    lite = run_tune(short, "ctc_pd", 4, tmp_path / "lite", seed=8, batch=2, workers=1)  # SQLite, same seed
    assert b["paths"]["trials"].read_bytes() == lite["paths"]["trials"].read_bytes()
    assert not (tmp_path / "pg" / "study.db").exists()
    with pytest.raises(Exception, match="was run with .*'seed': 8.*this run has .*'seed': 9"):
        run_tune(short, "ctc_pd", 4, tmp_path / "other", storage=postgres_url, seed=9, batch=2, workers=1)


def test_bad_storage_is_a_clear_error(short, tmp_path):
    from slidingmode.errors import StorageError

    with pytest.raises(StorageError, match=r"^storage postgresql\+psycopg2://nobody@127.0.0.1:9/x: cannot connect: "
                                           r"connection to server at \"127.0.0.1\", port 9 failed: Connection refused$"):
        run_tune(short, "ctc_pd", 1, tmp_path / "t", storage="postgresql+psycopg2://nobody@127.0.0.1:9/x", workers=1)
    assert not (tmp_path / "t").exists()  # the output folder is made only once there is something to write


def test_two_tune_processes_share_one_study_on_postgresql(tmp_path, postgres_url):
    """Two ``tune`` commands (as on two machines) on one PostgreSQL study split its batches and
    end with the trials and best gains of a single process."""
    import optuna
    import tomli_w

    d = _short_dict()
    d["name"] = "shared"
    d["simulation"]["horizon"] = 2.0
    path = tmp_path / "short.toml"
    path.write_text(tomli_w.dumps(d))
    extra = ("--samples", "4")
    single = subprocess.run(_tune_cmd(path, tmp_path / "single", *extra, trials="24"), capture_output=True,
                            text=True, timeout=600)
    assert single.returncode == 0, single.stderr
    procs = [subprocess.Popen([*_tune_cmd(path, tmp_path / out, *extra, trials="24"), "--storage", postgres_url],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for out in ("a", "b")]
    for p in procs:
        assert p.wait(timeout=600) == 0, p.stderr.read()
    for out in ("a", "b"):
        for name in ("trials.csv", "best.toml"):
            assert (tmp_path / out / name).read_bytes() == (tmp_path / "single" / name).read_bytes(), (out, name)
    done = [t for t in optuna.load_study(study_name="shared-ctc_pd", storage=postgres_url).trials
            if t.state == optuna.trial.TrialState.COMPLETE]
    assert len({t.user_attrs["worker"] for t in done}) == 2, "both processes should have evaluated trials"
    # a claim is a read then a write, so two processes can rarely both take a trial; they check
    # and the later claim yields, so (almost) every trial is evaluated once
    assert len(done) - len({t.user_attrs["index"] for t in done}) <= 1


_LAW = '''
import math
from slidingmode import ControlLaw, Param, kernel


@kernel
def pd(t, x, g, state, out):
    for i in range(x.q.shape[0]):
        out.u[i] = x.qddr[i] - g.k[i] * (x.q[i] - x.qr[i]) - DAMPING * math.sqrt(g.k[i]) * (x.qd[i] - x.qdr[i])
        out.s[i] = math.nan


class PD(ControlLaw):
    kernel = pd
    has_surface = False
    params = (Param("k", "stiffness", constraint="> 0", tune=(1.0, 100.0, "log")),)
'''


def test_a_study_is_not_resumed_across_an_edit_of_the_tuned_laws_code(tmp_path):
    """Trials scored with the law as it was and as it is would be mixed in one study (and
    best.toml could come from code that no longer exists): an edit of the law's kernel makes
    it another study, refused as another seed is."""
    pytest.importorskip("optuna")
    import tomli_w

    law = tmp_path / "tlaw.py"
    law.write_text("DAMPING = 2.0\n" + _LAW)
    d = short_sun2022_dict(0.01, ("rnftsmc",))
    d["controllers"] = [{"id": "mine", "law": "tlaw:PD", "k": [4.0, 4.0]}]
    d["figures"] = {"controllers": ["mine"]}
    scenario = tmp_path / "s.toml"
    scenario.write_text(tomli_w.dumps(d))
    cmd = [sys.executable, "-m", "slidingmode.cli", "tune", str(scenario), "--controller", "mine", "--batch", "1",
           "--workers", "1", "-q", "--out", str(tmp_path / "t"), "--trials"]
    first = subprocess.run([*cmd, "1"], capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    law.write_text("DAMPING = 3.0\n" + _LAW)  # the same law, its damping edited
    again = subprocess.run([*cmd, "2"], capture_output=True, text=True, timeout=600)
    assert again.returncode == 2 and "was run with" in again.stderr and "scenario_and_space" in again.stderr, again.stderr
    law.write_text("DAMPING = 2.0\n" + _LAW)  # as it was: the study continues
    resumed = subprocess.run([*cmd, "2"], capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
