"""Scenario simulator with ground truth, generated exactly from the estimator's models.

    scenario = load_scenario("aircraft_pos_vel")          # a built-in name or a TOML path
    sim = simulate(scenario, seed=7)
    for m in sim.messages():                               # SimMessage(t, vehicle, topic_kind, ...)
        ...
    engine = Engine(sim.engine_config())                   # the estimator that knows the true parameters
"""

from adaptnav.sim.scenario import Scenario, builtin_scenarios, load_scenario, parse_scenario
from adaptnav.sim.simulator import SimMessage, Simulation, TruthTrack, VehicleRun, simulate

__all__ = [
    "Scenario",
    "SimMessage",
    "Simulation",
    "TruthTrack",
    "VehicleRun",
    "builtin_scenarios",
    "load_scenario",
    "parse_scenario",
    "simulate",
]
