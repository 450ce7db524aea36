"""``simulate(...)``: one closed-loop run of a true plant under a controller (and observer)."""

from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass, field

import numpy as np
from numba.core.errors import NumbaError

from slidingmode._validate import integer, joint_vector, nonnegative, positive, scalar
from slidingmode.errors import ParameterError, SimulationDivergedError
from slidingmode.observers import NoObserver, Observer
from slidingmode.plants.true_plant import TruePlant
from slidingmode.simulation._optimize import loop_transforms_once
from slidingmode.simulation.compose import Loop, compile_error, compile_lock, compiled_loop

METHODS = {"rk4": 0, "euler": 1}
SIGNALS = ("position", "velocity", "observer state", "controller state", "torque")  # the loop's divergence kinds


@dataclass(frozen=True)
class SimOptions:
    """How to integrate.

    - ``dt``: fixed step (s). The paper's 100 Hz disturbance needs ``dt <= 1e-4``.
    - ``method``: ``"rk4"`` (default) or ``"euler"``.
    - ``control_period``: ``None`` for continuous-time control (controller and observer
      evaluated at every RK stage, the reference mode); a period (s) that is a whole multiple
      of ``dt`` for sampled-data control with a zero-order hold.
    - ``log_interval``: logging period (s), a whole multiple of ``dt`` (default 1 ms). The log
      always holds the first and the last instant (one longer than the horizon logs just those:
      metrics are computed on the log, so they are then coarse). A log that would not fit in half
      of the machine's memory is refused before the run.
    - Divergence bounds, checked after every step (a non-finite value always stops the run):
      ``max_abs`` for joint positions and velocities, ``max_state`` for observer and controller
      states, ``max_torque`` for the torque.

    Realism of the control (all off by default, so the paper's reading is unchanged):

    - ``torque_limit``: actuator saturation ``|tau_i| <= limit`` (N m; a number or one per joint);
    - the following need sampled control (``control_period``): ``delay`` (the torque computed at
      an instant is applied from the next one: a one-sample computation delay; zero torque
      before the first), ``q_noise`` (sd of Gaussian noise on the measured q, rad, seeded by
      ``seed``, an integer in [0, 2**32 - 1]), ``q_quantum`` (encoder resolution, rad: the measured q is the angle rounded to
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
    max_state: float = 1e12
    max_torque: float = 1e9
    torque_limit: float | tuple | None = None
    delay: bool = False
    q_noise: float | tuple = 0.0
    q_quantum: float | tuple = 0.0
    velocity_filter: float | None = None
    seed: int = 0

    def __post_init__(self):
        object.__setattr__(self, "dt", positive("dt", self.dt))
        if not isinstance(self.method, str) or self.method not in METHODS:
            from slidingmode.params import did_you_mean

            raise ParameterError(f"method must be one of {sorted(METHODS)}, got {self.method!r}"
                                 f"{did_you_mean(self.method, METHODS)}", "method", "rk4 or euler", self.method)
        if self.control_period is not None:
            object.__setattr__(self, "control_period", positive("control_period", self.control_period))
            self.steps_per("control_period", self.control_period)
        object.__setattr__(self, "log_interval", positive("log_interval", self.log_interval))
        self.steps_per("log_interval", self.log_interval)
        for name in ("max_abs", "max_state", "max_torque"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        for name in ("torque_limit", "q_noise", "q_quantum"):  # a number, or one per joint
            v = getattr(self, name)
            if v is not None or name != "torque_limit":
                object.__setattr__(self, name, joint_vector(name, v) if isinstance(v, list | tuple | np.ndarray)
                                   else scalar(name, v))
        if not isinstance(self.delay, bool | np.bool_):
            raise ParameterError(f"delay must be true or false, got {self.delay!r}", "delay", "a boolean", self.delay)
        object.__setattr__(self, "delay", bool(self.delay))
        # the compiled loop seeds NumPy's generator with a 32-bit integer: a larger seed would
        # give the noise of another seed without a word (2**32 that of 0)
        integer("seed", self.seed, 0, 2**32 - 1)
        if self.velocity_filter is not None:
            object.__setattr__(self, "velocity_filter", nonnegative("velocity_filter", self.velocity_filter))
        for name in ("q_noise", "q_quantum"):
            for i, v in enumerate(np.atleast_1d(getattr(self, name))):
                nonnegative(f"{name}[{i}]" if np.ndim(getattr(self, name)) else name, v)
        if self.torque_limit is not None:
            for i, v in enumerate(np.atleast_1d(self.torque_limit)):
                positive(f"torque_limit[{i}]" if np.ndim(self.torque_limit) else "torque_limit", v)
        if (self.measures() or self.delay) and self.control_period is None:
            raise ParameterError("delay, q_noise, q_quantum and velocity_filter need sampled control: set "
                                 "control_period (a whole multiple of dt)", "control_period", "set", None)

    @property
    def sampled(self) -> bool:
        """Whether the control is sampled (zero-order hold) rather than computed at every stage."""
        return self.control_period is not None

    def measures(self) -> bool:
        """Whether the controller sees a measured state rather than the true one."""
        return bool(np.any(np.asarray(self.q_noise) > 0) or np.any(np.asarray(self.q_quantum) > 0)
                    or self.velocity_filter is not None)

    def knobs(self, n: int) -> np.ndarray:
        """The realism settings as the loop's ``knobs`` array: measuring, velocity filter (-1:
        none), delay, seed, then ``q_quantum``, ``q_noise`` and the torque limits per joint."""
        limit = (np.full(n, np.inf) if self.torque_limit is None
                 else np.array(joint_vector("torque_limit", self.torque_limit, n)))
        return np.concatenate([
            [float(self.measures()), -1.0 if self.velocity_filter is None else self.velocity_filter,
             float(self.delay), float(self.seed)],
            joint_vector("q_quantum", self.q_quantum, n), joint_vector("q_noise", self.q_noise, n), limit,
        ]).astype(np.float64)

    def limits(self) -> np.ndarray:
        return np.array([self.max_abs, self.max_state, self.max_torque], dtype=np.float64)

    def check_log(self, horizon: float, n: int) -> None:
        """Refuse a log of ``n`` joints over ``horizon`` that would not fit in half of this
        machine's memory (a horizon of 1e12 s at 1 ms), before it is allocated. (A log interval
        longer than the horizon is a log of the first and the last instant: a short run's.)"""
        rows = math.floor(horizon / self.log_interval) + 2
        need = rows * (1 + 11 * n) * 8  # the time, the state and the logged signals, in float64
        try:
            have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        except (AttributeError, ValueError, OSError):  # not on this platform
            return
        if need > have / 2:
            raise ParameterError(f"horizon: a log of {rows:.3g} instants would take about {need / 2**30:.3g} GiB, more "
                                 f"than half of this machine's {have / 2**30:.3g} GiB; raise log_interval (now "
                                 f"{self.log_interval:g} s) or shorten the horizon, got {horizon!r}", "horizon",
                                 "a log that fits in memory", horizon)

    def steps_per(self, name: str, period: float) -> int:
        k = period / self.dt
        kr = round(k)
        if kr < 1 or not math.isclose(k, kr, rel_tol=1e-9, abs_tol=1e-9):
            raise ParameterError(f"{name} must be a whole multiple of dt = {self.dt!r}, got {period!r}", name,
                                 "a whole multiple of dt", period)
        return kr


