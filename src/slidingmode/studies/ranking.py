"""``slidingmode study sun2022-ranking``: does the paper's ranking survive equal tuning effort,
parameter uncertainty and realistic control?

The paper ranks RNFTSMC first on IAE and ITAE against [27] and [28], from one run on one
perturbation, with gains "by trial and error". This study

1. tunes every controller of ``sun2022`` with the same Optuna budget and the same objective
   (:mod:`slidingmode.studies.tune`; trials scored over ``tune_samples`` Monte Carlo samples, or
   the scenario's own run when 0);
2. sweeps the tuned controllers (and the paper's three with its gains, as ``*_paper``) over
   the scenario's ``[sweep]`` uncertainty (plant parameters, initial state, disturbance, load
   size and time) under each of :data:`CONDITIONS` (continuous control as in the paper; sampled
   at 1 kHz with a one-sample delay; plus encoder, noise and velocity from filtered differences;
   torque saturation), on samples drawn with a seed different from the tuning's;
3. ranks the controllers per condition and metric by the mean over samples, with 95 % confidence
   intervals, and compares RNFTSMC with each rival by paired differences on the same samples
   (a Student t interval of the mean difference), with the tuned gains and with the paper's.

Everything is resumable (the tunings and sweeps are); ``DIR/ranking.md`` is the report,
``DIR/ranking.csv`` the table behind it.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from slidingmode._validate import ParameterError, integer
from slidingmode.io import check_out, write_text
from slidingmode.scenario import load_scenario
from slidingmode.simulation import compile_missing
from slidingmode.studies.cluster import TaskPool
from slidingmode.studies.sweep import ci95_half, draw_sample, perturbed_jobs, run_sweep
from slidingmode.studies.tune import run_tune, tuned_spec

# name -> (what it is, SimOptions changes)
CONDITIONS: dict[str, tuple[str, dict]] = {
    "continuous": ("continuous-time control, as in the paper", {}),
    "sampled": ("control at 1 kHz, zero-order hold, one-sample computation delay",
                {"control_period": 1e-3, "delay": True}),
    "sensors": ("as sampled, plus a 16-bit encoder (9.6e-5 rad), 5e-5 rad noise on q, and velocity from "
                "filtered differences of q (2 ms)",
                {"control_period": 1e-3, "delay": True, "q_quantum": 2 * math.pi / 2**16, "q_noise": 5e-5,
                 "velocity_filter": 2e-3}),
    "saturated": ("continuous-time control, torque limited to 100 N m", {"torque_limit": 100.0}),
}
PAPER = ("rnftsmc", "yang2011", "boukattaya2018")  # the paper's three: RNFTSMC, [27], [28]
METRICS = ("iae_1", "iae_2", "itae_1", "itae_2")
GAINS = {"tuned": "", "paper": "_paper"}  # which gains the claim is checked with -> the ids' suffix


def _mean_ci(x: np.ndarray) -> tuple[float, float]:
    """The mean and the half-width of its 95 % Student t interval."""
    return float(x.mean()), ci95_half(x)


def rank_table(runs, condition: str):
    """Per controller and metric: mean, 95 % CI half-width, rank (1 = lowest mean), diverged runs.
    A controller with a diverged run ranks after every controller without one."""
    import pandas as pd

    rows = []
    for cid, g in runs.groupby("controller", sort=False):
        ok = g[~g["diverged"]]
        for m in METRICS:
            mean, half = _mean_ci(ok[m].to_numpy(float)) if len(ok) else (math.nan, math.nan)
            rows.append({"condition": condition, "controller": cid, "metric": m, "mean": mean, "ci95": half,
                         "n": len(ok), "diverged": int(g["diverged"].sum())})
    df = pd.DataFrame(rows)
    df["rank"] = 0
    for _, g in df.groupby("metric"):  # lexicographic: (has a diverged run, mean)
        order = sorted(g.index, key=lambda i: (df.at[i, "diverged"] > 0, np.nan_to_num(df.at[i, "mean"], nan=np.inf)))
        for r, i in enumerate(order, 1):
            df.at[i, "rank"] = r
    return df


def paired(runs, a: str, b: str, metric: str) -> dict:
    """``a - b`` on the samples both finished: mean, 95 % t half-width, n, and the verdict."""
    x = runs[runs["controller"] == a].set_index("sample")
    y = runs[runs["controller"] == b].set_index("sample")
    both = x.index[~x["diverged"]].intersection(y.index[~y["diverged"]])
    d = (x.loc[both, metric] - y.loc[both, metric]).to_numpy(float)
    if d.size < 2:
        return {"mean": math.nan, "ci95": math.nan, "n": int(d.size), "verdict": "too few samples"}
    mean, half = _mean_ci(d)
    verdict = "lower" if mean + half < 0 else "higher" if mean - half > 0 else "not distinguishable"
    return {"mean": mean, "ci95": half, "n": int(d.size), "rel": mean / float(y.loc[both, metric].mean()),
            "verdict": verdict}


def claim(runs, suffix: str = "") -> dict:
    """The paper's claim on one condition: RNFTSMC below [27] and [28] on IAE and ITAE, both joints
    (``suffix="_paper"``: the three with the paper's gains; ``""``: the tuned ones)."""
    out = {}
    for rival in PAPER[1:]:
        for m in METRICS:
            out[(rival, m)] = paired(runs, "rnftsmc" + suffix, rival + suffix, m)
    lower = sum(v["verdict"] == "lower" for v in out.values())
    higher = [k for k, v in out.items() if v["verdict"] == "higher"]
    status = ("holds" if lower == len(out) else "breaks" if higher else "not shown (some differences not distinguishable)")
    return {"pairs": out, "status": status, "lower": lower, "higher": higher}


def run_ranking(out: str | Path, trials: int = 24, samples: int = 12, seed: int = 0, tune_samples: int = 0,
                batch: int = 4, workers: int | None = None, scheduler: str | None = None,
                conditions: tuple[str, ...] | None = None, progress: bool | None = None, scenario=None) -> dict:
    """Run (or resume) the study; returns the report's paths and its verdicts. ``scenario``
    (default: ``sun2022``) must hold the paper's three controllers and a ``[sweep]`` table."""
    import pandas as pd

    t0 = time.perf_counter()
    trials, samples = integer("trials", trials, 1), integer("samples", samples, 2)
    seed, tune_samples = integer("seed", seed), integer("tune_samples", tune_samples)
    conditions = tuple(CONDITIONS) if conditions is None else tuple(conditions)
    for c in conditions:
        if c not in CONDITIONS:
            raise ParameterError(f"conditions: unknown condition {c!r}; known: {', '.join(CONDITIONS)}")
    out = check_out(out, "study")  # not a run's, a sweep's or a tuning's folder (a study's own resumes)
    sc = load_scenario("sun2022") if scenario is None else scenario
    for cid in PAPER:
        sc.controller(cid)  # a clear error if one is missing
    n = sc.nominal.n_joints
    tunable = [s for s in sc.controllers if s.controller.tuning_space()]
    variants = {c: replace(sc, options=replace(sc.options, **CONDITIONS[c][1])) for c in conditions}
    pool = TaskPool(workers, scheduler)  # its arguments checked before any compile
    # every loop the study needs, compiled in parallel before any worker starts (workers load them
    # from the cache): each controller's own loop for its tuning (on the scenario as given), the
    # shared loop of each condition for the sweeps (sampled and continuous control compile apart)
    compile_missing(perturbed_jobs(sc, draw_sample(sc, seed + 1, 0)), workers, loops="own")
    compile_missing([j for v in variants.values() for j in perturbed_jobs(v, draw_sample(v, seed + 1, 0))], workers)
    tuned, specs = {}, []
    with pool:
        for spec in tunable:
            res = run_tune(sc, spec.id, trials, out / "tune" / spec.id, seed=seed, batch=batch, samples=tune_samples,
                           progress=progress, pool=pool)
            tuned[spec.id] = res
            specs.append(tuned_spec(spec, res["best_params"], n, suffix=""))
        for cid in PAPER:  # the paper's three also with their published (or reconstructed) gains
            paper = sc.controller(cid)
            specs.append(replace(paper, id=f"{cid}_paper", label=f"{paper.label}, paper's gains"))
        runs = {}
        for c in conditions:
            v = replace(variants[c], controllers=tuple(specs))
            paths = run_sweep(v, samples, seed + 1, out / "sweep" / c, chunk=4, progress=progress, pool=pool)
            runs[c] = pd.read_parquet(paths["runs"])
        where = pool.describe()
    tables = pd.concat([rank_table(runs[c], c) for c in conditions], ignore_index=True)
    claims = {(c, g): claim(runs[c], suffix) for c in conditions for g, suffix in GAINS.items()}
    seconds = time.perf_counter() - t0
    paths = {"csv": out / "ranking.csv", "report": out / "ranking.md", "json": out / "ranking.json"}
    write_text(paths["csv"], tables.to_csv(index=False, float_format="%.6g"))
    text = report(tables, claims, tuned, runs, dict(name=sc.name, trials=trials, samples=samples, seed=seed, batch=batch,
                                                      tune_samples=tune_samples, where=where, seconds=seconds))
    write_text(paths["report"], text)
    write_text(paths["json"], json.dumps([{"condition": c, "gains": g, "status": v["status"], "lower": v["lower"],
                                           "higher": [list(k) for k in v["higher"]]} for (c, g), v in claims.items()],
                                         indent=2) + "\n")
    return {"paths": paths, "claims": claims, "tables": tables, "seconds": seconds, "report": text}


def _fmt(mean: float, half: float) -> str:
    return f"{mean:.4g} ± {half:.2g}" if math.isfinite(mean) else "-"


def _pair_text(metric: str, rival: str, p: dict, n_samples: int) -> str:
    where = "" if p["n"] == n_samples else f", on the {p['n']} samples both finished"
    return (f"{metric} vs {rival}: {p['mean']:+.3g} ± {p['ci95']:.2g} ({100 * p.get('rel', math.nan):+.0f} %, "
            f"{p['verdict']}{where})")


def diverged_text(runs, table=None) -> str:
    """One sentence: how many runs of each controller diverged (of how many), with the signal
    and the earliest time where the runs say it; from ``table`` (a :func:`rank_table`) when
    there are no runs."""
    parts = []
    if runs is not None:
        for cid, g in runs.groupby("controller", sort=False):
            bad = g[g["diverged"]]
            if len(bad) == 0:
                continue
            where = ""
            if "diverged_signal" in bad and "diverged_t" in bad:
                signals = ", ".join(sorted({s for s in bad["diverged_signal"].astype(str) if s}))
                t = bad["diverged_t"].astype(float).min()
                where = f" ({signals or 'signal unknown'}" + (f"; first at t = {t:.4g} s)" if math.isfinite(t) else ")")
            parts.append(f"{cid} {len(bad)} of {len(g)}{where}")
    elif table is not None:
        first = table.drop_duplicates("controller")
        parts = [f"{r.controller} {r.diverged} of {r.n + r.diverged}" for r in first.itertuples() if r.diverged]
    if not parts:
        return "No run diverged."
    return "Diverged runs (ranked after every controller without one; their metrics left out of the means): " \
        + "; ".join(parts) + "."


def report(tables, claims: dict, tuned: dict, runs: dict, info: dict) -> str:
    scored = f"{info['tune_samples']} Monte Carlo samples" if info["tune_samples"] else "the scenario's run"
    lines = [f"# {info['name']}-ranking: the paper's ranking under equal tuning, uncertainty and realistic control",
             "", f"Budget: {info['trials']} Optuna trials per controller (batch {info['batch']}, seed {info['seed']}), "
             f"each scored on {scored}; "
             f"then {info['samples']} Monte Carlo samples per condition (seed {info['seed'] + 1}, "
             f"the scenario's `[sweep]` distributions). Ran on {info['where']} in {info['seconds']:.0f} s.", "",
             "Means over samples with 95 % Student t intervals; `rank` 1 is the lowest mean (a controller with a "
             "diverged run ranks last). Comparisons of RNFTSMC with a rival are paired (same samples): "
             "the mean of the difference and its 95 % interval.", "",
             "## Tuned gains", "", "| controller | best objective | trial | gains |", "|---|---|---|---|"]
    for cid, res in tuned.items():
        gains = ", ".join(f"{k} = {v:.4g}" for k, v in sorted(res["best_params"].items()))
        nd = res.get("best_diverged_runs", 0)
        value = f"{res['best_value']:.4g}" + (f" ({nd} diverged runs)" if nd else "")
        lines.append(f"| {cid} | {value} | {res['best_trial']} | {gains} |")
    lines += ["", "`*_paper` are RNFTSMC, [27] and [28] with the paper's gains (the scenario's; [27] and [28] are "
              "reconstructions), untuned, for reference. Tuning scores the continuous-time paper setting.", ""]
    lines += ["## The paper's claim (RNFTSMC below [27] yang2011 and [28] boukattaya2018 on IAE and ITAE, both "
              "joints)", "", "| condition | gains | verdict | RNFTSMC significantly lower | significantly higher |",
              "|---|---|---|---|---|"]
    for (c, g), cl in claims.items():
        higher = ", ".join(f"{m} vs {r}" for r, m in cl["higher"]) or "-"
        lines.append(f"| {c} | {g} | **{cl['status']}** | {cl['lower']} of {len(cl['pairs'])} | {higher} |")
    lines.append("")
    n_samples = info["samples"]
    for c in dict.fromkeys(c for c, _ in claims):
        lines += [f"## {c}: {CONDITIONS[c][0]}", "", "| controller | " + " | ".join(METRICS) + " | diverged |",
                  "|---" * (len(METRICS) + 2) + "|"]
        t = tables[tables["condition"] == c]
        order = t[t["metric"] == "itae_1"].sort_values("rank")["controller"]
        for cid in order:
            r = t[t["controller"] == cid].set_index("metric")
            cells = [f"{_fmt(r.loc[m, 'mean'], r.loc[m, 'ci95'])} (#{r.loc[m, 'rank']})" for m in METRICS]
            lines.append(f"| {cid} | " + " | ".join(cells) + f" | {r['diverged'].iloc[0]} |")
        lines += ["", diverged_text(runs[c]) if c in runs else diverged_text(None, t)]
        best = {m: t[(t["metric"] == m) & (t["rank"] == 1)]["controller"].tolist() for m in METRICS}
        lines += ["", "Rank 1 (lowest mean among the laws without a diverged run): "
                  + "; ".join(f"{m} {', '.join(v)}" for m, v in best.items()) + ".", ""]
        for g in GAINS:
            lines += [f"RNFTSMC minus rival, {g} gains (paired): " + "; ".join(
                _pair_text(m, r, p, n_samples) for (r, m), p in claims[(c, g)]["pairs"].items()) + ".", ""]
    lines += ["## Verdict", ""]
    for g in GAINS:
        held = [c for (c, gg), cl in claims.items() if gg == g and cl["status"] == "holds"]
        broke = [c for (c, gg), cl in claims.items() if gg == g and cl["status"] == "breaks"]
        lines.append(f"- With the {g} gains, the paper's ranking holds (significantly, on all four metrics) in: "
                     f"{', '.join(held) or 'no condition'}; it breaks (a rival significantly lower on some metric) "
                     f"in: {', '.join(broke) or 'no condition'}.")
    for c in dict.fromkeys(c for c, _ in claims):
        t = tables[(tables["condition"] == c) & ~tables["controller"].str.endswith("_paper")]
        ours = t[t["controller"] == "rnftsmc"].set_index("metric")["mean"]
        beaten = {m: t[(t["metric"] == m) & (t["mean"] < ours[m]) & (t["diverged"] == 0)]["controller"].tolist()
                  for m in METRICS}  # a law with a diverged run does not count as beating RNFTSMC
        text = "; ".join(f"{m} by {', '.join(v)}" for m, v in beaten.items() if v)
        lines.append(f"- {c}, among all tuned controllers: RNFTSMC has the lowest mean on "
                     f"{', '.join(m for m, v in beaten.items() if not v) or 'no metric'}"
                     + (f"; it is beaten on {text}." if text else "."))
    lines += ["", "Where neither, some differences are not distinguishable at this budget; more samples "
              "(`--samples`) narrow the intervals, more trials (`--trials`) tune further.", ""]
    return "\n".join(lines)
