"""The ``fdi`` structure policy in the engine: every transition (join, leave, announced, scheduled,
unannounced, each fault kind, quarantine, re-admission, conflict), with assertions on the estimates,
their variances and the events."""

import json
import math
from functools import cache

import numpy as np
import pytest

from adaptnav.engine import Engine
from adaptnav.settings.structure import ScheduledSwitch, StructureSettings
from adaptnav.sim import load_scenario, simulate
from adaptnav.types import Code, Command, Estimate, Event, EventType, Mode, SensorSample
from adaptnav.wire.encode import encode_output

READMIT = StructureSettings().readmit_after


class Run:
    """One scenario through an engine: estimates with their truth, events, and the engine."""

    def __init__(self, name: str, structure: str = "fdi", seed: int = 1, settings: StructureSettings | None = None,
                 commands: bool = True, scenario=None, transform=None) -> None:
        sc = scenario if scenario is not None else load_scenario(name)
        sim = simulate(sc, seed=seed)
        config = sim.engine_config().model_copy(update={"structure": structure,
                                                        "structure_settings": settings or StructureSettings()})
        self.engine = Engine(config)
        truth, self.estimates, self.events, self.modes = {}, [], [], []
        messages = list(sim.messages())
        if transform is not None:
            messages = transform(messages)
        for m in messages:
            if m.topic_kind == "truth":
                truth[m.t] = m.payload
            elif m.topic_kind == "command":
                if commands:
                    self.events += self.engine.command(m.vehicle, m.payload)
            else:
                for o in self.engine.feed(m.vehicle, m.sensor, m.payload, receive_t=m.t):
                    if isinstance(o, Estimate):
                        self.estimates.append(o)
                        self.modes.append(self.engine.vehicles[o.vehicle].policy.mode_override)
                    elif isinstance(o, Event):
                        self.events.append(o)
        kept = [e for e in self.estimates if e.t in truth]
        self.t = np.array([e.t for e in kept])
        self.err = np.array([e.position[0] - truth[e.t].position[0] for e in kept])
        self.var = np.array([e.var_position[0] for e in kept])
        self.sensors = [e.sensors for e in kept]

    def of(self, kind: str, sensor: str | None = None, code: str | None = None) -> list[Event]:
        return [e for e in self.events if e.type == kind and (sensor is None or e.sensor == sensor)
                and (code is None or e.code == code)]

    def rms_ratio(self, t0: float, t1: float) -> float:
        k = (self.t >= t0) & (self.t < t1)
        return float(np.sqrt(np.mean(self.err[k] ** 2) / np.mean(self.var[k])))


@cache
def run(name: str, structure: str = "fdi") -> Run:
    return Run(name, structure)


FAULTS = {  # scenario: the codes that may isolate radio2, and the largest detection delay (s)
    "structure_bias3": ({Code.NIS, Code.VOTE}, 30.0),
    "structure_bias10": ({Code.VOTE, Code.NIS}, 10.0),
    "structure_ramp": ({Code.VOTE, Code.NIS}, 450.0),
    "structure_stuck": ({Code.STUCK}, 3.0),
    "structure_burst": ({Code.BURST, Code.NIS, Code.VOTE}, 60.0),
}


@pytest.mark.parametrize("name", sorted(FAULTS))
def test_a_failing_meter_of_three_is_isolated_quarantined_and_readmitted(name):
    codes, max_delay = FAULTS[name]
    r = run(name)
    faults = r.of(EventType.FAULT)
    assert [e.sensor for e in faults] == ["radio2"], faults
    fault = faults[0]
    assert fault.code in codes and 600.0 <= fault.t <= 600.0 + max_delay
    assert {"test", "statistic", "threshold"} <= set(fault.evidence)
    assert fault.evidence["statistic"] >= fault.evidence["threshold"]
    if fault.code == Code.VOTE:
        assert fault.evidence["voters"] == ["radio1", "radio3"]
    quarantine = r.of(EventType.STRUCTURE, "radio2", Code.QUARANTINE)
    assert len(quarantine) == 1 and quarantine[0].evidence["onset"] <= fault.t
    back = r.of(EventType.RECOVERED, "radio2", Code.READMITTED)
    # agreement counts from the last disagreement, which the CUSUM finds up to its delay before the end
    assert len(back) == 1 and 1200.0 + 0.5 * READMIT <= back[0].t <= 1200.0 + READMIT + 90.0
    # Estimate.sensors tells the truth: radio2 is out from its isolation to its re-admission
    for t, used in zip(r.t, r.sensors, strict=True):
        if fault.t < t < back[0].t:
            assert "radio2" not in used
        elif t > back[0].t + 1.0:
            assert "radio2" in used
    # the estimate stays honest through the fault: its error is of the predicted size (the gate's is not)
    assert r.rms_ratio(600.0, 1200.0) < 1.6
    assert run(name, "gate").rms_ratio(600.0, 1200.0) > 1.6


