"""Gain tuning with Optuna: ``slidingmode tune SCENARIO --controller ID --trials N --out DIR``.

The objective (weights in the scenario's ``[tuning]`` table, defaults below) is

    J = w_itae * sum_i ITAE_i + w_chattering * sum_i chattering_i + w_torque * max_i |tau_i|

on the scenario's run, or its mean over a few Monte Carlo samples of the scenario's ``[sweep]``
(``--samples``; the same samples for every trial); a diverged run scores ``penalty``. The
search space comes from the law's own declarations (each parameter's ``tune`` range, see
:func:`search_space`): one value shared by all joints for each gain (a per-joint space would
multiply the dimension by n for the same trial budget), inside the law's constraints (a parameter
declared ``above`` another, such as ``alpha > beta``, is drawn as the offset above it). A law that
declares no tuning range is an error, never silently left out.

The study lives in an Optuna storage (default: SQLite in ``DIR``; any URL Optuna accepts, e.g.
``postgresql://user@host/db``, which lets tuning runs on several machines keep one study).
Trials are asked in batches, evaluated in parallel on a local Dask cluster, an existing one
(``--scheduler``) or in process (``--workers 1``), and told; each trial's sampler is seeded by
``(seed, trial index)``, so the trials depend only on the seed and the batch size, whatever the
workers. Running the same command again continues the study up to ``--trials`` trials; a run
killed at any moment (trials asked but not told included) resumes to the same trials and files.
The best gains are written as ``DIR/best.toml``, a ``[[controllers]]`` fragment that
``slidingmode run`` and ``sweep`` accept with ``--add-controllers``; ``DIR/trials.csv`` lists every
trial. When every run of every trial diverged there are no best gains (only the penalty was
scored): no ``best.toml``, and ``slidingmode tune`` says so and exits 1.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import math
import os
import socket
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from slidingmode import metrics as mt
from slidingmode._validate import ParameterError, integer
from slidingmode.errors import OutputError, StorageError
from slidingmode.io import check_out, write_text
from slidingmode.sampling import check_load_time
from slidingmode.simulation import SimulationDivergedError, compile_missing
from slidingmode.studies.cluster import TaskPool
from slidingmode.studies.progress import progress_bar
from slidingmode.studies.storage import (
    RETRY_FOR,
    Retrying,
    deferred_interrupts,
    engine_kwargs,
    is_database_error,
    open_storage,
)

DEFAULT_WEIGHTS = {"itae": 1.0, "chattering": 1e-4, "torque": 1e-4, "penalty": 1e6}


def tuning_weights(sc) -> dict[str, float]:
    """The objective's weights (and ``samples``): the defaults updated by the scenario's ``[tuning]``."""
    w = dict(DEFAULT_WEIGHTS)
    w.update(getattr(sc, "tuning", {}) or {})
    return w


def _optuna():
    try:
        import optuna
    except ImportError:  # pragma: no cover - depends on the environment
        raise ParameterError("tuning needs Optuna: pip install 'slidingmode[studies]'") from None
    return optuna


def search_space(law) -> dict:
    """The law's Optuna search space, from its parameters' declarations (and its parts'): dotted
    name -> (declaration, range). A law that declares no tuning range cannot be tuned."""
    space = law.tuning_space()
    if not space:
        raise ParameterError(f"the law {type(law).__name__} declares no tuning range (Param(..., tune=(lo, hi))): "
                             "it cannot be tuned", "tune", "a tuning range", type(law).__name__)
    return space


def _put(table: dict, name: str, value) -> None:
    *outer, last = name.split(".")
    for k in outer:
        table = table[k]
    table[last] = value


def _get(table: dict, name: str):
    for k in name.split("."):
        table = table[k]
    return table


def suggest_table(trial, spec, n: int) -> dict:
    """The controller's TOML table with the trial's gains in place of the scenario's: one value per
    declared tunable parameter, shared by every joint; a parameter declared ``above`` another is
    drawn as the offset above it, named ``alpha_minus_beta`` (``alpha > beta``)."""
    law = spec.controller
    t = law.table()
    space = search_space(law)
    order = sorted(space, key=lambda k: space[k][1].above is not None)  # offsets after what they sit on
    for name in order:
        p, tune = space[name]
        # an offset is named for what it is (alpha_minus_beta), so the study's table reads right
        key = f"{name}_minus_{tune.above}" if tune.above else name
        v = trial.suggest_float(key, tune.lo, tune.hi, log=tune.log)
        if tune.above:
            prefix = name.rsplit(".", 1)[0] + "." if "." in name else ""
            base = _get(t, prefix + tune.above)
            v = (base[0] if isinstance(base, list) else base) + v
        _put(t, name, v if p.shape == "scalar" else [v] * p.size(n))
    return t


def tuned_spec(spec, params: dict, n: int, suffix: str = "_tuned"):
    """``spec`` with the gains of an Optuna parameter set (e.g. a study's best)."""
    table = suggest_table(_optuna().trial.FixedTrial(params), spec, n)
    return replace(spec, id=spec.id + suffix, label=f"{spec.label}, tuned", paper_iae=None, paper_itae=None,
                   controller=type(spec.controller).from_table(table, f"controllers.{spec.id}", n))


def objective_value(r, w: dict) -> float:
    return float(w["itae"] * mt.itae(r).sum() + w["chattering"] * mt.chattering_index(r).sum()
                 + w["torque"] * mt.max_abs_torque(r).max())


def objective_jobs(sc, cid: str, table: dict, samples: int, seed: int) -> list:
    """The runs that score one gain table: the scenario's own run (``samples=0``), or Monte Carlo
    samples ``0 .. samples-1`` of its ``[sweep]`` distributions drawn with ``seed`` (the same
    samples for every trial: common random numbers)."""
    from slidingmode.studies.sweep import draw_sample, perturbed_jobs

    spec = sc.controller(cid)
    ctrl = type(spec.controller).from_table(table, f"controllers.{cid}", sc.nominal.n_joints)
    one = replace(sc, controllers=(replace(spec, controller=ctrl),))
    if samples == 0:
        return perturbed_jobs(one, {})
    if not sc.sweep:
        raise ParameterError(f"tuning over samples needs a [sweep] table in scenario {sc.name!r}")
    return [perturbed_jobs(one, draw_sample(sc, seed, i))[0] for i in range(samples)]


def evaluate(jobs: list, w: dict) -> dict:
    """Mean objective over ``jobs`` (a diverged run scores ``w['penalty']``); a Dask task. Also
    how many runs diverged and, of the first that did, the signal and the time."""
    values, diverged, first = [], 0, None
    for job in jobs:
        try:
            values.append(objective_value(job.run(), w))
        except SimulationDivergedError as exc:
            values.append(w["penalty"])
            diverged += 1
            first = first or exc
    value = float(np.mean(values))
    out = {"value": value if math.isfinite(value) else w["penalty"], "diverged": diverged}
    if first is not None:
        out["diverged_signal"] = first.signal
        out["diverged_index"] = first.index
        out["diverged_t"] = None if first.t is None else float(first.t)
    return out


def _slot_seed(seed: int, index: int) -> int:
    return int(np.random.SeedSequence(seed, spawn_key=(index,)).generate_state(1)[0])


HEARTBEAT = 2  # s between heartbeats of the trials a process is evaluating
GRACE = 10  # s without a heartbeat after which another process takes the trial over


def propose(optuna, history: list, spec, n: int, seed: int, k: int) -> dict:
    """Trial ``k``'s gains: a TPE sampler seeded by ``(seed, k)`` on an in-memory copy of
    ``history`` (the completed trials of earlier batches, in index order) and nothing else, so
    they do not depend on which process asks, when, or what else the shared study holds."""
    scratch = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=_slot_seed(seed, k)))
    scratch.add_trials(history)
    trial = scratch.ask()
    suggest_table(trial, spec, n)
    return dict(trial.params)


