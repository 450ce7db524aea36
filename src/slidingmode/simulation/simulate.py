"""``simulate(...)``: one closed-loop run of a true plant under a controller (and observer)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from slidingmode._validate import ParameterError, integer, joint_vector, nonnegative, positive
from slidingmode.observers import NoObserver
from slidingmode.plants.true_plant import TruePlant
from slidingmode.reference import Reference
from slidingmode.simulation.compose import compiled_loop

METHODS = {"rk4": 0, "euler": 1}


class SimulationDivergedError(RuntimeError):
    """The closed loop produced a non-finite or runaway state; the message says when and where."""

    def __init__(self, message: str, t: float, joint: int, value: float):
        super().__init__(message)
        self.t = t
        self.joint = joint
        self.value = value


@dataclass(frozen=True)
class SimOptions:
    """How to integrate.

    - ``dt``: fixed step (s). The paper's 100 Hz disturbance needs ``dt <= 1e-4``.
    - ``method``: ``"rk4"`` (default) or ``"euler"``.
    - ``control_period``: ``None`` for continuous-time control (controller and observer
      evaluated at every RK stage, the reference mode); a period (s) that is a whole multiple
      of ``dt`` for sampled-data control with a zero-order hold.
    - ``log_interval``: logging period (s), a whole multiple of ``dt`` (default 1 ms).
    - ``max_abs``: a joint position or velocity beyond this stops the run as diverged.

    Realism of the control (all off by default, so the paper's reading is unchanged):

    - ``torque_limit``: actuator saturation ``|tau_i| <= limit`` (N m; a number or one per joint);
    - the following need sampled control (``control_period``): ``delay`` (the torque computed at
      an instant is applied from the next one: a one-sample computation delay; zero torque
      before the first), ``q_noise`` (sd of Gaussian noise on the measured q, rad, seeded by
      ``seed``), ``q_quantum`` (encoder resolution, rad: the measured q is the angle rounded to
      it, plus the noise), ``velocity_filter`` (a time constant, s: the controller's velocity is
      the difference of successive measured angles through a first-order low-pass filter, from
      0 at the first instant, instead of the true velocity). The observer sees the same
      measurements and the computed (saturated) torque.
    """

    dt: float = 1e-4
    method: str = "rk4"
    control_period: float | None = None
    log_interval: float = 1e-3
    max_abs: float = 1e6
    torque_limit: float | tuple | None = None
    delay: bool = False
    q_noise: float | tuple = 0.0
    q_quantum: float | tuple = 0.0
    velocity_filter: float | None = None
    seed: int = 0

    def __post_init__(self):
        object.__setattr__(self, "dt", positive("dt", self.dt))
        if self.method not in METHODS:
            raise ParameterError(f"method must be one of {sorted(METHODS)}, got {self.method!r}")
        if self.control_period is not None:
            object.__setattr__(self, "control_period", positive("control_period", self.control_period))
            self.steps_per("control_period", self.control_period)
        object.__setattr__(self, "log_interval", positive("log_interval", self.log_interval))
        self.steps_per("log_interval", self.log_interval)
        object.__setattr__(self, "max_abs", positive("max_abs", self.max_abs))
        for name in ("torque_limit", "q_noise", "q_quantum"):
            if isinstance(getattr(self, name), list | np.ndarray):
                object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        if not isinstance(self.delay, bool):
            raise ParameterError(f"delay must be true or false, got {self.delay!r}")
        integer("seed", self.seed)
        if self.velocity_filter is not None:
            object.__setattr__(self, "velocity_filter", nonnegative("velocity_filter", self.velocity_filter))
        for name in ("q_noise", "q_quantum"):
            for i, v in enumerate(np.atleast_1d(getattr(self, name))):
                nonnegative(f"{name}[{i}]" if np.ndim(getattr(self, name)) else name, v)
        if self.torque_limit is not None:
            for i, v in enumerate(np.atleast_1d(self.torque_limit)):
                positive(f"torque_limit[{i}]" if np.ndim(self.torque_limit) else "torque_limit", v)
        if self.measures() or self.delay:
            if self.control_period is None:
                raise ParameterError("delay, q_noise, q_quantum and velocity_filter need sampled control: "
                                     "set control_period (a whole multiple of dt)")

    def measures(self) -> bool:
        """Whether the controller sees a measured state rather than the true one."""
        return bool(np.any(np.asarray(self.q_noise) > 0) or np.any(np.asarray(self.q_quantum) > 0)
                    or self.velocity_filter is not None)

    def knobs(self, n: int) -> np.ndarray:
        """The realism settings as the loop's ``knobs`` array (see the loop's ``run``)."""
        limit = np.inf if self.torque_limit is None else self.torque_limit
        return np.concatenate([
            [float(self.measures()), -1.0 if self.velocity_filter is None else self.velocity_filter,
             float(self.delay), float(self.seed)],
            joint_vector("q_quantum", self.q_quantum, n), joint_vector("q_noise", self.q_noise, n),
            np.broadcast_to(np.asarray(limit, dtype=float), (n,)) if self.torque_limit is None
            else joint_vector("torque_limit", self.torque_limit, n),
        ]).astype(np.float64)

    def steps_per(self, name: str, period: float) -> int:
        k = period / self.dt
        kr = round(k)
        if kr < 1 or not math.isclose(k, kr, rel_tol=1e-9, abs_tol=1e-9):
            raise ParameterError(f"{name} must be a whole multiple of dt = {self.dt!r}, got {period!r}")
        return kr


@dataclass
class SimulationResult:
    """Everything a run logged; time is axis 0 of every array, joints the last axis.

    ``gamma`` is the true lumped uncertainty of eq (3), ``Gamma = M0 qdd + C0 qd + G0 - tau``,
    so that ``gamma - gamma_hat`` is the observer error of eq (37).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    tau: np.ndarray
    s: np.ndarray
    gamma_hat: np.ndarray
    gamma: np.ndarray
    z: np.ndarray
    xc: np.ndarray
    stats: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)

    @property
    def e(self) -> np.ndarray:
        return self.q - self.q_ref

    @property
    def edot(self) -> np.ndarray:
        return self.qd - self.qd_ref

    @property
    def n_joints(self) -> int:
        return self.q.shape[1]


