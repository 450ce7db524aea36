"""The optimised loop against the logs of the loop before the speed work (commit 9325cfa).

The optimisations (LLVM-level inlining, fixed-shape buffers, time-only terms evaluated once per
distinct stage time) do not reorder any floating-point operation, so the results must agree to
1e-12 (they are in fact bit-identical on the machine that made the file).
"""

from pathlib import Path

import numpy as np
import pytest

from slidingmode.simulation import SimOptions, simulate

GOLDEN = Path(__file__).parent / "data" / "loop_9325cfa.npz"


@pytest.mark.parametrize("cid", ["rnftsmc", "nftsmc"])
@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_same_results_as_before_the_speed_work(sun2022, cid, mode):
    golden = np.load(GOLDEN)
    spec = sun2022.controller(cid)
    opts = SimOptions() if mode == "continuous" else SimOptions(control_period=1e-3)
    r = simulate(sun2022.plant, sun2022.nominal, spec.controller, sun2022.reference, q0=sun2022.q0, qd0=sun2022.qd0,
                 horizon=12.0, observer=spec.observer, options=opts)
    for f in ("q", "qd", "tau", "s", "gamma_hat", "gamma"):
        ref = golden[f"{cid}/{mode}/{f}"]
        got = getattr(r, f)[::50]
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max(), err_msg=f)


def test_borrowed_views_and_stack_buffers_behave_as_arrays():
    """The loop's refcount-free arrays must behave as arrays inside kernels (``.size``, ``.shape``,
    ``.copy()``: the CRBA copies its parameter vector); an unset item count once made the copy
    garbage. Stack buffers start at zero and index row-major."""
    from numba import njit

    from slidingmode.simulation._borrow import borrow, stack_zeros

    @njit
    def use(a, m):
        v = borrow(a)
        w = stack_zeros(3, 2)
        zero = w.copy()
        for i in range(3):
            for j in range(3):
                w[i, j] = m[i, j]
        u = stack_zeros(4, 1)
        u[3] = 2.0
        return v.size, v.copy(), w.size, w.shape, w.copy(), zero, u.copy()

    a, m = np.arange(7.0), np.arange(9.0).reshape(3, 3)
    n, c, nm, shape, cm, zero, u = use(a, m)
    assert n == 7 and nm == 9 and shape == (3, 3)
    np.testing.assert_array_equal(c, a)
    np.testing.assert_array_equal(cm, m)
    np.testing.assert_array_equal(zero, np.zeros((3, 3)))
    np.testing.assert_array_equal(u, [0.0, 0.0, 0.0, 2.0])


