"""Sensors' time offsets: the cross-spectral phase estimate against Monte Carlo runs with known delays,
the simulator's late stamps, the vehicle's shifted measurement times, and online learning end to end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adaptnav.config import EngineConfig, with_adaptive_roles
from adaptnav.engine import Engine
from adaptnav.settings.tuning import TuningSettings
from adaptnav.sim import Scenario, simulate
from adaptnav.tuning.delay_learner import MAX_SE_SHARE
from adaptnav.tuning.delays import PairSpectrum
from adaptnav.types import Estimate, ParamReport

RATES = (50.0, 47.9)


def _ou_acceleration_pair(seed: int, delay: float, duration: float, noise: tuple[float, float]):
    """Two accelerometers' interval means of one OU velocity (beta 2 1/s, C2 1), y's stamps late by
    ``delay``: the exact velocity at the interval ends, differenced (the mean acceleration over each)."""
    rng = np.random.default_rng(seed)
    beta, C2 = 2.0, 1.0
    stamps = [np.arange(0.2, duration, 1.0 / rate) for rate in RATES]
    measured = [stamps[0], stamps[1] - delay]
    times = np.unique(np.concatenate(measured))
    v = np.empty(times.size)
    v[0] = rng.normal() * math.sqrt(C2)
    a = np.exp(-beta * np.diff(times))
    w = rng.normal(size=a.size) * np.sqrt(C2 * (1.0 - a * a))
    for i in range(1, times.size):
        v[i] = a[i - 1] * v[i - 1] + w[i - 1]
    out = []
    for which, (stamp, at) in enumerate(zip(stamps, measured, strict=True)):
        vel = np.interp(at, times, v)
        mean = np.diff(vel) / np.diff(at)
        out.append((stamp[1:], mean + noise[which] * rng.normal(size=mean.size)))
    return out


def _estimate(seed: int, delay: float, duration: float = 45.0, noise: tuple[float, float] = (0.3, 0.6)):
    (tx, zx), (ty, zy) = _ou_acceleration_pair(seed, delay, duration, noise)
    spectrum = PairSpectrum("acceleration", "acceleration", 1)
    events = sorted([(t, 0, z) for t, z in zip(tx, zx, strict=True)] + [(t, 1, z) for t, z in zip(ty, zy, strict=True)])
    for t, which, z in events:
        spectrum.add(which, float(t), (float(z),))
    return spectrum.estimate()


def test_the_phase_slopes_se_matches_the_scatter_of_monte_carlo_delays():
    """400 independent runs of 45 s with a 12 ms delay: the SD of the errors over the RMS of the SEs is 1
    for an honest SE, known to about 4 % from 400 runs (the errors are close to normal); the band
    fails an SE 20 % too large (0.83) or too small (1.25)."""
    truth = 0.012
    estimates = [_estimate(seed, truth) for seed in range(400)]
    assert all(e is not None for e in estimates)
    errors = np.array([e.value - truth for e in estimates])
    se = np.array([e.se for e in estimates])
    assert abs(np.mean(errors)) < 3.0 * np.std(errors) / math.sqrt(errors.size)  # unbiased
    band = (0.89, 1.12)
    for wrong, inside in ((1.0, True), (1.2, False), (1 / 1.2, False)):
        ratio = float(np.std(errors, ddof=1) / np.sqrt(np.mean((wrong * se) ** 2)))
        assert (band[0] < ratio < band[1]) is inside, (wrong, ratio)


def test_no_estimate_before_enough_segments_and_none_without_coherence():
    short = _estimate(0, 0.01, duration=20.0)
    assert short is None
    (tx, zx), (ty, _) = _ou_acceleration_pair(1, 0.0, 60.0, (0.3, 0.6))
    spectrum = PairSpectrum("acceleration", "acceleration", 1)
    rng = np.random.default_rng(5)
    events = sorted([(t, 0, z) for t, z in zip(tx, zx, strict=True)] + [(t, 1, rng.normal()) for t in ty])
    for t, which, z in events:
        spectrum.add(which, float(t), (float(z),))
    e = spectrum.estimate()  # y is independent noise: no phase to fit, or an SE too wide to be proposed
    assert e is None or e.se > MAX_SE_SHARE / RATES[1]


def _scenario(delay: float, duration: float = 120.0, seed: int = 4) -> Scenario:
    return Scenario.model_validate({
        "name": "delay", "duration": duration, "seed": seed,
        "vehicles": [{"name": "v", "axes": ["x"], "motion": {"C2": 4.0, "beta": 1.0},
                      "truth": {"c0": [0.0], "c1": [0.0]},
                      "sensors": [
                          {"name": "a", "kind": "position", "sigma2": 1e-5, "rate": 50.0},
                          {"name": "b", "kind": "position", "sigma2": 4e-5, "rate": 47.9, "delay": delay}]}]})


def test_a_simulated_sensor_stamps_its_samples_late_and_the_truth_is_given_at_the_stamps():
    delay = 0.03
    late, on_time = simulate(_scenario(delay, 20.0)), simulate(_scenario(0.0, 20.0))
    b_late, b_on = late.vehicles["v"].sensors["b"], on_time.vehicles["v"].sensors["b"]
    assert np.array_equal(b_late.t_ns - b_on.t_ns, np.full(b_on.t_ns.size, 30_000_000))
    truth = late.vehicles["v"].truth
    assert set(b_late.t_ns.tolist()) <= set(truth.t_ns.tolist())
    # the sample stamped t measured the position at t - delay: closer to the truth then than at t
    at = np.searchsorted(truth.t_ns, b_late.t_ns)
    earlier = np.interp(b_late.t_ns - 30_000_000, truth.t_ns, truth.position[:, 0])
    noise = math.sqrt(4e-5 * 47.9)
    assert np.std(b_late.value[:, 0] - earlier) < 1.3 * noise
    assert np.std(b_late.value[:, 0] - truth.position[at, 0]) > 1.5 * noise
    with pytest.raises(ValueError, match="late"):
        _scenario(-0.01)


def _run(config: EngineConfig, sim) -> tuple[np.ndarray, np.ndarray, ParamReport]:
    engine = Engine(config)
    truth = {}
    estimates: list[Estimate] = []
    last = None
    for m in sim.messages():
        if m.topic_kind == "truth":
            truth[round(m.t * 1e9)] = m.payload.position[0]
        elif m.topic_kind == "sensor":
            for o in engine.feed(m.vehicle, m.sensor, m.payload):
                if type(o) is Estimate and o.t > 20.0:
                    estimates.append(o)
                elif type(o) is ParamReport:
                    last = o
    err = np.array([e.position[0] - truth[round(e.t * 1e9)] for e in estimates])
    var = np.array([e.var_position[0] for e in estimates])
    return err, var, last


def test_the_filter_takes_a_late_sensor_at_its_measurement_time_and_publishes_at_the_stamp():
    """With b's 30 ms delay known the estimate is as accurate as with no delay at all (the late sensor
    only adds its information later) and its variance is honest; taken at its stamps it is far worse."""
    delay = 0.03
    late = simulate(_scenario(delay))
    known = late.engine_config()
    err, var, _ = _run(known, late)
    err0, _, _ = _run(simulate(_scenario(0.0)).engine_config(), simulate(_scenario(0.0)))
    nees = float(np.mean(err**2 / var))
    # ~5900 estimates, correlated over about the filter's time constant (~0.1 s): n_eff >= 500
    assert 0.85 < nees < 1.15
    assert np.mean(err**2) < 1.25 * np.mean(err0**2)
    ignored = known.model_copy(deep=True)
    ignored.vehicles["v"].sensors["b"] = ignored.vehicles["v"].sensors["b"].replace(delay=0.0)
    err_ignored, _, _ = _run(ignored, late)
    assert np.mean(err_ignored**2) > 1.4 * np.mean(err**2)


def test_the_default_roles_learn_a_delay_and_report_it_and_report_none_without_one():
    config = with_adaptive_roles(EngineConfig(tuning_settings=TuningSettings(time_reference="a")))
    _, _, report = _run(config, simulate(_scenario(0.03, 200.0)))
    d = report.sensors["b"]["delay"]
    assert abs(d.value - 0.03) < max(2.0 * d.se, 1e-3) and d.se > 0.0
    assert "delay" not in report.sensors["a"]
    # one stream (seed 5): how often a delay is learned where there is none is measured by `bench delays`
    _, _, report0 = _run(config, simulate(_scenario(0.0, 200.0, seed=5)))
    assert all("delay" not in values for values in report0.sensors.values())


def test_offsets_join_the_pairs_into_offsets_against_the_reference():
    """A chain r-a-b: b's offset is the sum of the two pairs' and its variance the sum of theirs; a
    third pair r-b averages in with inverse-variance weights; a sensor no pair joins is left out."""
    from adaptnav.tuning.delay_learner import offsets
    from adaptnav.tuning.delays import DelayEstimate

    chain = {("a", "r"): DelayEstimate(-0.010, 0.001, 40), ("a", "b"): DelayEstimate(0.004, 0.002, 40),
             ("c", "d"): DelayEstimate(0.5, 0.001, 40)}
    got = offsets(chain, "r")
    assert set(got) == {"a", "b"}
    assert math.isclose(got["a"].value, 0.010) and math.isclose(got["b"].value, 0.014)
    assert math.isclose(got["b"].se, math.hypot(0.001, 0.002))
    closed = {**chain, ("b", "r"): DelayEstimate(-0.016, 0.002, 40)}
    b = offsets(closed, "r")["b"]
    via_chain, direct = (0.014, 0.001**2 + 0.002**2), (0.016, 0.002**2)
    w = (1 / via_chain[1], 1 / direct[1])
    # (a's offset moves too: the weighted mean of b over its two routes is a bound on the change)
    assert min(via_chain[0], direct[0]) < b.value < max(via_chain[0], direct[0])
    assert b.se < math.sqrt(1 / sum(w)) * 1.0001
