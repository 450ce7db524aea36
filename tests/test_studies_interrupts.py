"""Interrupts: Ctrl-C (SIGINT to the whole process group, as a terminal sends it) or SIGTERM
during a sweep or a tuning run on a local Dask cluster (or in process) ends it within seconds, quietly, with no
process and no temporary file left behind; run again, it finishes with the files of an
uninterrupted run."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

psutil = pytest.importorskip("psutil")
pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[1]

# what the CLI does with the interrupts (its owner's part): one line and 130, or 143
CHILD = textwrap.dedent("""
    import signal, sys
    signal.signal(signal.SIGTERM, lambda *a: sys.exit(143))
    try:
        {call}
    except KeyboardInterrupt:
        print("slidingmode: interrupted", file=sys.stderr, flush=True)
        sys.exit(130)
""")

# the signal comes while Python runs a gc callback in this process's main thread, as it did in CI
# with Dask's scheduler's callback: the KeyboardInterrupt raised there was printed as "Exception
# ignored in: <function GCDiagnosis._gc_callback ...>" and dropped, and the sweep ran to its end (exit
# 0). SIGUSR1 arms it: the next collection's callback raises the signal, whose handler runs in there.
IN_GC_CALLBACK = textwrap.dedent("""
    import gc, signal, sys, threading, time
    signal.signal(signal.SIGTERM, lambda *a: sys.exit(143))

    def fire(phase, info):
        if armed and not fired and threading.current_thread() is threading.main_thread():
            fired.append(1)
            signal.raise_signal(SIGNAL)
            time.sleep(0.05)  # the handler runs in here, in the gc callback

    def arm(*args):
        armed.append(1)
        gc.collect()  # the callbacks run now, in this thread

    armed, fired = [], []
    gc.callbacks.append(fire)
    signal.signal(signal.SIGUSR1, arm)
    try:
        {call}
    except KeyboardInterrupt:
        print("slidingmode: interrupted", file=sys.stderr, flush=True)
        sys.exit(130)