def test_samples_since_the_onset_are_taken_out_when_the_fault_is_isolated():
    """A 3-sigma step in one of three meters is caught by the NIS window a few samples after its
    onset; the samples from the window's start on are removed from the estimate, so the estimate right
    after the isolation is the one of the other two meters (the gate's drifts by b/3 = 1 km)."""
    r = run("structure_bias3")
    fault = r.of(EventType.FAULT, "radio2")[0]
    assert fault.evidence["onset"] <= 600.0 + 1.0
    k = (r.t > fault.t) & (r.t < fault.t + 60.0)
    assert np.max(np.abs(r.err[k])) < 4.0 * np.sqrt(np.max(r.var[k]))
    gate = run("structure_bias3", "gate")
    kg = (gate.t > 700.0) & (gate.t < 1200.0)
    assert np.mean(np.abs(gate.err[kg])) > 500.0


def test_spikes_are_left_out_one_by_one_and_the_meter_stays_in_use():
    r = run("structure_spikes")
    assert not r.of(EventType.FAULT)
    spikes = r.of(EventType.ALARM, code=Code.SPIKE)
    assert all(e.sensor == "radio2" and 600.0 <= e.t <= 1200.0 for e in spikes)
    # 5 % of 601 samples spiked by 10 sigma (binomial: 30 +- 5.3); each is beyond the spike threshold
    assert 14 <= len(spikes) <= 46
    assert all("radio2" in used for t, used in zip(r.t, r.sensors, strict=True) if t > 10.0)
    assert r.rms_ratio(600.0, 1200.0) < 1.5


def test_two_meters_in_conflict_go_to_memory_then_the_one_that_agrees_returns():
    r = run("structure_conflict")
    conflicts = r.of(EventType.FAULT, code=Code.CONFLICT)
    assert sorted(e.sensor for e in conflicts) == ["radio1", "radio2"]
    t_conflict = max(e.t for e in conflicts)
    assert 600.0 <= t_conflict <= 700.0
    # degraded while both are out; then radio1 agrees with the memory of both and is used again
    back = {e.sensor: e.t for e in r.of(EventType.RECOVERED, code=Code.READMITTED)}
    assert t_conflict + READMIT <= back["radio1"] <= t_conflict + READMIT + 60.0
    assert back["radio2"] >= 1200.0
    resolved = r.of(EventType.STRUCTURE, "radio1", Code.CONFLICT)
    assert len(resolved) == 1
    times = np.array([e.t for e in r.estimates])
    modes = np.array([m == Mode.DEGRADED for m in r.modes])
    inside = (times > t_conflict + 1.0) & (times < back["radio1"])
    assert modes[inside].all() and not modes[times > back["radio1"] + 1.0].any()
    assert all(not used for t, used in zip(r.t, r.sensors, strict=True) if t_conflict + 1.0 < t < back["radio1"])
    # memory mode is honest: its predicted variance grows with its error
    assert 0.5 < r.rms_ratio(t_conflict, back["radio1"]) < 2.0


def test_a_silent_sensor_is_not_in_use_until_its_next_sample():
    r = run("structure_dropout_dr")
    timeouts = r.of(EventType.STRUCTURE, "radio", Code.TIMEOUT)
    assert len(timeouts) == 2
    gone, back = timeouts
    assert 600.0 < gone.t <= 600.0 + 6.0 and 900.0 < back.t <= 902.0
    assert "back after" in back.detail
    assert not r.of(EventType.FAULT)
    for t, used in zip(r.t, r.sensors, strict=True):
        if gone.t <= t < 900.0:
            assert used == ("doppler",)
    # dead reckoning: the predicted variance grows at least by the velocity meter's white part (8.19),
    # sigma2 t, and the error stays of its size
    k0, k1 = np.searchsorted(r.t, [610.0, 895.0])
    assert r.var[k1] - r.var[k0] > 1.0 * (r.t[k1] - r.t[k0])
    assert r.rms_ratio(600.0, 1000.0) < 2.0


def test_an_unannounced_sensor_joins_with_its_first_sample_and_leaves_with_its_silence():
    r = run("structure_vpv_unannounced")
    assert not r.of(EventType.FAULT)
    joined = r.of(EventType.SENSOR_JOINED, "radio")
    assert len(joined) == 1 and joined[0].t == pytest.approx(300.0)
    left = r.of(EventType.STRUCTURE, "radio", Code.TIMEOUT)
    assert len(left) == 1 and 900.0 < left[0].t < 906.0
    assert all(used == ("doppler",) for t, used in zip(r.t, r.sensors, strict=True) if t > left[0].t)


def test_a_schedule_known_in_advance_switches_sensors_at_its_times():
    """Variant 1 of 12.5: the configuration's schedule switches the position meter off at 600 s although
    it keeps sending; its samples are not used from then on."""
    settings = StructureSettings(schedule=(ScheduledSwitch(t=600.0, sensor="radio", on=False),))
    r = Run("schedule_vpv", settings=settings, commands=False)
    switched = r.of(EventType.STRUCTURE, "radio", Code.ANNOUNCED)
    assert len(switched) == 1 and switched[0].t == 600.0 and "sensor_off by schedule" in switched[0].detail
    for t, used in zip(r.t, r.sensors, strict=True):
        if 300.0 < t < 600.0:
            assert "radio" in used
        elif t > 600.0:
            assert "radio" not in used


