"""report.md and the theory it quotes: verdicts computed from metrics, eqs (15) and (35) against closed
forms, and the report of the full Sun (2022) run."""

import copy
import math

import numpy as np
import pytest

from slidingmode import theory
from slidingmode.control import NFTSMC, RobustSat, Sign
from slidingmode.report import PAPER_THREE, check_claims, render, steady_error

# Table 1 of the paper: (IAE joint 1, joint 2), (ITAE joint 1, joint 2)
TABLE1 = {
    "boukattaya2018": ((0.3237, 0.4027), (0.6194, 2.6276)),
    "yang2011": ((0.2963, 0.2456), (0.1511, 0.2581)),
    "rnftsmc": ((0.2952, 0.2356), (0.1232, 0.0959)),
}


def _metrics():
    """Synthetic metrics of the paper's three controllers in which every claim of Section 4 holds."""
    a = np.array
    return {
        "rnftsmc": {"iae": a([0.29, 0.23]), "itae": a([0.12, 0.09]), "max_abs_error_after": a([1e-4, 1e-4]),
                    "chattering_index": a([60.0, 70.0]), "steady_error": a([1e-5, 2e-5]), "reaching_time": 0.2},
        "yang2011": {"iae": a([0.30, 0.25]), "itae": a([0.15, 0.26]), "max_abs_error_after": a([3e-4, 1e-3]),
                     "chattering_index": a([50.0, 40.0]), "steady_error": a([2e-4, 1e-3]), "reaching_time": 0.5},
        "boukattaya2018": {"iae": a([0.32, 0.40]), "itae": a([0.62, 2.6]), "max_abs_error_after": a([1e-3, 4e-2]),
                           "chattering_index": a([400.0, 95.0]), "steady_error": a([1e-3, 4e-2]),
                           "reaching_time": 1.0},
    }


def _verdicts(m):
    return {c.statement: c.holds for c in check_claims(m)}


def _find(claims, words):
    hits = [s for s in claims if words in s]
    assert len(hits) == 1, (words, list(claims))
    return hits[0]


OVERSHOOT, STEADY, CHATTER, FASTEST, IAE, ITAE = (
    "smallest overshoot", "steady-state error", "chatter less", "converges fastest", "lowest IAE", "lowest ITAE")


def test_all_claims_hold_on_metrics_built_to_satisfy_them():
    claims = check_claims(_metrics())
    assert len(claims) == 6
    assert all(c.holds is True and c.verdict == "holds" for c in claims), [(c.statement, c.holds) for c in claims]
    for c in claims:
        assert c.source.startswith("Section 4") and c.evidence
    ev = {c.statement: c.evidence for c in claims}
    # the evidence quotes the numbers the verdict was computed from
    assert "boukattaya2018 400 / 95" in ev[_find(ev, CHATTER)]
    assert "rnftsmc 0.29 / 0.23" in ev[_find(ev, IAE)]


# (claim, controller, metric, joint or None for a scalar, new value): each change must make that claim fail
FLIPS = [
    (OVERSHOOT, "rnftsmc", "max_abs_error_after", 1, 5e-3),  # no longer the smallest on joint 2
    (OVERSHOOT, "boukattaya2018", "max_abs_error_after", 0, 2e-4),  # no longer the largest on joint 1
    (STEADY, "yang2011", "steady_error", 0, 1e-6),  # smaller than RNFTSMC's on joint 1
    (CHATTER, "boukattaya2018", "chattering_index", 1, 65.0),  # below RNFTSMC's 70 on joint 2
    (CHATTER, "yang2011", "chattering_index", 0, 450.0),
    (FASTEST, "yang2011", "reaching_time", None, 0.1),
    (FASTEST, "rnftsmc", "reaching_time", None, math.nan),  # RNFTSMC never reaches
    (IAE, "yang2011", "iae", 1, 0.2),
    (IAE, "boukattaya2018", "iae", 0, 0.28),
    (ITAE, "boukattaya2018", "itae", 1, 0.05),
]


@pytest.mark.parametrize("claim, cid, key, joint, value", FLIPS)
def test_one_changed_number_flips_its_claim_and_only_it(claim, cid, key, joint, value):
    m = _metrics()
    before = _verdicts(m)
    changed = copy.deepcopy(m)
    if joint is None:
        changed[cid][key] = value
    else:
        changed[cid][key][joint] = value
    after = _verdicts(changed)
    name = _find(after, claim)
    assert before[name] is True and after[name] is False, (before[name], after[name])
    others = {k: v for k, v in after.items() if k != name}
    assert all(v is True for v in others.values()), others


