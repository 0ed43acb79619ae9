"""The tolerance forecast and its alarm (book section 12.6, (12.23), (6.89), (5.38); theory ch09-12
oracle 15: "(12.23) integrates a piecewise-constant sigma^2(t) exactly; the alarm time solves
D(t*) = sigma0^2", with sigma = 1, B = 0.1 m/s, C0 = 50 m, sigma0 = 300 m -> t* = 2908 s)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from contract import simulated

from adaptnav.accuracy.forecast import Forecast, continuous_form, restrict
from adaptnav.accuracy.formulas import DeadReckoningClock, dead_reckoning_variance, memory_variance
from adaptnav.engine import Engine
from adaptnav.filters.kalman import ContinuousDiscreteKF
from adaptnav.filters.measurement import innovate
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.settings.accuracy import AccuracySettings
from adaptnav.types import Code, Estimate, Event, EventType

BOOK_T_STAR = (-1.0 + math.sqrt(1.0 + 4.0 * 0.01 * (300.0**2 - 50.0**2))) / (2.0 * 0.01)
"""D(t) = t + 0.01 t^2 + 2500 = 300^2: 2908.4 s."""


def test_the_dead_reckoning_clock_gives_the_books_alarm_time():
    clock = DeadReckoningClock(t0=0.0, C0_2=50.0**2, sigma2=1.0, B2_av=0.1**2)
    t_star = clock.alarm_time(300.0**2)
    assert t_star == pytest.approx(BOOK_T_STAR, abs=1e-9) and round(t_star) == 2908
    assert clock.variance(t_star) == pytest.approx(300.0**2, rel=1e-12)
    assert clock.variance(1000.0) == pytest.approx(dead_reckoning_variance(1000.0, 1.0, 0.01, 2500.0), rel=1e-14)


def test_the_clock_integrates_a_piecewise_constant_sigma2_exactly():
    clock = DeadReckoningClock(t0=100.0, C0_2=400.0, sigma2=1.0, B2_av=0.0025)
    clock.set_sigma2(400.0, 4.0)
    clock.set_sigma2(1000.0, 0.25)
    t = 1500.0
    integral = 1.0 * 300.0 + 4.0 * 600.0 + 0.25 * 500.0
    assert clock.variance(t) == pytest.approx(400.0 + integral + 0.0025 * 1400.0**2, rel=1e-13)
    t_star = clock.alarm_time(1e4)
    assert t_star > 1000.0 and clock.variance(t_star) == pytest.approx(1e4, rel=1e-12)
    with pytest.raises(ValueError):
        clock.set_sigma2(900.0, 1.0)


def _dead_reckoning_filter(until: float) -> tuple[ContinuousDiscreteKF, SensorParams]:
    motion = MotionParams(C2=100.0, beta=1e-3, var_c0=2500.0, var_c1=100.0)
    doppler = SensorParams(kind="velocity", sigma2=1.0, B2=0.01, period=0.2)
    model = assemble(motion, {"doppler": doppler})
    f = ContinuousDiscreteKF(model)
    for k in range(1, round(until / 0.2) + 1):
        f.predict(k * 0.2)
        f.apply(innovate(f, model.measurements["doppler"], np.zeros(1), 0.2))
    return f, doppler


def test_the_forecast_follows_the_sampled_filter_in_dead_reckoning():
    """From the filter at t = 10 s, the continuous flow predicts the 5 Hz filter's variance 990 s and
    3990 s later, and the time it reaches a level, to the sampling's own effect (a few 1e-4)."""
    start, _ = _dead_reckoning_filter(10.0)
    form = continuous_form(start.model, ["doppler"])
    fc = Forecast(form, horizon=86400.0)
    P = restrict(start.P, start.model.states, form.states)
    for dt in (990.0, 3990.0):
        later, _ = _dead_reckoning_filter(10.0 + dt)
        assert fc.at(P, dt)[0, 0] == pytest.approx(later.P[0, 0], rel=1e-3)
    target, _ = _dead_reckoning_filter(1000.0)
    assert fc.time_to(P, target.P[0, 0]) == pytest.approx(990.0, abs=2.0)
    assert fc.time_to(P, 1.0) == 0.0
    assert fc.time_to(P, 1e30) is None


