"""``report.md``: Table 1 against the paper, the paper's qualitative claims checked against our
metrics, and the paper's bounds against our runs. Every verdict is computed from results here;
nothing is written by hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slidingmode import theory
from slidingmode.control import TSMC, RobustSat, Sign
from slidingmode.results import units_text

PAPER_THREE = ("rnftsmc", "yang2011", "boukattaya2018")
THEORY_S_TOL = 1e-4  # ||S||: above the O(H dt) chattering of a sign switch at dt = 1e-4
THEORY_E_TOL = 1e-4  # rad (m at a prismatic joint)
THEORY_WINDOW = 2.0  # s: the regions of eqs (35)/(45) are compared with sup ||S|| over t >= this


@dataclass(frozen=True)
class Claim:
    """One of the paper's statements, its verdict and the numbers behind it."""

    source: str
    statement: str
    holds: bool | None  # None: the run cannot decide it (e.g. it ends before the load step)
    evidence: str

    @property
    def verdict(self) -> str:
        return "cannot be checked on this run" if self.holds is None else ("holds" if self.holds else "does not hold")


def _reaching_verdict(t_sim: float, bound: float, resolution: float) -> str:
    """Whether a reaching time measured on the log (the first logged time after which ||S|| stays
    small: the true one lies within one log interval before it) is within ``bound``."""
    if t_sim <= bound:
        return "holds"
    if t_sim - resolution > bound:
        return "does not hold"
    return f"cannot be decided at the log resolution of {resolution * 1e3:g} ms"


def _v(x) -> str:
    x = np.atleast_1d(np.asarray(x, dtype=float))
    return " / ".join(f"{v:.4g}" for v in x)


def _diag_text(v) -> str:
    """A diagnostic's value as report.md shows it: per-joint lists joined by " / ", none as "-"."""
    if isinstance(v, list | tuple | np.ndarray):
        return " / ".join(_diag_text(x) for x in v)
    if v is None:
        return "-"
    if isinstance(v, float | np.floating):
        return f"{v:.6g}"
    return str(v)


def _argbest(values: dict[str, np.ndarray], joint: int, largest: bool = False) -> str | None:
    keys = list(values)
    vals = np.array([values[k][joint] for k in keys], dtype=float)
    if np.isnan(vals).any():
        return None
    return keys[int(np.argmax(vals) if largest else np.argmin(vals))]


def _all_greater(a, b) -> bool | None:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return None if np.isnan(a).any() or np.isnan(b).any() else bool(np.all(a > b))


def _all_equal(found: list, want: str) -> bool | None:
    return None if None in found else all(f == want for f in found)


