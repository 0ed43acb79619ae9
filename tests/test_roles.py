"""The configuration's words for the roles are exactly the registries' names, and a wrong one is a
clear configuration error."""

import json
from typing import get_args

import pytest

from adaptnav.accuracy import INDICATORS
from adaptnav.apps.cli import main
from adaptnav.apps.simulate import write_simulation
from adaptnav.config import ADAPTIVE_ROLES, EngineConfig, with_adaptive_roles
from adaptnav.io.mcap.recording import RecordingWriter, read_recording
from adaptnav.sim import load_scenario, simulate
from adaptnav.structure import POLICIES
from adaptnav.tuning import TUNERS


@pytest.mark.parametrize(("field", "registry"), [("tuning", TUNERS), ("structure", POLICIES),
                                                  ("accuracy", INDICATORS)])
def test_every_registered_role_can_be_configured_and_nothing_else(field, registry):
    assert set(get_args(EngineConfig.model_fields[field].annotation)) == set(registry)
    for name in registry:
        assert getattr(EngineConfig.model_validate({field: name}), field) == name


def test_an_unknown_role_names_the_known_ones(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('tuning = "magic"\n')
    with pytest.raises(ValueError, match=r"tuning: Input should be 'fixed', 'auto' or 'two_level'$"):
        EngineConfig.from_toml(path)


def test_the_commands_play_the_adaptive_roles_the_configuration_leaves_open():
    assert {r: getattr(with_adaptive_roles(), r) for r in ADAPTIVE_ROLES} == ADAPTIVE_ROLES
    chosen = with_adaptive_roles(EngineConfig(structure="fdi", accuracy="covariance"))
    assert (chosen.tuning, chosen.structure, chosen.accuracy) == ("auto", "fdi", "covariance")
    assert EngineConfig().tuning == "fixed"  # the library gets exactly what its configuration says


def test_replay_without_a_configuration_learns(tmp_path):
    inp, out = tmp_path / "in.mcap", tmp_path / "out.mcap"
    with RecordingWriter(inp) as writer:
        write_simulation(simulate(load_scenario("two_position_meters"), seed=2), writer)
    assert main(["replay", str(inp), "--output", str(out), "--no-progress"]) == 0
    sources = [json.loads(m.data)["source"] for m in read_recording(out) if m.topic.endswith("/params")]
    assert sources[0] == "prior" and sources[-1] in ("learned", "mixed")