@dataclass
class SimulationResult:
    """Everything a run logged; time is axis 0 of every array, joints the last axis.

    ``gamma`` is the true lumped uncertainty of eq (3), ``Gamma = M0 qdd + C0 qd + G0 - tau``,
    so that ``gamma - gamma_hat`` is the observer error of eq (37). ``z`` is the observer's state,
    ``xc`` the controller's (e.g. adaptive gains). ``joint_types``: the plant's, per joint
    ``"revolute"``, ``"continuous"`` or ``"prismatic"`` (the units of its signals: rad or m, N m
    or N; given empty, all revolute).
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
    joint_types: tuple = ()

    def __post_init__(self):
        self.joint_types = tuple(self.joint_types) or ("revolute",) * self.q.shape[1]
        if len(self.joint_types) != self.q.shape[1]:
            raise ValueError(f"joint_types has {len(self.joint_types)} entries for {self.q.shape[1]} joints")

    @property
    def e(self) -> np.ndarray:
        return self.q - self.q_ref

    @property
    def edot(self) -> np.ndarray:
        return self.qd - self.qd_ref

    @property
    def n_joints(self) -> int:
        return self.q.shape[1]

    def to_xarray(self):
        """Every logged signal as an ``xarray.Dataset`` (dims ``time``, ``joint``; units and long names)."""
        from slidingmode.results import result_dataset

        return result_dataset(self)

    def plot(self, signals=("q", "e", "tau", "s"), **kwargs):
        """A figure of the logged signals (see :func:`slidingmode.plotting.plot_result`)."""
        from slidingmode.plotting import plot_result

        return plot_result(self, signals, **kwargs)


def check_run(plant, nominal, controller, reference, observer, q0, qd0, horizon, options: SimOptions):
    """Validate one run's arguments before any work: returns ``(controller, observer, q0, qd0,
    horizon, nsteps, log_every, ctrl_every)`` (``ctrl_every = 0``: continuous-time control), the
    components resolved to the plant's joint count."""
    from slidingmode.control import ControlLaw

    if not isinstance(plant, TruePlant):
        raise ParameterError(f"plant must be a TruePlant, got {type(plant).__name__}", "plant", "a TruePlant", plant)
    n = plant.n_joints
    if not isinstance(getattr(nominal, "n_joints", None), int) or not hasattr(nominal, "with_params"):
        hint = " (the nominal model is the TruePlant's model, or a copy the controller knows)" \
            if isinstance(nominal, TruePlant) else ""
        raise ParameterError(f"nominal must be an arm model (e.g. slidingmode.TwoLinkArm, or a robot's SerialChain), "
                             f"got {type(nominal).__name__}{hint}", "nominal", "an arm model", nominal)
    if nominal.n_joints != n:
        raise ParameterError(f"nominal model has {getattr(nominal, 'n_joints', None)} joints, the plant has {n}",
                             "nominal", f"{n} joints", nominal)
    if not isinstance(controller, ControlLaw):
        raise ParameterError(f"controller must be a slidingmode ControlLaw, got {type(controller).__name__}",
                             "controller", "a ControlLaw", controller)
    controller = _resolved("controller", controller, n)
    observer = NoObserver() if observer is None else observer
    if not isinstance(observer, Observer):
        raise ParameterError(f"observer must be a slidingmode Observer or None, got {type(observer).__name__}",
                             "observer", "an Observer", observer)
    observer = _resolved("observer", observer, n)
    from slidingmode.reference import Reference

    if not isinstance(reference, Reference):
        raise ParameterError(f"reference must be a slidingmode.Reference (e.g. Reference.sun2022()), got "
                             f"{type(reference).__name__}", "reference", "a Reference", reference)
    reference.check_joints(n)
    mode = "sampled" if options.sampled else "continuous"
    if mode not in controller.modes:
        raise ParameterError(f"the law {type(controller).__name__} is defined for {' and '.join(controller.modes)} "
                             f"control only, and this run's control is {mode}", "control_period", controller.modes,
                             options.control_period)
    q0 = np.array(joint_vector("q0", q0, n))
    qd0 = np.array(joint_vector("qd0", qd0, n))
    horizon = positive("horizon", horizon)
    nsteps = options.steps_per("horizon", horizon)
    log_every = options.steps_per("log_interval", options.log_interval)
    options.check_log(horizon, n)
    ctrl_every = 0 if options.control_period is None else options.steps_per("control_period", options.control_period)
    return controller, observer, q0, qd0, horizon, nsteps, log_every, ctrl_every


