"""What a user's law leaves unwritten or breaks shows as such in the result: a sliding variable
it never writes is logged as NaN (not as zeros, which read as a run on the manifold from t = 0,
with a reaching time of 0), a NaN that it returns only at an RK trial state, between two
checked instants, is reported with where it can have come from; what its diagnostics() says
reaches report.md."""

import math
import sys

import numpy as np
import pytest

import slidingmode as sm
from slidingmode import metrics

# a PD law that never writes out.s, and returns NaN at the mid-step trial states (t = (k + 1/2) dt)
# after ``after``: the states and torques the loop checks, at the steps' starts, stay finite
LAW = '''
import math
from slidingmode import ControlLaw, Param, kernel


@kernel
def quiet_pd(t, x, g, state, out):
    mid = t * 1e4 - math.floor(t * 1e4 + 1e-6) > 0.25
    for i in range(x.q.shape[0]):
        out.u[i] = x.qddr[i] - 20.0 * (x.qd[i] - x.qdr[i]) - 100.0 * (x.q[i] - x.qr[i])
        if mid and t > g.after[i]:
            out.u[i] = math.nan
        out.diag[i] = max(out.diag[i], abs(out.u[i]))


class QuietPD(ControlLaw):
    id = "quiet_pd"
    params = (Param("after", "time after which the law fails at trial states (s)", constraint=">= 0",
                    tune=False),)
    kernel = quiet_pd
    diag_per_joint = 1

    def diagnostics(self, diag, n):
        return {"peak_u": diag.tolist(), "note": None}
'''


@pytest.fixture
def quiet_pd(tmp_path, monkeypatch):
    (tmp_path / "quiet_law.py").write_text(LAW)
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        from quiet_law import QuietPD

        yield QuietPD
    finally:
        sys.modules.pop("quiet_law", None)


def _run(law, horizon=0.05):
    arm = sm.TwoLinkArm()
    return sm.simulate(sm.TruePlant(arm), arm, law, sm.Reference.sun2022(), q0=[0.8, 1.5], qd0=[-1.0, 1.0],
                       horizon=horizon)


def test_an_unwritten_sliding_variable_is_nan_and_a_nan_inside_a_step_is_named(quiet_pd):
    r = _run(quiet_pd(after=1e9))
    assert np.isfinite(r.q).all() and np.abs(r.e[-1]).max() < np.abs(r.e[0]).max()
    assert np.isnan(r.s).all()  # never written: no sliding variable, not S = 0
    assert math.isnan(metrics.reaching_time(r))  # was 0.0: "on the manifold from the start"
    qr, qdr, qddr = sm.Reference.sun2022()(0.0)  # the law's u at t = 0, one of the values its peak is over
    u0 = qddr - 20.0 * (np.array([-1.0, 1.0]) - qdr) - 100.0 * (np.array([0.8, 1.5]) - qr)
    assert np.all(np.array(r.diagnostics["peak_u"]) >= np.abs(u0)) and np.isfinite(r.diagnostics["peak_u"]).all()
    # the law fails at the trial states after 0.02 s: the state at 0.0201 s is the first non-finite
    with pytest.raises(sm.SimulationDivergedError) as info:
        _run(quiet_pd(after=0.02))
    d = info.value
    assert d.step == 201 and d.t == pytest.approx(0.0201) and d.bound is None and not math.isfinite(d.value)
    assert d.signal in ("position", "velocity")
    assert ("became non-finite; at t = 0.02 s the state and the torque were finite, so a derivative in the step "
            "from there was not (the law's torque or the observer's output at a trial state, or the plant's "
            "acceleration)") in str(d), str(d)


def test_a_law_without_a_surface_logs_none():
    """The built-in open-loop law declares no sliding variable: its log says so."""
    arm = sm.TwoLinkArm()
    r = sm.simulate(sm.TruePlant(arm), arm, sm.ZeroTorque(2), sm.Reference.constant([0.0, 0.0]), q0=[0.1, -0.2],
                    qd0=[0.0, 0.0], horizon=0.01)
    assert np.isnan(r.s).all() and math.isnan(metrics.reaching_time(r))


def test_a_users_diagnostics_reach_the_report(quiet_pd, tmp_path):
    from slidingmode.experiment import run_scenario
    from slidingmode.report import render
    from slidingmode.scenario import scenario_from_dict
    from tests.conftest import short_sun2022_dict

    d = short_sun2022_dict(0.02, ("rnftsmc",))
    d["controllers"] = [{"id": "q", "label": "quiet PD", "law": "quiet_law:QuietPD", "after": [1e9, 1e9]}]
    d["figures"]["controllers"] = ["q"]
    run = run_scenario(scenario_from_dict(d, folder=tmp_path), theory=False)
    peak = run.results["q"].diagnostics["peak_u"]
    text = render(run)
    assert "## What the laws report (their diagnostics)" in text
    assert f"- quiet PD: peak_u = {peak[0]:.6g} / {peak[1]:.6g}; note = -" in text.splitlines()
