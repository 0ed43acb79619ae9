"""The systematic variance B^2 of the accuracy indication: its sources (section 12.6 a, b, c) and the
estimate of a continuous meter's B from accurate fixes (12.24).

Oracles: the error covariance of the filter when the truth's B^2 is another than the filter's (joint
covariance of state and estimate, tests/accuracy_oracles.py), and simulated runs whose own biases are
known from their samples.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from accuracy_oracles import actual_error, periodic

from adaptnav.accuracy.factors import group_factors, make_plan
from adaptnav.accuracy.parameters import parameters
from adaptnav.accuracy.shadow import GroupShadow
from adaptnav.accuracy.systematic import AuxiliaryB2, B2Value, InitialSegmentB2, PriorB2
from adaptnav.engine import Engine
from adaptnav.filters.kalman import ContinuousDiscreteKF
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import ParamState
from adaptnav.settings.accuracy import AccuracySettings, SystematicSource
from adaptnav.sim import parse_scenario, simulate
from adaptnav.types import Estimate


@pytest.mark.parametrize("true_B2", [400.0, 2500.0, 1e4])
def test_a_b2_from_a_source_gives_the_actual_error_of_a_bias_of_that_size(true_B2):
    """The filter assumes B^2 = 2500 m^2; its source says ``true_B2``: the indication is the filter's
    actual error variance on data whose bias has ``true_B2`` (the part of P due to B^2 is linear in it
    at the filter's gains), exactly."""
    motion = MotionParams(C2=100.0, beta=1e-3, var_c0=1e4, var_c1=100.0)
    sensors = {"radio": SensorParams(kind="position", sigma2=1e6, B2=2500.0, gamma=1e-3, period=1.0),
               "doppler": SensorParams(kind="velocity", sigma2=1.0, period=1.0)}
    periods = {"radio": 1.0, "doppler": 1.0}
    schedule = periodic(periods, 600.0)
    model = assemble(motion, sensors)
    f = ContinuousDiscreteKF(model, t=0.0)
    shadow = GroupShadow(model, parameters(model, motion, sensors), t=0.0)
    for t, name in schedule:
        m = model.measurements[name]
        f.predict(t)
        shadow.predict(t)
        shadow.update(name, f.update(m.h, np.zeros(1), m.sigma2), nominal=False)
        shadow.anchor(f.P)
    state = ParamState((motion,), {k: (v,) for k, v in sensors.items()})
    plan = make_plan(shadow.params, (0,), state, True)
    factor = group_factors(shadow.sensitivities(), plan, (0,), {"radio": B2Value((true_B2,), (0.0,))}).position[0]
    truth = assemble(motion, {**sensors, "radio": sensors["radio"].replace(B2=true_B2)})
    assert f.P[0, 0] * factor == pytest.approx(actual_error(truth, model, periods, schedule)[0, 0], rel=1e-9)


def test_the_sources_give_their_b2_and_its_standard_error():
    prior = PriorB2(SystematicSource(source="prior", B2=900.0, B2_se=300.0))
    assert prior.value((2500.0, 2500.0), (0.0, 0.0)) == B2Value((900.0, 900.0), (300.0, 300.0))
    assert PriorB2(SystematicSource()).value((2500.0,), (0.0,)) == B2Value((2500.0,), (0.0,))
    aux = AuxiliaryB2(SystematicSource(source="auxiliary", station=(1000.0, 0.0), ranges=(0.0, 1e5),
                                       B2_at=(400.0, 6400.0)))
    assert pytest.approx((400.0 + 0.5 * 6000.0,) * 2) == aux.value((1.0, 1.0), (1000.0 + 3e4, 4e4)).B2
    assert aux.value((1.0,) * 2, (1e7, 0.0)).B2 == (6400.0, 6400.0)  # held beyond the table
    assert aux.value((7.0,) * 2, (math.nan, 0.0)).B2 == (7.0, 7.0)  # no range: the filter's own
    seg = InitialSegmentB2(SystematicSource(source="initial_segment", duration=100.0))
    assert seg.value((2500.0,), (0.0,)).B2 == (2500.0,)  # until the segment is over
    seg.observe_start(10.0)
    assert not seg.due(109.0) and seg.due(110.0)
    seg.take((30.0,), (100.0,))
    assert seg.value((2500.0,), (0.0,)) == B2Value((1000.0,), (math.sqrt(2.0) * 1000.0,))
    with pytest.raises(ValueError):
        SystematicSource(source="auxiliary", ranges=(0.0,), B2_at=(1.0,))
    with pytest.raises(ValueError):
        SystematicSource(source="fixes")


FIXES = """
name = "fixes"
duration = 3600.0
[[vehicles]]
name = "v"
[vehicles.motion]
C2 = 100.0
beta = 1e-3
[vehicles.truth]
c0 = 0.0
c1 = 2.0
[[vehicles.sensors]]
name = "radio"
kind = "position"
rate = 1.0
sigma2 = 1e4
B2 = 1e4
[[vehicles.sensors]]
name = "fix"
kind = "position"
rate = 0.01
sigma2 = 100.0
"""


def test_12_24_estimates_the_bias_of_the_run_from_the_fixes():
    """A constant bias: every fix sees the same b, so (12.24) measures this run's b^2 and says it is one
    chi-square sample of B^2. At a fix, z1 - x2 = b + e - n with e the meter filter's error (variance
    D_r, independent from fix to fix 100 s apart: its time constant is 33 s) and n the fix's: the mean
    of (z1 - x2)^2 - D_r - r over N fixes is b^2 to 3 SE, SE^2 = (4 b^2 D + 2 D^2) / N, D = D_r + r."""
    settings = AccuracySettings(systematic={"radio": SystematicSource(source="fixes", fixes="fix")})
    for seed in (1, 2, 3):
        sim = simulate(parse_scenario(FIXES), seed=seed)
        engine = Engine(sim.engine_config().model_copy(update={"accuracy": "honest",
                                                               "accuracy_settings": settings}))
        last = None
        for m in sim.messages():
            if m.topic_kind == "sensor":
                for o in engine.feed(m.vehicle, m.sensor, m.payload):
                    if isinstance(o, Estimate) and o.extras:
                        last = o.extras
        run = sim.vehicles["v"]
        out = run.sensors["radio"]
        i = np.searchsorted(run.truth.t_ns, out.t_ns)
        b = float(np.mean(out.value[:, 0] - run.truth.position[i, 0]))  # the run's bias, to 0.2 m
        src = engine.vehicles["v"].indicator.systematic.sources["radio"]
        D = float(src.filter.P[0, 0]) + 100.0 * 0.01  # r = sigma2 / period of the fixes
        se = math.sqrt((4.0 * b * b * D + 2.0 * D * D) / src.n)
        estimate = last["systematic_rms"]["radio"][0] ** 2
        assert max(b * b - 3.0 * se, 0.0) <= estimate <= b * b + 3.0 * se, (estimate, b * b, se)
        assert src.n >= 30 and src.n_eff == pytest.approx(1.0)
