"""Monte Carlo sweeps: determinism across worker counts, prefixes, errors, and kill-and-resume."""

import os
import signal
import subprocess
import sys
import time
import tomllib

import numpy as np
import pandas as pd
import pytest

from slidingmode._validate import ParameterError
from slidingmode.scenario import ScenarioError, load_scenario, scenario_from_dict
from slidingmode.studies.cluster import TaskPool
from slidingmode.studies.sweep import run_sweep
from tests.conftest import short_sun2022_dict


def _short_dict():
    d = short_sun2022_dict(2.0, ("rnftsmc", "nftsmc"))
    d["sweep"]["load_time"] = {"uniform": [0.5, 1.5]}
    return d


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    d = _short_dict()
    path = tmp_path_factory.mktemp("sweep") / "short.toml"
    import tomli_w

    path.write_text(tomli_w.dumps(d))
    return path


def test_sweep_is_deterministic_across_workers_and_a_prefix_of_longer_runs(short, tmp_path):
    sc = load_scenario(short)
    a = run_sweep(sc, 4, 7, tmp_path / "a", workers=1, chunk=2, figures=False)
    b = run_sweep(sc, 4, 7, tmp_path / "b", workers=2, chunk=2, figures=False)
    assert a["runs"].read_bytes() == b["runs"].read_bytes()
    assert a["summary"].read_bytes() == b["summary"].read_bytes()
    runs = pd.read_parquet(a["runs"])
    assert len(runs) == 4 * 2 and set(runs.controller) == {"rnftsmc", "nftsmc"}
    assert {"iae_1", "itae_2", "chattering_index_1", "sampled_plant_scale", "sampled_q0_2", "seed"} <= set(runs)
    assert runs.groupby("sample")["sampled_plant_scale"].nunique().eq(1).all()  # one draw per sample
    assert runs["sampled_plant_scale"].nunique() == 4  # and different samples differ
    assert runs["sampled_load_time"].between(0.5, 1.5).all()
    assert not runs["diverged"].any() and runs["diverged_index"].isna().all() and (runs["diverged_signal"] == "").all()
    summ = pd.read_csv(a["summary"])
    count = summ[summ.metric == "diverged_runs"].set_index("controller")
    assert count["mean"].to_dict() == {"rnftsmc": 0, "nftsmc": 0} and count["n"].to_dict() == {"rnftsmc": 4, "nftsmc": 4}
    # sample i depends only on (seed, i): 2 samples are the first 2 of 4, whatever the chunking
    c = run_sweep(sc, 2, 7, tmp_path / "c", workers=1, chunk=1, figures=False)
    pd.testing.assert_frame_equal(pd.read_parquet(c["runs"]), runs[runs["sample"] < 2].reset_index(drop=True))


def test_sweep_on_a_real_dask_cluster_equals_the_serial_run(short, tmp_path, dask_scheduler):
    """A ``dask scheduler`` and two ``dask worker`` processes on loopback (fixture), reached by
    address as a remote cluster would be: the files equal those of the in-process run."""
    from distributed import Client

    sc = load_scenario(short)

    def executed():
        with Client(dask_scheduler) as client:
            return client.run(lambda dask_worker: dask_worker.state.executed_count)

    a = run_sweep(sc, 4, 3, tmp_path / "serial", workers=1, chunk=2, figures=False)
    before = executed()
    b = run_sweep(sc, 4, 3, tmp_path / "remote", chunk=2, figures=False, scheduler=dask_scheduler)
    after = executed()
    for key in ("runs", "summary", "envelopes"):
        assert a[key].read_bytes() == b[key].read_bytes(), key
    assert sum(after[w] - before[w] for w in after) == 4  # the 4 samples ran on the remote workers
    assert len(after) == 2


def test_pool_arguments_are_checked_and_an_unreachable_scheduler_is_a_clear_error():
    with pytest.raises(ParameterError, match="workers must be an integer >= 1, got 0"):
        TaskPool(workers=0)
    with pytest.raises(ParameterError, match="cannot reach a Dask scheduler at 'tcp://127.0.0.1:9'"):
        with TaskPool(scheduler="tcp://127.0.0.1:9", timeout=1):
            pass
    # not an address at all: refused on construction, before any compile or connection (it was
    # distributed's "ValueError: missing port number" as an internal error, after the compile)
    for bad in ("notaurl", "foo://x:1", "tcp://host", "tcp://host:0", "tcp://host:70000", ""):
        with pytest.raises(ParameterError, match=r"scheduler must be a Dask scheduler's address"):
            TaskPool(scheduler=bad)
    for good in ("tcp://127.0.0.1:8786", "10.0.0.5:8786", "tls://node-1.lab:8786", "tcp://[::1]:8786"):
        assert TaskPool(scheduler=good).scheduler == good


def test_single_plant_parameters_are_drawn_applied_and_round_trip(tmp_path):
    from slidingmode.scenario import dump_toml
    from slidingmode.studies.sweep import draw_sample, perturbed_jobs

    d = _short_dict()
    d["sweep"] = {"plant": {"m2": {"normal": [2.0, 0.1]}, "J1": {"uniform": [4.0, 6.0]}}}
    sc = scenario_from_dict(d)
    assert set(sc.sweep) == {"plant.m2", "plant.J1"}
    v = draw_sample(sc, 5, 0)
    rng = np.random.default_rng(np.random.SeedSequence(5, spawn_key=(0,)))  # by name: J1, then m2
    assert v["plant.J1"] == rng.uniform(4.0, 6.0) and v["plant.m2"] == rng.normal(2.0, 0.1)
    model = perturbed_jobs(sc, v)[0].plant.model
    assert (model.m2, model.J1, model.m1) == (v["plant.m2"], v["plant.J1"], sc.plant.model.m1)
    again = scenario_from_dict(tomllib.loads(dump_toml(sc)))
    assert again.sweep == sc.sweep
    d["sweep"] = {"plant": {"m3": {"uniform": [1, 2]}}}
    with pytest.raises(ScenarioError,
                       match=r"sweep.plant: unknown parameter 'm3' \(did you mean 'm2'\?\); this plant's: m1, m2"):
        scenario_from_dict(d)


