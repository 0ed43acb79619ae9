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
    assert re.findall(r"getattr\(self\.(\w+)", vehicle) == []


def test_an_announcement_says_whether_it_changed_anything():
    presence = Presence()
    assert presence.announce("gnss", on=False)
    assert not presence.announce("gnss", on=False)
    assert presence.announce("gnss", alive=True)
    assert not presence.announce("gnss", on=False, alive=True)
    assert presence.join("gnss", "position", None).commanded_on is False


def test_new_values_replace_the_standard_errors_and_counts_of_their_owners_only():
    from adaptnav.models.params import MotionParams, SensorParams
    from adaptnav.models.state import MOTION, ParamState

    gnss, radio = SensorParams(kind="position", sigma2=4.0), SensorParams(kind="position", sigma2=9.0)
    state = ParamState.uniform(MotionParams(C2=1.0), 2).with_sensor("gnss", gnss, "config")
    state = state.with_sensor("radio", radio, "config")
    state = state.with_values(sensors={"gnss": gnss, "radio": radio}, source="learned",
                              se={("gnss", "sigma2"): (0.5, 0.5), ("radio", "sigma2"): (1.0, 1.0)},
                              n={("gnss", "sigma2"): 100, ("radio", "sigma2"): 50})
    learned = state.with_values(MotionParams(C2=2.0), {"gnss": (gnss, gnss.replace(sigma2=8.0)), "lidar": gnss},
                                "learned", {(MOTION, "C2"): (0.1, 0.1)}, {(MOTION, "C2"): 10})
    assert learned.motion == (MotionParams(C2=2.0),) * 2
    assert learned.sensors["gnss"][1].sigma2 == 8.0 and "lidar" not in learned.sensors
    assert learned.se == {("radio", "sigma2"): (1.0, 1.0), (MOTION, "C2"): (0.1, 0.1)}
    assert learned.n == {("radio", "sigma2"): 50, (MOTION, "C2"): 10}
    assert learned.sources == {MOTION: "learned", "gnss": "learned", "radio": "learned"}


def test_a_key_of_two_names_reads_back_however_a_snapshot_wrote_it():
    from adaptnav.types import key_from_text, key_text

    assert key_text(("gnss", "sigma2")) == "gnss|sigma2"
    assert key_from_text(key_text(("gnss", "sigma2"))) == ("gnss", "sigma2")
    assert key_from_text("gnss\x1fsigma2") == ("gnss", "sigma2")  # the auto tuner's snapshots before
    assert key_from_text(key_text(("motion", "C2"))) == ("motion", "C2")


def test_the_fault_detection_is_split_into_parts_of_a_readable_size():
    """No class of the structure role is past 300 lines; the fault detection's functions take one
    per-sample context, not a dozen arguments, and none is past 50 lines."""
    import ast

    for path in sorted((PACKAGE / "structure").rglob("*.py")):
        fdi = path.stem.startswith("fdi") or path.stem == "quarantine"
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                assert node.end_lineno - node.lineno < 300, (path.name, node.name)
            elif fdi and isinstance(node, ast.FunctionDef):
                assert len(node.args.args) <= 7, (path.name, node.name)
                assert node.end_lineno - node.lineno <= 50, (path.name, node.name)
