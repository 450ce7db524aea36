"""Batches (simulate_many) and the bench command."""

import json
import subprocess
import sys

import numpy as np
import pytest

from slidingmode import metrics
from slidingmode.simulation import Job, simulate_many


def _jobs(sc, k=6, horizon=0.5):
    spec = sc.controller("rnftsmc")
    rng = np.random.default_rng(7)
    return [Job(sc.plant, sc.nominal, spec.controller, sc.reference, tuple(np.add(sc.q0, rng.normal(0, 0.05, 2))),
                sc.qd0, horizon, spec.observer, sc.options) for _ in range(k)]


def test_batch_is_bit_identical_for_any_worker_count(sun2022):
    jobs = _jobs(sun2022)
    one = simulate_many(jobs, workers=1, reduce=metrics.iae)
    two = simulate_many(jobs, workers=2, reduce=metrics.iae)
    assert np.array_equal(np.array(one), np.array(two))
    # and equal to the plain call, in job order
    assert np.array_equal(metrics.iae(jobs[3].run()), one[3])
    assert len({tuple(x) for x in one}) == len(jobs)  # the variants really differ


def test_batch_rejects_bad_input(sun2022):
    with pytest.raises(ValueError, match=r"jobs\[0\] must be a slidingmode.simulation.Job"):
        simulate_many([object()])
    with pytest.raises(ValueError, match="workers must be an integer >= 1, got 0"):
        simulate_many(_jobs(sun2022, 2), workers=0)


def test_bench_json_fields():
    res = subprocess.run([sys.executable, "-m", "slidingmode.cli", "bench", "sun2022", "--repeat", "2", "--json"],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    b = json.loads(res.stdout)
    assert b["steps"] == 200_000 and b["sim_seconds"] == 20.0 and b["controller"] == "rnftsmc"
    assert 0 < b["seconds_min"] <= b["seconds_median"]
    assert b["realtime_factor"] == pytest.approx(20.0 / b["seconds_min"])
