"""A retune reaches the fault detector: its pairwise tests judge against the parameters in use, so a
learned slow error component is not taken for a fault (and the learned values survive a snapshot)."""

from __future__ import annotations

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.sim import load_scenario, simulate
from adaptnav.types import Code, Event, EventType

DURATION = 1800.0
FAULT_CODES = {Code.VOTE, Code.CONFLICT, Code.NIS, Code.CUSUM, Code.BURST}


def _faults(retune_to_truth: bool) -> tuple[list[Event], Engine]:
    """tuning_two_position (a precise meter with a slow error component, B = 20 m over 20 s, next to
    a white one; no fault) through the fault detector, configured with the sensor kinds' priors only;
    with ``retune_to_truth`` the true values are handed over after the first samples, as the tuner
    would."""
    sim = simulate(load_scenario("tuning_two_position"), seed=3)
    truth = sim.engine_config()
    engine = Engine(EngineConfig(structure="fdi"))
    faults: list[Event] = []
    retuned = False
    for m in sim.messages():
        if m.t >= DURATION:
            break
        if m.topic_kind != "sensor":
            continue
        if retune_to_truth and not retuned and m.t >= 5.0:
            sensors = {name: truth.sensor_for(m.vehicle, name, kind) for name, kind in (("gnss", "position"),
                                                                                          ("radio", "position"))}
            engine.set_params(m.vehicle, truth.motion_for(m.vehicle), sensors, m.t)
            retuned = True
        faults += [o for o in engine.feed(m.vehicle, m.sensor, m.payload)
                   if isinstance(o, Event) and o.type == EventType.FAULT and o.code in FAULT_CODES]
    return faults, engine


def test_the_pairwise_tests_take_the_parameters_in_use():
    with_priors, _ = _faults(retune_to_truth=False)
    retuned, engine = _faults(retune_to_truth=True)
    assert with_priors, "the priors miss the slow component: the pairs should find the meters inconsistent"
    assert retuned == []  # the same data judged against the learned model: no fault

    policy = engine.vehicles["aircraft"].policy
    assert policy.state.params("gnss").B2 == 400.0
    restored = Engine(engine.config)
    restored.restore(engine.snapshot())
    assert restored.vehicles["aircraft"].policy.state.params("gnss").B2 == 400.0
    assert restored.snapshot() == engine.snapshot()