def test_reaching_time_nan_for_a_rival_is_never_reaching():
    m = _metrics()
    m["yang2011"]["reaching_time"] = math.nan
    m["boukattaya2018"]["reaching_time"] = math.nan
    assert _verdicts(m)[_find(_verdicts(m), FASTEST)] is True


@pytest.mark.parametrize("key, claims", [
    ("max_abs_error_after", (OVERSHOOT,)),  # a run that ends before the load step
    ("iae", (IAE,)),
    ("itae", (ITAE,)),
    ("steady_error", (STEADY,)),
    ("chattering_index", (CHATTER,)),
])
def test_all_nan_metric_cannot_be_checked(key, claims):
    m = _metrics()
    for cid in PAPER_THREE:
        m[cid][key] = np.full(2, np.nan)
    out = {c.statement: c for c in check_claims(m)}
    for words in claims:
        c = out[_find(out, words)]
        assert c.holds is None, (key, c.statement, c.holds)
        assert c.verdict == "cannot be checked on this run"
    untouched = [c for s, c in out.items() if not any(w in s for w in claims)]
    assert all(c.holds is True for c in untouched)


def test_claims_need_the_papers_three_controllers():
    m = _metrics()
    del m["yang2011"]
    assert check_claims(m) == []


# ------------------------------------------------------------------ eq (15)

def _nftsmc(K1, K2, alpha, beta, K=(100.0, 80.0), H=(2.0, 3.0), switching=None):
    return NFTSMC(K1=K1, K2=K2, alpha=alpha, beta=beta, K=K, H=H,
                  switching=RobustSat() if switching is None else switching)


def test_settling_time_eq15_against_the_closed_form():
    """With k1 -> 0 the integrand of eq (15) is k2^{1/b} e^{-1/b}: int_a^E = k2^{1/b} (E^{1-1/b} - a^{1-1/b}) / (1 - 1/b)."""
    k2, b = (1.0, 1.7), (5 / 3, 1.4)
    ctrl = _nftsmc(K1=(1e-12, 1e-12), K2=k2, alpha=(2.0, 2.0), beta=b)
    for joint in (0, 1):
        kk, bb = k2[joint], b[joint]
        p = 1 - 1 / bb
        for E in (0.6, -0.5, 2.0, 1e-3):
            exact = kk ** (1 / bb) * abs(E) ** p / p
            assert theory.settling_time_eq15(ctrl, E, joint) == pytest.approx(exact, rel=1e-6), (joint, E)
        exact = kk ** (1 / bb) * (0.6**p - 1e-4**p) / p
        assert theory.settling_time_eq15(ctrl, 0.6, joint, e_to=1e-4) == pytest.approx(exact, rel=1e-6)
        assert theory.settling_time_eq15(ctrl, 1e-5, joint, e_to=1e-4) == 0.0


def test_settling_time_eq15_is_faster_than_tsmc_eq24():
    """Eq (24): with beta1 = 1/beta and k3 = k2^{-1/beta}, the TSMC time of eq (23), |e|^{1-beta1}/(k3 (1-beta1)),
    exceeds T_nf of eq (15) for k1 > 0; and T_nf decreases as k1 grows."""
    E = 0.6
    times = []
    for k1 in (0.5, 1.0, 4.0):
        ctrl = _nftsmc(K1=(k1, k1), K2=(1.0, 1.3), alpha=(2.0, 2.0), beta=(5 / 3, 5 / 3))
        t_nf = theory.settling_time_eq15(ctrl, E, 1)
        beta1, k3 = 3 / 5, 1.3 ** (-3 / 5)
        t_t = E ** (1 - beta1) / (k3 * (1 - beta1))
        assert 0 < t_nf < t_t
        times.append(t_nf)
    assert times[0] > times[1] > times[2]


# ------------------------------------------------------------------ eq (35)

