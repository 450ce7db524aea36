"""The closed loop, compiled: one RK4 (or Euler) run of a true plant under a controller and an
observer, logged every ``log_every`` steps.

This module is the template of every compiled loop. The block between the ``slots`` markers
names the components: :mod:`slidingmode.simulation.compose` writes a copy of this file with that
block replaced by the components of a simulation (their kernels, the sizes, and the structure
that is compiled in as constants) and numba caches the copy. As written here the block holds
the paper's run -- RNFTSMC (eq 41) with the NDOB (eq 36) on the two-link arm of eq (47) with
friction (48), the disturbance (49) and the reference of Section 4 -- so this file is itself a
working loop. ``slidingmode loop show SCENARIO`` prints the loop of a scenario.

One evaluation of the closed loop (:func:`stage`, called from one place in :func:`run`, so its
code is compiled and inlined once), at every RK stage for continuous-time control:

1. the state ``(q, qd, z, xc)`` (views of the integrator's trial state); ``cos`` and ``sin`` of
   the joint angles, once for both models;
2. what the controller sees: the true ``q``, ``qd`` or, with sampled control and a sensor model,
   the measured ones; the reference at ``t``;
3. the observer's output: ``gamma_hat`` and the velocity the controller uses;
4. the nominal model ``M0``, ``h0`` at that state; the law's commanded acceleration ``u``; the
   torque ``tau = M0 u + h0 - gamma_hat`` (applied here, for every law), saturated;
5. the observer's derivative under that torque;
6. the true plant: friction, disturbance, forward dynamics: ``qdd``.

Structure is a compile-time constant (the sizes, the reference's and the disturbance's layouts,
the control mode, the integration method, which kernels), values are not (gains, masses,
amplitudes, the initial state: they arrive as named tuples built in Python): runs that differ
only in values share one compiled loop. A loop may hold several laws and observers, picked per
run by index (``law``, ``obs``), so every controller of a scenario runs in one compilation.

Divergence: after every step the state and the step's torque are checked against ``bounds``
(one per state entry, then the torque's): a non-finite value or one beyond its bound stops the
run, which returns where and when. A stop requested from another thread (``stop[0] != 0``, e.g.
on Ctrl-C) ends the run at the next step.
"""

import collections
import math

import numpy as np
from numba import njit

from slidingmode.control.base import LawOutput, Signals
from slidingmode.kernels import kernel
from slidingmode.linalg import matvec
from slidingmode.observers.base import Estimate, ObserverSignals
from slidingmode.plants.joints import joint_trig
from slidingmode.simulation._borrow import atomic_read, borrow_all, segment, stack_matrix, stack_rows, stack_zeros

# --- slots: from here to the end marker, compose writes the components of a simulation ---
# isort: split
from slidingmode.control.base import ReachingOutput, Sliding, State, SurfaceOutput  # noqa: E402
from slidingmode.control.reaching import sun26_reaching  # noqa: E402
from slidingmode.control.surfaces import nftsm_surface  # noqa: E402
from slidingmode.control.switching import robust_sat_switch  # noqa: E402
from slidingmode.observers.ndob import ndob_deriv, ndob_output  # noqa: E402
from slidingmode.plants.arm2 import TwoLinkArm, arm2_dynamics, arm2_forward  # noqa: E402
from slidingmode.plants.disturbance import sinusoid_sum  # noqa: E402
from slidingmode.plants.friction import viscous_coulomb  # noqa: E402
from slidingmode.reference import exp_sine_reference  # noqa: E402

nominal_dynamics = arm2_dynamics
true_forward = arm2_forward
friction = viscous_coulomb
reference = exp_sine_reference
disturbance = sinusoid_sum

N = 2  # joints
NZ = 2  # observer states (the largest of the loop's observers; at least 1)
NC = 1  # controller states (the largest of the loop's laws; at least 1)
SAMPLED = False  # sampled-data control (zero-order hold) instead of control at every RK stage
RK4 = True  # classical RK4, else forward Euler
LAYOUT_REFERENCE = (2, 2, 0, 1, 2, 0, 1, 0, 0, 0, 0)  # see slidingmode.reference.exp_sine_reference
LAYOUT_DISTURBANCE = (3, 2, 0, 1, 1, 0, 1, 1)  # see slidingmode.plants.disturbance.sinusoid_sum
LAW_TORQUE = (False,)  # per law: it writes the torque itself
OBS_ACCEL = (False, False)  # per observer: its estimate is an acceleration (the loop applies M0)
RUNTIME = False  # numba's runtime: code from outside the package, which may allocate

