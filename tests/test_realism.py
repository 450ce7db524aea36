"""The realism knobs of sampled control: saturation, delay, seeded noise, quantization and
velocity estimation. All are off by default (the regression test covers that path)."""

import numpy as np
import pytest

from slidingmode import metrics
from slidingmode.simulation import SimOptions, simulate

H = 2.0


def _run(sc, **kw):
    spec = sc.controller("rnftsmc")
    return simulate(sc.plant, sc.nominal, spec.controller, sc.reference, q0=sc.q0, qd0=sc.qd0, horizon=H,
                    observer=spec.observer, options=SimOptions(**kw))


def test_torque_limit_bounds_the_applied_torque(sun2022):
    free = _run(sun2022)
    assert np.abs(free.tau).max() > 150.0  # the unsaturated law asks for ~200 N m at t = 0
    cut = _run(sun2022, torque_limit=(60.0, 80.0))
    assert np.all(np.abs(cut.tau) <= np.array([60.0, 80.0]) + 1e-12)
    assert np.isclose(np.abs(cut.tau[:, 1]).max(), 80.0)  # the limit is reached, so it acts
    assert not np.array_equal(cut.q, free.q)


def test_one_sample_delay_applies_the_previous_torque(sun2022):
    base = _run(sun2022, control_period=1e-3)
    late = _run(sun2022, control_period=1e-3, delay=True)
    assert np.all(late.tau[0] == 0.0)  # nothing computed before the first instant
    # the torque applied over [1, 2) ms is the one computed at t = 0 (same state both runs)
    np.testing.assert_array_equal(late.tau[1], base.tau[0])
    assert metrics.iae(late).sum() != metrics.iae(base).sum()


def test_noise_is_seeded_and_zero_noise_is_exact(sun2022):
    base = _run(sun2022, control_period=1e-3)
    a = _run(sun2022, control_period=1e-3, q_noise=1e-4, seed=1)
    b = _run(sun2022, control_period=1e-3, q_noise=1e-4, seed=1)
    c = _run(sun2022, control_period=1e-3, q_noise=1e-4, seed=2)
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.array_equal(a.q, c.q)
    assert not np.array_equal(a.q, base.q)
    zero = _run(sun2022, control_period=1e-3, q_quantum=0.0, q_noise=0.0, velocity_filter=None, seed=3)
    np.testing.assert_array_equal(zero.q, base.q)


def test_quantization_and_velocity_filter(sun2022):
    base = _run(sun2022, control_period=1e-3)
    fine = _run(sun2022, control_period=1e-3, q_quantum=1e-12)
    np.testing.assert_allclose(fine.q, base.q, atol=1e-7)  # a vanishing quantum changes next to nothing
    coarse = _run(sun2022, control_period=1e-3, q_quantum=2 * np.pi / 2**12)  # a 12-bit encoder
    assert np.isfinite(coarse.q).all()
    assert metrics.iae(coarse).sum() > metrics.iae(base).sum()
    est = _run(sun2022, control_period=1e-3, velocity_filter=5e-3)
    assert np.isfinite(est.q).all() and not np.array_equal(est.q, base.q)
    # the loop still converges with an estimated velocity, to a looser tolerance
    assert np.abs(est.e[est.t >= 1.5]).max() < 2e-2


def test_knobs_need_sampled_control():
    with pytest.raises(ValueError, match="need sampled control: set control_period"):
        SimOptions(q_noise=1e-3)
    with pytest.raises(ValueError, match=r"torque_limit\[1\] must be > 0, got -1"):
        SimOptions(torque_limit=(10.0, -1.0))


@pytest.mark.parametrize("seed", [-1, 2**32, 2**53 + 1, 2**64, 1.0, True])
def test_a_seed_the_generator_cannot_take_is_refused_not_aliased(seed):
    """The loop seeds NumPy's generator with 32 bits: 2**32 gave the noise of seed 0, and 2**53 + 1
    (through a float) that of 2**53, without a word."""
    from slidingmode.errors import ParameterError

    with pytest.raises(ParameterError, match=r"seed must be an integer in \[0, 4294967295\]"):
        SimOptions(control_period=1e-3, q_noise=1e-4, seed=seed)
    assert SimOptions(seed=2**32 - 1).seed == 2**32 - 1
