"""Reproducibility, schedules, commands, message order and output faults of the simulator."""

import math

import numpy as np
import pytest
from scipy import stats

from adaptnav.sim import Scenario, load_scenario, simulate
from adaptnav.types import Command

NS = 10**9


def _scenario(p=None, a=None, n_axes=2, duration=100.0, seed=5, **extra):
    return Scenario.model_validate({
        "name": "f", "duration": duration, "seed": seed,
        "vehicles": [{
            "name": "v", "axes": [f"x{i}" for i in range(n_axes)],
            "motion": {"C2": 100.0, "beta": 1e-2}, "truth": {"c0": 0.0, "c1_std": 2.0},
            "sensors": [{"name": "p", "kind": "position", "rate": 1.0, "sigma2": 100.0, **(p or {})},
                        {"name": "a", "kind": "acceleration", "rate": 2.0, "sigma2": 1e-4, **(a or {})}],
        }, *extra.get("more_vehicles", [])],
    })


def _at(out, t0, t1):
    t = out.t_ns / NS
    return (t >= t0) & (t <= t1)


def test_same_seed_same_messages_and_a_different_seed_different_ones():
    scenario = load_scenario("pos_astro_vel_failure")
    first = list(simulate(scenario, seed=11).messages())
    assert first == list(simulate(scenario, seed=11).messages())
    assert list(simulate(scenario).messages()) == list(simulate(scenario, seed=scenario.seed).messages())
    other = list(simulate(scenario, seed=12).messages())
    assert [m.t for m in other] == [m.t for m in first]
    assert sum(a.payload != b.payload for a, b in zip(first, other, strict=True)) == len(first)
    with pytest.raises(ValueError, match="non-negative"):
        simulate(scenario, seed=-1)


def test_faults_change_only_the_reported_samples_and_exactly_as_configured():
    p_faults = [
        {"type": "bias_step", "t0": 20.0, "t1": 40.0, "value": [100.0, -200.0] * 25},
        {"type": "ramp", "t0": 50.0, "t1": 60.0, "rate": 3.0},
        {"type": "spikes", "t0": 70.0, "t1": 90.0, "p": 0.3, "magnitude": 1e4},
    ]
    a_faults = [{"type": "stuck", "t0": 30.0, "t1": 35.0},
                {"type": "noise_burst", "t0": 60.0, "t1": 80.0, "factor": 10.0}]
    clean = simulate(_scenario(n_axes=50)).vehicles["v"]
    faulty = simulate(_scenario({"faults": p_faults}, {"faults": a_faults}, n_axes=50)).vehicles["v"]
    for field in ("t_ns", "position", "velocity"):
        np.testing.assert_array_equal(getattr(clean.truth, field), getattr(faulty.truth, field))

    p, p0 = faulty.sensors["p"], clean.sensors["p"]
    diff = p.value - p0.value
    t = p.t_ns / NS
    bias, ramp, spikes = _at(p, 20, 40), _at(p, 50, 60), _at(p, 70, 90)
    np.testing.assert_array_equal(diff[~(bias | ramp | spikes)], 0.0)
    np.testing.assert_allclose(diff[bias], np.broadcast_to([100.0, -200.0] * 25, diff[bias].shape), atol=1e-9)
    np.testing.assert_allclose(diff[ramp], np.outer(3.0 * (t[ramp] - 50.0), [1.0] * 50), atol=1e-9)
    hits = diff[spikes]
    assert set(np.round(np.unique(hits))) == {-1e4, 0.0, 1e4}
    n = hits.size
    assert stats.binom.ppf(1e-4, n, 0.3) < np.count_nonzero(hits) < stats.binom.ppf(1 - 1e-4, n, 0.3)

    a, a0 = faulty.sensors["a"], clean.sensors["a"]
    stuck, burst = _at(a, 30, 35), _at(a, 60, 80)
    assert a.t_ns[stuck][0] == 30 * NS
    np.testing.assert_array_equal(a.value[stuck], np.broadcast_to(a0.value[stuck][0], a.value[stuck].shape))
    np.testing.assert_array_equal(a.value[~(stuck | burst)], a0.value[~(stuck | burst)])
    extra = (a.value - a0.value)[burst]
    ratio = float(np.sum(extra**2)) / ((10.0 - 1.0) * 1e-4 / 0.5)
    assert stats.chi2.ppf(1e-4, extra.size) < ratio < stats.chi2.ppf(1 - 1e-4, extra.size)