TwoLinkArmGains = TwoLinkArm.Gains


@kernel
def nominal_params(p):
    """The packed parameters as the kernel receives them."""
    return TwoLinkArmGains(p[0], p[1], p[2], p[3], p[4], p[5], p[6])


@kernel
def true_params(p):
    """The packed parameters as the kernel receives them."""
    return TwoLinkArmGains(p[0], p[1], p[2], p[3], p[4], p[5], p[6])


@kernel
def law_0(t, x, g, xc, dxc, out):
    """NFTSMC: surface NFTSMSurface, switching RobustSat, reaching Sun26Reaching; u = (qdd_d - R) - phi."""
    phi, sw, r = stack_zeros(N, 1), stack_zeros(N, 1), stack_zeros(N, 1)  # on the stack
    gs = stack_zeros(0, 1)
    nftsm_surface(t, x, g[0], State(segment(xc, 0, 0), segment(dxc, 0, 0)),
                  SurfaceOutput(out.s, gs, phi, segment(out.diag, 0, 0)))
    robust_sat_switch(out.s, g[1], sw)
    sun26_reaching(t, x, g[2], Sliding(out.s, gs, sw),
                   State(segment(xc, 0, 0), segment(dxc, 0, 0)), ReachingOutput(r, segment(out.diag, 0, 0)))
    for i in range(N):
        out.u[i] = (x.qddr[i] - r[i]) - phi[i]


@kernel
def control_law(law, t, x, g, xc, dxc, out):
    law_0(t, x, g[0], xc, dxc, out)


@kernel
def observer_output(obs, t, q, qd, g, z, est):
    if obs == 1:
        ndob_output(t, q, qd, g[1], segment(z, 0, 2), est)


@kernel
def observer_deriv(obs, t, x, g, z, dz):
    if obs == 1:
        ndob_deriv(t, x, g[1], segment(z, 0, 2), segment(dz, 0, 2))
# --- end of slots ---


NX = 2 * N + NZ + NC  # the integrated state: q, qd, observer, controller
OZ = 2 * N  # where the observer's state starts in it
OC = 2 * N + NZ  # where the controller's starts
#: the signals logged per joint (see :func:`log_row`)
LOGGED = ("qr", "qdr", "qddr", "tau", "s", "gh", "qdd", "gamma")
#: every per-joint signal of a stage: a buffer of ``N`` entries each
ROWS = LOGGED + ("qm", "qdm", "qdu", "h0", "h", "u", "fr", "d", "rhs", "held", "tdel", "tlim", "tauc")
#: the stage's buffers, on the stack of :func:`run`: the nominal and true mass matrices, cos and sin
#: of the true and the measured angles, scratch, the times of the cached time-only terms, a log-only
#: evaluation's diagnostics, and the signals of :data:`ROWS` by name
Buffers = collections.namedtuple("Buffers", ("M0", "M", "cs", "csm", "work", "tlast", "diag_log") + ROWS)
#: the integrator's state and trial state, its stage derivative, the RK sum, the held derivative
Integrator = collections.namedtuple("Integrator", "x xt kk acc dxb")
#: views of the trial state ``xt`` and of the stage derivative ``kk``
Views = collections.namedtuple("Views", "q qd z xc dq qdd dz dxc")
#: the components' parameters: the nominal model's (packed), the friction's (a named tuple), per
#: law slot a tuple of its parts' gains, per observer slot its gains, and the reference's and the
#: disturbance's packed values
Params = collections.namedtuple("Params", "nominal friction laws observers p_ref p_dist")
NROWS = len(ROWS)
NINTEGRATOR = len(Integrator._fields)
NCS = 2 * N  # cos and sin per joint
NWORK = N * (N + 2)


