"""The fault tests one by one (CUSUM onset, stuck values, clock jumps), the pairwise consistency of two
channels (12.19) on simulated data, and the vote."""

import math

import numpy as np
import pytest

from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.structure import thresholds as th
from adaptnav.structure.detectors import cusum, stuck, timing
from adaptnav.structure.pairs import PairAlarm, PairMonitor
from adaptnav.structure.vote import Conflict, Isolation, vote


def test_cusum_finds_a_step_and_estimates_its_onset():
    rng = np.random.default_rng(1)
    z = rng.standard_normal(2000)
    z[1000:] += 1.0
    h = th.cusum_threshold(0.25, 1e5)
    state, found = cusum.initial(1), None
    for i, v in enumerate(z.tolist()):
        state, alarm = cusum.step(state, (v,), float(i), 0.25, h)
        if alarm is not None:
            found = (i, alarm)
            break
    assert found is not None
    i, alarm = found
    assert alarm.direction == +1 and 1000 <= i <= 1000 + 3 * th.siegmund_arl(0.25, h, 1.0)
    assert abs(alarm.onset - 1000) < 25  # Page's estimate: the start of the run that alarmed


def test_stuck_counts_identical_values_and_the_first_repeat():
    state = stuck.EMPTY
    for t, v in enumerate([1.0, 2.0, 2.0, 2.0, 3.0]):
        state = stuck.step(state, (v,), float(t))
        if t == 3:
            assert state.run == 3 and state.since == 2.0
    assert state.run == 1


@pytest.mark.parametrize(("interval", "jump"), [(1.0, False), (3.0, False), (1.5, True), (0.4, True),
                                                (2.6, True), (30.4, False)])
def test_a_clock_jump_is_off_the_grid_a_dropout_is_not(interval, jump):
    assert timing.is_jump(interval, 1.0) is jump
    assert timing.is_jump(interval, None) is False


def _pair_alarms(sigma2_model: float, n: int, rate_per_hour: float, seed: int) -> tuple[int, float]:
    """Two position meters (true sigma2 = 1e6 each) observing the book's aircraft motion at 1 Hz; the
    pair's streams are tested with thresholds for ``rate_per_hour`` alarms per hour and stream."""
    motion = MotionParams(C2=100.0, beta=1e-3)
    model = {"a": SensorParams(kind="position", sigma2=sigma2_model), "b": SensorParams(kind="position",
                                                                                      sigma2=sigma2_model)}
    pair = PairMonitor(("a", "b"), motion, model, 1)
    rng = np.random.default_rng(seed)
    # the motion: dr/dt = u, du = -beta u dt + dw, E dw^2 = 2 beta C2 dt (2.26); exact steps of 1 s
    beta, C2 = 1e-3, 100.0
    a = math.exp(-beta)
    s, u = 0.0, rng.normal(0.0, math.sqrt(C2))
    dof = th.ewma_dof(200)
    h = th.cusum_threshold(0.25, th.arl_samples(rate_per_hour, 1.0), dof)
    alarms = 0
    for k in range(n):
        u_new = a * u + rng.normal(0.0, math.sqrt(C2 * (1 - a * a)))
        s += 0.5 * (u + u_new)  # trapezoid step: its error (centimetres) is nothing against the 1 km noise
        u = u_new
        for name in ("a", "b"):
            z = s + rng.normal(0.0, 1e3)
            found = pair.observe(name, float(k) + (0.0 if name == "a" else 0.5), (z,), 1.0,
                                 None if k == 0 else float(k - 1) + (0.0 if name == "a" else 0.5),
                                 0.25, h, 200, False)
            if found is not None:
                alarms += 1
                pair.reset_tests()
    return alarms, h


def test_a_consistent_pair_alarms_at_the_derived_rate_whatever_the_configured_sigma():
    """The pair's innovations are white under the model: its CUSUMs alarm at the stated rate (here a
    high one, 36 per hour per stream, to count enough in 6 simulated hours); with sigma2 configured 30 %
    too small the stream's level absorbs the constant factor, and the rate is still the stated one."""
    n, rate = 21_600, 36.0
    expected = 2 * rate * n / 3600.0  # two streams
    for sigma2 in (1e6, 0.7e6):
        alarms, _ = _pair_alarms(sigma2, n, rate, seed=4)
        assert abs(alarms - expected) < 3.0 * math.sqrt(expected) + 0.1 * expected, (sigma2, alarms, expected)


def test_an_inconsistent_pair_alarms_soon():
    motion = MotionParams(C2=100.0, beta=1e-3)
    model = {"a": SensorParams(kind="position", sigma2=1e6), "b": SensorParams(kind="position", sigma2=1e6)}
    pair = PairMonitor(("a", "b"), motion, model, 1)
    rng = np.random.default_rng(9)
    h = th.cusum_threshold(0.25, th.arl_samples(0.025, 1.0), th.ewma_dof(200))
    found = None
    for k in range(2000):
        for name, shift in (("a", 0.0), ("b", 1000.0 if k >= 1000 else 0.0)):
            t = float(k) + (0.0 if name == "a" else 0.5)
            prev = None if k == 0 else t - 1.0
            alarm = pair.observe(name, t, (rng.normal(0.0, 1e3) + shift,), 1.0, prev, 0.25, h, 200, False)
            if alarm is not None and found is None:
                found = alarm
    assert found is not None and 1000 <= found.t < 1000 + 120 and found.onset >= 980


def _alarm(sensor: str, t: float) -> PairAlarm:
    return PairAlarm(sensor, t, t - 5.0, 30.0, 20.0, 0, 1)


def test_vote_isolates_the_sensor_of_two_inconsistent_pairs():
    alarms = {("r1", "r2"): _alarm("r2", 10.0), ("r2", "r3"): _alarm("r2", 12.0)}
    d = vote(alarms, ["r1", "r2", "r3"], 12.0, 60.0)
    assert isinstance(d, Isolation) and d.sensor == "r2" and d.voters == ("r1", "r3") and d.agreeing == ()
    assert d.onset == 5.0


def test_vote_waits_for_a_third_sensor_then_calls_a_conflict():
    alarms = {("r1", "r2"): _alarm("r2", 10.0)}
    assert vote(alarms, ["r1", "r2", "r3"], 30.0, 60.0) is None
    late = vote(alarms, ["r1", "r2", "r3"], 70.0, 60.0)
    assert isinstance(late, Conflict) and late.sensors == ("r1", "r2") and late.third == ("r3",)
    two = vote(alarms, ["r1", "r2"], 10.0, 60.0)
    assert isinstance(two, Conflict) and two.third == ()


def test_vote_ignores_pairs_of_sensors_not_in_use():
    alarms = {("r1", "r2"): _alarm("r2", 10.0), ("r2", "r3"): _alarm("r2", 12.0)}
    assert vote(alarms, ["r1", "r3"], 12.0, 60.0) is None