def check_claims(metrics: dict[str, dict], steady_window: tuple[float, float] | None = None) -> list[Claim]:
    """The claims of Section 4 for the paper's three controllers, from their metrics."""
    ids = [c for c in PAPER_THREE if c in metrics]
    if len(ids) < 3:
        return []
    m = {c: metrics[c] for c in ids}
    n = len(m[ids[0]]["iae"])
    claims = []

    def per_joint(key, largest=False):
        return [_argbest({c: m[c][key] for c in ids}, j, largest) for j in range(n)]

    def table(key):
        return "; ".join(f"{c} {_v(m[c][key])}" for c in ids)

    best_after = per_joint("max_abs_error_after")
    worst_after = per_joint("max_abs_error_after", largest=True)
    claims.append(Claim(
        "Section 4, Figs 4-5",
        "after the load step RNFTSMC has the smallest overshoot, [28] the largest",
        None if None in best_after + worst_after
        else _all_equal(best_after, "rnftsmc") and _all_equal(worst_after, "boukattaya2018"),
        f"max |e| after the load step (rad, joint 1 / 2): {table('max_abs_error_after')}",
    ))
    claims.append(Claim(
        "Section 4, Figs 4-5",
        "[27] responds smoothly but keeps a small steady-state error (larger than RNFTSMC's)",
        _all_greater(m["yang2011"]["steady_error"], m["rnftsmc"]["steady_error"]),
        f"max |e| over the last 2 s (rad): {table('steady_error')}",
    ))
    chat = {c: m[c]["chattering_index"] for c in ids}
    claims.append(Claim(
        "Section 4, Fig 6",
        "RNFTSMC and [27] chatter less than [28]",
        _all_greater(chat["boukattaya2018"], np.maximum(chat["rnftsmc"], chat["yang2011"])),
        f"chattering index (N m/s, total variation of tau per second on a 1 kHz grid): {table('chattering_index')}",
    ))
    reach = {c: m[c]["reaching_time"] for c in ids}
    claims.append(Claim(
        "Section 4, Fig 7",
        "RNFTSMC converges fastest (sliding manifold)",
        min(reach, key=lambda c: (math.inf if math.isnan(reach[c]) else reach[c])) == "rnftsmc"
        and not math.isnan(reach["rnftsmc"]),
        "reaching time (s; ||S|| stays below the scenario's reaching_tol; nan = never): "
        + "; ".join(f"{c} {reach[c]:.4g}" for c in ids),
    ))
    for key, name in (("iae", "IAE"), ("itae", "ITAE")):
        best = per_joint(key)
        claims.append(Claim(
            "Section 4, Table 1",
            f"RNFTSMC has the lowest {name} on both joints",
            _all_equal(best, "rnftsmc"),
            f"{name} (joint 1 / 2): {table(key)}",
        ))
    return claims


def steady_error(r, window: float = 2.0) -> np.ndarray:
    """``max |e_i|`` over the last ``window`` seconds."""
    return np.abs(r.e[r.t >= r.t[-1] - window]).max(axis=0)


def _pct(a, b) -> str:
    return f"{100 * (a - b) / b:+.1f} %" if b else ""


def _finite(*xs) -> bool:
    return all(isinstance(x, int | float) and math.isfinite(x) for x in xs)


