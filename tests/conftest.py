import numpy as np
import pytest

import slidingmode as sm
from slidingmode.scenario import load_scenario


@pytest.fixture(scope="session")
def sun2022():
    return load_scenario("sun2022")


@pytest.fixture(scope="session")
def sun2022_run(sun2022):
    from slidingmode.experiment import run_scenario

    return run_scenario(sun2022)


@pytest.fixture
def rng():
    return np.random.default_rng(20221213)


def passive_arm_run(dt, horizon=1.0, method="rk4", q0=(0.3, -0.4), qd0=(0.5, -0.2)):
    """The unforced, frictionless arm (gravity only) under zero torque."""
    arm = sm.TwoLinkArm()
    return sm.simulate(sm.TruePlant(arm), arm, sm.ZeroTorque(2), sm.Reference.constant([0.0, 0.0]),
                       q0=q0, qd0=qd0, horizon=horizon,
                       options=sm.SimOptions(dt=dt, method=method, log_interval=horizon / 10))


def short_sun2022_dict(horizon: float, controllers: tuple[str, ...]) -> dict:
    """The resolved sun2022 scenario as a dict, cut to ``horizon`` with the load step halfway and
    only ``controllers`` (the first one drawn in the figures): small studies for tests."""
    import tomllib

    from slidingmode.scenario import dump_toml

    d = tomllib.loads(dump_toml(load_scenario("sun2022")))
    d["simulation"]["horizon"] = horizon
    d["plant"]["events"][0]["time"] = horizon / 2
    d["controllers"] = [c for c in d["controllers"] if c["id"] in controllers]
    d["figures"]["controllers"] = [controllers[0]]
    d["metrics"]["after"] = horizon / 2
    return d