def test_compiled_layouts_reproduce_the_components_evaluated_alone():
    """The loop holds the reference's and the disturbance's layouts as compile-time constants
    (LLVM unrolls their sums); every feature of both must still give what the components give
    evaluated on their own: exponentials with shared and distinct rates, a plain and a gated
    sinusoid, a quintic move; disturbance terms sharing one sin across joints and not. The
    disturbance shows in the logged lumped uncertainty: with the nominal model equal to the
    true arm, no friction and zero torque, ``Gamma = M qdd + h - tau = tau_d`` up to rounding."""
    import slidingmode as sm
    from slidingmode.control import ZeroTorque
    from slidingmode.plants.disturbance import SinusoidalDisturbance, SinusoidTerm
    from slidingmode.simulation import Loop
    from slidingmode.simulation.compose import loop_source

    ref = sm.Reference((
        sm.JointReference(0.5, ((1.0, 2.0), (-0.3, 0.5)), ((0.2, 3.0, 0.1), (0.1, 5.0, -np.pi / 2, 0.3))),
        sm.JointReference(-1.0, ((0.7, 0.5), (0.1, 7.0)), (), (0.4, 0.2, 0.5)),
    ))
    w = 2 * np.pi * 7
    dist = SinusoidalDisturbance((SinusoidTerm(1, 0.5, w), SinusoidTerm(2, -0.3, w), SinusoidTerm(2, 1.0, 2.0, 0.4),
                                  SinusoidTerm(1, 0.2, 3.0)))
    arm = sm.TwoLinkArm()
    plant = sm.TruePlant(arm, disturbance=dist)
    r = simulate(plant, arm, ZeroTorque(2), ref, q0=(0.1, -0.2), qd0=(0.0, 0.0), horizon=1.0,
                 options=SimOptions(log_interval=0.01))
    expect = np.array([ref(t) for t in r.t])  # (time, q/qd/qdd, joint)
    for k, got in enumerate((r.q_ref, r.qd_ref, r.qdd_ref)):
        np.testing.assert_allclose(got, expect[:, k], rtol=1e-14, atol=1e-15)
    d = np.array([dist(t, 2) for t in r.t])
    np.testing.assert_allclose(r.gamma, d, rtol=0, atol=1e-11 * np.abs(d).max())
    # the gated sinusoid and the quintic took effect inside the horizon, so the test saw them
    assert abs(expect[-1, 0, 0] - expect[20, 0, 0]) > 0.01 and abs(expect[-1, 0, 1] - expect[0, 0, 1]) > 0.3
    # the layouts are in the loop's key: new values of the same structure share the loop; a term
    # that joins another's sin changes the structure, and so does the control mode
    base = Loop.of(plant, arm, ZeroTorque(2), ref, sm.NoObserver(2))
    moved = sm.TruePlant(arm, disturbance=SinusoidalDisturbance((*dist.terms[:3], SinusoidTerm(1, 0.9, 3.0))))
    joins = sm.TruePlant(arm, disturbance=SinusoidalDisturbance((*dist.terms[:3], SinusoidTerm(1, 0.2, w))))
    key = loop_source(base)[0]
    assert loop_source(Loop.of(moved, arm, ZeroTorque(2), ref, sm.NoObserver(2)))[0] == key
    assert loop_source(Loop.of(joins, arm, ZeroTorque(2), ref, sm.NoObserver(2)))[0] != key
    assert loop_source(Loop.of(plant, arm, ZeroTorque(2), ref, sm.NoObserver(2), sampled=True))[0] != key


def test_a_loop_of_the_other_control_mode_is_refused(sun2022):
    """Continuous and sampled control compile different loops; handing a run the other one is
    an error before any work."""
    from slidingmode._validate import ParameterError
    from slidingmode.simulation import Loop

    spec = sun2022.controller("rnftsmc")
    args = (sun2022.plant, sun2022.nominal, spec.controller, sun2022.reference, spec.observer)
    with pytest.raises(ParameterError, match=r"does not hold this run.*control is sampled, the loop's continuous"):
        simulate(*args[:4], q0=sun2022.q0, qd0=sun2022.qd0, horizon=0.01, observer=spec.observer,
                 options=SimOptions(control_period=1e-3), loop=Loop.of(*args, sampled=False))


def test_stack_rows_are_separate_zeroed_buffers():
    """The stage's signals are ``stack_rows``: each its own zero-filled buffer of the given length."""
    from numba import njit

    from slidingmode.simulation._borrow import stack_rows

    @njit
    def use():
        a, b, c = stack_rows(3, 2)
        b[1] = 5.0
        c[0] = -1.0
        return a.copy(), b.copy(), c.copy(), a.shape[0]

    a, b, c, n = use()
    assert n == 2
    np.testing.assert_array_equal(a, [0.0, 0.0])
    np.testing.assert_array_equal(b, [0.0, 5.0])
    np.testing.assert_array_equal(c, [-1.0, 0.0])