def theory_section(sc, results: dict, truns: dict, base_id: str = "rnftsmc") -> tuple[list[str], dict]:
    """Markdown lines and numbers comparing eqs (14), (15), (35), (45) with the runs; a bound that
    does not apply to this run (another switching function, a horizon shorter than the window, a
    run that never reaches the manifold) says so instead of a verdict."""
    base = sc.controller(base_id).controller
    out, nums = [], {}
    why = theory.applies(base)
    if why:
        return [f"Not computed: {why}.", ""], nums
    sign = base.replace(switching=Sign())
    nominal = truns.get("nominal")
    if nominal is None:
        out += ["### Reaching time, eq (14), nominal case", "Not computed: the nominal run is missing (it diverged or "
                "was not made).", ""]
    else:
        rb = theory.reaching_time_bound(sign, nominal, THEORY_S_TOL)
        nums["eq14"] = rb
        out += ["### Reaching time, eq (14), nominal case",
                f"NFTSMC (eq 8, sign, this scenario's gains) on the nominal plant (no friction, disturbance or load "
                f"step). V(0) = {rb['V0']:.4g}."]
        if not math.isfinite(rb["simulated"]):
            out += [f"The run never stays below ||S|| = {THEORY_S_TOL:g} before it ends, so the bound cannot be "
                    "checked on it.", ""]
        else:
            out += [
                f"Simulated reaching time (||S|| stays below {THEORY_S_TOL:g}; log resolution "
                f"{sc.options.log_interval * 1e3:g} ms): **{rb['simulated']:.4g} s**.",
                f"- with |edot| frozen at its initial value (rho1 = {rb['rho1_frozen']:.4g}, rho2 = "
                f"{rb['rho2_frozen']:.4g}): bound {rb['bound_edot_frozen']:.4g} s -- "
                f"**{_reaching_verdict(rb['simulated'], rb['bound_edot_frozen'], sc.options.log_interval)}**;",
                f"- with the smallest |edot_i| the run passes through before reaching "
                f"({_v(rb['min_abs_edot_before_reaching'])}): bound {rb['bound_along_run']:.4g} s -- "
                f"**{_reaching_verdict(rb['simulated'], rb['bound_along_run'], sc.options.log_interval)}**.",
                "The bound depends on |edot|^(beta-1), which vanishes wherever edot_i crosses zero; it is a bound only "
                "for the smallest |edot| along the trajectory, which the paper does not give and which makes it "
                "infinite (not computable) on any trajectory through edot_i = 0.", ""]
        rows = theory.settling_comparison(sign, nominal, THEORY_S_TOL, THEORY_E_TOL)
        nums["eq15"] = rows
        out += ["### Settling along the manifold, eq (15)"]
        if not any(_finite(r["t_reach"]) for r in rows):
            out += ["Not computable: the nominal run does not reach the manifold.", ""]
        else:
            rad = units_text("rad", nominal.joint_types)
            out += [f"From the simulated reaching time to |e_i| < {THEORY_E_TOL:g} {rad} (eq 15 integrated from "
                    "|e_i(t_r)| down to that tolerance; to 0 in the last column).", "",
                    f"| joint | t_r (s) | e_i(t_r) ({rad}) | eq (15) to tol (s) | simulated (s) | diff | eq (15) to 0 (s) |",
                    "|---|---|---|---|---|---|---|"]
            for r in rows:
                sim = r["simulated"]
                diff = _pct(sim, r["eq15_to_tol"]) if _finite(sim, r["eq15_to_tol"]) and r["eq15_to_tol"] else ""
                sim_s = f"{sim:.4g}" if _finite(sim) else "does not settle before the end"
                out.append(f"| {r['joint']} | {r['t_reach']:.4g} | {r['e_at_reach']:.4g} | {r['eq15_to_tol']:.4g} | "
                           f"{sim_s} | {diff} | {r['eq15_to_zero']:.4g} |")
            out.append("")
    for key, run, eq, what in (("eq35", truns.get("no_observer"), "35", "D"), ("eq45", results.get(base_id), "45", "d")):
        label = "without the observer (robust sat only)" if eq == "35" else "with the NDOB (RNFTSMC)"
        head = f"### Convergence region, eq ({eq}), {label}"
        if not isinstance(base.switching, RobustSat):
            out += [head, f"Not applicable: eqs (35) and (45) are for the robust sat of eq (26); {base_id} uses "
                    f"{type(base.switching).__name__}.", ""]
            continue
        if run is None:
            out += [head, "Not computed: the run is missing (it diverged or was not made).", ""]
            continue
        if run.t[-1] <= THEORY_WINDOW:
            out += [head, f"Not computed: the bounds are compared over t >= {THEORY_WINDOW:g} s, after the initial "
                    f"transient, and this run ends at {run.t[-1]:g} s.", ""]
            continue
        mb = theory.measured_bounds(run, sc.nominal, THEORY_WINDOW)
        reg = theory.convergence_region(base, mb["M0_inv_norm"], mb[what])
        holds = mb["sup_S"] <= reg["region"]
        nums[key] = {**mb, **reg, "holds": bool(holds)}
        o2 = (f"{reg['omega2']:.4g}" if not math.isnan(reg["omega2"])
              else f"not computable (the logarithm's argument is {reg['omega2_log_argument']:.3g} <= 0)")
        out += [head,
                f"Measured over t >= {THEORY_WINDOW:g} s: {what} = {mb[what]:.4g} (sup of "
                f"{'||Gamma||' if what == 'D' else '||Gamma - Gamma_hat||'}), sup ||M0^-1|| = {mb['M0_inv_norm']:.4g}. "
                f"Omega1 = {reg['omega1']:.4g}, Omega2 = {o2}; region ||S|| <= {reg['region']:.4g}. "
                f"Simulated sup ||S|| = {mb['sup_S']:.4g}: **{'holds' if holds else 'does not hold'}**.", ""]
    return out, nums


