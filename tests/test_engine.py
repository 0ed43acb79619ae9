"""The I/O-free engine: one estimate per accepted sample, rejections, commands, several vehicles."""

import math

import numpy as np
import pytest

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.models import MotionParams, SensorParams
from adaptnav.types import Command, Estimate, Event, ParamReport, SensorSample


def _estimates(outputs):
    return [o for o in outputs if isinstance(o, Estimate)]


def _events(outputs, kind=None):
    return [o for o in outputs if isinstance(o, Event) and (kind is None or o.type == kind)]


def test_every_accepted_sample_gives_exactly_one_estimate_at_its_time():
    e = Engine()
    for k in range(50):
        out = e.feed("v1", "gnss", SensorSample(k * 0.5, "position", (float(k), -float(k))))
        (est,) = _estimates(out)
        assert est.t == k * 0.5 and est.seq == k + 1
        assert len(est.position) == 2 and all(math.isfinite(x) for x in est.var_position)
    assert est.sensors == ("gnss",)


@pytest.mark.parametrize(
    ("sample", "reason"),
    [
        (SensorSample(1.0, "position", (float("nan"),)), "non-finite"),
        (SensorSample(float("inf"), "position", (1.0,)), "t is not"),
        (SensorSample(1.0, "altitude", (1.0,)), "unknown kind"),
        (SensorSample(1.0, "position", (1.0, 2.0)), "axes"),
        (SensorSample(0.5, "position", (1.0,)), "not after"),
    ],
)
def test_bad_samples_are_rejected_without_losing_what_was_accepted(sample, reason):
    e = Engine()
    e.feed("v1", "gnss", SensorSample(0.5, "position", (10.0,)))
    before = e.state("v1")["estimate"]
    out = e.feed("v1", "gnss", sample)
    assert _estimates(out) == []
    (ev,) = _events(out, "input_rejected")
    assert reason in ev.detail and ev.sensor == "gnss"
    assert e.state("v1")["estimate"] == before
    (est,) = _estimates(e.feed("v1", "gnss", SensorSample(3.0, "position", (11.0,))))
    assert est.seq == 2 and e.counters.rejected == 1


def test_a_sample_contradicting_its_sensors_kind_gets_an_estimate_but_is_not_used():
    e = Engine()
    for k in range(10):
        e.feed("v1", "gnss", SensorSample(float(k), "position", (10.0,)))
    out = e.feed("v1", "gnss", SensorSample(10.0, "velocity", (500.0,)))
    (est,) = _estimates(out)
    assert est.t == 10.0 and abs(est.velocity[0]) < 5.0
    (alarm,) = _events(out, "alarm")
    assert "kind 'velocity'" in alarm.detail
    out = e.feed("v1", "gnss", SensorSample(11.0, "velocity", (500.0,)))
    assert len(_estimates(out)) == 1 and not _events(out)  # reported once


def test_vehicles_are_independent():
    e = Engine()
    for k in range(20):
        e.feed("a", "p", SensorSample(float(k), "position", (100.0 + k,)))
        e.feed("b", "p", SensorSample(float(k), "position", (-50.0,)))
    a, b = e.state("a")["estimate"], e.state("b")["estimate"]
    assert a["position"][0] == pytest.approx(119.0, abs=2.0)
    assert b["position"][0] == pytest.approx(-50.0, abs=2.0)
    assert a["seq"] == b["seq"] == 20


def test_sensor_off_command_stops_its_use_and_dead_reckoning_takes_over():
    cfg = EngineConfig(sensors={"p": SensorParams(kind="position", sigma2=100.0),
                                "v": SensorParams(kind="velocity", sigma2=0.01)})
    e = Engine(cfg)
    for k in range(100):
        e.feed("v1", "p", SensorSample(k * 1.0, "position", (2.0 * k,)))
        e.feed("v1", "v", SensorSample(k * 1.0 + 0.5, "velocity", (2.0,)))
    out = e.command("v1", Command("sensor_off", "p", 100.0))
    assert _events(out, "structure")
    vars_ = []
    for k in range(100, 200):
        (est,) = _estimates(e.feed("v1", "p", SensorSample(k * 1.0, "position", (1e5,))))
        assert est.sensors == ("v",) and est.mode == "dead_reckoning"
        (est,) = _estimates(e.feed("v1", "v", SensorSample(k * 1.0 + 0.5, "velocity", (2.0,))))
        vars_.append(est.var_position[0])
    assert est.position[0] == pytest.approx(2.0 * 199.5, abs=5.0)  # the wild positions were not used
    assert np.all(np.diff(vars_) > 0)  # dead reckoning: the variance grows (8.23)
    e.command("v1", Command("sensor_on", "p", 200.0))
    (est,) = _estimates(e.feed("v1", "p", SensorSample(200.0, "position", (400.0,))))
    assert est.sensors == ("p", "v") and est.mode == "normal"