@kernel
def stage(law, obs, t, ctrl, hold, measuring, v, b, sig, est, out, osig, G, gn, gt):
    """One evaluation of the closed loop at ``t`` on the trial state (views ``v``), writing the
    stage derivative through ``v`` (see the module docstring). ``ctrl``: compute the control here
    (every stage when continuous; the instants and log steps when sampled); ``hold``: apply the
    held torque (sampled control between instants; the observer's and the controller's states
    then have zero derivative, as they advance by Euler at the instants). ``gn``, ``gt``: the
    nominal model's and the true plant's parameters."""
    joint_trig(v.q, b.cs)  # once for both models at the true state
    if ctrl:
        cs_seen = b.cs
        if SAMPLED and measuring:  # the controller sees the measured state (sensor model)
            joint_trig(sig.q, b.csm)
            cs_seen = b.csm
        if t != b.tlast[0]:  # time-only terms once per distinct stage time (RK4's stages 2 and 3 share one)
            reference(t, G.p_ref, LAYOUT_REFERENCE, b.qr, b.qdr, b.qddr)
            b.tlast[0] = t
        for i in range(N):
            b.qdu[i] = osig.qd[i]  # the velocity the controller uses, unless the observer estimates it
        observer_output(obs, t, sig.q, osig.qd, G.observers, v.z, est)
        nominal_dynamics(sig.q, cs_seen, b.qdu, gn, b.M0, b.h0)
        if OBS_ACCEL[obs]:  # an acceleration estimate: Gamma_hat = M0 d_hat
            for i in range(N):
                b.work[i] = b.gh[i]
            matvec(b.M0, b.work, b.gh)
        for i in range(N):  # a law that does not write its sliding variable logs none, not S = 0
            b.s[i] = math.nan
        control_law(law, t, sig, G.laws, v.xc, v.dxc, out)
        if LAW_TORQUE[law]:
            for i in range(N):
                b.tau[i] = b.u[i]
        else:  # tau = M0 u + h0 - Gamma_hat: the one place where the observer's estimate is applied
            matvec(b.M0, b.u, b.tau)
            for i in range(N):
                b.tau[i] += b.h0[i] - b.gh[i]
        for i in range(N):  # actuator saturation (infinite limits: off)
            b.tau[i] = min(max(b.tau[i], -b.tlim[i]), b.tlim[i])
        observer_deriv(obs, t, osig, G.observers, v.z, v.dz)
        if SAMPLED:
            for i in range(N):
                b.tauc[i] = b.tau[i]  # the torque the law computed, before a hold or a delay
    if SAMPLED and hold:
        for i in range(N):
            b.tau[i] = b.held[i]
        for i in range(NZ):
            v.dz[i] = 0.0
        for i in range(NC):
            v.dxc[i] = 0.0
    # the true plant, eq (1): M qdd = tau + tau_d - C qd - G - F
    friction(v.q, v.qd, G.friction, b.fr)
    if t != b.tlast[1]:
        disturbance(t, G.p_dist, LAYOUT_DISTURBANCE, b.d)
        b.tlast[1] = t
    for i in range(N):
        b.rhs[i] = b.tau[i] + b.d[i]
        v.dq[i] = v.qd[i]
    true_forward(v.q, b.cs, v.qd, b.rhs, b.fr, gt, b.M, b.h, v.qdd)


@kernel
def measure(x, knobs, b, first, period):
    """Sampled control's sensor model at an instant: the encoder (angle rounded to ``q_quantum``)
    plus seeded Gaussian noise; the velocity from the measured angles through a first-order
    filter (time constant ``knobs[1]``), or the true one."""
    vel_tau = knobs[1]
    for i in range(N):
        v = x[i]
        qq = knobs[4 + i]
        if qq > 0.0:
            v = math.floor(v / qq + 0.5) * qq
        v += knobs[4 + N + i] * np.random.standard_normal()
        if vel_tau >= 0.0:
            raw = 0.0 if first else (v - b.qm[i]) / period
            b.qdm[i] += period / (vel_tau + period) * (raw - b.qdm[i])
        else:
            b.qdm[i] = x[N + i]
        b.qm[i] = v


