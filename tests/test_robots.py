"""The compiled serial-chain kernel against Pinocchio, and the paper's arm three ways."""

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from slidingmode.plants import TwoLinkArm  # noqa: E402
from slidingmode.robots import arm2_pinocchio, chain_from_pinocchio, load_robot, pinocchio_model  # noqa: E402


def _models():
    arm = TwoLinkArm()
    return {
        "arm2": (arm2_pinocchio(arm), chain_from_pinocchio(arm2_pinocchio(arm), "arm2")),
        "panda": (pinocchio_model("panda"), load_robot("panda")),
        "ur5": (pinocchio_model("ur5"), load_robot("ur5")),
    }


MODELS = _models()


def _rel(a, b):
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)


@pytest.mark.parametrize("name", list(MODELS))
def test_chain_kernel_matches_pinocchio(name):
    model, chain = MODELS[name]
    data = model.createData()
    rng = np.random.default_rng(11)
    n = chain.n_joints
    assert n == model.nv == {"arm2": 2, "panda": 7, "ur5": 6}[name]
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, n)
        qd = rng.uniform(-3, 3, n)
        tau = rng.uniform(-20, 20, n)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(model, data, q, qd)
        qdd = pin.aba(model, data, q, qd, tau)
        Mk, hk = chain.mass_matrix(q), chain.bias(q, qd)
        assert _rel(Mk, M) < 1e-12
        assert _rel(hk, h) < 1e-12
        for route in ("aba", "crba"):  # the true plant's two kernels: ABA, CRBA + Cholesky
            assert _rel(chain.with_params(forward_algorithm=route).forward(q, qd, tau), qdd) < 1e-12, route


def test_paper_arm_analytic_pinocchio_and_chain_agree():
    arm = TwoLinkArm()
    model, chain = MODELS["arm2"]
    data = model.createData()
    rng = np.random.default_rng(3)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.uniform(-3, 3, 2)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(model, data, q, qd)
        assert _rel(arm.mass_matrix(q), M) < 1e-12
        assert _rel(arm.bias(q, qd), h) < 1e-12
        assert _rel(chain.mass_matrix(q), M) < 1e-12


def test_payload_and_inertia_scale():
    model, chain = MODELS["ur5"]
    q = np.full(6, 0.3)
    # +20 % on every inertia: M scales by 1.2 exactly (no armature on the UR5 model)
    assert np.allclose(chain.scaled(1.2).mass_matrix(q), 1.2 * chain.mass_matrix(q), rtol=1e-12)
    # a point payload at the last frame's origin: Pinocchio with the same mass appended agrees
    m2 = model.copy()
    m2.inertias[6] = m2.inertias[6] + pin.Inertia(2.0, np.zeros(3), np.zeros((3, 3)))
    d2 = m2.createData()
    M = pin.crba(m2, d2, q)
    M = np.triu(M) + np.triu(M, 1).T
    assert _rel(chain.with_params(payload_mass=2.0).mass_matrix(q), M) < 1e-12
    with pytest.raises(ValueError, match=r"unknown parameter 'm2' of a SerialChain; known: forward_algorithm, "):
        chain.with_params(m2=3.0)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_robot_scenario_loads_round_trips_and_rnftsmc_converges(name):
    import tomllib

    from slidingmode import metrics
    from slidingmode.scenario import dump_toml, load_scenario, scenario_from_dict
    from slidingmode.simulation import simulate

    sc = load_scenario(name)
    assert sc.nominal.n_joints == {"panda": 7, "ur5": 6}[name] and sc.nominal.inertia_scale == 1.2
    text = dump_toml(sc)
    assert dump_toml(scenario_from_dict(tomllib.loads(text), name)) == text
    spec = sc.controller("rnftsmc")
    r = simulate(sc.plant, sc.nominal, spec.controller, sc.reference, q0=sc.q0, qd0=sc.qd0, horizon=sc.horizon,
                 observer=spec.observer, options=sc.options)
    # converges despite +20 % inertia error, friction, disturbance and the 2 kg payload at t = 5 s
    assert np.abs(r.e[r.t >= 9.0]).max() < 1e-3
    assert metrics.max_abs_error(r, 5.0).max() < 0.05
    # and the payload really acted: the NDOB's estimate of joint 2's lumped uncertainty moved
    k = np.searchsorted(r.t, 5.0)
    assert abs(r.gamma_hat[k + 500, 1] - r.gamma_hat[k - 1, 1]) > 1.0


mujoco = pytest.importorskip("mujoco")


