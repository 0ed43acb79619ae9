"""The configuration's words for the roles are exactly the registries' names, and a wrong one is a
clear configuration error."""

from typing import get_args

import pytest

from adaptnav.accuracy import INDICATORS
from adaptnav.config import EngineConfig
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