def test_unknown_command_and_unknown_sensor_are_rejected():
    e = Engine()
    assert _events(e.command("v1", Command("explode")), "input_rejected")
    assert _events(e.command("v1", Command("sensor_off")), "input_rejected")


def test_a_sensor_announced_off_before_its_first_sample_joins_switched_off():
    e = Engine()
    assert _events(e.command("v1", Command("sensor_off", "gnss", 0.0)), "structure")
    (est,) = _estimates(e.feed("v1", "gnss", SensorSample(1.0, "position", (5.0,))))
    assert est.sensors == () and est.mode == "memory"
    e.command("v1", Command("sensor_on", "gnss", 2.0))
    (est,) = _estimates(e.feed("v1", "gnss", SensorSample(3.0, "position", (5.0,))))
    assert est.sensors == ("gnss",)


def test_liveliness_loss_is_a_sensor_left_event_and_drops_the_sensor():
    e = Engine()
    e.feed("v1", "p", SensorSample(0.0, "position", (0.0,)))
    (ev,) = e.sensor_alive("v1", "p", False, 1.0)
    assert ev.type == "sensor_left"
    (est,) = _estimates(e.feed("v1", "p", SensorSample(2.0, "position", (0.0,))))
    assert est.sensors == () and est.mode == "memory"


def test_an_outlier_is_not_used_and_raises_an_alarm():
    e = Engine(EngineConfig(sensors={"p": SensorParams(kind="position", sigma2=100.0)}))
    for k in range(60):
        e.feed("v1", "p", SensorSample(float(k), "position", (0.0,)))
    out = e.feed("v1", "p", SensorSample(60.0, "position", (1e6,)))
    (est,) = _estimates(out)
    assert abs(est.position[0]) < 50.0
    assert _events(out, "alarm")


def test_parameters_change_between_two_samples_without_a_jump():
    e = Engine()
    for k in range(30):
        e.feed("v1", "p", SensorSample(float(k), "position", (3.0 * k,)))
    before = e.state("v1")["estimate"]
    out = e.set_params("v1", motion=MotionParams(C2=400.0), sensors={"p": SensorParams(kind="position", sigma2=1e4)},
                       t=29.0)
    assert _events(out, "retune") and any(isinstance(o, ParamReport) and o.motion["C2"].value == 400.0 for o in out)
    assert e.state("v1")["estimate"] == before
    assert e.state("v1")["sensors"]["p"]["params"][0]["sigma2"] == 1e4


def test_params_are_reported_at_the_configured_interval():
    e = Engine(EngineConfig(params_interval=5.0))
    reports = []
    for k in range(21):
        reports += [o for o in e.feed("v1", "p", SensorSample(float(k), "position", (0.0,)))
                    if isinstance(o, ParamReport)]
    assert [r.t for r in reports] == [0.0, 5.0, 10.0, 15.0, 20.0]
    assert reports[0].sensors["p"]["sigma2"].value == 1e6


def test_snapshot_is_plain_data():
    import json

    e = Engine()
    e.feed("v1", "p", SensorSample(0.0, "position", (1.0,)))
    json.dumps(e.snapshot())


def test_liveliness_before_the_first_sample_is_not_reported_twice():
    e = Engine()
    (ev,) = e.sensor_alive("v1", "p", True, 0.0)
    assert ev.type == "sensor_joined"
    out = e.feed("v1", "p", SensorSample(1.0, "position", (0.0,)))
    assert not _events(out, "sensor_joined") and _events(out, "structure")