def provenance(sc) -> tuple[str, list[str]]:
    """``(kind, differences)``: ``"paper"`` (the paper's benchmark as shipped, or a subset of its
    controllers), ``"edited"`` (derived from it: the same arm; ``differences`` lists the dotted
    fields that differ) or ``"other"`` (another setup altogether: no comparison with the paper)."""
    from slidingmode.plants import TwoLinkArm
    from slidingmode.scenario import paper_differences

    if not isinstance(sc.nominal, TwoLinkArm) or sc.nominal.n_joints != 2:
        return "other", []
    diffs = paper_differences(sc)
    return ("paper" if not diffs else "edited"), diffs


def _paper_columns(sc, kind: str, diffs: list[str], spec) -> bool:
    """Whether ``spec``'s row is compared with Table 1: it has the paper's numbers, and neither the
    scenario's setup nor the controller differs from the paper's."""
    if spec.paper_iae is None and spec.paper_itae is None:
        return False
    if kind == "other":
        return False
    setup = [d for d in diffs if not d.startswith("controllers.")]
    mine = [d for d in diffs if d.startswith(f"controllers.{spec.id}.") and not d.endswith((".label", ".source"))]
    return not setup and not mine


def paper_compared(sc) -> dict[str, bool]:
    """Per controller id of ``sc``: whether its row is compared with the paper's Table 1 (the
    report's, table1.csv's and the terminal's one rule): it has the paper's numbers, and neither
    the scenario's setup (plant, reference, horizon, ...) nor the controller differs from the paper's."""
    kind, diffs = provenance(sc)
    return {spec.id: _paper_columns(sc, kind, diffs, spec) for spec in sc.controllers}


def simulation_text(sc) -> str:
    """How the scenario's runs were simulated, in one sentence: horizon, integrator, step, the
    control (continuous, or sampled with the sensor model and the delay), saturation, log."""
    o = sc.options
    jt = sc.plant.joint_types

    def per_joint(v, unit):
        u = units_text(unit, jt)
        return (_diag_text(list(v)) if isinstance(v, tuple | list) else f"{v:g}") + (f" ({u})" if ";" in u else f" {u}")

    method = {"rk4": "RK4", "euler": "forward Euler"}.get(o.method, o.method)
    parts = [f"Simulated over {sc.horizon:g} s with {method} at dt = {o.dt:g} s"]
    if o.control_period is None:
        parts.append("control at every integration stage (continuous-time)")
    else:
        sensed = []
        if o.delay:
            sensed.append("the torque applied one sample late")
        if any(np.atleast_1d(o.q_quantum)):
            sensed.append(f"encoder resolution {per_joint(o.q_quantum, 'rad')}")
        if any(np.atleast_1d(o.q_noise)):
            sensed.append(f"noise on q of sd {per_joint(o.q_noise, 'rad')} (seed {o.seed})")
        if o.velocity_filter is not None:
            sensed.append(f"velocity from the measured angles through a {o.velocity_filter:g} s filter"
                          if o.velocity_filter > 0 else "velocity from differences of the measured angles")
        parts.append(f"control sampled every {o.control_period:g} s (zero-order hold"
                     + ("; " + ", ".join(sensed) if sensed else "") + ")")
    if o.torque_limit is not None:
        parts.append(f"torques saturated at {per_joint(o.torque_limit, 'N m')}")
    parts.append(f"logged every {o.log_interval:g} s")
    return ", ".join(parts) + "."