@kernel
def check(x, tau, bounds):
    """The index of the first state entry (then torque entry, after the ``NX`` state entries) that
    is non-finite or beyond its bound, and its value; ``(-1, 0.0)`` if none."""
    for i in range(NX):
        if not abs(x[i]) <= bounds[i]:  # also true for NaN
            return i, x[i]
    for i in range(N):
        if not abs(tau[i]) <= bounds[NX]:
            return NX + i, tau[i]
    return -1, 0.0


@kernel
def log_row(k, t, x, v, b, L_t, L_x, L_sig):
    """Log row ``k``: the time, the state, and every signal of :data:`LOGGED` (the true lumped
    uncertainty of eq (3) computed here: ``Gamma = M0 qdd + C0 qd + G0 - tau``)."""
    L_t[k] = t
    for i in range(NX):
        L_x[k, i] = x[i]
    for i in range(N):
        b.qdd[i] = v.qdd[i]
        g = b.h0[i] - b.tau[i]
        for j in range(N):
            g += b.M0[i, j] * v.qdd[j]
        b.gamma[i] = g
    logged = (b.qr, b.qdr, b.qddr, b.tau, b.s, b.gh, b.qdd, b.gamma)  # LOGGED, in its order
    for r in range(len(LOGGED)):
        row = logged[r]
        for i in range(N):
            L_sig[k, r, i] = row[i]