def _initial_state(component, size: int, *args) -> np.ndarray:
    """``component.initial_state(*args)``, checked before any work: ``size`` finite numbers (its
    state's size), one line naming the component otherwise."""
    from slidingmode.params import kind_name

    try:
        x = np.asarray(component.initial_state(*args), dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{kind_name(type(component))}.initial_state() must return {size} numbers, and it "
                             f"raised {type(exc).__name__}: {exc}", "initial_state", f"{size} numbers", None) from None
    if x.shape != (size,):
        raise ParameterError(f"{kind_name(type(component))}.initial_state() must return {size} numbers (its state's "
                             f"size), got shape {x.shape}", "initial_state", f"{size} numbers", x.shape)
    if not np.all(np.isfinite(x)):
        raise ParameterError(f"{kind_name(type(component))}.initial_state() must return finite numbers, got "
                             f"{x.tolist()}", "initial_state", "finite", x.tolist())
    return x


def _resolved(field: str, component, n: int):
    """``component.resolved(n)``, its error naming the argument."""
    try:
        return component.resolved(n)
    except ParameterError as exc:
        raise ParameterError(f"{field}: {exc}", field, exc.constraint, exc.value) from None


def own_loop(plant, nominal, controller, reference, observer, options: SimOptions) -> Loop:
    """The loop a run compiles when it is not given a shared one."""
    return Loop.of(plant, nominal, controller, reference, observer, sampled=options.sampled,
                   rk4=options.method == "rk4")