def render(run, truns: dict | None = None, command: str = "") -> str:
    """The whole report as Markdown."""
    sc = run.scenario
    kind, diffs = provenance(sc)
    allm = {cid: {**m, "steady_error": steady_error(run.results[cid])} for cid, m in run.metrics.items()}
    title = f"# Reproduction report: {sc.name}" if kind == "paper" else f"# Report: {sc.name}"
    lines = [title, "", sc.description, ""]
    if kind == "paper":
        lines.append("This is the paper's benchmark (Sun 2022, Section 4) as shipped, in the canonical reading; "
                     "every number and verdict below is computed from this run.")
    elif kind == "edited":
        shown = ", ".join(f"`{d}`" for d in diffs[:12]) + (f" and {len(diffs) - 12} more" if len(diffs) > 12 else "")
        lines.append(f"This scenario is derived from the paper's benchmark (sun2022) but differs from it in {shown}: "
                     "it is compared with the paper's Table 1 only for controllers whose setup is still the paper's, "
                     "and the paper's claims are not checked on it.")
    else:
        lines.append("This scenario is not the paper's benchmark: nothing below is compared with the paper.")
    if command:
        lines += ["", f"Made by `{command}`."]
    lines += ["", simulation_text(sc), ""]
    compared = paper_compared(sc)
    with_paper = any(compared.values())
    lines += ["## IAE and ITAE" + (" against Table 1 of the paper" if with_paper else ""), ""]
    if with_paper:
        lines += ["| controller | joint | IAE | paper | diff | ITAE | paper | diff |", "|---|---|---|---|---|---|---|---|"]
    else:
        lines += ["| controller | joint | IAE | ITAE |", "|---|---|---|---|"]
    for spec in sc.controllers:
        if spec.id not in allm:
            continue
        m = allm[spec.id]
        for j in range(len(m["iae"])):
            if not with_paper:
                lines.append(f"| {spec.label} | {j + 1} | {m['iae'][j]:.4f} | {m['itae'][j]:.4f} |")
                continue
            pi = spec.paper_iae[j] if compared[spec.id] and spec.paper_iae else None
            pt = spec.paper_itae[j] if compared[spec.id] and spec.paper_itae else None
            diff_iae = "" if pi is None else _pct(m["iae"][j], pi)
            diff_itae = "" if pt is None else _pct(m["itae"][j], pt)
            lines.append(f"| {spec.label} | {j + 1} | {m['iae'][j]:.4f} | {'' if pi is None else pi} | {diff_iae} | "
                         f"{m['itae'][j]:.4f} | {'' if pt is None else pt} | {diff_itae} |")
    failed = getattr(run, "failed", {}) or {}
    if failed:
        lines += ["", "## Runs that diverged", ""]
        for cid, exc in failed.items():
            lines.append(f"- **{cid}**: {exc}")
    recon = [s for s in sc.controllers if s.controller.reconstruction and s.id in allm]
    if recon:
        lines += ["", "### Reconstructions", ""]
        for s in recon:
            lines.append(f"- **{s.label}**: {s.source}. {type(s.controller).__doc__.strip().splitlines()[0]}")
        if with_paper:
            lines.append("The texts of [27] and [28] are not available to us, so their rows compare a reconstruction "
                         "with the paper's numbers: a gap says how far the reconstruction is from what Sun ran, not "
                         "that the paper is wrong.")
    if kind == "paper":
        lines += ["", "## The paper's claims (Section 4) against our metrics", "",
                  "Verdicts that involve [27] or [28] compare RNFTSMC with our reconstructions of them.", ""]
        claims = check_claims(allm)
        if not claims:
            lines.append(f"(needs the controllers {', '.join(PAPER_THREE)}, each run to the end)")
        for c in claims:
            lines.append(f"- **{c.verdict}** -- {c.statement} ({c.source}). {c.evidence}.")
    tsmc = [s for s in sc.controllers if isinstance(s.controller, TSMC) and s.id in run.results]
    if tsmc:
        lines += ["", "## The singularity of conventional TSMC (Remark 1)", ""]
        for s in tsmc:
            r = run.results[s.id]
            dg = r.diagnostics
            ref = "nftsmc" if "nftsmc" in run.results else None
            first = [math.nan if x is None else x for x in dg["guard_first_time"]]
            t1 = min(1.0, 0.5 * float(r.t[-1]))
            term = tsmc_singular_term(s.controller, r, t1)
            nm = units_text("N m", r.joint_types)
            joints = " / ".join(str(j + 1) for j in range(r.n_joints))
            lines.append(
                f"- {s.label}: the guard |e_i| >= {dg['guard_e_floor']:g} acted at {dg['guard_evaluations']} stage "
                f"evaluations (joint {joints}), first at t = {_v(first)} s. The singular term k3 beta1 |e|^(beta1-1) "
                f"|edot| of eq (22) peaks at {_v(term)} {units_text('rad s-2', r.joint_types)} on the log after "
                f"t = {t1:g} s; peak torque after t = {t1:g} s {_v(peak_torque_after(r, t1))} {nm}"
                + (f", against {_v(peak_torque_after(run.results[ref], t1))} {nm} for NFTSMC, whose |e|^(alpha-1) "
                   "(alpha > 1) has no singularity." if ref else "."))
        if kind == "paper":
            lines.append("On this benchmark the tracking error gets below the guard long after the transient, where "
                         "|edot| is small too, so the singularity shows in the guard acting, not in a torque blow-up: "
                         "we report it as found. It does blow up where e crosses zero with a sizeable edot "
                         "(the tests evaluate eq 22 there).")
    others = [s for s in sc.controllers if s not in tsmc and s.id in run.results and run.results[s.id].diagnostics]
    if others:  # what a law's diagnostics() reports (a user's law, say), which no other section reads
        lines += ["", "## What the laws report (their diagnostics)", ""]
        for s in others:
            dg = run.results[s.id].diagnostics
            lines.append(f"- {s.label}: " + "; ".join(f"{k} = {_diag_text(v)}" for k, v in dg.items()))
    if run.engines:
        lines += ["", "## The true plant on MuJoCo", ""] + engine_section(run)
    if truns:
        lines += ["", "## Theory against simulation", ""]
        sec, _ = theory_section(sc, run.results, truns)
        lines += sec
    return "\n".join(lines) + "\n"


