"""Scenario files: the built-ins load and simulate; a bad scenario fails saying what is wrong."""

import copy

import numpy as np
import pytest

from adaptnav.sim import builtin_scenarios, load_scenario, parse_scenario, simulate
from adaptnav.sim.scenario import Scenario

BASE = {
    "name": "t",
    "duration": 100.0,
    "vehicles": [{
        "name": "v1",
        "axes": ["along", "cross"],
        "motion": {"C2": 100.0, "beta": 1e-3},
        "truth": {"c0": 0.0, "c1": [1.0, 2.0]},
        "sensors": [
            {"name": "radio", "kind": "position", "rate": 1.0, "sigma2": 1e6, "B2": 100.0},
            {"name": "ins", "kind": "acceleration", "rate": 2.0, "sigma2": 1e-4},
        ],
    }],
}


def _with(path: str, value: object) -> dict:
    """BASE with one entry set; ``path`` is dotted, list indices as numbers."""
    data = copy.deepcopy(BASE)
    *head, last = path.split(".")
    node: object = data
    for key in head:
        node = node[int(key)] if isinstance(node, list) else node[key]  # type: ignore[index]
    node[int(last) if isinstance(node, list) else last] = value  # type: ignore[index]
    return data


def test_base_is_valid():
    sim = simulate(Scenario.model_validate(BASE))
    assert sim.axes == {"v1": ("along", "cross")} and sim.n_samples == 100 + 199


def test_every_builtin_loads_and_every_sensor_reports():
    names = builtin_scenarios()
    assert {"aircraft_position", "aircraft_pos_vel", "aircraft_pos_vel_ins", "velocity_then_fix",
            "schedule_vpv", "pos_astro_dropout", "pos_astro_vel_failure", "three_channel_faults",
            "sigma_drift", "periodic_fixes", "ship", "jamming", "multi_vehicle"} <= set(names)
    for name in names:
        scenario = load_scenario(name)
        assert scenario.name == name and scenario.description and "\n" not in scenario.description
        assert Scenario.model_validate(scenario.model_dump()) == scenario
        sim = simulate(scenario)
        assert 0 < sim.n_samples <= 120_000, name  # (slow error components need hour-long records)
        for run in sim.vehicles.values():
            for sensor, out in run.sensors.items():
                assert out.t_ns.size > 0, (name, sensor)
                assert np.isfinite(out.value).all() and out.value.shape[1] == len(run.axes)


def test_the_throughput_scenario_has_three_sensors_at_the_stated_rates():
    sim = simulate(load_scenario("aircraft_pos_vel_ins"))
    counts = {name: out.t_ns.size for name, out in sim.vehicles["aircraft"].sensors.items()}
    assert counts == {"radio": 600, "doppler": 6000, "astro": 5999}


