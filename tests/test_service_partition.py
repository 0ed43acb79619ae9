"""Two daemon processes share a fleet by key-expression partition, their routers linked: each
estimates its own vehicles, a client connected to either reaches both."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest

from adaptnav.io.zenoh.config import client_config, open_session
from adaptnav.io.zenoh.partition import daemon_name, serves, vehicle_chunks

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO)}


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _serve(config: Path, state: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, "-m", "adaptnav.apps.cli", "serve", "--config", str(config),
                             "--state-dir", str(state)], env=ENV, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    for line in proc.stderr:
        if line.startswith("adaptnav serve: listening on"):
            return proc
    raise AssertionError(f"serve did not start (exit {proc.wait()})")


def test_partition_chunks_and_default_names() -> None:
    chunks = vehicle_chunks("adaptnav", ["east-$*", "v1"])
    assert serves("adaptnav", chunks, "east-12") and serves("adaptnav", chunks, "v1")
    assert not serves("adaptnav", chunks, "west-1") and not serves("adaptnav", chunks, "v10")
    assert daemon_name("adaptnav", ("*",)) == "adaptnavd"
    assert daemon_name("adaptnav", chunks) == daemon_name("adaptnav", chunks) != daemon_name("adaptnav", ("v1",))
    for bad in (["east/*"], ["**"], ["*", "v1"], [], ["_daemon"], ["a b"]):
        with pytest.raises(ValueError):
            vehicle_chunks("adaptnav", bad)


def test_two_daemons_share_a_fleet(tmp_path: Path) -> None:
    east_port, west_port = _port(), _port()
    (tmp_path / "east.toml").write_text(
        f'[zenoh]\nname = "east"\nlisten = ["tcp/127.0.0.1:{east_port}"]\nvehicles = ["east-$*"]\n'
        '[security]\ntrusted_daemons = ["west"]\n[daemon]\nhealth_interval_s = 0.5\n')
    (tmp_path / "west.toml").write_text(
        f'[zenoh]\nname = "west"\nlisten = ["tcp/127.0.0.1:{west_port}"]\n'
        f'connect = ["tcp/127.0.0.1:{east_port}"]\nvehicles = ["west-$*"]\n'
        '[security]\ntrusted_daemons = ["east"]\n[daemon]\nhealth_interval_s = 0.5\n')
    east = _serve(tmp_path / "east.toml", tmp_path / "state")
    west = _serve(tmp_path / "west.toml", tmp_path / "state")
    estimates: Counter[str] = Counter()
    lock = threading.Lock()

    def count(sample) -> None:
        with lock:
            estimates[str(sample.key_expr).split("/")[1]] += 1

    try:
        # a tool connected to the east daemon only; the sensors of every vehicle connected there too
        with open_session(client_config(f"tcp/127.0.0.1:{east_port}")) as session:
            subscriber = session.declare_subscriber("adaptnav/*/estimate", count)
            deadline = time.monotonic() + 10.0
            while len(list(session.liveliness().get("adaptnav/_daemon/*", timeout=1.0))) < 2:
                assert time.monotonic() < deadline, "the west daemon never became visible through east"
                time.sleep(0.2)
            vehicles = ["east-1", "east-2", "west-1", "west-2"]
            for i in range(50):
                for v in vehicles:
                    session.put(f"adaptnav/{v}/sensor/gps", json.dumps(
                        {"t": 100.0 + 0.1 * i, "kind": "position", "value": [float(i)], "seq": i}))
            deadline = time.monotonic() + 10.0
            while sum(estimates.values()) < 200 and time.monotonic() < deadline:
                time.sleep(0.1)
            states = [json.loads(r.ok.payload.to_bytes()) for r in session.get("adaptnav/*/state", timeout=2.0)]
            health = {json.loads(r.ok.payload.to_bytes())["daemon"]: json.loads(r.ok.payload.to_bytes())
                      for r in session.get("adaptnav/_daemon/*/health", timeout=2.0)}
            subscriber.undeclare()
        assert estimates == {v: 50 for v in vehicles}  # every sample estimated once, by one daemon
        served = {s["vehicle"]: s["daemon"] for s in states}
        assert served == {"east-1": "east", "east-2": "east", "west-1": "west", "west-2": "west"}
        assert health["east"]["vehicles"] == 2 and health["west"]["vehicles"] == 2
        assert health["east"]["accepted"] == health["west"]["accepted"] == 100
    finally:
        for proc in (west, east):
            proc.terminate()
        for proc in (west, east):
            assert proc.wait(timeout=20) == 0
    assert {p.name for p in (tmp_path / "state").iterdir()} == {"east.snapshot.json", "west.snapshot.json",
                                                                 "east.seq.json", "west.seq.json"}