def test_memory_mode_forecast_is_the_extrapolation_of_chapter_5():
    """No sensor: the flow is the prediction itself. From exactly known s, u and c1 it is (5.38),
    D_s = C^2/beta^2 (2 beta dt - 3 + 4E - E^2), 3.362e7 m^2 at dt = 1000 s (theory ch05-08, oracle 1);
    from a filtered state it is (6.89) corrected, to O(beta dt) (here a ship's beta = 1e-5 1/s)."""
    motion = MotionParams(C2=100.0, beta=1e-3, var_c0=0.0, var_c1=0.0)
    model = assemble(motion, {})
    form = continuous_form(model, [])
    fc = Forecast(form, horizon=86400.0)
    P0 = np.zeros((model.n, model.n))
    E = math.exp(-1.0)
    assert fc.at(P0, 1000.0)[0, 0] == pytest.approx(100.0 / 1e-6 * (2.0 - 3.0 + 4.0 * E - E * E), rel=1e-9)
    assert fc.at(P0, 1000.0)[0, 0] == pytest.approx(3.362e7, rel=1e-3)
    ship = assemble(MotionParams(C2=1e4, beta=1e-5, var_c0=0.0, var_c1=0.0), {})
    s, u = ship.index("s"), ship.index("u")
    P = np.zeros((ship.n, ship.n))
    P[s, s], P[s, u], P[u, u] = 900.0, 30.0, 4.0
    P[u, s] = P[s, u]
    fc = Forecast(continuous_form(ship, []), horizon=86400.0)
    for dt in (20.0, 100.0):
        expected = memory_variance(dt, 900.0, 30.0, 4.0, 1e4, 1e-5)
        assert fc.at(P, dt)[0, 0] == pytest.approx(expected, rel=2e-5 * dt)


def _book_run(settings: AccuracySettings, fixes_on_alarm: bool) -> tuple[list[Event], list[Estimate]]:
    sim = simulated("accuracy_fix_on_demand")  # seed 3, simulated once for the five runs
    config = sim.engine_config().model_copy(update={"accuracy": "honest", "accuracy_settings": settings})
    engine = Engine(config)
    events, estimates = [], []
    alarmed = False
    for m in sim.messages():
        if m.topic_kind != "sensor" or m.vehicle != "book" or m.t > 4000.0:
            continue
        if m.sensor == "fix" and not (fixes_on_alarm and alarmed):
            continue
        for o in engine.feed(m.vehicle, m.sensor, m.payload):
            if isinstance(o, Estimate):
                estimates.append(o)
            elif isinstance(o, Event) and o.code == Code.TOLERANCE:
                events.append(o)
                alarmed = o.type == EventType.ALARM
    return events, estimates


def test_the_indicator_forecasts_and_raises_the_books_dead_reckoning_alarm():
    events, estimates = _book_run(AccuracySettings(tolerance=300.0), fixes_on_alarm=False)
    first = next(e for e in estimates if e.t >= 10.0)
    (t_left,) = first.extras["time_to_tolerance"]
    assert first.t + t_left == pytest.approx(BOOK_T_STAR, abs=3.0)
    assert [e.type for e in events] == [EventType.ALARM]
    assert events[0].t == pytest.approx(BOOK_T_STAR, abs=3.0)
    assert events[0].evidence["tolerance"] == 300.0 and events[0].evidence["rms"] >= 300.0
    at_alarm = next(e for e in estimates if e.t >= events[0].t)
    assert math.sqrt(at_alarm.var_position[0]) == pytest.approx(300.0, rel=2e-3)


def test_a_fix_taken_on_the_alarm_brings_the_recovered_event_and_a_new_forecast():
    events, estimates = _book_run(AccuracySettings(tolerance=300.0), fixes_on_alarm=True)
    assert [e.type for e in events][:2] == [EventType.ALARM, EventType.RECOVERED]
    alarm, recovered = events[0], events[1]
    assert 0.0 < recovered.t - alarm.t <= 10.0 + 3.0  # a fix comes every 10 s
    assert recovered.evidence["rms"] < 0.9 * 300.0
    after = next(e for e in estimates if e.t > recovered.t + 5.0)
    (t_left,) = after.extras["time_to_tolerance"]
    assert t_left > 1000.0  # dead reckoning again from a 10 m fix


def test_the_lead_raises_the_alarm_that_much_before_the_crossing():
    events, _ = _book_run(AccuracySettings(tolerance=300.0, tolerance_lead=600.0), fixes_on_alarm=False)
    assert events[0].type == EventType.ALARM
    assert events[0].t == pytest.approx(BOOK_T_STAR - 600.0, abs=3.0)
    assert events[0].evidence["rms"] < 300.0
    assert "will exceed" in events[0].detail


def test_no_tolerance_means_no_forecast_and_a_wrong_axis_count_is_reported_once():
    _, estimates = _book_run(AccuracySettings(), fixes_on_alarm=False)
    assert all("time_to_tolerance" not in (e.extras or {}) for e in estimates)
    events, estimates = _book_run(AccuracySettings(tolerance=(300.0, 300.0)), fixes_on_alarm=False)
    assert len(events) == 1 and events[0].type == EventType.ALARM and "not given for 1 axes" in events[0].detail
    assert all("time_to_tolerance" not in (e.extras or {}) for e in estimates)