def test_mujoco_agrees_with_the_analytic_arm_and_with_pinocchio():
    from slidingmode.plants.mujoco_plant import arm2_mjcf, mass_and_bias, robot_mujoco_model

    rng = np.random.default_rng(5)
    arm = TwoLinkArm()
    m = mujoco.MjModel.from_xml_string(arm2_mjcf(arm))
    d = mujoco.MjData(m)
    for _ in range(100):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
        M, h = mass_and_bias(m, d, q, qd)
        assert _rel(M, arm.mass_matrix(q)) < 1e-12
        assert _rel(h, arm.bias(q, qd)) < 1e-12
    for name in ("panda", "ur5"):
        mm = robot_mujoco_model(name)
        dd = mujoco.MjData(mm)
        pm, _chain = MODELS[name]
        pd = pm.createData()
        assert mm.nv == pm.nv
        for _ in range(100):
            q, qd = rng.uniform(-np.pi, np.pi, pm.nq), rng.uniform(-3, 3, pm.nv)
            M, h = mass_and_bias(mm, dd, q, qd)
            Mp = pin.crba(pm, pd, q)
            Mp = np.triu(Mp) + np.triu(Mp, 1).T
            assert _rel(M, Mp) < 1e-12, name
            assert _rel(h, pin.nonLinearEffects(pm, pd, q, qd)) < 1e-12, name


def test_sun2022_on_mujoco_matches_our_sampled_loop(sun2022):
    from slidingmode import metrics
    from slidingmode.simulation import SimOptions, simulate
    from slidingmode.simulation.mujoco_sim import simulate_mujoco

    spec = sun2022.controller("rnftsmc")
    kw = dict(q0=sun2022.q0, qd0=sun2022.qd0, horizon=3.0, observer=spec.observer,
              options=SimOptions(control_period=1e-3))
    a = simulate(sun2022.plant, sun2022.nominal, spec.controller, sun2022.reference, **kw)
    m = simulate_mujoco(sun2022.plant, sun2022.nominal, spec.controller, sun2022.reference, **kw)
    assert m.stats["engine"] == "mujoco" and m.t.shape == a.t.shape
    # same model, same sampled control, different integrator details: IAE within 0.1 %
    np.testing.assert_allclose(metrics.iae(m), metrics.iae(a), rtol=1e-3)
    assert np.abs(m.q - a.q).max() < 1e-3


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_chain_mjcf_agrees_with_pinocchio_and_with_the_kernel_when_perturbed(name):
    """Our MJCF of a chain (the model MuJoCo simulates as a true plant) against Pinocchio on the
    URDF's chain, and, scaled and with a payload, against our RNEA kernel."""
    from slidingmode.plants.mujoco_plant import chain_mjcf, mass_and_bias

    rng = np.random.default_rng(11)
    pm, chain = MODELS[name]
    pd = pm.createData()
    perturbed = chain.with_params(inertia_scale=1.2, payload_mass=2.0, payload_com=(0.0, 0.0, 0.05))
    for c, check in ((chain, "pinocchio"), (perturbed, "kernel")):
        mm = mujoco.MjModel.from_xml_string(chain_mjcf(c))
        dd = mujoco.MjData(mm)
        for _ in range(100):
            q, qd = rng.uniform(-np.pi, np.pi, pm.nq), rng.uniform(-3, 3, pm.nv)
            M, h = mass_and_bias(mm, dd, q, qd)
            if check == "pinocchio":
                Mp = pin.crba(pm, pd, q)
                Mp, hp = np.triu(Mp) + np.triu(Mp, 1).T, pin.nonLinearEffects(pm, pd, q, qd)
            else:
                Mp, hp = c.mass_matrix(q), c.bias(q, qd)
            assert _rel(M, Mp) < 1e-12, (name, check)
            assert _rel(h, hp) < 1e-12, (name, check)


def test_panda_on_mujoco_matches_our_sampled_loop():
    """The panda scenario (payload event included) with MuJoCo as the true plant against our loop
    with the same 1 kHz sampled control."""
    from dataclasses import replace

    from slidingmode import metrics
    from slidingmode.scenario import load_scenario
    from slidingmode.simulation import simulate
    from slidingmode.simulation.mujoco_sim import simulate_mujoco

    sc = load_scenario("panda")
    spec = sc.controller("rnftsmc")
    # at the scenario's dt = 1 ms MuJoCo's held friction and disturbance cost up to 34 % of joint
    # 7's (tiny) IAE; at 0.2 ms both integrators have converged to within 2 %
    opts = replace(sc.options, dt=2e-4, control_period=1e-3)
    kw = dict(q0=sc.q0, qd0=sc.qd0, horizon=6.0, observer=spec.observer, options=opts)
    a = simulate(sc.plant, sc.nominal, spec.controller, sc.reference, **kw)
    m = simulate_mujoco(sc.plant, sc.nominal, spec.controller, sc.reference, **kw)
    assert sc.plant.events[0].time < 6.0  # the payload lands inside the run
    np.testing.assert_allclose(metrics.iae(m), metrics.iae(a), rtol=3e-2)
    assert np.abs(m.q - a.q).max() < 5e-4


