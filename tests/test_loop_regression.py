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


def test_borrowed_views_keep_size_and_copy():
    """The loop's refcount-free views must behave as arrays inside kernels (``.size``, ``.copy()``:
    the CRBA copies its parameter vector); an unset item count once made the copy garbage."""
    from numba import njit

    from slidingmode.simulation._borrow import borrow, borrow_fixed

    @njit
    def use(a, m):
        v, w = borrow(a), borrow_fixed(m, 3)
        return v.size, v.copy(), w.size, w.copy()

    a, m = np.arange(7.0), np.arange(9.0).reshape(3, 3)
    n, c, nm, cm = use(a, m)
    assert n == 7 and nm == 9
    np.testing.assert_array_equal(c, a)
    np.testing.assert_array_equal(cm, m)
