"""The honest indicator in the engine: what it publishes, on every estimate, and that it resumes
exactly from a snapshot.

With the true parameters and nothing uncertain it publishes the filter's own variance (its budget
parts then sum to it by Euler's theorem, :mod:`adaptnav.accuracy.parameters`); the optional fields
are finite and go on the wire; faults, switches and learned parameters never make it publish a NaN
or a negative variance.
"""

from __future__ import annotations

import json
import math

import pytest

from adaptnav.accuracy import INDICATORS, HonestIndicator
from adaptnav.engine import Engine
from adaptnav.models.state import MOTION
from adaptnav.settings.accuracy import AccuracySettings
from adaptnav.sim import load_scenario, simulate
from adaptnav.types import Code, Estimate
from adaptnav.wire.encode import encode_estimate


def _run(name: str, accuracy: str, settings: AccuracySettings | None = None, seed: int = 1, until: float = math.inf):
    sim = simulate(load_scenario(name), seed=seed)
    update = {"accuracy": accuracy}
    if settings is not None:
        update["accuracy_settings"] = settings
    engine = Engine(sim.engine_config().model_copy(update=update))
    out = []
    for m in sim.messages():
        if m.t > until:
            break
        if m.topic_kind == "command":
            out += engine.command(m.vehicle, m.payload)
        elif m.topic_kind == "sensor":
            out += engine.feed(m.vehicle, m.sensor, m.payload)
    return engine, out, sim


def test_it_is_registered():
    assert INDICATORS["honest"] is HonestIndicator


@pytest.mark.parametrize("name", ["aircraft_pos_vel", "schedule_vpv", "aircraft_pos_vel_ins"])
def test_with_the_true_parameters_it_publishes_the_filters_variance_and_its_budget(name):
    _, plain, _ = _run(name, "covariance")
    _, honest, _ = _run(name, "honest", AccuracySettings(tolerance=500.0))
    plain_e = [o for o in plain if isinstance(o, Estimate)]
    honest_e = [o for o in honest if isinstance(o, Estimate)]
    assert [e.t for e in plain_e] == [e.t for e in honest_e]
    with_budget = 0
    for p, h in zip(plain_e, honest_e, strict=True):
        assert h.position == p.position and h.mode == p.mode
        assert h.var_position == pytest.approx(p.var_position, rel=1e-9)
        assert h.var_velocity == pytest.approx(p.var_velocity, rel=1e-9)
        if h.mode == "initializing" or h.extras is None or "budget" not in h.extras:
            continue  # the first estimates, before a sample has become final
        with_budget += 1
        x = h.extras
        axes = len(h.position)
        for k in ("budget", "budget_velocity"):
            shares = [sum(x[k][part][a] for part in x[k]) for a in range(axes)]
            assert shares == pytest.approx([1.0] * axes, rel=1e-9)
            assert x[k]["parameters"] == [0.0] * axes and x[k]["self_check"] == [0.0] * axes
        assert all(0.0 <= v <= 1.0 + 1e-9 for part in x["budget"].values() for v in part)
        cov = x["cov_position_velocity"]
        assert all(c * c <= vp * vv * (1 + 1e-9) for c, vp, vv in zip(cov, h.var_position, h.var_velocity,
                                                                          strict=True))
        json.loads(encode_estimate(h))  # finite, and on the wire
    assert with_budget > 0.95 * len(honest_e)


def test_faults_and_learned_parameters_never_put_nan_or_negative_variance_on_the_wire():
    engine, out, sim = _run("three_channel_faults", "honest", AccuracySettings(tolerance=200.0), until=1500.0)
    v = engine.vehicles["aircraft"]
    se = {(MOTION, "C2"): (40.0,), (MOTION, "beta"): (5e-4,)}
    se.update({(s, "sigma2"): (0.5 * p[0].sigma2,) for s, p in v.params.sensors.items()})
    out += v.set_params(v.params.motion, dict(v.params.sensors), t=1500.0, se=se, source="learned",
                        code=Code.LEARNED)
    for m in sim.messages():
        if m.topic_kind == "sensor" and m.t > 1500.0:
            out += engine.feed(m.vehicle, m.sensor, m.payload)
    estimates = [o for o in out if isinstance(o, Estimate)]
    assert estimates
    for e in estimates:
        assert all(math.isfinite(x) and x >= 0.0 for x in e.var_position + e.var_velocity)
        json.loads(encode_estimate(e))
    after = [e for e in estimates if e.t > 1600.0]
    assert all(e.extras["budget"]["parameters"][0] > 0.0 for e in after)


def test_a_restored_engine_continues_bit_identically():
    settings = AccuracySettings(tolerance=300.0)
    sim = simulate(load_scenario("jamming"), seed=3)
    config = sim.engine_config().model_copy(update={"accuracy": "honest", "accuracy_settings": settings})
    messages = [m for m in sim.messages() if m.topic_kind == "sensor"]
    cut = next(i for i, m in enumerate(messages) if m.t >= 1000.0)  # during the jam, self-check flagged
    a = Engine(config)
    for m in messages[:cut]:
        a.feed(m.vehicle, m.sensor, m.payload)
    snap = json.loads(json.dumps(a.snapshot()))
    b = Engine(config)
    b.restore(snap)
    for m in messages[cut:cut + 3000]:
        assert a.feed(m.vehicle, m.sensor, m.payload) == b.feed(m.vehicle, m.sensor, m.payload)


def test_a_retune_between_two_samples_of_one_time_does_not_break_the_pairwise_check():
    # three position meters sampled together; a retune after the first one's sample gives its sensor a
    # slow error (a new state): the next two samples of that time have a larger model than the first
    sim = simulate(load_scenario("structure_bias3"), seed=1)
    engine = Engine(sim.engine_config().model_copy(update={"accuracy": "honest"}))
    v = None
    out = []
    for m in sim.messages():
        if m.t > 400.0:
            break
        if m.topic_kind != "sensor":
            continue
        out += engine.feed(m.vehicle, m.sensor, m.payload)
        v = engine.vehicles[m.vehicle]
        if m.t == 300.0 and m.sensor == "radio1":
            slow = v.params.sensors["radio1"][0].replace(B2=1e4, gamma=1e-3)
            out += v.set_params(sensors={"radio1": slow}, t=m.t, source="learned",
                                se={("radio1", "B2"): (5e3,)}, code=Code.LEARNED)
    assert v is not None and "radio1.b" in v.bank.filters[0].model.states
    estimates = [o for o in out if isinstance(o, Estimate) and o.t > 300.0]
    assert len(estimates) > 200
    assert all(math.isfinite(x) and x > 0.0 for e in estimates for x in e.var_position + e.var_velocity)