def test_a_gap_beyond_max_gap_restarts_the_vehicle_instead_of_publishing_nonsense():
    e = Engine(EngineConfig(sensors={"p": SensorParams(kind="position", sigma2=100.0)}))
    for k in range(10):
        e.feed("v1", "p", SensorSample(float(k) - 5.0, "position", (1.0,)))
    out = e.feed("v1", "p", SensorSample(3e6, "position", (1.0,)))
    (est,) = _estimates(out)
    assert any("restarted" in ev.detail and ev.code == "gap" for ev in _events(out, "structure"))
    assert est.mode == "initializing" and est.var_position[0] > 1e6  # the sample after the gap is not used


@pytest.mark.parametrize("t", [1e308, -1e12, 1e30])
def test_an_absurd_time_is_rejected_and_never_becomes_the_clock(t):
    e = Engine(EngineConfig(sensors={"p": SensorParams(kind="position", sigma2=100.0)}))
    for k in range(10):
        e.feed("v1", "p", SensorSample(float(k), "position", (1.0,)))
    (rejected,) = e.feed("v1", "q", SensorSample(t, "position", (1.0,)))
    assert rejected.type == "input_rejected" and rejected.code == "time_implausible" and rejected.t == t
    assert "q" not in e.vehicles["v1"].presence.tracks
    (est,) = _estimates(e.feed("v1", "p", SensorSample(10.0, "position", (1.0,))))
    assert est.t == 10.0 and est.seq == 11 and est.mode == "normal"


def test_a_time_far_ahead_of_the_receive_clock_is_rejected_with_its_code():
    """With receive times, a sample may run ahead of its vehicle's clock only by what the receive time
    advanced plus limits.max_time_lead: one far ahead cannot hijack the clock."""
    e = Engine(EngineConfig(sensors={"p": SensorParams(kind="position", sigma2=100.0)}))
    for k in range(10):
        e.feed("v1", "p", SensorSample(float(k), "position", (1.0,)), receive_t=1000.0 + k)
    lead = e.config.limits.max_time_lead
    ahead = e.feed("v1", "q", SensorSample(9.0 + 0.5 + lead + 1.0, "position", (1.0,)), receive_t=1009.5)
    assert [o.code for o in ahead] == ["time_implausible"]
    fine = e.feed("v1", "q", SensorSample(9.0 + 0.5 + lead - 1.0, "position", (1.0,)), receive_t=1009.5)
    assert _estimates(fine)
    # a silence of ten days on both clocks is no lead at all
    later = e.feed("v1", "p", SensorSample(864000.0, "position", (1.0,)), receive_t=1009.5 + 864000.0)
    assert _estimates(later)


def test_a_real_jump_of_the_clock_is_taken_once_samples_agree_on_it():
    e = Engine(EngineConfig(sensors={"p": SensorParams(kind="position", sigma2=100.0)}))
    for k in range(10):
        e.feed("v1", "p", SensorSample(float(k), "position", (1.0,)), receive_t=float(k))
    outs = [e.feed("v1", "p", SensorSample(3e6 + k, "position", (1.0,)), receive_t=10.0 + k) for k in range(3)]
    assert [o[0].code for o in outs[:2]] == ["time_implausible"] * 2
    assert _estimates(outs[2]) and any(ev.code == "gap" for ev in _events(outs[2], "structure"))


def test_no_vehicle_is_created_for_rejected_samples_and_limits_bound_what_is_kept():
    e = Engine(EngineConfig(limits={"max_vehicles": 3, "max_sensors": 2, "max_axes": 4}))
    for i in range(10_000):
        e.feed(f"junk{i}", "p", SensorSample(float("nan"), "position", (1.0,)))
    assert e.vehicles == {} and e.counters.by_code == {"bad_time": 10_000}
    for i in range(5):
        out = e.feed(f"v{i}", "p", SensorSample(1.0, "position", (1.0,)))
    assert len(e.vehicles) == 3 and out[0].code == "vehicle_limit"
    assert e.feed("v0", "q", SensorSample(2.0, "position", (1.0,)))
    assert e.feed("v0", "r", SensorSample(2.0, "position", (1.0,)))[0].code == "sensor_limit"
    assert e.feed("w", "p", SensorSample(1.0, "position", (1.0,) * 5))[0].code == "vehicle_limit"
    e.release("v2")
    assert e.feed("w", "p", SensorSample(1.0, "position", (1.0,) * 5))[0].code == "axis_limit"
    assert set(e.counters.by_code) <= {"bad_time", "vehicle_limit", "sensor_limit", "axis_limit"}