def test_loop_transforms_once_is_scoped_to_the_loop_it_compiles(monkeypatch):
    """While a generated loop compiles, every library but the top-level one is built without loop
    unrolling, interleaving and vectorization (they happen once, after inlining); the hooks exist
    on the installed numba (else the loop would compile slower without a word), numba is given
    back its own functions afterwards, also after an error, and the results do not change."""
    import llvmlite.binding as llvm
    from numba import njit
    from numba.core import codegen

    from slidingmode.kernels import kernel
    from slidingmode.simulation import _optimize

    assert _optimize._hooks() is not None, "this numba lacks the hooks: generated loops compile without the change"
    before = (codegen.create_pass_builder, codegen.CPUCodeLibrary.finalize, codegen.CPUCodeLibrary.add_llvm_module)
    seen = []
    create = llvm.create_pass_builder

    def spy(tm, pto):
        library = getattr(_optimize._current, "library", None)
        seen.append((getattr(library, "name", None), pto.loop_unrolling, pto.loop_vectorization))
        return create(tm, pto)

    monkeypatch.setattr(llvm, "create_pass_builder", spy)

    @kernel
    def scaled_sum(x, a):
        acc = 0.0
        for i in range(x.shape[0]):
            acc += a * x[i]
        return acc

    def run(x):
        return scaled_sum(x, 0.5)

    x = np.linspace(0.0, 1.0, 11)
    with _optimize.loop_transforms_once(run.__qualname__):  # numba names a library by its function's qualname
        got = njit(run)(x)
    assert got == 0.5 * x.sum() or np.isclose(got, 0.5 * x.sum(), rtol=1e-15)
    kernel_passes = [s for s in seen if s[0] == scaled_sum.__qualname__]
    top_passes = [s for s in seen if s[0] == run.__qualname__]
    assert kernel_passes and all(not u and not v for _, u, v in kernel_passes)
    assert top_passes and any(u for _, u, v in top_passes)
    assert (codegen.create_pass_builder, codegen.CPUCodeLibrary.finalize,
            codegen.CPUCodeLibrary.add_llvm_module) == before
    with pytest.raises(RuntimeError, match="inside"), _optimize.loop_transforms_once("run"):
        raise RuntimeError("inside")
    assert (codegen.create_pass_builder, codegen.CPUCodeLibrary.finalize,
            codegen.CPUCodeLibrary.add_llvm_module) == before


_ALLOCATING_LAW = '''
import numpy as np

from slidingmode.control.base import ControlLaw
from slidingmode.kernels import kernel
from slidingmode.params import Param


@kernel
def pd_law(t, x, g, state, out):
    for i in range(x.q.shape[0]):
        e = x.q[i] - x.qr[i]
        out.s[i] = e
        out.u[i] = x.qddr[i] - g.kp[i] * e - g.kd[i] * (x.qd[i] - x.qdr[i])


@kernel
def pd_law_allocating(t, x, g, state, out):
    e = np.empty(x.q.shape[0])  # an allocation: the loop needs numba's runtime
    for i in range(e.shape[0]):
        e[i] = x.q[i] - x.qr[i]
        out.s[i] = e[i]
        out.u[i] = x.qddr[i] - g.kp[i] * e[i] - g.kd[i] * (x.qd[i] - x.qdr[i])


class PD(ControlLaw):
    id = "pd_test"
    title = "PD"
    source = "a test"
    kernel = pd_law
    params = (Param("kp", constraint="> 0", tune=False), Param("kd", constraint="> 0", tune=False))


class AllocatingPD(PD):
    id = "pd_alloc_test"
    kernel = pd_law_allocating
'''


def test_numba_runtime_only_in_loops_whose_kernels_may_allocate(sun2022, tmp_path, monkeypatch):
    """A loop of the package's own kernels, which never allocate, is compiled without numba's
    runtime (reference counting: compile time only), the URDF chain's included (its work space
    is ``scratch``); one with a user's code keeps it, so a user's kernel that allocates compiles
    and runs, with the results of its twin that does not."""
    from slidingmode.simulation import Job, Loop, shared_loops, simulate_many
    from slidingmode.simulation.compose import loop_source, needs_runtime

    spec = sun2022.controller("rnftsmc")
    paper = Loop.of(sun2022.plant, sun2022.nominal, spec.controller, sun2022.reference, spec.observer)
    assert not needs_runtime(paper)
    assert "\nRUNTIME = False " in loop_source(paper)[1]
    (tmp_path / "alloc_law.py").write_text(_ALLOCATING_LAW)
    monkeypatch.syspath_prepend(str(tmp_path))
    import alloc_law

    gains = {"kp": (100.0, 100.0), "kd": (20.0, 20.0)}
    jobs = [Job(sun2022.plant, sun2022.nominal, law, sun2022.reference, sun2022.q0, sun2022.qd0, 0.05,
                options=SimOptions(log_interval=1e-3)) for law in (alloc_law.PD(**gains), alloc_law.AllocatingPD(**gains))]
    (loop,) = set(shared_loops(jobs))  # both laws in one compiled loop
    assert needs_runtime(loop), "a user's code may allocate"
    runs = simulate_many(jobs, workers=1)
    assert np.array_equal(runs[0].q, runs[1].q) and np.isfinite(runs[0].q).all()
    pytest.importorskip("pinocchio")
    from slidingmode.scenario import load_scenario

    panda = load_scenario("panda")
    spec = panda.controller("rnftsmc")
    chain = Loop.of(panda.plant, panda.nominal, spec.controller, panda.reference, spec.observer)
    assert not needs_runtime(chain)
    assert "\nRUNTIME = False " in loop_source(chain)[1]


