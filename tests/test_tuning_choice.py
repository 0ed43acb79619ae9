"""Model choice where the data cannot decide (adaptnav/tuning/choice.py): a velocity meter's slow
error enters the model when the expected loss asks for it, never merely because it is not excluded.

The case that used to go wrong: a poor position meter (sigma 1000 m s^1/2) and a good velocity meter.
Given a slow error it does not have, the velocity meter stops carrying the dead reckoning and the
estimate falls back on the position meter. Oracles: the simulation's truth and the ideal filter."""

from __future__ import annotations

import math

import numpy as np
from bench_parts import ReferenceFilter

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.sim import parse_scenario, simulate
from adaptnav.tuning.choice import choose_level
from adaptnav.types import Estimate

SCENARIO = """
name = "choice"
duration = 3600.0
[[vehicles]]
name = "v"
[vehicles.motion]
C2 = 400.0
beta = 3e-3
[vehicles.truth]
c0 = 0.0
c1 = 2.0
[[vehicles.sensors]]
name = "radio"
kind = "position"
rate = 1.0
sigma2 = 1e6
[[vehicles.sensors]]
name = "doppler"
kind = "velocity"
rate = 1.0
sigma2 = 0.01
{slow}
"""


def _run(slow: str, seed: int) -> tuple[float, float, float]:
    """(B2 of the doppler at the end, MSE(ideal) / MSE after the first 10 %, NEES after it)."""
    sim = simulate(parse_scenario(SCENARIO.format(slow=slow)), seed=seed)
    engine = Engine(EngineConfig(tuning="auto"))
    ideal = ReferenceFilter(sim.engine_config(), "v", dict(sim.vehicles["v"].kinds), 1)
    truth = {m.t: m.payload.position[0] for m in sim.messages() if m.topic_kind == "truth"}
    err, var, err_ideal = [], [], []
    for m in sim.messages():
        if m.topic_kind != "sensor":
            continue
        mine = [o for o in engine.feed("v", m.sensor, m.payload) if type(o) is Estimate]
        best = [o for o in ideal.feed("v", m.sensor, m.payload) if type(o) is Estimate]
        if m.t > 360.0 and mine and best:
            err.append(mine[-1].position[0] - truth[mine[-1].t])
            var.append(mine[-1].var_position[0])
            err_ideal.append(best[-1].position[0] - truth[best[-1].t])
    e, v, ei = np.array(err), np.array(var), np.array(err_ideal)
    b2 = engine.vehicles["v"].params.sensors["doppler"][0].B2
    return b2, float(np.mean(ei**2) / np.mean(e**2)), float(np.mean(e**2 / v))


MOTION = MotionParams(C2=400.0, beta=3e-3)
POOR_POSITION = {"radio": SensorParams(kind="position", sigma2=1e6),
                 "doppler": SensorParams(kind="velocity", sigma2=0.01)}
GAMMA, UPPER = 1e-4, 2.3e-3
"""A knee below a 1 h record's band and a level its spectra cannot exclude (the case above)."""


def test_a_component_the_data_exclude_stays_out():
    # the likelihood rises steeply for any level above a 512th of the upper limit: 'none' has all the mass
    def excluded(log_level: float) -> float:
        return 0.0 if log_level < math.log(UPPER * 2.0**-9) else 1e6

    assert choose_level(MOTION, POOR_POSITION, "doppler", GAMMA, UPPER, excluded) == 0.0


def test_where_the_data_cannot_decide_the_expected_loss_does():
    # a flat likelihood: leaving a real component out costs a drift of kilometres (the mistuned steady
    # variance of section 3.9), modelling an absent one some hundreds of m^2: a level enters, below the
    # upper limit
    level = choose_level(MOTION, POOR_POSITION, "doppler", GAMMA, UPPER, lambda log_level: 0.0)
    assert 0.0 < level < UPPER


def test_a_velocity_meter_with_a_slow_error_gets_one():
    # B = 0.3 m/s with a 200 s correlation time: left out, the dead reckoning drifts tens of metres
    b2, efficiency, nees = _run("B2 = 0.09\ngamma = 5e-3", 1)
    assert b2 > 0.0
    assert efficiency > 0.5
    assert nees < 2.0