""")

SWEEP = ("from slidingmode.scenario import load_scenario; from slidingmode.studies.sweep import run_sweep; "
         "run_sweep(load_scenario({path!r}), 12, 11, {out!r}, workers={workers}, chunk=2, figures=False, progress=False)")
TUNE = ("from slidingmode.scenario import load_scenario; from slidingmode.studies.tune import run_tune; "
        "run_tune(load_scenario({path!r}), 'ctc_pd', 8, {out!r}, seed=4, batch=4, workers={workers}, progress=False)")


def _interrupt(call: str, started, sig: int, group: bool, workers: int, child: str = CHILD):
    """Run ``call`` in a child (``child``) in its own session; once ``started()``, send ``sig``
    (to the process group: a terminal's Ctrl-C; or to the child alone: ``kill``). Returns the
    exit code, the seconds it took to exit, its stderr and the descendants it had."""
    p = subprocess.Popen([sys.executable, "-c", child.format(call=call)], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.time() + 300
        while time.time() < deadline and not started() and p.poll() is None:
            time.sleep(0.01)
        assert p.poll() is None, f"the child ended before the interrupt: {p.communicate()}"
        kids = psutil.Process(p.pid).children(recursive=True)
        if workers > 1:
            assert len(kids) >= workers, "a local cluster's workers (and multiprocessing's resource tracker)"
        t0 = time.perf_counter()
        (os.killpg if group else os.kill)(p.pid, sig)
        _, err = p.communicate(timeout=60)
        took = time.perf_counter() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    deadline = time.time() + 2
    while time.time() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.05)
    return p.returncode, took, err, [k for k in kids if _alive(k)]


def _alive(proc) -> bool:
    try:
        return proc.is_running() and proc.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _check_interrupted(code, took, err, left, sig, out: Path, workers: int):
    assert code == (130 if sig == signal.SIGINT else 143), err
    assert took < 4.0, f"took {took:.2f} s to end"
    assert not left, f"left processes: {left}"
    # quiet: no traceback nor KeyboardInterrupt of the workers, only the CLI's line
    assert err.strip() == ("slidingmode: interrupted" if sig == signal.SIGINT else ""), err
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]
    print(f"{signal.Signals(sig).name}, workers={workers}: ended in {took:.2f} s")


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    import tomli_w

    from tests.test_sweep import _short_dict

    path = tmp_path_factory.mktemp("interrupts") / "short.toml"
    path.write_text(tomli_w.dumps(_short_dict()))
    return path


@pytest.fixture(scope="module")
def sweep_full(sweep_file, tmp_path_factory):
    """The uninterrupted sweep's files."""
    from slidingmode.scenario import load_scenario
    from slidingmode.studies.sweep import run_sweep

    return run_sweep(load_scenario(sweep_file), 12, 11, tmp_path_factory.mktemp("full"), workers=1, chunk=2,
                     figures=False, progress=False)


@pytest.fixture(scope="module")
def tune_file(tmp_path_factory):
    import tomli_w

    from tests.test_tune import _short_dict

    path = tmp_path_factory.mktemp("interrupts") / "tune.toml"
    path.write_text(tomli_w.dumps(_short_dict()))
    return path


@pytest.fixture(scope="module")
def tune_full(tune_file, tmp_path_factory):
    """The uninterrupted tuning run's files."""
    from slidingmode.scenario import load_scenario
    from slidingmode.studies.tune import run_tune

    return run_tune(load_scenario(tune_file), "ctc_pd", 8, tmp_path_factory.mktemp("full"), seed=4, batch=4, workers=1,
                    progress=False)


@pytest.mark.parametrize("sig,group,workers", [(signal.SIGINT, True, 2), (signal.SIGTERM, False, 2),
                                               (signal.SIGINT, True, 1)],
                         ids=["sigint", "sigterm", "sigint-in-process"])
def test_interrupted_sweep_ends_cleanly_and_resumes(sweep_file, sweep_full, tmp_path, sig, group, workers):
    from slidingmode.scenario import load_scenario
    from slidingmode.studies.sweep import run_sweep

    sc = load_scenario(sweep_file)
    full = sweep_full
    out = tmp_path / "interrupted"
    code, took, err, left = _interrupt(SWEEP.format(path=str(sweep_file), out=str(out), workers=workers),
                                       lambda: list((out / "chunks").glob("*.parquet")), sig, group, workers)
    _check_interrupted(code, took, err, left, sig, out, workers)
    assert 1 <= len(list((out / "chunks").glob("*.parquet"))) < 6 and not (out / "runs.parquet").exists()
    again = run_sweep(sc, 12, 11, out, workers=1, chunk=2, figures=False, progress=False)
    for key in ("runs", "summary", "envelopes"):
        assert again[key].read_bytes() == full[key].read_bytes(), key


@pytest.mark.parametrize("sig,group,workers", [(signal.SIGINT, True, 2), (signal.SIGTERM, False, 2),
                                               (signal.SIGINT, True, 1)],
                         ids=["sigint", "sigterm", "sigint-in-process"])
def test_interrupted_tuning_ends_cleanly_and_resumes(tune_file, tune_full, tmp_path, sig, group, workers):
    import optuna

    from slidingmode.scenario import load_scenario
    from slidingmode.studies.tune import run_tune
    from tests.test_tune import _told

    sc = load_scenario(tune_file)
    full = tune_full
    out = tmp_path / "interrupted"
    code, took, err, left = _interrupt(TUNE.format(path=str(tune_file), out=str(out), workers=workers),
                                       lambda: _told(out / "study.db") >= 1, sig, group, workers)
    _check_interrupted(code, took, err, left, sig, out, workers)
    assert 1 <= _told(out / "study.db") < 8 and not (out / "best.toml").exists()
    # the trials claimed and under way were released (failed), so the rerun asks them again at once (a trial
    # asked in the instant of the interrupt may stay RUNNING unclaimed, without an index: no one waits for it)
    study = optuna.load_study(study_name=f"{sc.name}-ctc_pd", storage=f"sqlite:///{out / 'study.db'}")
    assert not [t for t in study.trials if t.state == optuna.trial.TrialState.RUNNING and "index" in t.user_attrs]
    t0 = time.perf_counter()
    again = run_tune(sc, "ctc_pd", 8, out, seed=4, batch=4, workers=1, progress=False)
    assert time.perf_counter() - t0 < 60
    for key in ("trials", "best"):
        assert again["paths"][key].read_bytes() == full["paths"][key].read_bytes(), key


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_an_interrupt_that_lands_in_a_gc_callback_still_ends_the_sweep(sweep_file, tmp_path, sig):
    """Deterministically, the moment of the CI failure: the signal's handler runs inside a gc
    callback, where its exception is swallowed; the sweep must end all the same, as quietly.
    (A tuning run is not shown: the signals that come during its database calls are held
    there and acted on after each, in ordinary code.)"""
    out = tmp_path / "interrupted"
    call = SWEEP.format(path=str(sweep_file), out=str(out), workers=2)
    child = IN_GC_CALLBACK.replace("SIGNAL", str(int(sig)))
    code, took, err, left = _interrupt(call, lambda: list((out / "chunks").glob("*.parquet")), signal.SIGUSR1,
                                       False, 2, child=child)
    _check_interrupted(code, took, err, left, sig, out, 2)
    assert not (out / "runs.parquet").exists()