def simulate(
    plant: TruePlant,
    nominal,
    controller,
    reference,
    *,
    q0,
    qd0,
    horizon: float,
    observer=None,
    options: SimOptions | None = None,
    t0: float = 0.0,
    loop: Loop | None = None,
) -> SimulationResult:
    """Run the closed loop ``plant <- tau = controller(nominal, reference, observer)``.

    The controller and observer see only ``nominal``; ``plant`` (with its friction,
    disturbance and events) is the truth. Raises :class:`SimulationDivergedError` (when, what,
    which joint or state, the value) if a state, the torque, the observer's or the controller's
    state becomes non-finite or exceeds its bound in ``options``. Ctrl-C (or any exception in
    this thread) stops the compiled loop at its next step.

    ``loop``: a shared compiled loop (:meth:`Loop.union`) that holds this run's law and observer,
    e.g. one for every controller of a batch; by default the run's own (:meth:`Loop.of`). The
    result is the same either way.
    """
    options = SimOptions() if options is None else options
    if not isinstance(options, SimOptions):
        raise ParameterError(f"options must be a slidingmode.SimOptions (e.g. SimOptions(dt=1e-4)), got "
                             f"{type(options).__name__}", "options", "a SimOptions", options)
    t0 = scalar("t0", t0)
    controller, observer, q0, qd0, horizon, nsteps, log_every, ctrl_every = check_run(
        plant, nominal, controller, reference, observer, q0, qd0, horizon, options)
    n = plant.n_joints
    own = own_loop(plant, nominal, controller, reference, observer, options)
    if loop is None:
        loop = own
    elif not isinstance(loop, Loop):
        raise ParameterError(f"loop must be a slidingmode.simulation.Loop or None, got {type(loop).__name__}",
                             "loop", "a Loop", loop)
    elif not loop.covers(own):
        raise ParameterError(f"loop does not hold this run's components: {loop.mismatch(own)} (build it with "
                             "Loop.union of this run's Loop.of)", "loop", "covers the run", None)
    P_true = np.ascontiguousarray(np.stack([m.pack() for m in plant.models()]))
    event_steps = plant.event_steps(options.dt)
    nz, nc, nd, _ = loop.sizes
    NZ, NC = max(nz, 1), max(nc, 1)
    z0 = np.zeros(NZ)
    z0[:observer.n_state(n)] = _initial_state(observer, observer.n_state(n), q0, qd0)
    qr0, qdr0, _ = reference(t0)
    xc0 = np.zeros(NC)
    xc0[:controller.n_state(n)] = _initial_state(controller, controller.n_state(n), q0, qd0, qr0, qdr0)
    nlog = nsteps // log_every + 1 + (1 if nsteps % log_every else 0)
    t_build = time.perf_counter()
    module = compiled_loop(loop)
    law, obs = loop.law_index(controller), loop.observer_index(observer)
    G = module.Params(
        nominal.pack(), plant.friction.gains(n),
        tuple(_law_gains(controller if k == law else s.component, n) for k, s in enumerate(loop.laws)),
        tuple((observer if k == obs else s.component).gains(n) for k, s in enumerate(loop.observers)),
        reference.pack(), plant.disturbance.pack())
    x0 = np.concatenate([q0, qd0, z0, xc0]).astype(float)
    nx = x0.shape[0]
    bounds = np.array([options.max_abs] * (2 * n) + [options.max_state] * (NZ + NC) + [options.max_torque])
    L_t, L_x, L_sig = np.zeros(nlog), np.zeros((nlog, nx)), np.zeros((nlog, len(module.LOGGED), n))
    diag, diag_log = np.zeros(max(nd, 1)), np.zeros(max(nd, 1))
    stop = np.zeros(1)
    run = module.run
    args = [float(t0), options.dt, nsteps, ctrl_every, log_every, P_true, event_steps, G, bounds, options.knobs(n), stop,
            x0, L_t, L_x, L_sig, diag, diag_log, law, obs]
    misses = sum(run.stats.cache_misses.values())
    hits = sum(run.stats.cache_hits.values())
    if not run.signatures:  # compile or load here, where Ctrl-C can interrupt it, not in the loop's thread
        with compile_lock(module):  # another process compiling this loop now: wait, then load its machine code
            t_compile = time.perf_counter()
            try:
                with loop_transforms_once(run.py_func.__qualname__):
                    run(*args[:2], 0, *args[3:])
            except (NumbaError, NotImplementedError) as exc:  # numba's "no definition for lowering" too
                raise compile_error(exc, loop) from exc
            t_compile = time.perf_counter() - t_compile
        diag[:] = 0.0  # the compiling call's first stage may have counted in the law's diagnostics
    compiled_now = sum(run.stats.cache_misses.values()) > misses
    if compiled_now:
        from slidingmode.feedback import record_compile

        record_compile(loop, t_compile)
    t_start = time.perf_counter()
    status, step, index, value = _interruptible(run, args, stop)
    t_end = time.perf_counter()
    if status == 1:
        raise _diverged(t0 + step * options.dt, step, index, value, n, NZ, NC, options, plant.joint_types)
    if status == 2:
        raise KeyboardInterrupt("simulation stopped")
    rows = {name: L_sig[:, k] for k, name in enumerate(module.LOGGED)}
    return SimulationResult(
        t=L_t, q=L_x[:, :n], qd=L_x[:, n:2 * n], qdd=rows["qdd"],
        q_ref=rows["qr"], qd_ref=rows["qdr"], qdd_ref=rows["qddr"],
        tau=rows["tau"], s=rows["s"], gamma_hat=rows["gh"], gamma=rows["gamma"],
        z=L_x[:, 2 * n:2 * n + observer.n_state(n)], xc=L_x[:, 2 * n + NZ:2 * n + NZ + controller.n_state(n)],
        stats={
            "steps": nsteps, "dt": options.dt, "sim_seconds": horizon, "wall_seconds": t_end - t_start,
            "setup_seconds": t_start - t_build, "compiled": bool(compiled_now),
            "cache_hit": sum(run.stats.cache_hits.values()) > hits, "method": options.method,
            "control_period": options.control_period, "log_interval": options.log_interval,
        },
        diagnostics=controller.diagnostics(diag[:controller.n_diag(n)], n), joint_types=plant.joint_types,
    )