def test_a_dropout_removes_samples_and_an_accelerometer_integrates_through_it():
    drop = [{"type": "dropout", "t0": 20.0, "t1": 30.0}]
    clean = simulate(_scenario()).vehicles["v"]
    faulty = simulate(_scenario({"faults": drop}, {"faults": drop})).vehicles["v"]

    p, p0 = faulty.sensors["p"], clean.sensors["p"]
    assert not _at(p, 20, 30).any() and p.t_ns.size == p0.t_ns.size - 11
    assert list(p.seq[19:21]) == [19, 31]
    np.testing.assert_array_equal(p.value, p0.value[p0.seq[p.seq]])

    a, a0 = faulty.sensors["a"], clean.sensors["a"]
    after = int(np.flatnonzero(a.t_ns == int(30.5 * NS))[0])
    assert a.t_ns[after - 1] == int(19.5 * NS) and a.seq[after] - a.seq[after - 1] == 22
    merged = a0.value[(a0.t_ns > int(19.5 * NS)) & (a0.t_ns <= int(30.5 * NS))]
    np.testing.assert_allclose(a.value[after], merged.mean(axis=0), rtol=1e-12)
    np.testing.assert_array_equal(np.delete(a.value, after, axis=0), a0.value[np.delete(a.seq, after)])

    common = np.isin(clean.truth.t_ns, faulty.truth.t_ns)
    np.testing.assert_array_equal(clean.truth.position[common], faulty.truth.position)


@pytest.mark.parametrize("announced", [True, False])
def test_sensors_report_only_inside_their_on_windows(announced):
    windows = [[0.0, 30.0], [50.0, 70.0], [80.0, 100.0]]
    schedule = {"on": windows, "announced": announced}
    sim = simulate(_scenario(schedule, schedule))
    run = sim.vehicles["v"]
    assert list(run.sensors["p"].t_ns // NS) == [*range(0, 30), *range(50, 70), *range(80, 100)]
    a_times = run.sensors["a"].t_ns / NS
    expected = [t / 2 for w0, w1 in windows for t in range(int(2 * w0) + 1, int(2 * w1))]
    assert list(a_times) == expected
    commands = [m.payload for m in sim.messages() if m.topic_kind == "command"]
    if announced:
        assert commands == [Command(kind, s, t) for t, kind in [(30.0, "sensor_off"), (50.0, "sensor_on"),
                                                                  (70.0, "sensor_off"), (80.0, "sensor_on")]
                            for s in ("a", "p")]
    else:
        assert commands == []


def test_messages_are_in_time_order_commands_first_then_samples_by_sensor_then_truth():
    second = {"name": "w", "truth": {"c0": 0.0, "c1": 0.0},
              "sensors": [{"name": "q", "kind": "velocity", "rate": 4.0, "sigma2": 1.0}]}
    sim = simulate(_scenario({"on": [[0.0, 40.0], [50.0, 100.0]], "announced": True}, more_vehicles=[second]))
    messages = list(sim.messages())
    rank = {"command": 0, "sensor": 1, "truth": 2}
    keys = [(m.t, rank[m.topic_kind], m.vehicle, m.sensor or "") for m in messages]
    assert keys == sorted(keys)
    at_50 = [(m.vehicle, m.topic_kind, m.sensor) for m in messages if m.t == 50.0]
    assert at_50 == [("v", "command", None), ("v", "sensor", "a"), ("v", "sensor", "p"), ("w", "sensor", "q"),
                     ("v", "truth", None), ("w", "truth", None)]
    truth_t = {(m.vehicle, m.t) for m in messages if m.topic_kind == "truth"}
    assert truth_t == {(m.vehicle, m.t) for m in messages if m.topic_kind == "sensor"}
    for m in messages:
        if m.topic_kind == "sensor":
            assert m.payload.t == m.t and len(m.payload.value) == len(sim.axes[m.vehicle])
            assert all(isinstance(x, float) and math.isfinite(x) for x in m.payload.value)


def test_engine_config_carries_the_true_parameters_at_a_time_with_the_period():
    scenario = _scenario({"B2": 4.0, "changes": [{"param": "sigma2", "t0": 40.0, "to": 900.0}]},
                         {"Omega": 0.0})
    sim = simulate(scenario)
    early, late = sim.engine_config(), sim.engine_config(t=50.0)
    v = early.vehicles["v"]
    assert v.axes == ("x0", "x1") and v.motion == scenario.vehicles[0].motion
    assert (v.sensors["p"].sigma2, v.sensors["p"].B2, v.sensors["p"].period) == (100.0, 4.0, 1.0)
    assert (v.sensors["a"].kind, v.sensors["a"].Omega, v.sensors["a"].period) == ("acceleration", 0.0, 0.5)
    assert late.vehicles["v"].sensors["p"].sigma2 == 900.0