def test_scratch_is_zeroed_stack_memory_of_run_time_size_released_on_return():
    """``kernels.scratch``: compiled, zeros of a shape known only at run time, C-ordered, each
    call a buffer of its own, and stack memory released when the kernel returns (a million
    calls of 160 kB each would overflow any stack otherwise); from Python, ``np.zeros``."""
    from numba import njit

    from slidingmode.kernels import kernel, scratch

    @kernel
    def fill(n, out):
        a = scratch((n, 3))
        b = scratch(n)
        c = scratch((2, n, 3))
        for i in range(n):
            for j in range(3):
                a[i, j] = 3 * i + j
                c[1, i, j] = a[i, j] + b[i] + c[0, i, j]
        for i in range(n):
            out[i] = a[i, 2] + c[1, i, 1]
        return a.shape[0] * 100 + c.strides[0] // 8 + a.strides[1] // 8 * 1000

    @njit
    def many(n, calls, out):
        code = 0
        for _ in range(calls):
            code = fill(n, out)
        return code

    expected = np.array([6.0 * i + 3.0 for i in range(5)])
    out = np.zeros(5)
    assert many(5, 3, out) == 1000 + 500 + 15 and np.array_equal(out, expected)
    out_py = np.zeros(5)
    fill(5, out_py)
    assert np.array_equal(out_py, expected)
    assert isinstance(scratch((2, 3)), np.ndarray) and not scratch((2, 3)).any()
    big = np.zeros(2000)
    assert many(2000, 1_000_000 // 100, big) == 1000 + 200_000 + 6000  # 10^4 calls of 160 kB: 1.6 GB if kept
    assert big[-1] == 6.0 * 1999 + 3.0


def test_the_packages_kernels_do_not_allocate():
    """No kernel of the package calls an allocating NumPy function or ``.copy()`` (work space is
    ``scratch``): the loops of the package's kernels compile without numba's runtime, which
    could not compile an allocation (a kernel reached by no test's loop would fail in a user's)."""
    import ast
    import inspect
    import textwrap

    import slidingmode.control
    import slidingmode.observers
    import slidingmode.plants
    import slidingmode.reference  # noqa: F401  (the modules that define kernels)
    from slidingmode.kernels import KERNELS

    allocating = {"empty", "zeros", "ones", "full", "array", "copy", "empty_like", "zeros_like", "ones_like",
                  "full_like", "arange", "linspace", "concatenate", "stack", "dot", "outer", "eye", "identity"}
    found = []
    ours = [fn for fn in KERNELS if fn.__module__.startswith("slidingmode.")]
    assert len(ours) > 50
    for fn in ours:
        tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                f = node.func
                chain = ast.unparse(f).split(".")
                if (chain[0] in ("np", "numpy") and (chain[-1] in allocating or "linalg" in chain)) \
                        or f.attr == "copy":
                    found.append(f"{fn.__module__}.{fn.__qualname__}: {ast.unparse(node)}")
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in allocating:
                found.append(f"{fn.__qualname__}: {ast.unparse(node)} (imported from NumPy?)")
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.MatMult):
                found.append(f"{fn.__qualname__}: {ast.unparse(node)}")
            if isinstance(node, ast.For | ast.While):  # scratch takes stack space until the kernel returns
                found += [f"{fn.__qualname__}: scratch in a loop" for inner in ast.walk(node)
                          if isinstance(inner, ast.Call) and getattr(inner.func, "id", None) == "scratch"]
    assert not found, found