def test_load_from_a_path_and_unknown_names(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('name = "mine"\nduration = 10.0\n[[vehicles]]\nname = "v"\n[vehicles.truth]\n'
                    'c0 = 0.0\nc1 = 0.0\n[[vehicles.sensors]]\nname = "p"\nkind = "position"\n'
                    'rate = 2.0\nsigma2 = 1.0\n')
    assert simulate(load_scenario(str(path))).n_samples == 20
    with pytest.raises(ValueError, match=r"unknown scenario 'nope'.*aircraft_position"):
        load_scenario("nope")
    with pytest.raises(ValueError, match=r"cannot read scenario .*missing\.toml"):
        load_scenario(str(tmp_path / "missing.toml"))
    with pytest.raises(ValueError, match="cannot read scenario <string>"):
        parse_scenario("name = = 1")


@pytest.mark.parametrize(("path", "value", "reason"), [
    ("vehicles.0.sensors.0.colour", "red", "Extra inputs are not permitted"),
    ("vehicles.0.sensors.0.kind", "sonar", "'position', 'velocity' or 'acceleration'"),
    ("vehicles.0.sensors.0.rate", 0.0, "greater than 0"),
    ("vehicles.0.sensors.0.sigma2", float("nan"), "finite number"),
    ("vehicles.0.sensors.0.period", 1.0, "give rate, not period"),
    ("vehicles.0.sensors.0.name", "a b", "should match pattern"),
    ("vehicles.0.sensors.1.name", "radio", "sensor names repeat"),
    ("vehicles.0.sensors.0.on", [[0.0, 50.0], [40.0, 60.0]], "sorted and separated"),
    ("vehicles.0.sensors.0.on", [[10.0, 10.0]], "is empty"),
    ("vehicles.0.sensors.0.on", [[50.0, 150.0]], "ends after the run"),
    ("vehicles.0.sensors.0.gyro", {"B0_2": 1e-6}, "gyro drift belongs to an acceleration sensor"),
    ("vehicles.0.truth", {"c1": 0.0}, "c0 has a diffuse prior"),
    ("vehicles.0.truth", {"c0": 0.0, "c0_std": 1.0, "c1": 0.0}, "give c0 or c0_std, not both"),
    ("vehicles.0.truth", {"c0": 0.0, "c1": [1.0, 2.0, 3.0]}, "truth.c1 has 3 values for 2 axes"),
    ("vehicles.0.truth", {"c0": 0.0, "c1": 0.0, "c2": 1.0}, "no constant acceleration"),
    ("vehicles.0.truth", {"c0": 0.0, "c1": [1.0, float("inf")]}, "finite number"),
    ("vehicles.0.axes", ["x", "x"], "axis names repeat"),
    ("vehicles.0.axes", [], "at least 1 item"),
    ("vehicles.0.motion", {"beta": 0.0}, "greater than 0"),
    ("vehicles.0.sensors.0.faults", [{"type": "stuck", "t0": 5.0}], "t1"),
    ("vehicles.0.sensors.0.faults", [{"type": "melt", "t0": 5.0}], "does not match any of the expected tags"),
    ("vehicles.0.sensors.0.faults", [{"type": "noise_burst", "t0": 5.0, "t1": 9.0, "factor": 0.5}],
     "greater than or equal to 1"),
    ("vehicles.0.sensors.0.faults", [{"type": "dropout", "t0": 9.0, "t1": 5.0}], "needs t1 >= t0"),
    ("vehicles.0.sensors.0.faults", [{"type": "spikes", "p": 1.5, "magnitude": 1.0}],
     "less than or equal to 1"),
    ("vehicles.0.sensors.0.faults", [{"type": "bias_step", "value": [1.0, 2.0, 3.0]}],
     "bias_step.value has 3 values for 2 axes"),
    ("vehicles.0.sensors.0.changes", [{"param": "Omega", "t0": 1.0, "to": 2.0}], "'sigma2', 'B2' or 'gamma'"),
    ("vehicles.0.sensors.0.changes", [{"param": "sigma2", "t0": 5.0, "t1": 2.0, "to": 2.0}], "t1 > t0"),
    ("vehicles.0.sensors.0.changes", [{"param": "sigma2", "t0": 1.0, "t1": 50.0, "to": 2.0},
                                      {"param": "sigma2", "t0": 20.0, "to": 3.0}], "overlaps the previous"),
    ("vehicles.0.sensors.0.changes", [{"param": "sigma2", "t0": 1.0, "to": -2.0}],
     "sigma2 = -2.0 is not valid"),
    ("vehicles.0.sensors.0.changes", [{"param": "B2", "t0": 1.0, "to": 0.0}], "B2 must stay > 0"),
    ("vehicles.0.sensors.1.changes", [{"param": "B2", "t0": 1.0, "to": 1.0}], "B2 must stay > 0"),
    ("vehicles.0.sensors.0.changes",
     [{"param": "gamma", "t0": 1.0, "t1": 2.0, "to": 1.0, "shape": "geometric"}],
     "geometric ramp needs positive values"),
    ("vehicles.0.motion_changes", [{"param": "beta", "t0": 1.0, "to": 0.0}], "beta = 0.0 is not valid"),
    ("duration", -1.0, "greater than 0"),
    ("seed", -1, "greater than or equal to 0"),
])
def test_invalid_scenarios_say_why(path, value, reason):
    with pytest.raises(ValueError, match=reason):
        Scenario.model_validate(_with(path, value))


def test_a_scenario_with_too_many_samples_is_refused():
    data = _with("vehicles.0.sensors.0.rate", 1e4)
    data["duration"] = 1000.0
    with pytest.raises(ValueError, match=r"about 1e\+07 samples \(limit 5e\+06\)"):
        Scenario.model_validate(data)


def test_a_toml_error_names_the_field():
    text = 'name = "x"\nduration = 10.0\n[[vehicles]]\nname = "v"\n[vehicles.truth]\nc0 = 0.0\nc1 = 0.0\n' \
           '[[vehicles.sensors]]\nname = "p"\nkind = "position"\nrate = "fast"\nsigma2 = 1.0\n'
    with pytest.raises(ValueError, match=r"(?s)invalid scenario <string>.*vehicles\.0\.sensors\.0\.rate"):
        parse_scenario(text)


def test_a_copy_with_a_shorter_duration_cuts_the_on_windows():
    scenario = load_scenario("schedule_vpv")
    short = simulate(scenario.model_copy(update={"duration": 600.0})).vehicles["aircraft"]
    assert short.sensors["radio"].t_ns[[0, -1]].tolist() == [300 * 10**9, 599 * 10**9]
    assert [(c.type, c.t) for c in short.commands] == [("sensor_on", 300.0)]
    shorter = simulate(scenario.model_copy(update={"duration": 200.0})).vehicles["aircraft"]
    assert shorter.sensors["radio"].t_ns.size == 0 and shorter.sensors["doppler"].t_ns.size == 1000