def engine_section(run) -> list[str]:
    """Our loop against MuJoCo as the true plant, control sampled alike, and the continuous run."""
    from slidingmode import metrics as mt

    e = run.engines
    cid = e["mujoco"].stats.get("controller", "rnftsmc")
    cont = run.results.get(cid)
    rows = [("our RK4, continuous-time control (the canonical run)", cont)] if cont is not None else []
    cp = e["mujoco"].stats["control_period"]
    mj = f"MuJoCo {e['mujoco'].stats['mujoco_version']} ({e['mujoco'].stats['integrator']})"
    rows += [(f"our RK4, control sampled at {1 / cp:g} Hz", e["analytic_sampled"]),
             (f"{mj}, control at {1 / cp:g} Hz", e["mujoco"])]
    if "mujoco_fine" in e:
        dtf = e["mujoco_fine"].stats["dt"]
        rows += [(f"our RK4, dt = {dtf:g} s, control at {1 / cp:g} Hz", e["analytic_fine"]),
                 (f"{mj}, dt = {dtf:g} s, control at {1 / cp:g} Hz", e["mujoco_fine"])]
    what = "our MJCF of eq 47" if run.scenario.plant.model.__class__.__name__ == "TwoLinkArm" else \
        "our MJCF of the serial chain, rebuilt at the payload event"
    try:  # the compared controller as the scenario labels it
        label = run.scenario.controller(cid).label
    except Exception:  # noqa: BLE001  (a run built by hand)
        label = cid
    out = [f"{label}. MuJoCo steps the arm ({what}) at the same dt; friction and the disturbance "
           "are applied per MuJoCo step (held inside its RK4 step, where our RK4 evaluates them at every stage), and "
           "the control is sampled because MuJoCo cannot call the controller at its inner stages.", "",
           "| run | IAE | ITAE | max abs(e) after the load step | wall s |", "|---|---|---|---|---|"]
    for name, r in rows:
        out.append(f"| {name} | {_v(mt.iae(r))} | {_v(mt.itae(r))} | {_v(mt.max_abs_error_after(r, run.scenario.after))} "
                   f"| {r.stats['wall_seconds']:.2f} |")

    def diff(a, m):
        return (f"IAE {_v(100 * (mt.iae(m) - mt.iae(a)) / mt.iae(a))} %, ITAE "
                f"{_v(100 * (mt.itae(m) - mt.itae(a)) / mt.itae(a))} % (per joint); largest difference in q "
                f"{_v(np.abs(m.q - a.q).max(axis=0))} {units_text('rad', a.joint_types)} (per joint)")

    out += ["", f"MuJoCo against our loop with the same sampling: {diff(e['analytic_sampled'], e['mujoco'])}."]
    if "mujoco_fine" in e:
        out += ["", f"The same pair at dt = {e['mujoco_fine'].stats['dt']:g} s: "
                f"{diff(e['analytic_fine'], e['mujoco_fine'])}. What shrinks with the step is the integration: "
                "MuJoCo holds friction (which switches with the sign of qd) and the disturbance over its step."]
    else:
        out += ["", "We attribute what remains to the friction and disturbance held inside MuJoCo's step (Coulomb "
                "friction switches with the sign of qd, which crosses zero often after the load step)."]
    return out


