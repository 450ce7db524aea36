"""The closed loop with MuJoCo as the true plant (``simulate_mujoco``).

MuJoCo steps the arm with its own integrator at ``options.dt`` (its ``timestep``); the
controller and observer run at ``options.control_period`` (a zero-order hold, required here:
MuJoCo's integrator cannot call back into the controller at its inner stages), exactly as in
:func:`~slidingmode.simulation.simulate`'s sampled mode: the control law and the observer are the
same compiled kernels, called from Python once per control step, and their states advance by
forward Euler over the period. Friction and the disturbance are the plant's own components,
evaluated once per MuJoCo step from the current state and time and applied as generalised forces
(``qfrc_applied``), so inside one MuJoCo RK4 step they are held, unlike in our RK4, which
evaluates them at every stage. Timed events rebuild the MuJoCo model from the changed arm at the
step boundary and carry the state over.

Supported plants: the paper's two-link arm (:class:`~slidingmode.plants.TwoLinkArm`) and any
:class:`~slidingmode.plants.chain.SerialChain` (the Panda, the UR5), each through our own MJCF
(:func:`~slidingmode.plants.mujoco_plant.plant_mjcf`); a payload event rebuilds the chain's model.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from slidingmode.errors import ParameterError
from slidingmode.kernels import compiled, kernel
from slidingmode.plants.disturbance import sinusoid_sum
from slidingmode.plants.friction import ViscousCoulombFriction, viscous_coulomb
from slidingmode.plants.joints import trig
from slidingmode.plants.mujoco_plant import _mujoco, plant_mjcf
from slidingmode.simulation.simulate import SimOptions, SimulationDivergedError, SimulationResult, check_run


@kernel
def _applied(t, q, qd, g_fr, p_dist, l_dist, tau, fr, d, out):
    """``out = tau + tau_d(t) - F(q, qd)``: the generalised force MuJoCo applies this step."""
    viscous_coulomb(q, qd, g_fr, fr)
    sinusoid_sum(t, p_dist, l_dist, d)
    for i in range(q.shape[0]):
        out[i] = tau[i] + d[i] - fr[i]


def simulate_mujoco(plant, nominal, controller, reference, *, q0, qd0, horizon: float, observer=None,
                    options: SimOptions | None = None, integrator: str = "RK4") -> SimulationResult:
    """Run the closed loop on MuJoCo. ``options.control_period`` defaults to 1 ms here."""
    mujoco = _mujoco()
    options = options or SimOptions(control_period=1e-3)
    if options.control_period is None:
        options = replace(options, control_period=max(options.dt, 1e-3))
    if options.measures() or options.delay or options.torque_limit is not None:
        raise ParameterError("simulate_mujoco does not model delay, sensor noise, quantization, velocity "
                             "filtering or torque limits yet; use simulate for those")
    controller, observer, q0, qd0, horizon, nsteps, log_every, ctrl_every = check_run(
        plant, nominal, controller, reference, observer, q0, qd0, horizon, options)
    n = plant.n_joints
    dt = options.dt
    models = plant.models()
    event_steps = list(plant.event_steps(dt))

    def build(arm):
        m = mujoco.MjModel.from_xml_string(plant_mjcf(arm, dt, integrator))
        return m, mujoco.MjData(m)

    plant_mjcf(models[0], dt, integrator)  # an unsupported model type is an error before any work

    model, data = build(models[0])
    data.qpos[:] = q0
    data.qvel[:] = qd0
    from slidingmode.control.base import evaluate
    from slidingmode.observers.base import Estimate, ObserverSignals
    from slidingmode.params import Component

    if not isinstance(plant.friction, ViscousCoulombFriction):
        raise ParameterError("simulate_mujoco applies the viscous-Coulomb friction of eq (48) only", "friction",
                             "ViscousCoulombFriction", type(plant.friction).__name__)
    g_nom = nominal.gains() if isinstance(nominal, Component) else nominal.pack()
    g_fr, p_dist = plant.friction.gains(n), plant.disturbance.pack()
    l_dist = np.array(plant.disturbance.layout(), dtype=np.int64)
    nom_k = compiled(type(nominal).dynamics if isinstance(nominal, Component) else type(nominal).kernel)
    kern = observer.kernels()
    obs_out = compiled(kern["output"]) if kern else None
    obs_der = compiled(kern["deriv"]) if kern else None
    g_obs = observer.gains(n)
    z = observer.initial_state(q0, qd0).astype(float)
    qr0, qdr0, _ = reference(0.0)
    xc = controller.initial_state(q0, qd0, qr0, qdr0).astype(float)
    M0, h0, gh, qdu = np.zeros((n, n)), np.zeros(n), np.zeros(n), np.zeros(n)
    tau, s = np.zeros(n), np.zeros(n)
    work = np.zeros(n * (n + 2))
    diag = np.zeros(controller.n_diag(n))
    fr, d, applied = np.zeros(n), np.zeros(n), np.zeros(n)
    applied_k = compiled(_applied)
    accel = observer.estimate == "acceleration"
    nlog = nsteps // log_every + 1
    L = {k: np.zeros((nlog, n)) for k in ("q", "qd", "qdd", "qr", "qdr", "qddr", "tau", "s", "gh", "gamma")}
    L_t, L_z, L_xc = np.zeros(nlog), np.zeros((nlog, z.size)), np.zeros((nlog, xc.size))
    ev, ilog = 0, 0
    wall0 = time.perf_counter()
    for k in range(nsteps + 1):
        t = k * dt
        while ev < len(event_steps) and event_steps[ev] <= k:
            ev += 1
            qpos, qvel = data.qpos.copy(), data.qvel.copy()
            model, data = build(models[ev])
            data.qpos[:], data.qvel[:], data.time = qpos, qvel, t
        q, qd = data.qpos.copy(), data.qvel.copy()
        state = np.concatenate([q, qd])
        bad_mask = ~np.isfinite(state) | (np.abs(state) > options.max_abs)
        if bad_mask.any():
            bad = int(np.argmax(bad_mask))
            value = float(state[bad])
            raise SimulationDivergedError(f"MuJoCo simulation diverged at t = {t:.6g} s: "
                                          f"{'position' if bad < n else 'velocity'} of joint {bad % n + 1} "
                                          f"is {value!r}", t=t, step=k, signal="position" if bad < n else "velocity",
                                          index=bad % n + 1, value=value, bound=options.max_abs)
        instant = k % ctrl_every == 0 and k < nsteps
        if instant or k % log_every == 0:
            qr, qdr, qddr = reference(t)
            qdu[:] = qd
            gh[:] = 0.0
            if obs_out is not None:
                obs_out(t, q, qd, g_obs, z, Estimate(gh, qdu))
            nom_k(q, trig(q), qdu, g_nom, M0, h0)
            if accel:
                gh[:] = M0 @ gh
        if instant:
            from slidingmode.control.base import Signals

            x = Signals(q, qdu, qr, qdr, qddr, M0, h0, gh, options.control_period, work)
            res = evaluate(controller, t, x, xc, diag)
            tau[:] = np.clip(res.tau, -np.inf, np.inf)
            s[:] = res.s
            Tc = dt * ctrl_every
            if obs_der is not None:
                dz = np.zeros_like(z)
                obs_der(t, ObserverSignals(q, qd, qdu, tau, M0, h0, gh, work), g_obs, z, dz)
                z += Tc * dz
            xc += Tc * res.dxc
        if k % log_every == 0:
            applied_k(t, q, qd, g_fr, p_dist, l_dist, tau, fr, d, applied)
            data.qfrc_applied[:] = applied
            mujoco.mj_forward(model, data)
            qdd = data.qacc.copy()
            L_t[ilog] = t
            for key, v in (("q", q), ("qd", qd), ("qdd", qdd), ("qr", qr), ("qdr", qdr), ("qddr", qddr),
                           ("tau", tau), ("s", s), ("gh", gh)):
                L[key][ilog] = v
            L["gamma"][ilog] = M0 @ qdd + h0 - tau  # eq (3)
            L_z[ilog], L_xc[ilog] = z, xc
            ilog += 1
        if k == nsteps:
            break
        applied_k(t, q, qd, g_fr, p_dist, l_dist, tau, fr, d, applied)
        data.qfrc_applied[:] = applied
        mujoco.mj_step(model, data)
    wall = time.perf_counter() - wall0
    return SimulationResult(
        t=L_t, q=L["q"], qd=L["qd"], qdd=L["qdd"], q_ref=L["qr"], qd_ref=L["qdr"], qdd_ref=L["qddr"],
        tau=L["tau"], s=L["s"], gamma_hat=L["gh"], gamma=L["gamma"], z=L_z, xc=L_xc,
        stats={"steps": nsteps, "dt": dt, "sim_seconds": horizon, "wall_seconds": wall, "engine": "mujoco",
               "mujoco_version": mujoco.__version__, "integrator": integrator,
               "control_period": options.control_period, "log_interval": options.log_interval},
        diagnostics=controller.diagnostics(diag, n), joint_types=plant.joint_types,
    )