def test_convergence_region_eq35_by_hand():
    sw = RobustSat(rho=2.0, sigma=0.5, eps=1.0)
    ctrl = _nftsmc(K1=(1.0, 1.0), K2=(1.0, 1.0), alpha=(2.0, 2.0), beta=(5 / 3, 5 / 3), K=(100.0, 80.0),
                   H=(2.0, 3.0), switching=sw)
    # k_min = 80, eta_min = 2, 1 - exp(-eps^rho/sigma) = 1 - exp(-2) = 0.8646647167633873
    # ||M0^-1|| D = 0.2 * 5 = 1: the log argument is 1 - 0.8646647 / 2 = 0.5676676416183064 > 0
    reg = theory.convergence_region(ctrl, 0.2, 5.0)
    arg = 1 - 1.0 * (1 - math.exp(-2.0)) / 2.0
    assert arg == pytest.approx(0.5676676416183064, rel=1e-15)
    assert reg["omega2_log_argument"] == pytest.approx(arg, rel=1e-14)
    assert reg["omega1"] == pytest.approx(1.0 / 80.0, rel=1e-14)
    assert reg["omega2"] == pytest.approx(math.sqrt(-0.5 * math.log(arg)), rel=1e-14)
    assert reg["omega2"] == pytest.approx(0.53208, rel=1e-4)  # sqrt(0.5 * 0.56623), by hand
    assert reg["region"] == pytest.approx(1.0 / 80.0, rel=1e-14)  # the smaller of the two
    # the paper's rho = 1, sigma = eps = 1e-3: 1 - exp(-1) = 0.63212, and with ||M0^-1|| D = 1 the argument is
    # 1 - 0.63212 / 2 = 0.68394, Omega2 = -1e-3 ln(0.68394) = 3.7989e-4 < Omega1 = 1/80: Omega2 is the region
    paper_sw = RobustSat(rho=1.0, sigma=1e-3, eps=1e-3)
    ctrl = _nftsmc(K1=(1.0, 1.0), K2=(1.0, 1.0), alpha=(2.0, 2.0), beta=(5 / 3, 5 / 3), K=(100.0, 80.0),
                   H=(2.0, 3.0), switching=paper_sw)
    reg = theory.convergence_region(ctrl, 0.25, 4.0)
    arg = 1 - (1 - math.exp(-1.0)) / 2.0
    assert reg["omega2_log_argument"] == pytest.approx(arg, rel=1e-14)
    assert reg["omega2"] == pytest.approx(-1e-3 * math.log(arg), rel=1e-12)
    assert reg["omega2"] == pytest.approx(3.7989e-4, rel=1e-4)
    assert reg["omega1"] == pytest.approx(1.0 / 80.0, rel=1e-14)
    assert reg["region"] == reg["omega2"]


def test_convergence_region_omega2_is_nan_when_the_log_argument_is_not_positive():
    ctrl = _nftsmc(K1=(1.0, 1.0), K2=(1.0, 1.0), alpha=(2.0, 2.0), beta=(5 / 3, 5 / 3), K=(100.0, 80.0),
                   H=(2.0, 3.0), switching=RobustSat(rho=1.0, sigma=1e-3, eps=1e-3))
    # 1 - exp(-1) = 0.632; ||M0^-1|| D = 0.5 * 10 = 5: the argument is 1 - 5 * 0.632 / 2 = -0.58 <= 0
    reg = theory.convergence_region(ctrl, 0.5, 10.0)
    assert reg["omega2_log_argument"] == pytest.approx(1 - 5.0 * (1 - math.exp(-1.0)) / 2.0, rel=1e-14)
    assert reg["omega2_log_argument"] < 0
    assert math.isnan(reg["omega2"])
    assert reg["omega1"] == pytest.approx(5.0 / 80.0) and reg["region"] == reg["omega1"]
    # eta_min > ||M0^-1|| D (1 - exp(-eps^rho/sigma)) is the condition for Omega2 to exist
    eta_min = 2.0
    assert 5.0 * (1 - math.exp(-1.0)) > eta_min
    with pytest.raises(TypeError, match="robust sat"):
        theory.convergence_region(_nftsmc(K1=(1.0, 1.0), K2=(1.0, 1.0), alpha=(2.0, 2.0), beta=(5 / 3, 5 / 3),
                                          switching=Sign()), 0.5, 1.0)


# ------------------------------------------------------------------ the report of the full run