def tsmc_singular_term(ctrl, r, t0: float) -> np.ndarray:
    """``max_t k3 beta1 max(|e|, e_floor)^(beta1 - 1) |edot|`` per joint over ``t >= t0`` (eq 22)."""
    w = r.t >= t0
    k3, b1 = np.array(ctrl.K3), np.array(ctrl.beta1)
    ae = np.maximum(np.abs(r.e[w]), ctrl.e_floor)
    return (k3 * b1 * ae ** (b1 - 1.0) * np.abs(r.edot[w])).max(axis=0)


def peak_torque_after(r, t0: float) -> np.ndarray:
    return np.abs(r.tau[r.t >= t0]).max(axis=0)


_CSS = """body{font:15px/1.5 system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#1b1b1b}h1,h2,h3{line-height:1.2}table{border-collapse:collapse;margin:1em 0;font-size:13px}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}th{background:#f3f3f3}td:first-child,
th:first-child{text-align:left}pre{background:#f6f6f6;padding:1em;overflow:auto;font-size:12px}
figure{margin:1.5em 0}figure img{max-width:100%;height:auto;border:1px solid #eee}figcaption{color:#555;font-size:13px}
.meta{color:#555;font-size:13px}code{background:#f3f3f3;padding:0 .2em}"""


def render_html(markdown_text: str, figures: dict, scenario_toml: str, command: str, title: str) -> str:
    """``report.html``: the report, every figure (PNG, embedded) and the resolved scenario in one
    file that opens offline (no script, no external resource)."""
    import base64
    import html

    import markdown

    from slidingmode import __version__

    body = markdown.markdown(markdown_text, extensions=["tables", "fenced_code"])
    figs = []
    for name, path in sorted(figures.items()):
        if not str(path).endswith(".png"):
            continue
        data = base64.b64encode(open(path, "rb").read()).decode("ascii")
        figs.append(f'<figure><img alt="{html.escape(name)}" src="data:image/png;base64,{data}">'
                    f"<figcaption>{html.escape(name)}</figcaption></figure>")
    meta = (f'<p class="meta">slidingmode {html.escape(__version__)}'
            + (f" &middot; made by <code>{html.escape(command)}</code>" if command else "") + "</p>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{html.escape(title)}</title>"
            f"<style>{_CSS}</style></head><body>{meta}{body}"
            + ("<h2>Figures</h2>" + "".join(figs) if figs else "")
            + f"<h2>The scenario</h2><pre>{html.escape(scenario_toml)}</pre></body></html>\n")
