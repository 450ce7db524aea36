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
