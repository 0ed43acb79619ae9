"""The house: roles meet through their seams and the methods of the objects they hold, not through
the inside of another's data."""

import re
from pathlib import Path

from adaptnav.structure.presence import Presence

PACKAGE = Path(__file__).resolve().parents[1] / "adaptnav"


def _source(relative: str) -> str:
    return (PACKAGE / relative).read_text()


def test_the_engine_asks_its_vehicles_and_the_daemon_its_ingest():
    assert ".presence." not in _source("engine.py")
    assert "._last_seen" not in _source("io/zenoh/daemon.py")


def test_the_vehicle_probes_no_role_for_undeclared_members():
    vehicle = _source("vehicle.py")
    assert "hasattr(" not in vehicle
    assert re.findall(r"getattr\(self\.(\w+)", vehicle) == ["tuner"]  # the tuners of adaptnav/tuning/


def test_an_announcement_says_whether_it_changed_anything():
    presence = Presence()
    assert presence.announce("gnss", on=False)
    assert not presence.announce("gnss", on=False)
    assert presence.announce("gnss", alive=True)
    assert not presence.announce("gnss", on=False, alive=True)
    assert presence.join("gnss", "position", None).commanded_on is False