def _heartbeats(storage, alive: dict, stop) -> None:
    while not stop.wait(HEARTBEAT):
        for trial_id in list(alive):
            try:
                storage.record_heartbeat(trial_id)
            except Exception:  # a passing database error: the next beat retries (GRACE allows several misses)
                pass


def _release(optuna, url: str, db, trial_ids: list[int], exc: BaseException) -> None:
    """Mark the trials ``trial_ids`` failed after ``exc`` stopped their evaluation, within about
    a second, or leave them (heartbeats then expire them after :data:`GRACE`).

    An interrupt inside a database operation can leave that operation's connection open in the
    frames of ``exc``'s traceback, with its transaction and (SQLite) its lock: the frames' locals
    are cleared and this thread's session discarded first, and the trials are failed through a
    fresh connection that waits at most a second for a lock."""
    import gc
    import traceback

    traceback.clear_frames(exc.__traceback__)
    with contextlib.suppress(Exception):
        db.scoped_session.remove()
    quick = engine_kwargs(url)  # with shorter waits: for a lock (SQLite), to connect (libpq)
    if "timeout" in quick.get("connect_args", {}):
        quick["connect_args"]["timeout"] = 1
    if "connect_timeout" in quick.get("connect_args", {}):
        quick["connect_args"]["connect_timeout"] = 2
    try:
        fresh = optuna.storages.RDBStorage(url, engine_kwargs=quick, skip_compatibility_check=True,
                                           skip_table_creation=True)
    except Exception:
        return
    try:
        for trial_id in trial_ids:
            for attempt in range(2):
                try:
                    fresh.set_trial_state_values(trial_id, state=optuna.trial.TrialState.FAIL)
                except Exception as e:  # (a trial told meanwhile is finished: left as it is)
                    if attempt == 0 and "locked" in str(e.__cause__ or e):
                        gc.collect()  # the interrupted connection, holding the lock, may sit in a reference cycle
                        continue
                break
    finally:
        fresh.engine.dispose()