def _law_gains(law, n: int) -> tuple:
    """What a law slot receives: the gains of each of its parts, in evaluation order."""
    return tuple(c.gains(n) for _, c in law.parts())


def _diverged(t, step, index, value, n, nz, nc, options, joint_types=()) -> SimulationDivergedError:
    """The loop's divergence report (an index into the state, then the torque) as an exception.
    The message calls a prismatic joint's torque its force (``signal`` stays ``"torque"``)."""
    if index < 2 * n:
        kind, i, bound, name = (0 if index < n else 1), index % n, options.max_abs, "max_abs"
    elif index < 2 * n + nz + nc:
        kind = 2 if index < 2 * n + nz else 3
        i = index - 2 * n - (0 if kind == 2 else nz)
        bound, name = options.max_state, "max_state"
    else:
        kind, i, bound, name = 4, index - 2 * n - nz - nc, options.max_torque, "max_torque"
    what = SIGNALS[kind]
    prismatic = kind == 4 and i < len(joint_types) and joint_types[i] == "prismatic"
    where = f"{'force' if prismatic else what} of joint {i + 1}" if kind in (0, 1, 4) else f"{what} {i + 1}"
    finite = math.isfinite(value)
    reason = f"exceeded {name} = {bound:g}" if finite else "became non-finite"
    if not finite and kind != 4 and step > 0:
        # the check before this step passed: the state and the torque at its start were finite
        reason += (f"; at t = {t - options.dt:.6g} s the state and the torque were finite, so a derivative in the step "
                   "from there was not (the law's torque or the observer's output at a trial state, or the plant's "
                   "acceleration)")
    return SimulationDivergedError(f"simulation diverged at t = {t:.6g} s: {where} {reason} (value {value!r})",
                                   t=t, step=step, signal=what, index=i + 1, value=value,
                                   bound=bound if finite else None)


def _interruptible(run, args, stop):
    """Run the compiled loop (which holds no GIL) in a thread, so that this thread stays free to
    take Ctrl-C or SIGTERM: on any exception here the loop is asked to stop (it checks every
    step) and the exception goes on once it has."""
    if threading.current_thread() is not threading.main_thread():
        return run(*args)
    box: dict = {}

    def target():
        try:
            box["out"] = run(*args)
        except BaseException as exc:  # handed to the calling thread
            box["err"] = exc

    th = threading.Thread(target=target, name="slidingmode-loop", daemon=True)
    th.start()
    try:
        while th.is_alive():
            th.join(0.2)
    except BaseException:
        stop[0] = 1.0
        th.join()
        raise
    if "err" in box:
        raise box["err"]
    return box["out"]


__all__ = ["Loop", "SimOptions", "SimulationDivergedError", "SimulationResult", "check_run", "own_loop", "simulate"]