def test_report_of_the_paper_run_has_every_verdict_and_table1(sun2022_run):
    text = render(sun2022_run)
    lines = text.splitlines()
    allm = {cid: {**m, "steady_error": steady_error(sun2022_run.results[cid])} for cid, m in sun2022_run.metrics.items()}
    claims = check_claims(allm)
    assert len(claims) == 6
    start = lines.index("## The paper's claims (Section 4) against our metrics")
    end = next(i for i in range(start + 1, len(lines)) if lines[i].startswith("## "))
    verdict_lines = [ln for ln in lines[start:end] if ln.startswith("- **")]
    assert len(verdict_lines) == len(claims)
    for c in claims:
        want = f"- **{c.verdict}** -- {c.statement} ({c.source})."
        assert sum(ln.startswith(want) for ln in verdict_lines) == 1, want
    assert all(v.split("**")[1] in ("holds", "does not hold", "cannot be checked on this run") for v in verdict_lines)
    # Table 1: every row of the paper, with our value and the percent difference, computed here
    for cid, (paper_iae, paper_itae) in TABLE1.items():
        label = sun2022_run.scenario.controller(cid).label
        m = sun2022_run.metrics[cid]
        for j in range(2):
            cells = [f"{m['iae'][j]:.4f}", f"{paper_iae[j]}", f"{100 * (m['iae'][j] - paper_iae[j]) / paper_iae[j]:+.1f} %",
                     f"{m['itae'][j]:.4f}", f"{paper_itae[j]}",
                     f"{100 * (m['itae'][j] - paper_itae[j]) / paper_itae[j]:+.1f} %"]
            row = f"| {label} | {j + 1} | " + " | ".join(cells) + " |"
            assert row in lines, row
    # every controller of the run has its rows; the reconstructions are labelled as such
    for spec in sun2022_run.scenario.controllers:
        assert sum(ln.startswith(f"| {spec.label} | ") for ln in lines) == 2, spec.id
    assert "(reconstruction)" in sun2022_run.scenario.controller("yang2011").label
    assert "(reconstruction)" in sun2022_run.scenario.controller("boukattaya2018").label
    assert "## The singularity of conventional TSMC (Remark 1)" in text



def test_the_terminal_table_and_table1_csv_compare_with_the_paper_where_the_report_does(sun2022_run):
    """One rule for report.md, table1.csv and the table printed by run/reproduce: a row has the
    paper's numbers (and the terminal a percent difference) only while the controller's setup is
    the paper's. The same results under a scenario that differs in its horizon (part of every
    controller's setup) have none, and the printed table then has no paper or diff columns."""
    import dataclasses
    import tomllib

    from slidingmode.experiment import format_table, table1_rows
    from slidingmode.scenario import dump_toml, scenario_from_dict

    rows = {(r["controller"], r["joint"]): r for r in table1_rows(sun2022_run)}
    printed = format_table(list(rows.values())).splitlines()
    assert printed[0].split() == ["controller", "joint", "IAE", "paper", "diff", "ITAE", "paper", "diff"]
    for cid, (paper_iae, paper_itae) in TABLE1.items():
        m = sun2022_run.metrics[cid]
        for j in range(2):
            r = rows[cid, j + 1]
            assert (r["paper_iae"], r["paper_itae"]) == (paper_iae[j], paper_itae[j])
            pct = f"{100 * (m['iae'][j] - paper_iae[j]) / paper_iae[j]:+.1f}%"
            assert any(ln.split()[:5] == [cid + "*" * (cid != "rnftsmc"), str(j + 1), f"{m['iae'][j]:.4f}",
                                          f"{paper_iae[j]:.6g}", pct] for ln in printed), (cid, j, printed)
    d = tomllib.loads(dump_toml(sun2022_run.scenario))
    d["simulation"]["horizon"] = 19.0
    edited = dataclasses.replace(sun2022_run, scenario=scenario_from_dict(d, "edited"))
    assert "`simulation.horizon`" in render(edited) and "| paper |" not in render(edited)
    rows = table1_rows(edited)
    assert rows and all(r["paper_iae"] is None and r["paper_itae"] is None for r in rows)
    printed = format_table(rows).splitlines()
    assert printed[0].split() == ["controller", "joint", "IAE", "ITAE"]
    assert not any("%" in ln for ln in printed), printed

def test_the_theory_runs_share_the_scenarios_loop_and_the_nominal_one_is_undisturbed(sun2022):
    """reproduce compiles one loop: the theory's runs must share the controllers' (a plant
    without disturbance terms has another layout, so another loop, 16-20 s of compile). The
    nominal run's disturbance is the scenario's scaled to zero: exactly 0 at every time."""
    from slidingmode.experiment import scenario_jobs
    from slidingmode.simulation import shared_loops
    from slidingmode.simulation.compose import loop_source

    jobs = theory.theory_jobs(sun2022)
    quiet = jobs["nominal"].plant.disturbance
    for t in (0.0, 0.00123, 0.3, 7.7, 19.99):
        assert np.all(quiet(t, 2) == 0.0)
    everything = [*scenario_jobs(sun2022, sun2022.controllers), *jobs.values()]
    assert len({loop_source(lp)[0] for lp in shared_loops(everything)}) == 1