_STATIC_SIZE_PROBE = """
import json
import numpy as np
from numba import njit
from numba.core import event
from slidingmode.linalg import solve_spd, sym_eigmin
from slidingmode.simulation._borrow import stack_matrix


def check(n, src, b):
    out, work = np.zeros(n), np.zeros(n * n)
    solve_spd(src, b, out, work)
    return out, sym_eigmin(src, work)


def sized(n):
    @njit
    def solve(src, b):
        M = stack_matrix(n, n)  # n: a constant of the closure, as N is of a generated loop
        for i in range(n):
            for j in range(n):
                M[i, j] = src[i, j]
        out, work = np.zeros(n), np.zeros(n * n)
        solve_spd(M, b, out, work)
        return out, sym_eigmin(M, work)

    return solve


rng = np.random.default_rng(5)
report = {}
for n in (2, 7):
    fn = sized(n)
    a = rng.normal(size=(n, n))
    src, b = a @ a.T + n * np.eye(n), rng.normal(size=n)
    with event.install_recorder("numba:compile") as rec:
        x, lam = fn(src, b)
    names = sorted({ev.data["dispatcher"].py_func.__qualname__ for _, ev in rec.buffer
                    if ev.is_start and ev.data and "dispatcher" in ev.data})
    generic = njit(check)(n, src, b)
    python = check(n, src, b)
    report[n] = {"names": names, "same_as_generic": bool(np.array_equal(x, generic[0]) and lam == generic[1]),
                 "same_as_python": bool(np.array_equal(x, python[0]) and lam == python[1]),
                 "solves": bool(np.allclose(src @ x, b, rtol=1e-12)),
                 "eigmin": bool(np.isclose(lam, np.linalg.eigvalsh(src)[0], rtol=1e-12))}
print(json.dumps(report))
"""


def test_a_mass_matrix_of_static_size_compiles_only_its_sizes_solvers():
    """The loop's mass matrices are typed with their size (``StackMatrix``), so ``solve_spd``
    and ``sym_eigmin`` compile the closed form for two joints and no Cholesky or Jacobi code,
    and the Cholesky and Jacobi code alone for seven; same numbers as the run-time branches of
    the generic kernels (plain arrays, and Python). In a fresh process: numba compiles a kernel
    once per argument types per process, so what a first call compiles is seen only there."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _STATIC_SIZE_PROBE], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout.strip().splitlines()[-1])
    for n in ("2", "7"):
        r = report[n]
        assert r["same_as_generic"] and r["same_as_python"] and r["solves"] and r["eigmin"], (n, r)
    two, seven = set(report["2"]["names"]), set(report["7"]["names"])
    assert "solve2" in two and not two & {"cholesky_solve", "jacobi_eigmin"}, two
    assert {"cholesky_solve", "jacobi_eigmin"} <= seven and not seven & {"solve2", "_eigmin2"}, seven


def test_a_stack_matrix_is_an_array_to_a_users_code():
    """``x.M0`` (a ``StackMatrix``) merged with a plain array in an if/else or a list, passed to
    a function typed for plain arrays, and the sized solvers called with keyword arguments: all
    compile and give the plain arrays' numbers; ``@kernel(allocates=True)`` (code written when it
    chose the runtime) is still accepted."""
    from numba import njit

    from slidingmode.kernels import kernel
    from slidingmode.linalg import solve_spd, sym_eigmin
    from slidingmode.simulation._borrow import stack_matrix

    @njit("float64(float64[:, ::1])")
    def trace(M):
        return M[0, 0] + M[1, 1]

    @njit
    def use(flag, src):
        M = stack_matrix(2, 2)
        for i in range(2):
            for j in range(2):
                M[i, j] = src[i, j]
        A = M if flag else np.zeros((2, 2))
        B = M if flag else stack_matrix(3, 3)
        listed = [M, np.zeros((2, 2))]
        out, work = np.zeros(2), np.zeros(4)
        solve_spd(M, out=out, work=work, b=np.ones(2))
        return A[0, 1] + B[1, 1] + listed[0][1, 0] + trace(M), out, sym_eigmin(work=work, M=M)

    src = np.array([[2.0, 0.5], [0.5, 1.0]])
    total, x, lam = use(True, src)
    assert total == 0.5 + 1.0 + 0.5 + 3.0
    assert np.allclose(x, np.linalg.solve(src, np.ones(2)), rtol=1e-14)
    assert np.isclose(lam, np.linalg.eigvalsh(src)[0], rtol=1e-14)

    @kernel(allocates=True)
    def doubled(x):
        return 2.0 * x

    assert doubled(1.5) == 3.0 and njit(lambda v: doubled(v))(2.0) == 4.0