def loop_spec(plant, nominal, controller, reference, observer) -> tuple[dict, tuple[int, int, int, int]]:
    """The kernels and sizes ``(n, nz, nc, ws)`` that pick the compiled loop of a run."""
    n = plant.n_joints
    kernels = {
        "true_forward": plant.model.forward_kernel,
        "nominal_dynamics": nominal.kernel,
        "friction": plant.friction.kernel,
        "disturbance": plant.disturbance.kernel,
        "reference": reference.kernel,
        "control_law": controller.kernel,
        "observer_output": observer.output_kernel,
        "observer_deriv": observer.deriv_kernel,
    }
    return kernels, (n, observer.n_state, controller.n_state, max(controller.work_size, 1) * n)


def check_run(plant, nominal, controller, reference, observer, q0, qd0, horizon, options: SimOptions):
    """Validate one run's arguments before any work: returns ``(observer, q0, qd0, horizon,
    nsteps, log_every, ctrl_every)`` (``ctrl_every = 0``: continuous-time control)."""
    n = plant.n_joints
    observer = observer or NoObserver(n)
    if not isinstance(plant, TruePlant):
        raise ParameterError(f"plant must be a TruePlant, got {type(plant).__name__}")
    if nominal.n_joints != n:
        raise ParameterError(f"nominal model has {nominal.n_joints} joints, the plant has {n}")
    if controller.n_joints != n:
        raise ParameterError(f"controller has {controller.n_joints} joints, the plant has {n}")
    reference.check_joints(n)
    if observer.n_state not in (0, n):
        raise ParameterError(f"observer has {observer.n_state} joints, the plant has {n}")
    q0 = np.array(joint_vector("q0", q0, n))
    qd0 = np.array(joint_vector("qd0", qd0, n))
    horizon = positive("horizon", horizon)
    nsteps = options.steps_per("horizon", horizon)
    log_every = options.steps_per("log_interval", options.log_interval)
    ctrl_every = 0 if options.control_period is None else options.steps_per("control_period", options.control_period)
    return observer, q0, qd0, horizon, nsteps, log_every, ctrl_every