def test_commands_and_liveliness_for_unknown_vehicles_are_remembered_within_a_bound():
    e = Engine(EngineConfig(limits={"pending": 10}))
    for i in range(100):
        e.command(f"v{i}", Command("sensor_off", "p", 0.0))
    assert e.vehicles == {} and len(e._pending) == 10
    e.command("v99", Command("sensor_off", "p", 0.0))
    e.feed("v99", "q", SensorSample(1.0, "position", (1.0,)))
    out = e.feed("v99", "p", SensorSample(1.0, "position", (1.0,)))
    assert _estimates(out)[0].sensors == ("q",)  # p joined switched off, as announced


def test_innovations_that_stay_beyond_the_gate_are_followed_not_ignored():
    """Priors 10x too optimistic in sigma: the gate must not lock the filter out of its only sensor."""
    e = Engine(EngineConfig(sensors={"p": SensorParams(kind="position", sigma2=1.0)}, gate_sigma=5.0))
    rng = np.random.default_rng(5)
    alarms = []
    for k in range(400):
        out = e.feed("v1", "p", SensorSample(float(k), "position", (rng.normal(0.0, 10.0),)))
        alarms += _events(out, "alarm")
    (est,) = _estimates(out)
    assert abs(est.position[0]) < 40.0
    assert 1 <= len(alarms) <= 6 and any("in a row" in a.detail for a in alarms)


def test_removing_a_sensor_marginalises_its_blocks_without_a_jump():
    cfg = EngineConfig(sensors={"p": SensorParams(kind="position", sigma2=100.0),
                                "v": SensorParams(kind="velocity", sigma2=0.01, B2=0.01, gamma=1e-3)})
    e = Engine(cfg)
    for k in range(50):
        e.feed("v1", "p", SensorSample(float(k), "position", (2.0 * k,)))
        e.feed("v1", "v", SensorSample(k + 0.5, "velocity", (2.0,)))
    before = e.state("v1")
    assert "v.b" in before["states"]
    (ev,) = e.remove_sensor("v1", "v", 50.0)
    after = e.state("v1")
    assert ev.type == "structure" and "v.b" not in after["states"] and after["estimate"] == before["estimate"]
    (est,) = _estimates(e.feed("v1", "p", SensorSample(50.0, "position", (100.0,))))
    assert est.sensors == ("p",)
    assert _events(e.remove_sensor("v1", "ghost"), "input_rejected")


def _pos_vel_ins_config():
    return EngineConfig(sensors={"p": SensorParams(kind="position", sigma2=1e4),
                                 "v": SensorParams(kind="velocity", sigma2=0.01, B2=0.01, gamma=1e-3),
                                 "a": SensorParams(kind="acceleration", sigma2=1e-4)})


def _stream(n=300):
    rng = np.random.default_rng(11)
    out = []
    for k in range(n):
        t = 0.1 * k
        out.append(("p" if k % 5 == 0 else "v" if k % 5 in (1, 3) else "a", t, rng.normal()))
    kinds = {"p": "position", "v": "velocity", "a": "acceleration"}
    return [(s, SensorSample(t, kinds[s], (float(z), float(-z)))) for s, t, z in out]


def test_a_late_sample_is_taken_in_its_time_order():
    stream = _stream()
    in_order = Engine(_pos_vel_ins_config())
    by_t = {}
    for s, x in stream:
        (est,) = _estimates(in_order.feed("v1", s, x))
        by_t[x.t] = est
    shuffled = list(stream)
    # three samples arrive late, by 0.4, 0.1 and 0.4 s, one of them an accelerometer's
    moved = {100: 4, 152: 1, 205: 4}
    for i, shift in moved.items():
        shuffled.insert(i + shift, shuffled.pop(i))
    late = Engine(_pos_vel_ins_config())
    late_times = {stream[i][1].t for i in moved}
    for s, x in shuffled:
        (est,) = _estimates(late.feed("v1", s, x))
        if x.t in late_times:
            assert est.position == by_t[x.t].position  # its estimate is the in-order one, exactly
    assert late.state("v1")["estimate"]["t"] == stream[-1][1].t
    f_in, f_late = in_order.vehicles["v1"].bank.filters[0], late.vehicles["v1"].bank.filters[0]
    np.testing.assert_array_equal(f_in.x, f_late.x)
    np.testing.assert_array_equal(f_in.P, f_late.P)