def _quiet_optuna(fn):
    """Silence Optuna's notes on what we use on purpose: heartbeats without ``Study.optimize``,
    and the experimental status of heartbeats and ``PartialFixedSampler``; and its storage's
    multi-line warnings of a database error it falls back from (the SQL and its parameters):
    :class:`~slidingmode.studies.storage.Retrying` says so in one line."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        rdb = logging.getLogger("optuna.storages._rdb.storage")
        level = rdb.level
        rdb.setLevel(logging.ERROR)
        try:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=r".*(is experimental|an experimental feature)")
                warnings.filterwarnings("ignore", message="Heartbeat of storage is supposed to be used with "
                                                          "Study.optimize")
                return fn(*args, **kwargs)
        finally:
            rdb.setLevel(level)
    return wrapper


@_quiet_optuna
def run_tune(sc, cid: str, trials: int, out: str | Path, storage: str | None = None, seed: int = 0,
             workers: int | None = 1, scheduler: str | None = None, batch: int = 4, samples: int | None = None,
             progress: bool | None = None, pool: TaskPool | None = None,
             storage_retry: float = RETRY_FOR) -> dict:
    """Run or continue the study of controller ``cid`` until trials ``0 .. trials-1`` are complete.

    Trials go in batches of ``batch``. Trial ``k``'s gains come from :func:`propose` (a TPE
    sampler seeded by ``(seed, k)`` that sees the completed trials of the earlier batches only);
    the free trials of a batch are claimed in the study, evaluated in parallel on a
    :class:`~slidingmode.studies.cluster.TaskPool` (``workers``, ``scheduler``) and told; the next
    batch starts when all of them are complete. So the trials depend on ``seed`` and ``batch``
    only: not on the workers, nor on how many processes share the study (several ``tune``
    commands on several machines with one ``storage`` split each batch between them), nor on a
    kill: a trial whose process stopped sending heartbeats for :data:`GRACE` seconds is marked
    failed and asked again, with the same gains. ``samples`` (default: the scenario's
    ``[tuning] samples``, else 0) scores each trial over that many Monte Carlo samples.

    The storage's URL is shown with its password masked everywhere (messages, logs, the
    returned ``storage``). A storage that cannot be reached raises one
    :class:`~slidingmode.errors.StorageError` line; an operation that fails on a passing outage
    (a restarting server) is retried for up to ``storage_retry`` seconds
    (:class:`~slidingmode.studies.storage.Retrying`), then raises that line. On an exception or
    an interrupt, the trials this process was evaluating are marked failed, so a rerun asks them
    again at once (rather than after :data:`GRACE`), with the same gains.
    """
    import threading

    optuna = _optuna()
    trials = integer("trials", trials, 1)
    batch = integer("batch", batch, 1)
    seed = integer("seed", seed)
    spec = sc.controller(cid)
    n = sc.nominal.n_joints
    w = tuning_weights(sc)
    samples = integer("samples", int(w.get("samples", 0)) if samples is None else samples)
    setup_jobs = objective_jobs(sc, cid, spec.controller.table(), samples, seed)  # checks the setup before any work
    if samples:  # the samples' load steps inside the run (once here, not with every trial's jobs)
        check_load_time(sc.sweep, sc.horizon)
    out = check_out(out, "tune")  # not a run's or a sweep's folder (a study's own resumes)
    pool = pool or TaskPool(workers, scheduler)  # a pool passed in (a study's) overrides workers/scheduler
    if storage is None:  # the default SQLite file lives in out; with a URL, out is made when its files are written
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"creating {out} failed: {exc.strerror or exc}", str(out)) from None
    storage = storage or f"sqlite:///{(out / 'study.db').resolve()}"
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    name = f"{sc.name}-{cid}"
    db_call = Retrying(storage, storage_retry)
    shown = db_call.masked
    for attempt in range(4):  # processes starting together on a fresh database race to create its tables
        try:
            db = open_storage(optuna, storage, heartbeat_interval=HEARTBEAT, grace_period=GRACE)
            with deferred_interrupts():
                study = optuna.create_study(study_name=name, storage=db, load_if_exists=True, direction="minimize")
            break
        except StorageError:
            raise
        except Exception as exc:
            racing = "IntegrityError" in type(exc).__name__ or "already exists" in str(exc)
            if not is_database_error(exc) and not racing:
                raise
            if attempt == 3 or not racing:
                raise db_call.error("load the study", exc) from None
            time.sleep(0.5 * (attempt + 1))
    from slidingmode.scenario import dump_toml
    from slidingmode.studies.sweep import code_key, perturbed_jobs

    space = {k: (p.name, t) for k, (p, t) in search_space(spec.controller).items()}
    # what a trial's score depends on besides the gains: the scenario, the space, the compiled
    # loop and the scoring code (an edited law is another study)
    key = code_key(perturbed_jobs(replace(sc, controllers=(spec,)), {}), sys.modules[__name__])
    setup = hashlib.sha256(repr((dump_toml(sc), cid, space, *key)).encode()).hexdigest()[:16]
    protocol = {"seed": seed, "batch": batch, "samples": samples, "weights": {k: w[k] for k in sorted(w)},
                "scenario_and_space": setup}
    stored = db_call("read the study's attributes", lambda: study.user_attrs).get("protocol")
    if stored is None:
        db_call("set the study's protocol", study.set_user_attr, "protocol", protocol)
    elif stored != protocol:  # trials of another seed, batch or objective would be mixed in
        raise ParameterError(f"study {name!r} in {shown} was run with {stored}; this run has {protocol}. "
                             "Use the same settings to continue it, or another storage")
    Complete, Running = optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.RUNNING

    def by_index() -> dict:  # index -> its trial: a complete one if any, else a running one
        out = {}
        for t in db_call("get the trials", study.get_trials, deepcopy=False, states=(Running, Complete)):
            k = t.user_attrs.get("index")
            if k is not None and (k not in out or t.state == Complete):
                out[k] = t
        return out

    nbatches = math.ceil(trials / batch)
    known = by_index()
    alive: dict = {}  # trial id -> trial, of those this process is evaluating (kept alive by heartbeats)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    stop = threading.Event()
    beat = threading.Thread(target=_heartbeats, args=(db, alive, stop), daemon=True)
    beat.start()
    compile_missing(setup_jobs[:1], 1, loops="own")  # gains are run-time parameters: every trial runs this loop
    try:
        with pool, progress_bar(trials, f"tune {cid}", progress) as advance:
            advance(sum(i in known and known[i].state == Complete for i in range(trials)))
            for b in range(nbatches):
                slots = range(b * batch, min((b + 1) * batch, trials))
                history = None
                while True:
                    db_call("fail stale trials", optuna.storages.fail_stale_trials, study)
                    known = by_index()
                    free = [k for k in slots if k not in known]
                    if not free:
                        if all(known[k].state == Complete for k in slots):
                            break
                        time.sleep(0.2)  # another process is evaluating the rest of this batch
                        continue
                    free = free[:pool.capacity]  # claim what we run at once; others may take the rest
                    if history is None:  # fixed from here on: batches before b are complete
                        history = [known[i] for i in range(b * batch)]
                    todo = []
                    for k in free:
                        params = propose(optuna, history, spec, n, seed, k)
                        study.sampler = optuna.samplers.PartialFixedSampler(params, optuna.samplers.RandomSampler())
                        trial = db_call("ask a trial", study.ask)
                        alive[trial._trial_id] = trial
                        # before the claim: a claimed trial has a heartbeat
                        db_call("record a heartbeat", db.record_heartbeat, trial._trial_id)
                        db_call("claim a trial", trial.set_user_attr, "worker", worker)  # who evaluates it
                        db_call("claim a trial", trial.set_user_attr, "index", k)  # the claim
                        rivals = [t.number for t in db_call("get the trials", study.get_trials, deepcopy=False,
                                                            states=(Running, Complete))
                                  if t.user_attrs.get("index") == k and t.number != trial.number]
                        if rivals and min(rivals) < trial.number:  # another process claimed k first: leave it
                            db_call("tell a trial", study.tell, trial, state=optuna.trial.TrialState.FAIL,
                                    skip_if_finished=True)
                            del alive[trial._trial_id]
                            continue
                        todo.append((trial, db_call("suggest the gains", suggest_table, trial, spec, n)))
                    if not todo:
                        continue
                    jobs = [objective_jobs(sc, cid, table, samples, seed) for _, table in todo]
                    for k, res in pool.run(evaluate, [(j, w) for j in jobs]):
                        trial = todo[k][0]
                        try:  # another process may have failed it as stale meanwhile: then its result is dropped
                            db_call("record a trial", trial.set_user_attr, "diverged_runs", res["diverged"])
                            if res["diverged"]:
                                db_call("record a trial", trial.set_user_attr, "diverged_signal",
                                        res["diverged_signal"])
                                db_call("record a trial", trial.set_user_attr, "diverged_t", res["diverged_t"])
                                db_call("record a trial", trial.set_user_attr, "diverged_index",
                                        res["diverged_index"])
                            db_call("tell a trial", study.tell, trial, res["value"], skip_if_finished=True)
                        except optuna.exceptions.UpdateFinishedTrialError:
                            pass
                        alive.pop(trial._trial_id, None)
                        advance(1)
    except BaseException as exc:
        # interrupted or failed: release the trials under way, so that a rerun (here or elsewhere)
        # asks them again now rather than after GRACE s without a heartbeat; not if the database failed
        stop.set()
        if alive and not isinstance(exc, StorageError):
            _release(optuna, storage, db, list(alive), exc)
        raise
    finally:
        stop.set()
    done = sorted((i, t) for i, t in by_index().items() if i < trials)
    best_index, best = min(done, key=lambda it: (it[1].value, it[0]))
    table = suggest_table(optuna.trial.FixedTrial(best.params), spec, n)
    over = f"{samples} Monte Carlo samples" if samples else "the scenario's run"
    from slidingmode.params import kind_name

    fragment = {"controllers": [{"id": f"{cid}_tuned", "label": f"{spec.label}, tuned",
                                 "law": kind_name(type(spec.controller)),
                                 **table, "observer": spec.observer.to_dict(),
                                 "source": f"slidingmode tune, trial {best_index} of {trials} (seed {seed}, batch "
                                           f"{batch}), objective {best.value:.6g} over {over}"}]}
    import pandas as pd
    import tomli_w

    paths = {"best": out / "best.toml", "trials": out / "trials.csv"}
    # every run of every trial diverged: the best "gains" only scored the penalty, no result to
    # load back; best.toml is not written (nor an older one left to pass for this study's)
    runs = max(samples, 1)
    all_diverged = all(t.user_attrs.get("diverged_runs", 0) >= runs for _, t in done)
    if all_diverged:
        paths.pop("best").unlink(missing_ok=True)
    else:
        write_text(paths["best"], tomli_w.dumps(fragment))
    rows = [{"trial": i, "value": t.value, "diverged_runs": t.user_attrs.get("diverged_runs", 0),
             "diverged_signal": t.user_attrs.get("diverged_signal", ""),
             "diverged_t": t.user_attrs.get("diverged_t", math.nan),
             "diverged_index": t.user_attrs.get("diverged_index"),
             **{f"params_{k}": v for k, v in sorted(t.params.items())}} for i, t in done]
    table = pd.DataFrame(rows)
    table["diverged_index"] = pd.array(table["diverged_index"], dtype="Int64")  # a joint: 2, not 2.0, and empty if none
    write_text(paths["trials"], table.to_csv(index=False))
    return {"best_value": best.value, "best_params": best.params, "best_trial": best_index, "trials": len(done),
            "samples": samples, "storage": shown, "paths": paths, "storage_retries": db_call.retries,
            "best_diverged_runs": best.user_attrs.get("diverged_runs", 0),
            "finite": math.isfinite(best.value) and best.value < w["penalty"], "all_diverged": all_diverged,
            "first_diverged": None if not all_diverged else
            {"trial": done[0][0],
             **{k: done[0][1].user_attrs.get(k) for k in ("diverged_signal", "diverged_t", "diverged_index")}}}


def merge_controllers(sc, fragment_path: str | Path):
    """``sc`` with the ``[[controllers]]`` of a TOML fragment added; a controller of the fragment
    whose id the scenario has replaces it (so the ``best.toml`` of a tuning reruns the scenario
    with the tuned gains). The fragment holds nothing else, and its controllers are checked as a
    scenario's are (keys, gains, the control mode); errors name the fragment."""
    import tomllib

    from slidingmode.params import check_keys
    from slidingmode.scenario import ScenarioError, _parse_controller, check_control_mode, read_text

    where = f"--add-controllers {str(fragment_path)!r}"
    try:
        if not Path(fragment_path).exists():  # (read_text would offer the built-in scenarios)
            raise ScenarioError("no such file", "controllers", "a file", str(fragment_path))
        text, _, folder, _ = read_text(fragment_path)
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"not valid TOML: {exc}", "controllers", "valid TOML", None) from None
        check_keys(data, "the fragment", {"controllers"}, set(), ScenarioError)
        extra = data.get("controllers")
        if not isinstance(extra, list) or not extra:
            raise ScenarioError("needs a [[controllers]] array", "controllers", "an array", None)
        specs = []
        for i, t in enumerate(extra):
            specs.append(_parse_controller(t, i, sc.nominal.n_joints, folder or sc.folder, [s.id for s in specs]))
            check_control_mode(specs[-1], sc.options)
    except ScenarioError as exc:
        msg = str(exc).replace(f"scenario {str(fragment_path)!r} ", "the file ")
        raise ScenarioError(f"{where}: {msg}", exc.field, exc.constraint, exc.value) from None
    ids = {s.id for s in specs}
    return replace(sc, controllers=tuple(c for c in sc.controllers if c.id not in ids) + tuple(specs))