def test_announced_switches_are_taken_as_they_come_without_a_timeout():
    r = run("schedule_vpv")
    assert len(r.of(EventType.STRUCTURE, "radio", Code.COMMAND)) == 1  # sensor_off at 900 s
    assert not r.of(EventType.STRUCTURE, "radio", Code.TIMEOUT)
    assert not r.of(EventType.FAULT)


def test_a_lone_sensor_whose_noise_drifts_is_not_isolated():
    """Scenario 7: one position meter whose sigma drifts 600x. Nothing can be compared with it: a
    parameter change is not a fault (at most an alarm), and it stays in use."""
    r = run("sigma_drift")
    assert not r.of(EventType.FAULT)
    assert all(used == ("radio",) for used in r.sensors)


def test_a_clock_jump_leaves_its_sample_out_once():
    def jump(messages):
        out = []
        for m in messages:
            if m.topic_kind == "sensor" and m.sensor == "radio1" and m.t >= 300.0:
                s = m.payload
                m = m._replace(t=m.t + 0.4, payload=SensorSample(s.t + 0.4, s.kind, s.value, s.seq))
            out.append(m)
        return sorted(out, key=lambda m: m.t)

    sc = load_scenario("structure_clean").model_copy(update={"duration": 900.0})
    r = Run("structure_clean", scenario=sc, transform=jump)
    jumps = r.of(EventType.ALARM, code=Code.TIME_JUMP)
    assert len(jumps) == 1 and jumps[0].sensor == "radio1" and jumps[0].t == pytest.approx(300.4)
    assert not r.of(EventType.FAULT)


def test_bad_values_never_put_nan_or_a_negative_variance_on_the_wire():
    sc = load_scenario("structure_bias3").model_copy(update={"duration": 700.0})

    def salt(messages):
        out = []
        for m in messages:
            if m.topic_kind == "sensor" and m.sensor == "radio3" and 650.0 <= m.t < 660.0:
                s = m.payload
                m = m._replace(payload=SensorSample(s.t, s.kind, (1e300,), s.seq))
            out.append(m)
        return out

    r = Run("structure_bias3", scenario=sc, transform=salt)
    for e in r.estimates:
        assert all(math.isfinite(x) for x in (*e.position, *e.velocity))
        assert all(math.isfinite(v) and v >= 0.0 for v in (*e.var_position, *e.var_velocity))
    for o in r.events:
        json.loads(encode_output(o)[1])


def test_a_restored_engine_continues_bit_identically_in_quarantine():
    sc = load_scenario("structure_bias3")
    sim = simulate(sc, seed=2)
    config = sim.engine_config().model_copy(update={"structure": "fdi"})
    messages = [m for m in sim.messages() if m.topic_kind == "sensor"]
    half = next(i for i, m in enumerate(messages) if m.t >= 700.0)  # radio2 is in quarantine
    original = Engine(config)
    for m in messages[:half]:
        original.feed(m.vehicle, m.sensor, m.payload)
    policy = original.vehicles["aircraft"].policy
    assert policy.watches["radio2"].isolated
    snap = json.loads(json.dumps(original.snapshot()))
    restored = Engine(config)
    restored.restore(snap)
    assert json.loads(json.dumps(restored.snapshot())) == snap
    for m in messages[half:]:
        a = [encode_output(o) for o in original.feed(m.vehicle, m.sensor, m.payload)]
        b = [encode_output(o) for o in restored.feed(m.vehicle, m.sensor, m.payload)]
        assert a == b


def test_late_samples_taken_in_time_order_give_the_same_decisions():
    """Samples of one meter arriving 0.6 s late (out of order, within the reorder window) make the
    vehicle go back in time with the policy's marks: the same fault is found at the same time."""
    def late(messages):
        keyed = [((m.t + 0.6) if m.topic_kind == "sensor" and m.sensor == "radio1" else m.t, i, m)
                 for i, m in enumerate(messages)]
        return [m for _, _, m in sorted(keyed)]

    in_order = run("structure_bias3")
    shuffled = Run("structure_bias3", transform=late)
    def decisions(r):
        return [e for e in r.events if e.type in (EventType.FAULT, EventType.RECOVERED)]

    a, b = decisions(in_order), decisions(shuffled)
    assert [(e.type, e.sensor, e.code) for e in a] == [(e.type, e.sensor, e.code) for e in b]
    assert all(abs(x.t - y.t) <= 2.0 for x, y in zip(a, b, strict=True))


def test_commands_still_switch_an_isolated_sensor_off_and_on():
    r = Run("structure_stuck", transform=lambda ms: ms)
    engine = r.engine
    out = engine.command("aircraft", Command("sensor_off", "radio2"))
    assert out and out[0].code == Code.COMMAND
    assert "radio2" not in engine.vehicles["aircraft"].presence.in_use
