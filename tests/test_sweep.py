"""Monte Carlo sweeps: determinism across worker counts, prefixes, errors, and kill-and-resume."""

import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from slidingmode.scenario import ScenarioError, load_scenario, scenario_from_dict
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
    # sample i depends only on (seed, i): 2 samples are the first 2 of 4, whatever the chunking
    c = run_sweep(sc, 2, 7, tmp_path / "c", workers=1, chunk=1, figures=False)
    pd.testing.assert_frame_equal(pd.read_parquet(c["runs"]), runs[runs["sample"] < 2].reset_index(drop=True))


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