# nogil: it touches no Python object, so other threads (a study's heartbeats, a Ctrl-C) run meanwhile;
# error_model="numpy": a division by zero gives inf or NaN (which the divergence check reports) with
# no exception path compiled into every division; _nrt: numba's runtime only where a kernel needs
# it (RUNTIME, see compose.needs_runtime). Every array of the loop is an argument of run (alive
# for the call) or on its stack (no memory-info pointer), so without the runtime nothing changes
# but the compile: numba generates no incref and decref of each array of each named tuple at
# every call and copy (code LLVM then removes), a tenth of the loop's compile time
@njit(cache=True, nogil=True, error_model="numpy", _nrt=RUNTIME)
def run(t0, dt, nsteps, ctrl_every, log_every, P_true, event_steps, G_, bounds, knobs, stop, x0, L_t, L_x, L_sig,
        diag, diag_log, law, obs):
    """Integrate the closed loop with fixed steps (RK4 or Euler, as compiled) from ``x0`` (``NX``
    entries: ``q``, ``qd``, the observer's and the controller's states).

    ``ctrl_every = 0``: control at every stage (a loop with ``SAMPLED`` false); ``m > 0``:
    zero-order hold, the control and the observer's and controller's states (by forward Euler
    over the period) updated every ``m`` steps. ``G_``: the components' parameters (``Params``
    of the slots block); ``knobs``: the sensor model and the torque limits (see
    :meth:`~slidingmode.simulation.SimOptions.knobs`); ``diag``: the law's diagnostics (written),
    ``diag_log``: scratch of its size for log-only evaluations. Returns ``(status, step, index,
    value)``: status 0 ok, 1 diverged (``index`` from :func:`check`), 2 stopped by a request.
    """
    if (ctrl_every > 0) != SAMPLED:
        raise ValueError("ctrl_every does not match the control mode this loop was compiled for")
    G = borrow_all(G_)
    P_true = borrow_all(P_true)
    # the buffers and the integrator on this function's stack, the state copied in from x0: LLVM
    # sees each signal row as memory nothing else reaches and keeps it in registers (rows of an
    # array from Python could alias any other array, so every write forced reloads)
    tlast = stack_zeros(2, 1)
    tlast[0] = np.nan
    tlast[1] = np.nan
    b = Buffers(stack_matrix(N, N), stack_matrix(N, N), stack_zeros(NCS, 1), stack_zeros(NCS, 1),
                stack_zeros(NWORK, 1), tlast, borrow_all(diag_log), *stack_rows(NROWS, N))
    it = Integrator(*stack_rows(NINTEGRATOR, NX))
    for i in range(NX):
        it.x[i] = x0[i]
    x, xt, kk, acc = it.x, it.xt, it.kk, it.acc
    period = dt * ctrl_every
    measuring = SAMPLED and knobs[0] != 0.0  # the controller sees measured angles (and velocities)
    delay = SAMPLED and knobs[2] != 0.0
    for i in range(N):
        b.tlim[i] = knobs[4 + 2 * N + i]
    # what the components receive, built once over the buffers (named tuples of views)
    v = Views(segment(xt, 0, N), segment(xt, N, N), segment(xt, OZ, NZ), segment(xt, OC, NC),
              segment(kk, 0, N), segment(kk, N, N), segment(kk, OZ, NZ), segment(kk, OC, NC))
    sig = Signals(b.qm if measuring else v.q, b.qdu, b.qr, b.qdr, b.qddr, b.M0, b.h0, b.gh, period, b.work)
    est = Estimate(b.gh, b.qdu)
    out = LawOutput(b.u, b.s, borrow_all(diag))
    out_log = LawOutput(b.u, b.s, b.diag_log)  # a log-only evaluation leaves the diagnostics alone
    osig = ObserverSignals(sig.q, b.qdm if measuring else v.qd, b.qdu, b.tau, b.M0, b.h0, b.gh, b.work)
    gn = nominal_params(G.nominal)
    gt = true_params(P_true[0])
    if measuring:
        np.random.seed(int(knobs[3]))
    first = True
    if RK4:
        c_stage = (0.0, 0.5, 0.5, 1.0)
        weight = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)
        advance = (0.5, 0.5, 1.0, 0.0)
        nst = 4
    else:
        c_stage = (0.0, 0.0, 0.0, 0.0)
        weight = (1.0, 0.0, 0.0, 0.0)
        advance = (0.0, 0.0, 0.0, 0.0)
        nst = 1
    ev = 0
    ilog = 0
    status, last, index, value = 0, nsteps, -1, 0.0
    for k in range(nsteps + 1):
        t = t0 + k * dt
        while ev < event_steps.shape[0] and event_steps[ev] <= k:
            ev += 1
            gt = true_params(P_true[ev])
        instant = SAMPLED and k % ctrl_every == 0 and k < nsteps
        logging = k % log_every == 0 or k == nsteps
        for i in range(NX):
            xt[i] = x[i]
            acc[i] = 0.0
        for st in range(nst):
            # what this stage computes: the first stage is at (t_k, x_k) and also serves the log and
            # the control instant (sampled control computes the law at instants and, for the log
            # only, at logging steps); the later stages, with sampled control, hold the torque.
            # One call site: the stage's code is compiled (and inlined) once.
            ctrl, hold, o = not SAMPLED, SAMPLED, out
            if st == 0:
                if SAMPLED:
                    if instant and measuring:
                        measure(x, knobs, b, first, period)
                        first = False
                    if instant and delay:  # apply the torque computed one sample ago
                        for i in range(N):
                            b.held[i] = b.tdel[i]
                    ctrl, hold = instant or logging, not (instant and not delay)
                    if not instant:
                        o = out_log
                else:
                    ctrl, hold = True, False
            stage(law, obs, t + c_stage[st] * dt, ctrl, hold, measuring, v, b, sig, est, o, osig, G, gn, gt)
            if st == 0:
                if logging:
                    log_row(ilog, t, x, v, b, L_t, L_x, L_sig)
                    ilog += 1
                if SAMPLED and instant:  # hold the torque; the internal states take one Euler step below
                    for i in range(N):
                        if delay:
                            b.tdel[i] = b.tauc[i]
                        else:
                            b.held[i] = b.tau[i]
                    for i in range(2 * N, NX):
                        it.dxb[i] = kk[i]
                if k == nsteps:
                    break
                index, value = check(x, b.tau, bounds)
                if index >= 0:
                    status, last = 1, k
                    break
            w = weight[st]
            a = advance[st] * dt
            for i in range(NX):
                acc[i] += w * kk[i]
                xt[i] = x[i] + a * kk[i]
        if k == nsteps or status != 0:
            break
        if SAMPLED and instant:
            for i in range(2 * N, NX):
                acc[i] = 0.0
                x[i] += period * it.dxb[i]
        for i in range(NX):
            x[i] += dt * acc[i]
        if atomic_read(stop, 0) != 0.0:
            status, last = 2, k + 1
            break
    if status == 0:
        index, value = check(x, b.tau, bounds)
        if index >= 0:
            status = 1
    return status, last, index, value