def test_rnftsmc_with_any_switching_function_gets_a_report_that_says_what_does_not_apply(tmp_path):
    """Every law is documented to take any switching function: a run of rnftsmc with each one
    ends with a report, the bounds of eqs (35)/(45) (for the robust sat of eq 26) marked not
    applicable rather than failing. One scenario per case with the same controllers in the same
    order (only which one is ``rnftsmc`` changes), so every case runs the same compiled loop."""
    import tomllib
    from importlib import resources

    from slidingmode.experiment import run_scenario, write_outputs
    from slidingmode.params import registry
    from slidingmode.scenario import scenario_from_dict

    base = tomllib.loads(resources.files("slidingmode.scenarios").joinpath("sun2022.toml").read_text())
    template = next(c for c in base["controllers"] if c["id"] == "rnftsmc")
    names = sorted(k for k, c in registry("switching").items() if c.__module__.startswith("slidingmode."))
    assert {"sign", "sat", "robust_sat", "tanh", "fraction"} <= set(names)
    base["simulation"]["horizon"] = 0.02
    base["plant"]["events"][0]["time"] = 0.01
    base["metrics"]["after"] = 0.01
    base.pop("sweep", None)
    for chosen in names:
        d = copy.deepcopy(base)
        d["controllers"] = []
        for name in names:
            c = copy.deepcopy(template)
            c.pop("paper", None)
            c.update({"id": "rnftsmc" if name == chosen else f"with_{name}", "label": name, "switching": {"type": name}})
            d["controllers"].append(c)
        d["figures"] = {"controllers": ["rnftsmc"]}
        run = run_scenario(scenario_from_dict(d, f"switching-{chosen}"), theory=True, workers=1)
        assert set(run.results) == {"rnftsmc", *(f"with_{n}" for n in names if n != chosen)}, run.failed
        report = write_outputs(run, tmp_path / chosen, figures=False)["report"].read_text()
        assert "### Reaching time, eq (14), nominal case" in report  # eq (14) is for sign: always computed
        na = "Not applicable: eqs (35) and (45) are for the robust sat of eq (26); rnftsmc uses"
        assert (na in report) == (chosen != "robust_sat"), (chosen, report)


def test_a_reaching_time_bound_is_judged_within_the_log_resolution():
    """The measured reaching time is the first logged time after which ||S|| stays small: the true
    one lies up to one log interval before it. With a coarse log (0.1 s) a bound of 0.05 s against
    a measured 0.1 s was reported as 'does not hold'."""
    from slidingmode.report import _reaching_verdict

    assert _reaching_verdict(0.1, 0.05, 0.1) == "cannot be decided at the log resolution of 100 ms"
    assert _reaching_verdict(0.1, 0.1, 0.1) == "holds"
    assert _reaching_verdict(0.3, 0.15, 0.1) == "does not hold"
    assert _reaching_verdict(0.0101, 0.01, 0.001) == "cannot be decided at the log resolution of 1 ms"


def test_the_report_says_how_the_runs_were_simulated(sun2022):
    """A sampled run's report did not say that its control was sampled, delayed, noisy or
    saturated: the sentence under the title says so (units per joint)."""
    from dataclasses import replace

    from slidingmode.report import simulation_text

    assert simulation_text(sun2022) == ("Simulated over 20 s with RK4 at dt = 0.0001 s, control at every integration "
                                        "stage (continuous-time), logged every 0.001 s.")
    opts = replace(sun2022.options, control_period=2e-3, delay=True, q_quantum=1e-5, q_noise=(1e-4, 2e-4), seed=7,
                   velocity_filter=5e-3, torque_limit=(20.0, 5.0), method="euler", log_interval=2e-3)
    assert simulation_text(replace(sun2022, options=opts, horizon=1.0)) == (
        "Simulated over 1 s with forward Euler at dt = 0.0001 s, control sampled every 0.002 s (zero-order hold; the "
        "torque applied one sample late, encoder resolution 1e-05 rad, noise on q of sd 0.0001 / 0.0002 rad (seed 7), "
        "velocity from the measured angles through a 0.005 s filter), torques saturated at 20 / 5 N m, logged every "
        "0.002 s.")