def test_a_sample_older_than_the_reorder_window_is_taken_now_with_an_alarm():
    config = _pos_vel_ins_config()
    config = config.model_copy(update={"reorder_window": 0.3,
                                       "sensors": {**config.sensors, "q": SensorParams(kind="position", sigma2=1e4)}})
    e = Engine(config)
    stream = _stream()
    stream.insert(10, ("q", SensorSample(0.95, "position", (0.0, 0.0))))
    stream.append(("q", SensorSample(stream[-1][1].t - 1.0, "position", (0.0, 0.0))))  # 1 s late
    alarms = []
    for s, x in stream:
        out = e.feed("v1", s, x)
        assert len(_estimates(out)) == 1 and _estimates(out)[0].t == x.t
        alarms += [a for a in _events(out, "alarm") if "older than the newest" in a.detail]
    assert len(alarms) == 1


def test_estimates_can_carry_the_normalised_innovation_of_their_sample():
    """With innovations on, the field is (z - h x_pred) / sqrt(S): for the filter that knows the true
    model its square averages 1 (the NIS of a consistent filter; innovations are white, so every
    sample counts), and off it is absent."""
    from adaptnav.sim import load_scenario, simulate

    sim = simulate(load_scenario("aircraft_pos_vel"), seed=4)
    config = sim.engine_config().model_copy(update={"innovations": True})
    e, plain = Engine(config), Engine(sim.engine_config())
    squares = []
    for m in sim.messages():
        if m.topic_kind != "sensor":
            continue
        (est,) = _estimates(e.feed(m.vehicle, m.sensor, m.payload))
        assert _estimates(plain.feed(m.vehicle, m.sensor, m.payload))[0].extras is None
        if est.extras is not None and m.t > 60.0:
            assert est.extras["innovation_sensor"] == m.sensor and est.extras["innovation_used"]
            squares += [x * x for x in est.extras["innovation"]]
    # chi-square(1) samples, mean 1 +- 3 sqrt(2 / n): fails a variance 20 % off with these n
    assert len(squares) > 6000
    assert abs(np.mean(squares) - 1.0) < 3 * np.sqrt(2 / len(squares))


def test_absurd_magnitudes_are_rejected_and_the_filter_stays_finite():
    e = Engine()
    e.feed("v1", "p", SensorSample(1.0, "position", (1.0,)))
    for t, x in ((2.0, 1e300), (3.0, -1e308), (4.0, 2e10)):
        (rejected,) = e.feed("v1", "p", SensorSample(t, "position", (x,)))
        assert rejected.code == "value_implausible"
    (est,) = _estimates(e.feed("v1", "p", SensorSample(5.0, "position", (9e9,))))
    assert all(math.isfinite(x) for x in (*est.position, *est.var_position, *est.velocity, *est.var_velocity))
    assert e.feed("v1", "v", SensorSample(5.0, "velocity", (2e6,)))[0].code == "value_implausible"


def test_samples_closer_than_the_timestamps_resolution_are_not_increasing():
    """A white noise over a subnormal interval has an infinite per-sample variance (sigma2 / dt): such
    a sample is rejected, and nothing non-finite reaches an estimate."""
    engine = Engine(EngineConfig())
    first = engine.feed("v", "gps", SensorSample(t=0.0, kind="position", value=(1.0,)))
    assert any(isinstance(o, Estimate) for o in first)
    for t in (2.225073858507203e-309, 5e-324, 0.5e-9):
        out = engine.feed("v", "gps", SensorSample(t=t, kind="position", value=(2.0,)))
        assert [(o.type, o.code) for o in out] == [("input_rejected", "not_increasing")]
    out = engine.feed("v", "gps", SensorSample(t=1e-9, kind="position", value=(3.0,)))
    estimate = next(o for o in out if isinstance(o, Estimate))
    assert all(math.isfinite(x) for x in (*estimate.position, *estimate.var_position, *estimate.velocity))