def test_crba_keeps_the_rotational_inertia_of_a_massless_link():
    """A link with inertia but no mass (a frame carrying a rotor, say): the CRBA route must agree
    with the ABA route and with Pinocchio."""
    from dataclasses import replace

    _, chain = MODELS["ur5"]
    links = list(chain.links)
    links[-1] = replace(links[-1], mass=0.0, inertia=(0.02, 0.0, 0.0, 0.0, 0.03, 0.0, 0.0, 0.0, 0.04))
    massless = replace(chain, links=tuple(links))
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, qd, tau = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-3, 3, 6), rng.uniform(-20, 20, 6)
        a = massless.with_params(forward_algorithm="aba").forward(q, qd, tau)
        c = massless.with_params(forward_algorithm="crba").forward(q, qd, tau)
        assert _rel(c, a) < 1e-12


def test_the_mujoco_comparison_runs_our_loop_with_sampled_control(sun2022):
    """``reproduce --mujoco``: the comparison's run on our loop samples the control, so it needs
    a loop compiled for sampled control (the scenario's own runs are continuous: that loop is
    refused, as it once was here)."""
    from dataclasses import replace

    from slidingmode import metrics
    from slidingmode.experiment import mujoco_comparison

    out = mujoco_comparison(replace(sun2022, horizon=0.3))
    assert set(out) == {"analytic_sampled", "mujoco"}
    # a run of the comparison that diverges says which one (the CLI then writes the controllers' files)
    from slidingmode.errors import SimulationDivergedError

    hot = replace(sun2022, horizon=0.3, options=replace(sun2022.options, max_torque=1.0))
    with pytest.raises(SimulationDivergedError, match=r"^controller 'rnftsmc', MuJoCo comparison \(our loop, "
                       r"dt = 0.0001 s\): simulation diverged at t = 0 s: torque of joint \d exceeded max_torque = 1 "
                       ) as info:
        mujoco_comparison(hot)
    assert info.value.controller == "rnftsmc" and info.value.signal == "torque" and info.value.t == 0.0
    assert out["analytic_sampled"].stats["control_period"] == 1e-3
    np.testing.assert_allclose(metrics.iae(out["mujoco"]), metrics.iae(out["analytic_sampled"]), rtol=1e-2)

    # the report's table: "after the load step" is after the scenario's load step (10 s, past
    # this 0.3 s run: NaN, as in metrics.csv), not the whole run's max, and never an error
    from types import SimpleNamespace

    from slidingmode.report import engine_section

    short = replace(sun2022, horizon=0.3)
    assert short.after == 10.0
    rows = [ln for ln in engine_section(SimpleNamespace(engines=out, results={}, scenario=short)) if ln.startswith("| our")]
    assert rows and all(ln.split("|")[4].strip() == "nan / nan" for ln in rows), rows
    early = replace(short, metrics=replace(short.metrics, after=0.1))
    rows = [ln for ln in engine_section(SimpleNamespace(engines=out, results={}, scenario=early)) if ln.startswith("| our")]
    want = metrics.max_abs_error(out["analytic_sampled"], 0.1)
    assert rows[0].split("|")[4].strip() == " / ".join(f"{v:.4g}" for v in want)


def test_the_mujoco_comparison_runs_the_controller_it_is_given(sun2022, tmp_path):
    """``--mujoco-controller ID``: another of the scenario's controllers on MuJoCo, named by its
    label in the report's section; an id the scenario lacks is one line before any work."""
    import subprocess
    import sys
    from dataclasses import replace
    from types import SimpleNamespace

    from slidingmode import metrics
    from slidingmode.experiment import mujoco_comparison
    from slidingmode.report import engine_section

    short = replace(sun2022, horizon=0.05)
    out = mujoco_comparison(short, "ctc_pd")
    assert {r.stats["controller"] for r in out.values()} == {"ctc_pd"}
    np.testing.assert_allclose(metrics.iae(out["mujoco"]), metrics.iae(out["analytic_sampled"]), rtol=1e-2)
    text = engine_section(SimpleNamespace(engines=out, results={}, scenario=short))
    assert text[0].startswith("Computed-torque PD. MuJoCo steps the arm"), text[0]
    res = subprocess.run([sys.executable, "-m", "slidingmode.cli", "run", "sun2022", "--mujoco-controller", "ctcpd",
                          "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and not (tmp_path / "o").exists()
    assert res.stderr.strip().splitlines() == [
        "slidingmode: error: --mujoco compares the controller 'ctcpd', which scenario 'sun2022' does not have (did "
        "you mean 'ctc_pd'?); it has rnftsmc, nftsmc, nftsmc_bl, tsmc, yang2011, boukattaya2018, ctc_pd, smc"], res.stderr
