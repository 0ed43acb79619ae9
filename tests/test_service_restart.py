"""A crash or a restart does not cost the learned state: atomic snapshots in the state directory,
resumed by the same command line, with the estimates continuing exactly."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from adaptnav.config import EngineConfig, VehicleConfig
from adaptnav.engine import Engine
from adaptnav.io.statestore import FORMAT, VERSION, BackgroundWriter, SnapshotStore, default_state_dir
from adaptnav.io.zenoh.config import client_config, open_session
from adaptnav.io.zenoh.daemon import Daemon, DaemonOptions
from adaptnav.models.params import SensorParams
from adaptnav.wire.ingest import Ingest

REPO = Path(__file__).resolve().parents[1]
CONFIG = EngineConfig(sensors={"gps": SensorParams(kind="position", sigma2=25.0, period=0.1),
                               "dvl": SensorParams(kind="velocity", sigma2=0.04, period=0.1)},
                      vehicles={"v1": VehicleConfig(axes=("along", "cross"))})


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _inputs(n: int) -> list[tuple[str, bytes]]:
    """A vehicle at 10 m/s seen by a position and a velocity meter (fixed pseudo-noise)."""
    out = []
    for i in range(n):
        t = 1000.0 + 0.1 * i
        noise = ((i * 7919) % 13 - 6) / 3.0
        out.append(("adaptnav/v1/sensor/gps", json.dumps(
            {"t": t, "kind": "position", "value": [10.0 * i * 0.1 + noise, -noise], "seq": i}).encode()))
        out.append(("adaptnav/v1/sensor/dvl", json.dumps(
            {"t": t + 0.05, "kind": "velocity", "value": [10.0 + noise / 10, 0.0], "seq": i}).encode()))
    return out


class Estimates:
    def __init__(self, session) -> None:
        self.payloads: list[dict] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber("adaptnav/*/estimate", self._on)
        list(session.get("adaptnav/*/state", timeout=2.0))

    def _on(self, sample) -> None:
        with self._lock:
            self.payloads.append(json.loads(sample.payload.to_bytes()))

    def wait(self, n: int, timeout: float = 10.0) -> list[dict]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if len(self.payloads) >= n:
                    return list(self.payloads)
            time.sleep(0.02)
        raise AssertionError(f"{len(self.payloads)} estimates of {n}")


# the store -------------------------------------------------------------------------------------------

def _envelope(**extra) -> dict:
    return {"format": FORMAT, "version": VERSION, "engine": {"x": 1}, **extra}


def test_a_snapshot_is_replaced_atomically(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    store = SnapshotStore(tmp_path / "state", "d1")
    assert store.load() is None
    assert store.save(_envelope(n=1)) and store.load() == _envelope(n=1)

    def crash(*_args):  # the process dies between writing the new file and renaming it
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", crash)
    assert not store.save(_envelope(n=2)) and store.failures == 1
    monkeypatch.undo()
    assert store.load() == _envelope(n=1)  # the old snapshot, whole
    assert [p.name for p in (tmp_path / "state").iterdir()] == ["d1.snapshot.json"]  # no temp file left
    (tmp_path / "state" / ".d1.snapshot.json.999.tmp").write_text('{"torn')  # a crash mid-write elsewhere
    assert store.load() == _envelope(n=1)


@pytest.mark.parametrize("content, reason", [
    (b'{"format": "adaptnav-daemon-snapshot", "version": 1, "engine": {', "not JSON"),
    (b'{"format": "something else"}', "not an adaptnav daemon snapshot"),
    (b'{"format": "adaptnav-daemon-snapshot", "version": 99}', "version 99"),
])
def test_an_unusable_snapshot_is_moved_aside(tmp_path: Path, caplog, content: bytes, reason: str) -> None:
    store = SnapshotStore(tmp_path, "d1")
    store.path.write_bytes(content)
    assert store.load() is None
    assert reason in caplog.text
    assert not store.path.exists() and store.path.with_name("d1.snapshot.json.rejected").read_bytes() == content


def test_a_background_write_in_flight_makes_the_next_one_wait_its_turn(tmp_path: Path) -> None:
    store = SnapshotStore(tmp_path, "d1")
    writer = BackgroundWriter(store)
    gate = threading.Event()
    original = store.write

    def slow_write(data: bytes) -> bool:
        gate.wait(5)
        return original(data)

    store.write = slow_write  # type: ignore[method-assign]
    assert writer.submit(b'{"n": 1}')
    assert not writer.submit(b'{"n": 2}') and writer.skipped == 1  # nothing queues up behind a slow disk
    gate.set()
    writer.wait()
    assert store.path.read_bytes() == b'{"n": 1}' and store.writes == 1


def test_the_state_directory_follows_systemd_then_xdg(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("STATE_DIRECTORY", str(tmp_path / "sd"))
    assert default_state_dir() == tmp_path / "sd"
    monkeypatch.delenv("STATE_DIRECTORY")
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "xdg"))
    assert default_state_dir() == tmp_path / "xdg" / "adaptnav"
    monkeypatch.setenv("XDG_STATE_HOME", "relative/not/allowed")
    assert default_state_dir() == Path.home() / ".local" / "state" / "adaptnav"


# the daemon ------------------------------------------------------------------------------------------

def _daemon(endpoint: str, state: Path, config: EngineConfig = CONFIG) -> Daemon:
    return Daemon(Engine(config), endpoint, options=DaemonOptions(snapshots=SnapshotStore(state, "d1"),
                                                                  health_interval_s=None))


def test_a_restarted_daemon_continues_bit_identically(tmp_path: Path) -> None:
    inputs = _inputs(300)
    half = len(inputs) // 2
    offline = Ingest(CONFIG, prefix="adaptnav")
    expected = [json.loads(p.payload) for key, data in inputs for p in offline.receive(key, data, 0)
                if p.key.endswith("/estimate")]
    endpoint = _endpoint()
    received = []
    for part in (inputs[:half], inputs[half:]):
        with _daemon(endpoint, tmp_path) as daemon, open_session(client_config(endpoint)) as session:
            estimates = Estimates(session)
            for key, data in part:
                session.put(key, data)
            received += estimates.wait(len(part))
            resumed = daemon.stats.resumed_vehicles
    assert resumed == 1  # the second daemon started from the first one's on-exit snapshot
    assert received == expected  # the same numbers as one engine that never stopped


def test_a_snapshot_of_another_configuration_is_not_used(tmp_path: Path, caplog) -> None:
    endpoint = _endpoint()
    with _daemon(endpoint, tmp_path), open_session(client_config(endpoint)) as session:
        estimates = Estimates(session)
        for key, data in _inputs(5):
            session.put(key, data)
        estimates.wait(10)
    other = CONFIG.model_copy(update={"gate_sigma": 5.0})
    with _daemon(endpoint, tmp_path, other) as daemon:
        assert daemon.engine.vehicles == {} and daemon.stats.resumed_vehicles == 0
    assert "taken with another config_digest" in caplog.text
    assert (tmp_path / "d1.snapshot.json.rejected").exists()


def test_a_daemon_killed_with_sigkill_resumes_from_its_periodic_snapshot(tmp_path: Path) -> None:
    endpoint = _endpoint()
    command = [sys.executable, "-m", "adaptnav.apps.cli", "serve", "--listen", endpoint, "--state-dir",
               str(tmp_path), "--snapshot-interval", "0.3"]
    env = {**os.environ, "PYTHONPATH": str(REPO)}

    def start() -> subprocess.Popen[str]:
        proc = subprocess.Popen(command, env=env, stderr=subprocess.PIPE, text=True)
        assert proc.stderr is not None
        for line in proc.stderr:
            if line.startswith("adaptnav serve: listening on"):
                return proc
        raise AssertionError("serve did not start")

    inputs = _inputs(60)
    first = start()
    try:
        with open_session(client_config(endpoint)) as session:
            estimates = Estimates(session)
            for key, data in inputs[:60]:
                session.put(key, data)
            before = estimates.wait(60)[-1]
            time.sleep(1.0)  # a periodic snapshot after the last sample
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    second = start()  # the same command line
    try:
        with open_session(client_config(endpoint)) as session:
            (reply,) = session.get("adaptnav/v1/state", timeout=2.0)
            state = json.loads(reply.ok.payload.to_bytes())
            assert state["known"] and state["estimate"]["t"] == before["t"] and state["mode"] == "normal"
            estimates = Estimates(session)
            for key, data in inputs[60:]:
                session.put(key, data)
            after = estimates.wait(60)
    finally:
        second.terminate()
        assert second.wait(timeout=20) == 0
    assert after[0]["seq"] > before["seq"] and after[0]["mode"] == "normal"  # (above what was reserved)
    # the filter's state was kept: its variance goes on from where it was, not from the start-up placeholder
    assert all(a < 2.0 * b for a, b in zip(after[0]["var_position"], before["var_position"], strict=True))
