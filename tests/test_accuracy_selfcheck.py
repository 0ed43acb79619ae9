"""The self-check of the accuracy indication: its consistency test, the factor it measures, the
widening that factor gives, and the events that say so.

Oracles: chi-square statistics of simulated innovations with a known variance ratio lambda; the error
covariance of a filter whose sensor really has lambda times its modelled white noise, from the joint
covariance of state and estimate (tests/accuracy_oracles.py); and the jamming scenario (16), whose
radio noise rises 400x in intensity over [900, 1500] s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from accuracy_oracles import actual_error, periodic
from scipy.stats import binom, chi2

from adaptnav.accuracy.parameters import parameters
from adaptnav.accuracy.selfcheck import ConsistencyWindow, SensorCheck
from adaptnav.accuracy.shadow import GroupShadow
from adaptnav.engine import Engine
from adaptnav.filters.kalman import ContinuousDiscreteKF
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.sim import load_scenario, simulate
from adaptnav.types import Code, Estimate, Event, EventType


def test_the_test_keeps_its_false_alarm_rate_on_consistent_innovations():
    """Independent windows of 100 consistent innovations: the share flagged is alpha (binomial band)."""
    rng = np.random.default_rng(5)
    windows, alpha = 4000, 1e-2
    flagged = 0
    for _ in range(windows):
        w = ConsistencyWindow(100, alpha)
        for q in rng.standard_normal(100) ** 2:
            w.add(float(q), 1)
        flagged += w.flagged
    lo, hi = binom.ppf(0.0005, windows, alpha), binom.ppf(0.9995, windows, alpha)
    assert lo <= flagged <= hi


@pytest.mark.parametrize("lam", [1.0, 1.5, 4.0, 400.0])
def test_the_measured_factor_is_the_true_variance_ratio(lam):
    """Innovations lambda times their predicted variance: the window's factor is lambda to its chi-square
    spread (sqrt(2/dof)): 3 sigma bands, 2000 dof, so 1.5 is told from 1 and from 2."""
    rng = np.random.default_rng(int(lam * 10))
    w = ConsistencyWindow(1000, 1e-3)
    for q in lam * rng.standard_normal((1000, 2)) ** 2:
        w.add(float(q.sum()), 2)
    assert w.factor == pytest.approx(lam, rel=3.0 * math.sqrt(2.0 / 2000))
    assert w.flagged == (lam > 1.0)


def test_the_noise_factor_is_matched_on_the_applied_innovations_since_the_flag():
    """S = h'Ph + r with h'Ph = r: an innovation nu^2 = lambda r + h'Ph has matching term
    (nu^2 - h'Ph)/r = lambda; only flagged sensors get a factor, from their applied samples."""
    c = SensorCheck(50, 1e-3)
    rng = np.random.default_rng(1)
    for z in rng.standard_normal(50):
        nu2 = 2.0 * z * z  # consistent: E nu^2 = S = 2
        c.add(nu2 / 2.0, 1, nu2 - 1.0, 1)
    assert c.excess == 0.0
    lam = 25.0
    for z in rng.standard_normal(2000):
        nu2 = (lam + 1.0) * z * z
        applied = nu2 < 9.0 * 26.0
        c.add(nu2 / 2.0, 1, nu2 - 1.0 if applied else 0.0, 1 if applied else 0)
    assert c.all.flagged
    assert c.excess == pytest.approx(np.mean([v for v, _ in c.matching.values]) - 1.0, rel=1e-12)
    assert 0.0 < c.excess < lam - 1.0  # the applied ones are the smaller ones


def test_the_excess_covariance_is_the_actual_error_of_a_noisier_sensor():
    """A radio whose white noise is really lambda = 9 times its model's: P + X is the filter's actual
    error covariance (oracle: the filter's gains on data from the noisier truth), exactly."""
    motion = MotionParams(C2=100.0, beta=1e-3, var_c0=1e4, var_c1=100.0)
    sensors = {"radio": SensorParams(kind="position", sigma2=1e6, B2=2500.0, gamma=1e-3, period=1.0),
               "doppler": SensorParams(kind="velocity", sigma2=1.0, period=1.0)}
    lam = 9.0
    periods = {"radio": 1.0, "doppler": 1.0}
    schedule = periodic(periods, 300.0)
    model = assemble(motion, sensors)
    f = ContinuousDiscreteKF(model, t=0.0)
    shadow = GroupShadow(model, parameters(model, motion, sensors), t=0.0)
    for t, name in schedule:
        m = model.measurements[name]
        f.predict(t)
        shadow.predict(t)
        result = f.update(m.h, np.zeros(1), m.sigma2)
        shadow.update(name, result, nominal=False, excess=lam - 1.0 if name == "radio" else 0.0)
        shadow.anchor(f.P)
    truth = assemble(motion, {**sensors, "radio": sensors["radio"].replace(sigma2=lam * 1e6)})
    A = actual_error(truth, model, periods, schedule)
    np.testing.assert_allclose(f.P + shadow.X, A, rtol=1e-9, atol=1e-9 * np.abs(A).max())
    s = shadow.sensitivities()
    assert s.position + s.excess_position == pytest.approx(A[0, 0], rel=1e-9)


def _jamming(accuracy: str):
    sim = simulate(load_scenario("jamming"), seed=2)
    engine = Engine(sim.engine_config().model_copy(update={"accuracy": accuracy}))
    estimates, events = [], []
    for m in sim.messages():
        if m.topic_kind == "sensor":
            for o in engine.feed(m.vehicle, m.sensor, m.payload):
                if isinstance(o, Estimate):
                    estimates.append(o)
                elif isinstance(o, Event) and o.code == Code.SELF_CHECK:
                    events.append(o)
    return estimates, events


def test_jamming_is_flagged_the_indication_widened_and_the_recovery_said():
    honest, events = _jamming("honest")
    plain, none = _jamming("covariance")
    assert none == []
    radio = [e for e in events if e.sensor == "radio"]
    assert radio[0].type == EventType.ALARM and 900.0 <= radio[0].t <= 920.0
    assert radio[0].evidence["test"] == "nis" and radio[0].evidence["nis"] > radio[0].evidence["threshold"]
    assert "not to be trusted" in radio[0].detail
    back = next(e for e in radio if e.type == EventType.RECOVERED)
    assert back.t >= 1500.0  # once the filter's own innovations fit again: its error has decayed
    assert [e.t for e in honest] == [e.t for e in plain]  # the same estimates, one per sample
    late = [(h, p) for h, p in zip(honest, plain, strict=True) if 1300.0 <= h.t < 1500.0]
    assert min(h.var_position[0] / p.var_position[0] for h, p in late) > 10.0
    assert all(h.extras["self_check"][0] > 10.0 for h, _ in late)
    assert all(h.extras["budget"]["self_check"][0] > 0.9 for h, _ in late)
    before = [(h, p) for h, p in zip(honest, plain, strict=True) if 500.0 <= h.t < 900.0]
    assert all(h.var_position[0] == pytest.approx(p.var_position[0], rel=1e-9) for h, p in before)
    assert all(h.extras["self_check"][0] == 1.0 for h, _ in before)


def test_the_widening_decays_with_the_filters_memory_after_the_jam():
    honest, _ = _jamming("honest")
    ratio = {round(e.t): e.extras["self_check"][0] for e in honest if e.extras and e.t % 50.0 == 0.0}
    assert ratio[1500] > ratio[1700] > ratio[2000] > ratio[2350] >= 1.0
    assert ratio[2350] < 0.5 * ratio[1700]


def test_two_redundant_meters_are_checked_against_each_other():
    """The pairwise disagreement: the same kind sampled at the same times. Consistent meters pass; a
    meter 4 times noisier than its model is flagged by the pair too (chi-square, 100-sample window)."""
    from adaptnav.sim import parse_scenario

    text = """
name = "pair"
duration = 1200.0
[[vehicles]]
name = "v"
[vehicles.motion]
C2 = 100.0
beta = 1e-3
[vehicles.truth]
c0 = 0.0
c1 = 2.0
[[vehicles.sensors]]
name = "a"
kind = "position"
rate = 1.0
sigma2 = 1e4
[[vehicles.sensors]]
name = "b"
kind = "position"
rate = 1.0
sigma2 = 1e4
[[vehicles.sensors.faults]]
type = "noise_burst"
t0 = 600.0
t1 = 1200.0
factor = 4.0
"""
    sim = simulate(parse_scenario(text), seed=4)
    engine = Engine(sim.engine_config().model_copy(update={"accuracy": "honest"}))
    events = []
    for m in sim.messages():
        if m.topic_kind == "sensor":
            events += [o for o in engine.feed(m.vehicle, m.sensor, m.payload)
                       if isinstance(o, Event) and o.code == Code.SELF_CHECK]
    pair = [e for e in events if e.evidence and e.evidence["test"] == "disagreement"]
    assert pair and pair[0].type == EventType.ALARM and 600.0 <= pair[0].t <= 700.0
    assert pair[0].evidence["pair"] == ["a", "b"]
    assert not [e for e in events if e.t < 600.0]
    # the pair's predicted variance: twice the per-sample noise, the coordinate cancels
    from adaptnav.settings.accuracy import AccuracySettings

    threshold = chi2.ppf(1 - AccuracySettings().self_check_alpha, 100)
    assert pair[0].evidence["threshold"] == pytest.approx(threshold, rel=1e-9)


def test_the_mean_error_of_an_offset_is_the_filters_own_response_to_it():
    """A position meter offset by d = 40 m on both axes, the truth and the noise zero: the estimate's
    error is then the mean error alone, and the recursion M (driven by the same gains with d) is it,
    exactly."""
    motion = MotionParams(C2=100.0, beta=1e-3, var_c0=1e4, var_c1=100.0)
    sensors = {"radio": SensorParams(kind="position", sigma2=1e6, period=1.0),
               "doppler": SensorParams(kind="velocity", sigma2=1.0, period=1.0)}
    model = assemble(motion, sensors)
    f = ContinuousDiscreteKF(model, t=0.0, signals=2)
    shadow = GroupShadow(model, parameters(model, motion, sensors), t=0.0)
    d = np.array([40.0, -25.0])
    for t, name in periodic({"radio": 1.0, "doppler": 1.0}, 400.0):
        m = model.measurements[name]
        f.predict(t)
        shadow.predict(t)
        z = d if name == "radio" else np.zeros(2)
        result = f.update(m.h, z, m.sigma2)
        shadow.update(name, result, nominal=False, offset=d if name == "radio" else None)
        shadow.anchor(f.P)
    np.testing.assert_allclose(shadow.M, -f.x, rtol=1e-9, atol=1e-9)
    s = shadow.sensitivities()
    np.testing.assert_allclose(s.mean_position, -f.x[0], rtol=1e-9)


def test_a_bias_step_is_found_and_its_effect_carried_until_the_filter_forgets_it():
    """structure_bias10: one of three position meters steps by 10 sigma over [600, 1200] s. The
    self-check flags it, finds the offset and the indication carries the mean error it causes."""
    sim = simulate(load_scenario("structure_bias10"), seed=1)
    honest, plain = [], []
    events = []
    for accuracy, out in (("honest", honest), ("covariance", plain)):
        engine = Engine(sim.engine_config().model_copy(update={"accuracy": accuracy}))
        for m in sim.messages():
            if m.topic_kind == "sensor":
                for o in engine.feed(m.vehicle, m.sensor, m.payload):
                    if isinstance(o, Estimate):
                        out.append(o)
                    elif accuracy == "honest" and isinstance(o, Event) and o.code == Code.SELF_CHECK:
                        events.append(o)
    faulty = next(s.name for v in load_scenario("structure_bias10").vehicles for s in v.sensors if s.faults)
    first = next(e for e in events if e.sensor == faulty)
    assert first.type == EventType.ALARM and 600.0 <= first.t <= 640.0
    assert all(e.t >= 600.0 for e in events)
    late = [(h, p) for h, p in zip(honest, plain, strict=True) if 750.0 <= h.t < 1200.0]
    assert min(h.var_position[0] / p.var_position[0] for h, p in late) > 20.0
    before = [(h, p) for h, p in zip(honest, plain, strict=True) if 300.0 <= h.t < 600.0]
    assert all(h.var_position[0] == pytest.approx(p.var_position[0], rel=1e-9) for h, p in before)
