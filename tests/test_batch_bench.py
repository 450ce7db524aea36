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


@pytest.mark.parametrize("start", ["fork", "spawn"])
def test_batch_is_bit_identical_for_any_worker_count_and_start_method(sun2022, monkeypatch, start):
    """Spawned workers (macOS, Windows) import the package and load the loop from the disk cache;
    forked ones inherit it: the outcomes are the same bits."""
    monkeypatch.setenv("SLIDINGMODE_START_METHOD", start)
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
    with pytest.raises(ValueError, match=r"^reduce must be picklable to run in the worker processes .* got <function "
                                         r"test_batch_rejects_bad_input.<locals>.<lambda>"):
        simulate_many(_jobs(sun2022, 2), workers=2, reduce=lambda r: 1)  # refused before the pool starts


def test_bench_json_fields():
    res = subprocess.run([sys.executable, "-m", "slidingmode.cli", "bench", "sun2022", "--repeat", "2", "--json"],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    b = json.loads(res.stdout)
    assert b["steps"] == 200_000 and b["sim_seconds"] == 20.0 and b["controller"] == "rnftsmc"
    assert 0 < b["seconds_min"] <= b["seconds_median"]
    assert b["realtime_factor"] == pytest.approx(20.0 / b["seconds_min"])
    from slidingmode.bench import format_bench

    assert ", 2 runs after a warm-up" in format_bench(b) and ", 1 run after a warm-up" in format_bench(b | {"repeat": 1})


def test_shared_loop_gives_each_controller_its_own_loops_result(sun2022, sun2022_run):
    """run_scenario runs every controller in one loop that holds all their laws (sized for the
    largest controller state): each result must be bit-identical to the controller's own loop,
    over the load step, including an adaptive law's padded internal states."""
    from dataclasses import replace

    from slidingmode.simulation import Loop
    from slidingmode.simulation.batch import shared_loops

    jobs = [Job(sun2022.plant, sun2022.nominal, s.controller, sun2022.reference, sun2022.q0, sun2022.qd0,
                sun2022.horizon, s.observer, sun2022.options) for s in sun2022.controllers]
    loops = shared_loops(jobs)
    assert len({id(lp) for lp in loops}) == 1 and len(loops[0].laws) == 8  # 8 controllers, 8 distinct laws
    assert len(loops[0].observers) == 2  # none and the NDOB
    assert loops[0].sizes[:3] == (2, 6, 6)  # the NDOB's states, the adaptive gains, TSMC's diagnostics
    for spec, job in zip(sun2022.controllers, jobs, strict=True):
        own = job.run()
        shared = sun2022_run.results[spec.id]
        for name in ("q", "qd", "qdd", "tau", "s", "gamma_hat", "gamma", "z", "xc"):
            assert np.array_equal(getattr(own, name), getattr(shared, name), equal_nan=True), (spec.id, name)
    assert sun2022_run.results["boukattaya2018"].xc.shape[1] == 6 and sun2022_run.results["rnftsmc"].xc.shape[1] == 0
    # the law order is canonical: the same loop whatever the job order
    assert Loop.union([j.own_loop() for j in reversed(jobs)]) == Loop.union([j.own_loop() for j in jobs])
    # a loop must hold the run's components
    ctc = sun2022.controller("ctc_pd")
    only_rn = jobs[0].own_loop()
    with pytest.raises(ValueError, match="loop does not hold this run's components"):
        replace(jobs[0], controller=ctc.controller, observer=ctc.observer).run(only_rn)
    other_plant = replace(jobs[0], plant=replace(sun2022.plant, friction=None)).own_loop()
    assert other_plant.frame() == only_rn.frame()  # zero friction is the same kernel
    with pytest.raises(ValueError, match="differ in the control law and the observer"):
        Loop.union([only_rn, replace(only_rn, sampled=True)])
    with pytest.raises(ValueError, match="needs at least one Loop"):
        Loop.union([])
    with pytest.raises(ValueError, match="loop must be a slidingmode.simulation.Loop or None, got str"):
        jobs[0].run("x")
    with pytest.raises(ValueError, match=r"jobs\[1\] must be a slidingmode.simulation.Job, got int"):
        shared_loops([jobs[0], 3])
    from slidingmode.simulation import compile_missing

    with pytest.raises(ValueError, match="loops must be one of"):
        compile_missing(jobs[:1], 1, loops="all")


def test_compile_missing_compiles_a_loop_loaded_here_but_missing_on_disk(sun2022, tmp_path, monkeypatch):
    """A loop already loaded in this process but missing on disk is still compiled into the cache;
    a second call has nothing to do."""
    from slidingmode.simulation import compile_missing, missing_loops, shared_loops

    jobs = _jobs(sun2022, 1, horizon=0.01)
    jobs[0].run()  # loaded in this process, from the session's cache
    monkeypatch.setenv("SLIDINGMODE_CACHE_DIR", str(tmp_path))  # an empty cache: compile_missing must write it
    assert missing_loops(jobs) == shared_loops(jobs)
    assert compile_missing(jobs, 2) == 1
    assert missing_loops(jobs) == [] and missing_loops(jobs, "own") == []  # one law: shared is own
    assert compile_missing(jobs, 2) == 0


def test_a_diverging_job_is_returned_with_its_fields_and_the_others_finish(sun2022):
    """A divergence crosses the pool as itself, with when, what and where; with errors="raise" it
    is raised once every job has run."""
    from dataclasses import replace

    from slidingmode.errors import SimulationDivergedError
    from slidingmode.simulation import SimOptions

    jobs = _jobs(sun2022, 3, horizon=0.2)
    bad = replace(jobs[1], options=SimOptions(max_abs=1.2))  # q2 starts near 1.5 rad: beyond the bound at once
    outs = simulate_many([jobs[0], bad, jobs[2]], workers=2, reduce=metrics.iae, errors="return")
    assert isinstance(outs[1], SimulationDivergedError)
    assert outs[1].signal == "position" and outs[1].index == 2 and outs[1].t == 0.0 and outs[1].value == bad.q0[1]
    assert outs[1].bound == 1.2 and "position of joint 2 exceeded max_abs = 1.2" in str(outs[1])
    assert np.array_equal(outs[0], metrics.iae(jobs[0].run())) and np.array_equal(outs[2], metrics.iae(jobs[2].run()))
    with pytest.raises(SimulationDivergedError, match="position of joint 2"):
        simulate_many([jobs[0], bad], workers=2, reduce=metrics.iae)
