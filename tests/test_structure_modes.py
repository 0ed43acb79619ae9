"""What follows a decision: memory mode and dead reckoning, whose predicted variance grows as the theory
says ((5.39) and the OU extrapolation of (2.39); (8.19) for a velocity meter), and the modes the
structure allows."""

import math

import numpy as np
import pytest

from adaptnav.engine import Engine
from adaptnav.sim import parse_scenario, simulate
from adaptnav.structure.mode import steady_mode
from adaptnav.types import Code, Estimate, Event, EventType, Mode

LONE_STUCK = """
name = "lone_stuck"
duration = 1000.0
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
sigma2 = 100.0
[[vehicles.sensors.faults]]
type = "stuck"
t0 = 600.0
t1 = 1000.0
"""

DROPOUT = """
name = "dropout"
duration = 1000.0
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
[[vehicles.sensors.faults]]
type = "dropout"
t0 = 500.0
t1 = 1000.0
[[vehicles.sensors]]
name = "doppler"
kind = "velocity"
rate = 5.0
sigma2 = 1.0
"""


def _run(text: str, stop: float | None = None):
    sim = simulate(parse_scenario(text, "test"), seed=1)
    engine = Engine(sim.engine_config().model_copy(update={"structure": "fdi"}))
    estimates, events = [], []
    for m in sim.messages():
        if m.topic_kind != "sensor":
            continue
        if stop is not None and m.t > stop:
            break
        for o in engine.feed(m.vehicle, m.sensor, m.payload):
            (estimates if isinstance(o, Estimate) else events).append(o)
    return engine, estimates, [e for e in events if isinstance(e, Event)]


def ou_extrapolation(C2: float, beta: float, dt: float) -> float:
    """Variance of the coordinate extrapolated over dt from an exactly known velocity of the OU motion
    (2.26)-(2.39): (C^2/beta^2) [2 (beta dt - 1 + e^-beta dt) - (1 - e^-beta dt)^2], whose leading term
    is the book's memory-mode (5.39), (2/3) (C^2/beta^2) (beta dt)^3."""
    x = beta * dt
    return C2 / beta**2 * (2.0 * (x - 1.0 + math.exp(-x)) - (1.0 - math.exp(-x)) ** 2)


def test_the_ou_extrapolation_tends_to_the_books_memory_formula():
    for dt in (10.0, 30.0):
        assert ou_extrapolation(100.0, 1e-3, dt) == pytest.approx(2 / 3 * 100.0 / 1e-6 * (1e-3 * dt) ** 3, rel=0.03)


def test_a_stuck_lone_meter_leaves_the_vehicle_in_memory_mode_with_the_ou_growth():
    _, estimates, events = _run(LONE_STUCK)
    fault = next(e for e in events if e.type == EventType.FAULT)
    assert fault.code == Code.STUCK and fault.sensor == "radio" and 600.0 < fault.t <= 603.0
    after = [e for e in estimates if e.t > fault.t]
    assert all(e.mode == Mode.MEMORY and e.sensors == () for e in after)
    # the predicted variance from the state at the isolation: a' P a + the OU extrapolation
    engine2, _, _ = _run(LONE_STUCK, stop=fault.t)
    f = engine2.vehicles["v"].bank.filters[0]
    states = f.model.states
    T = f.t
    for e in after:
        dt = e.t - T
        if dt < 50.0:
            continue
        a = np.zeros(len(states))
        a[states.index("s")] = 1.0
        a[states.index("c1")] = dt
        a[states.index("u")] = (1.0 - math.exp(-1e-3 * dt)) / 1e-3
        expected = float(a @ f.P @ a) + ou_extrapolation(100.0, 1e-3, dt)
        assert e.var_position[0] == pytest.approx(expected, rel=0.02), dt
    # and the memory part dominates after a few minutes: its growth is the book's
    last = after[-1]
    assert last.var_position[0] > 10.0 * float(f.P[0, 0])


def test_dead_reckoning_on_a_velocity_meter_grows_as_sigma2_t():
    engine, estimates, events = _run(DROPOUT)
    gone = next(e for e in events if e.code == Code.TIMEOUT)
    assert 500.0 < gone.t < 506.0
    presence = engine.vehicles["v"].presence
    assert presence.in_use == ("doppler",) and steady_mode(presence.kinds_in_use()) == Mode.DEAD_RECKONING
    t = np.array([e.t for e in estimates])
    var = np.array([e.var_position[0] for e in estimates])
    k = (t > 700.0) & (t < 990.0)
    slope = np.polyfit(t[k], var[k], 1)[0]
    assert slope == pytest.approx(1.0, rel=0.1)  # (8.19): D = C0^2 + sigma^2 t, sigma^2 = 1 m^2/s