def simulate(
    plant: TruePlant,
    nominal,
    controller,
    reference: Reference,
    *,
    q0,
    qd0,
    horizon: float,
    observer=None,
    options: SimOptions | None = None,
    t0: float = 0.0,
) -> SimulationResult:
    """Run the closed loop ``plant <- tau = controller(nominal, reference, observer)``.

    The controller and observer see only ``nominal``; ``plant`` (with its friction,
    disturbance and events) is the truth. Raises :class:`SimulationDivergedError` if the state
    becomes non-finite or exceeds ``options.max_abs``.
    """
    options = options or SimOptions()
    observer, q0, qd0, horizon, nsteps, log_every, ctrl_every = check_run(
        plant, nominal, controller, reference, observer, q0, qd0, horizon, options)
    n = plant.n_joints
    models = plant.models()
    P_true = np.ascontiguousarray(np.stack([m.pack() for m in models]))
    event_steps = plant.event_steps(options.dt)
    kernels, sizes = loop_spec(plant, nominal, controller, reference, observer)
    nz, nd = observer.n_state, controller.n_diag
    t_build = time.perf_counter()
    run = compiled_loop(kernels, sizes)
    x0 = np.concatenate([q0, qd0, observer.initial_state(q0, qd0), controller.initial_state(q0, qd0)])
    nlog = nsteps // log_every + 1 + (1 if nsteps % log_every else 0)
    nx = x0.shape[0]
    L_t = np.zeros(nlog)
    L_x = np.zeros((nlog, nx))
    L_ref = np.zeros((nlog, 3, n))
    L_tau, L_s, L_gh, L_gamma, L_qdd = (np.zeros((nlog, n)) for _ in range(5))
    diag = np.zeros(nd)
    args = (x0, float(t0), options.dt, nsteps, METHODS[options.method], ctrl_every, log_every, P_true, event_steps,
            nominal.pack(), plant.friction.pack(), plant.disturbance.pack(), reference.pack(), controller.pack(),
            observer.pack(), options.max_abs, L_t, L_x, L_ref, L_tau, L_s, L_gh, L_gamma, L_qdd, diag, options.knobs(n))
    misses = sum(run.stats.cache_misses.values())
    hits = sum(run.stats.cache_hits.values())
    t_start = time.perf_counter()
    status, step, index, value = run(*args)
    t_end = time.perf_counter()
    compiled_now = sum(run.stats.cache_misses.values()) > misses
    if status != 0:
        t_fail = t0 + step * options.dt
        what = "position" if index < n else ("velocity" if index < 2 * n else "internal state")
        joint = index % n + 1 if index < 2 * n else index - 2 * n + 1
        reason = "became non-finite" if status == 1 else f"exceeded max_abs = {options.max_abs:g}"
        raise SimulationDivergedError(
            f"simulation diverged at t = {t_fail:.6g} s: {what} of joint {joint} {reason} (value {value!r})",
            t_fail, joint, value,
        )
    return SimulationResult(
        t=L_t, q=L_x[:, :n], qd=L_x[:, n:2 * n], qdd=L_qdd,
        q_ref=L_ref[:, 0], qd_ref=L_ref[:, 1], qdd_ref=L_ref[:, 2],
        tau=L_tau, s=L_s, gamma_hat=L_gh, gamma=L_gamma,
        z=L_x[:, 2 * n:2 * n + nz], xc=L_x[:, 2 * n + nz:],
        stats={
            "steps": nsteps, "dt": options.dt, "sim_seconds": horizon, "wall_seconds": t_end - t_start,
            "setup_seconds": t_start - t_build, "compiled": bool(compiled_now),
            "cache_hit": sum(run.stats.cache_hits.values()) > hits, "method": options.method,
            "control_period": options.control_period, "log_interval": options.log_interval,
        },
        diagnostics=controller.diagnostics(diag) if hasattr(controller, "diagnostics") else {},
    )
