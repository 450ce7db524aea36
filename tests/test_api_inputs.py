"""The Python API takes bad arguments as the command line takes bad files: the package's own
:class:`~slidingmode.errors.ParameterError` naming the argument, what it must be and what it got,
before any compile; never an AttributeError or a NumPy error from deep inside."""

import math

import numpy as np
import pytest

import slidingmode as sm
from slidingmode.errors import ParameterError

NOM = sm.TwoLinkArm()
PLANT = sm.TruePlant(NOM.scaled(1.2))
CTRL = sm.NFTSMC.sun2022()
REF = sm.Reference.sun2022()


def _simulate(**kw):
    args = dict(plant=PLANT, nominal=NOM, controller=CTRL, reference=REF, q0=[0.8, 1.5], qd0=[-1, 1], horizon=0.01)
    args.update(kw)
    return sm.simulate(args.pop("plant"), args.pop("nominal"), args.pop("controller"), args.pop("reference"), **args)


@pytest.mark.parametrize("kw, says", [
    ({"reference": None}, "reference must be a slidingmode.Reference"),
    ({"reference": "sun2022"}, "reference must be a slidingmode.Reference (e.g. Reference.sun2022()), got str"),
    ({"options": {"dt": 1e-4}}, "options must be a slidingmode.SimOptions"),
    ({"t0": "x"}, "t0 must be a number, got 'x'"),
    ({"t0": math.nan}, "t0 must be finite, got nan"),
    ({"q0": [[0.8, 1.5]]}, "q0 must have 2 entries (one per joint), got 1"),
    ({"controller": sm.NFTSMC}, "controller must be a slidingmode ControlLaw"),
    ({"observer": "ndob"}, "observer must be a slidingmode Observer or None, got str"),
    ({"nominal": PLANT}, "nominal must be an arm model (e.g. slidingmode.TwoLinkArm, or a robot's SerialChain), got "
                         "TruePlant (the nominal model is the TruePlant's model"),
    ({"nominal": "arm2"}, "nominal must be an arm model (e.g. slidingmode.TwoLinkArm, or a robot's SerialChain), got str"),
    ({"nominal": None}, "nominal must be an arm model"),
    ({"horizon": 1e12}, "horizon: a log of 1e+15 instants would take about"),
    ({"controller": CTRL.replace(**{k: v[:1] * 3 for k, v in CTRL._values.items() if isinstance(v, tuple)})},
     "controller: NFTSMC has 3 joints, the arm has 2"),
    ({"observer": sm.NDOB((1.0, 1.0, 1.0))}, "observer: NDOB has 3 joints, the arm has 2"),
])
def test_a_bad_argument_of_simulate_is_a_parameter_error(kw, says):
    with pytest.raises(ParameterError) as info:
        _simulate(**kw)
    assert says in str(info.value), str(info.value)


@pytest.mark.parametrize("kw, says", [
    ({"friction": "x"}, "friction must be a friction model"),
    ({"events": [{"time": 1.0, "set": {"m2": 3.5}}]}, "events must be a list of slidingmode.ParameterEvent"),
    ({"disturbance": [(1, 0.5, 1.0)]}, "disturbance must be a slidingmode.SinusoidalDisturbance"),
])
def test_a_bad_part_of_a_true_plant_is_a_parameter_error(kw, says):
    with pytest.raises(ParameterError, match=says):
        sm.TruePlant(NOM, **kw)
    with pytest.raises(ParameterError, match="model must be an arm model"):
        sm.TruePlant("arm2")


def test_options_take_numpy_scalars_and_refuse_other_types():
    assert sm.SimOptions(control_period=1e-3, delay=np.bool_(True)).delay is True
    assert sm.SimOptions(seed=np.int64(7)).seed == 7
    with pytest.raises(ParameterError, match=r"method must be one of \['euler', 'rk4'\], got \['rk4'\]"):
        sm.SimOptions(method=["rk4"])
