"""Gain tuning with Optuna: ``slidingmode tune SCENARIO --controller ID --trials N --out DIR``.

The objective (weights in the scenario's ``[tuning]`` table, defaults below) is

    J = w_itae * sum_i ITAE_i + w_chattering * sum_i chattering_i + w_torque * max_i |tau_i|

on the scenario's run (a diverged run scores ``penalty``). The search space per law is in
:data:`SPACES`: one value shared by all joints for each gain (a per-joint space would multiply
the dimension by n for the same trial budget), inside the law's validated ranges (e.g.
``1 < beta < 2 < alpha``). The study lives in an Optuna storage (default: SQLite in ``DIR``;
any URL Optuna accepts, e.g. PostgreSQL); running the same command again continues it up to
``--trials`` completed trials. TPE is seeded, so a serial study is reproducible. The best gains
are written as ``DIR/best.toml``, a ``[[controllers]]`` fragment that ``slidingmode run`` and
``sweep`` accept with ``--controllers``.
"""

from __future__ import annotations

import math
from pathlib import Path

from slidingmode import metrics as mt
from slidingmode._validate import ParameterError
from slidingmode.io import write_text
from slidingmode.simulation import SimulationDivergedError, simulate

# law -> gain -> (low, high, log); ranges inside each law's constraints
SPACES: dict[str, dict[str, tuple[float, float, bool]]] = {
    "nftsmc": {"K": (1.0, 500.0, True), "H": (0.1, 50.0, True), "K1": (0.1, 10.0, True), "K2": (0.1, 10.0, True),
               "beta": (1.05, 1.95, False), "alpha_minus_beta": (0.05, 1.5, False)},
    "tsmc": {"K": (1.0, 500.0, True), "H": (0.1, 50.0, True), "K3": (0.1, 10.0, True), "beta1": (0.55, 0.95, False)},
    "yang2011": {"K": (0.5, 200.0, True), "eta": (0.1, 20.0, True)},
    "boukattaya2018": {"K": (1.0, 200.0, True), "mu": (1.0, 200.0, True)},
    "ctc_pd": {"Kp": (1.0, 2000.0, True), "Kd": (1.0, 200.0, True)},
    "smc": {"Lambda": (0.5, 50.0, True), "K": (1.0, 500.0, True), "H": (0.1, 50.0, True)},
}
DEFAULT_WEIGHTS = {"itae": 1.0, "chattering": 1e-4, "torque": 1e-4, "penalty": 1e6}


def tuning_weights(sc) -> dict[str, float]:
    w = dict(DEFAULT_WEIGHTS)
    w.update(getattr(sc, "tuning", {}) or {})
    return w


def _optuna():
    try:
        import optuna
    except ImportError:  # pragma: no cover - depends on the environment
        raise ParameterError("tuning needs Optuna: pip install 'slidingmode[studies]'") from None
    return optuna


def suggest_table(trial, spec, n: int) -> dict:
    """The controller's TOML table with the trial's gains in place of the scenario's."""
    law = spec.controller.law
    if law not in SPACES:
        raise ParameterError(f"no search space for law {law!r}; tunable: {sorted(SPACES)}")
    t = spec.controller.table()
    for name, (lo, hi, log) in SPACES[law].items():
        v = trial.suggest_float(name, lo, hi, log=log)
        if name == "alpha_minus_beta":
            continue
        if name == "mu":
            t["mu"] = [v] * 3
        else:
            t[name] = [v] * n
    if "alpha_minus_beta" in SPACES[law]:
        t["alpha"] = [t["beta"][0] + trial.params["alpha_minus_beta"]] * n
    return t


def objective_value(r, w: dict) -> float:
    return float(w["itae"] * mt.itae(r).sum() + w["chattering"] * mt.chattering_index(r).sum()
                 + w["torque"] * mt.max_abs_torque(r).max())


def run_tune(sc, cid: str, trials: int, out: str | Path, storage: str | None = None, seed: int = 0) -> dict:
    """Run or continue the study of controller ``cid`` to ``trials`` completed trials."""
    optuna = _optuna()
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ParameterError(f"trials must be an integer >= 1, got {trials!r}")
    spec = sc.controller(cid)
    law_cls = type(spec.controller)
    n = sc.nominal.n_joints
    w = tuning_weights(sc)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    storage = storage or f"sqlite:///{(out / 'study.db').resolve()}"
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(study_name=f"{sc.name}-{cid}", storage=storage, load_if_exists=True,
                                direction="minimize", sampler=optuna.samplers.TPESampler(seed=seed))

    def objective(trial):
        table = suggest_table(trial, spec, n)
        ctrl = law_cls.from_table(table, n)
        try:
            r = simulate(sc.plant, sc.nominal, ctrl, sc.reference, q0=sc.q0, qd0=sc.qd0, horizon=sc.horizon,
                         observer=spec.observer, options=sc.options)
        except SimulationDivergedError as exc:
            trial.set_user_attr("diverged", str(exc))
            return w["penalty"]
        trial.set_user_attr("itae", mt.itae(r).tolist())
        return objective_value(r, w)

    done = sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
    if done < trials:
        study.optimize(objective, n_trials=trials - done)
    best = study.best_trial
    table = suggest_table(optuna.trial.FixedTrial(best.params), spec, n)
    fragment = {"controllers": [{"id": f"{cid}_tuned", "label": f"{spec.label}, tuned", "law": spec.controller.law,
                                 **table, "observer": spec.observer.to_dict(),
                                 "source": f"slidingmode tune, {len(study.trials)} trials, objective {best.value:.6g}"}]}
    import tomli_w

    paths = {"best": out / "best.toml", "trials": out / "trials.csv"}
    write_text(paths["best"], tomli_w.dumps(fragment))
    df = study.trials_dataframe(attrs=("number", "value", "params", "state"))
    write_text(paths["trials"], df.to_csv(index=False))
    return {"best_value": best.value, "best_params": best.params, "trials": len(study.trials),
            "storage": storage, "paths": paths, "finite": math.isfinite(best.value) and best.value < w["penalty"]}


def merge_controllers(sc, fragment_path: str | Path):
    """``sc`` with the ``[[controllers]]`` of a TOML fragment added (or replacing equal ids)."""
    import tomllib
    from dataclasses import replace

    from slidingmode.scenario import ScenarioError, _parse_controller

    try:
        data = tomllib.loads(Path(fragment_path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"{fragment_path}: {exc}") from None
    extra = data.get("controllers")
    if not isinstance(extra, list) or not extra:
        raise ScenarioError(f"{fragment_path}: needs a [[controllers]] array")
    specs = [_parse_controller(t, i, sc.nominal.n_joints) for i, t in enumerate(extra)]
    ids = {s.id for s in specs}
    return replace(sc, controllers=tuple(c for c in sc.controllers if c.id not in ids) + tuple(specs))