def test_sweep_table_is_validated():
    d = _short_dict()
    d["sweep"]["plant_scael"] = {"uniform": [1, 2]}
    with pytest.raises(ScenarioError, match="sweep: unknown key 'plant_scael'"):
        scenario_from_dict(d)
    d = _short_dict()
    d["sweep"]["q0"] = {"normal": [0.0, -1.0]}
    with pytest.raises(ScenarioError, match=r"sweep.q0: normal = \[mean, sd\] needs sd >= 0, got sd = -1.0"):
        scenario_from_dict(d)


def _sweep_cmd(short, out, workers="1"):
    return [sys.executable, "-m", "slidingmode.cli", "sweep", str(short), "--samples", "12", "--seed", "11",
            "--chunk", "2", "--workers", workers, "--out", str(out), "--no-figures"]


def test_killed_sweep_resumes_to_the_same_files(short, tmp_path):
    full = tmp_path / "full"
    assert subprocess.run(_sweep_cmd(short, full), capture_output=True, timeout=600).returncode == 0
    killed = tmp_path / "killed"
    p = subprocess.Popen(_sweep_cmd(short, killed), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and not list((killed / "chunks").glob("*.parquet")):
        time.sleep(0.005)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    done = list((killed / "chunks").glob("*.parquet"))
    assert 1 <= len(done) < 6, "the kill should land after the first chunk and before the last"
    assert not (killed / "runs.parquet").exists()
    res = subprocess.run(_sweep_cmd(short, killed), capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    for name in ("runs.parquet", "summary.csv", "envelopes.npz"):
        assert (killed / name).read_bytes() == (full / name).read_bytes(), name


def test_a_drawn_load_time_is_recorded_as_it_is_applied():
    """A normal whose mean is inside the run but whose tails are not: a draw before 0 or after the
    horizon is applied at 0 or at the horizon, on the step grid, and recorded so (runs.parquet
    said -0.196 s for a load step at 0 s)."""
    from slidingmode.studies.sweep import draw_sample, perturbed_jobs

    d = _short_dict()
    d["sweep"] = {"load_time": {"normal": [1.0, 1.5]}}
    sc = scenario_from_dict(d)
    seen = []
    for i in range(40):
        t = draw_sample(sc, 3, i)["load_time"]
        assert 0.0 <= t <= sc.horizon and abs(t / sc.options.dt - round(t / sc.options.dt)) < 1e-9
        assert {job.plant.events[0].time for job in perturbed_jobs(sc, draw_sample(sc, 3, i))} == {t}
        seen.append(t)
    assert 0.0 in seen and sc.horizon in seen  # the tails were drawn, and clipped


def test_a_drawn_load_value_the_plant_refuses_names_the_draw():
    from slidingmode.studies.sweep import draw_sample, perturbed_jobs

    d = _short_dict()
    d["sweep"] = {"load_value": {"uniform": [-1.0, 1.0]}}  # the m2 of the load step: <= 0 in half the draws
    sc = scenario_from_dict(d)
    with pytest.raises(ParameterError, match=r"^sweep drew \{'load_value': -?[0-9.e-]+\}: plant.events\[0\].set.m2 "
                                             r"must be > 0, got -"):
        for i in range(20):
            perturbed_jobs(sc, draw_sample(sc, 0, i))


def test_a_load_time_distribution_past_the_horizon_is_refused(tmp_path):
    """A fixed event after the horizon is refused; so is a sweep drawing load steps there (each
    such draw was a sample without its load step, accepted silently). A scenario that keeps such
    a table still loads and runs: only a study that draws from it is refused, before any work."""
    d = short_sun2022_dict(2.0, ("rnftsmc",))
    d["sweep"]["load_time"] = {"uniform": [0.0, 10.0]}
    sc = scenario_from_dict(d)
    with pytest.raises(ParameterError, match=r"sweep.load_time must lie within the horizon \[0, 2\] s, got uniform"):
        run_sweep(sc, 2, 0, tmp_path / "out", workers=1, progress=False)
    assert not (tmp_path / "out").exists()
    from slidingmode.studies.tune import run_tune

    with pytest.raises(ParameterError, match=r"sweep.load_time must lie within the horizon"):  # tuning over samples
        run_tune(sc, "rnftsmc", 1, tmp_path / "out", samples=2, workers=1, progress=False)
    assert not (tmp_path / "out").exists()
    d["sweep"]["load_time"] = {"normal": [5.0, 0.1]}
    with pytest.raises(ParameterError, match="got normal mean 5"):
        run_sweep(scenario_from_dict(d), 2, 0, tmp_path / "out", workers=1, progress=False)
    d["sweep"]["load_time"] = {"unifrom": [0.5, 1.5]}
    with pytest.raises(ScenarioError, match=r"\(did you mean 'uniform'\?\)"):
        scenario_from_dict(d)


def test_a_sweep_that_cannot_reach_its_scheduler_leaves_no_folder(short, tmp_path):
    sc = load_scenario(short)
    with pytest.raises(ParameterError, match="cannot reach a Dask scheduler at 'tcp://127.0.0.1:9'"):
        run_sweep(sc, 2, 0, tmp_path / "s", pool=TaskPool(scheduler="tcp://127.0.0.1:9", timeout=1), progress=False)
    assert not (tmp_path / "s").exists()  # was: an empty s/chunks/
