"""The daemon's bounded queue with back-pressure, its health summary (rates, latency, queue, rejections
by code, samples lost by seq), and sensor processes that die or hang (liveliness within about 1 s)."""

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

from adaptnav.engine import Engine
from adaptnav.io.zenoh.config import client_config, open_session
from adaptnav.io.zenoh.daemon import Daemon, DaemonOptions
from adaptnav.io.zenoh.health import HealthMonitor, health_line, latency_summary
from adaptnav.io.zenoh.inbox import Inbox

REPO = Path(__file__).resolve().parents[1]


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def test_a_full_inbox_blocks_the_producers_and_loses_nothing() -> None:
    inbox: Inbox[int] = Inbox(capacity=10)
    producers = [threading.Thread(target=lambda k=k: [inbox.put(1000 * k + i) for i in range(500)])
                 for k in range(4)]
    for p in producers:
        p.start()
    time.sleep(0.2)
    assert len(inbox) == 10 and inbox.stats.blocked >= 4  # every producer waits; memory stays bounded
    taken: list[int] = []
    while len(taken) < 2000:
        taken += inbox.take(max_items=7, timeout=1.0)
    for p in producers:
        p.join()
    assert sorted(taken) == sorted(1000 * k + i for k in range(4) for i in range(500))
    for k in range(4):  # each producer's items in its order
        mine = [x for x in taken if x // 1000 == k]
        assert mine == sorted(mine)
    assert inbox.stats.max_depth == 10 and inbox.take(5, timeout=0.05) == []


def test_latency_percentiles_and_the_health_line() -> None:
    monitor = HealthMonitor(started_ns=0)
    for i in range(1, 101):  # latencies 1..100 ms
        monitor.processed(0, i * 1_000_000, outputs=2)
    record = monitor.summary(10_000_000_000, {"queue_depth": 3, "rejected_by_code": {"not_json": 2}})
    assert record["input_rate"] == 10.0 and record["output_rate"] == 20.0
    assert record["latency_ms"]["p50"] == pytest.approx(50.5) and record["latency_ms"]["p99"] == pytest.approx(99.01)
    assert "10 inputs/s" in health_line(record) and "not_json 2" in health_line(record)
    assert monitor.summary(11_000_000_000, {})["latency_ms"] is None and latency_summary([]) is None


def test_health_is_published_logged_and_queryable(caplog: pytest.LogCaptureFixture) -> None:
    endpoint = _endpoint()
    caplog.set_level("INFO", logger="adaptnav")
    with Daemon(Engine(), endpoint, options=DaemonOptions(health_interval_s=0.3)) as daemon, \
            open_session(client_config(endpoint)) as session:
        published: list[dict] = []
        sub = session.declare_subscriber("adaptnav/_daemon/*/health",
                                         lambda s: published.append(json.loads(s.payload.to_bytes())))
        events: list[dict] = []
        event_sub = session.declare_subscriber("adaptnav/v1/event",
                                               lambda s: events.append(json.loads(s.payload.to_bytes())))
        list(session.get("adaptnav/*/state", timeout=2.0))
        for i in [*range(10), *range(15, 20)]:  # seq 10-14 never sent: 5 lost
            session.put("adaptnav/v1/sensor/gps", json.dumps(
                {"t": 1.0 + i, "kind": "position", "value": [float(i)], "seq": i}))
        session.put("adaptnav/v1/sensor/gps", b"junk")
        list(session.get("adaptnav/*/state", timeout=2.0))
        time.sleep(0.8)
        (reply,) = session.get("adaptnav/_daemon/adaptnavd/health", timeout=2.0)
        now = json.loads(reply.ok.payload.to_bytes())
        sub.undeclare()
        event_sub.undeclare()
        assert daemon.stats.errors == 0
    assert published and max(p["input_rate"] for p in published) > 0
    assert now["accepted"] == 15 and now["rejected_by_code"] == {"not_json": 1} and now["lost_samples"] == 5
    gaps = [e["evidence"] for e in events if e["code"] == "seq_gap"]  # the gap once: one alarm, counted once
    assert gaps == [{"lost": 5, "after_seq": 9, "before_seq": 15}]
    assert now["queue_capacity"] == 10_000 and now["vehicles"] == 1 and now["daemon"] == "adaptnavd"
    latency = next(p["latency_ms"] for p in published if p["latency_ms"])
    assert 0 < latency["p50"] <= latency["p99"] < 1000
    assert any("health:" in r.getMessage() and "lost 5" in r.getMessage() for r in caplog.records)
    warned = [r.getMessage() for r in caplog.records if "samples lost" in r.getMessage()]
    assert warned == ["5 samples lost on adaptnav/v1/sensor/gps (seq 9 to 15)"]


def _sensor_process(endpoint: str, sensor: str) -> subprocess.Popen[str]:
    """``adaptnav simulate --zenoh`` for one sensor of the aircraft, in real time."""
    command = [sys.executable, "-m", "adaptnav.apps.cli", "simulate", "aircraft_pos_vel", "--zenoh", "--connect",
               endpoint, "--speed", "1", "--sensor", f"aircraft/{sensor}"]
    return subprocess.Popen(command, env={**os.environ, "PYTHONPATH": str(REPO)}, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, text=True)


class _Departures:
    def __init__(self, session) -> None:
        self.seen: dict[str, list[tuple[str, float]]] = {}
        self._sub = session.liveliness().declare_subscriber("adaptnav/*/alive/*", self._on, history=True)
        self._events = session.declare_subscriber("adaptnav/*/event", self._on_event)

    def _on(self, sample) -> None:
        sensor = str(sample.key_expr).rsplit("/", 1)[-1]
        self.seen.setdefault(sensor, []).append((str(sample.kind), time.monotonic()))

    def _on_event(self, sample) -> None:
        event = json.loads(sample.payload.to_bytes())
        if event["type"] in ("sensor_left", "sensor_joined") and event["sensor"]:
            self.seen.setdefault("event:" + event["sensor"], []).append((event["type"], time.monotonic()))

    def wait(self, key: str, kind: str, since: float, timeout: float = 5.0) -> float:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            hits = [t for k, t in self.seen.get(key, []) if k.endswith(kind) and t >= since]
            if hits:
                return hits[0] - since
            time.sleep(0.01)
        raise AssertionError(f"no {kind} of {key} within {timeout} s: {self.seen.get(key)}")


def test_a_killed_or_hung_sensor_process_is_seen_within_about_a_second() -> None:
    endpoint = _endpoint()
    with Daemon(Engine(), endpoint) as daemon, open_session(client_config(endpoint)) as session:
        watch = _Departures(session)
        radio, doppler = _sensor_process(endpoint, "radio"), _sensor_process(endpoint, "doppler")
        try:
            watch.wait("event:radio", "sensor_joined", 0.0, timeout=20)
            watch.wait("event:doppler", "sensor_joined", 0.0, timeout=20)
            time.sleep(1.5)
            killed = time.monotonic()
            radio.send_signal(signal.SIGKILL)
            assert watch.wait("event:radio", "sensor_left", killed) < 1.0  # the socket closes at once
            hung = time.monotonic()
            doppler.send_signal(signal.SIGSTOP)  # alive but silent: the link lease (1 s) runs out
            assert watch.wait("event:doppler", "sensor_left", hung) < 2.5
            before = daemon.counters()["lost_samples"]
            resumed = time.monotonic()
            doppler.send_signal(signal.SIGCONT)
            watch.wait("event:doppler", "sensor_joined", resumed, timeout=10)
            time.sleep(1.0)
            # what it could not send while cut off is counted, not silent
            assert daemon.counters()["lost_samples"] > before
        finally:
            for proc in (radio, doppler):
                proc.send_signal(signal.SIGCONT)
                proc.kill()
                proc.wait()


def test_json_logs_carry_the_health_record(capsys: pytest.CaptureFixture[str]) -> None:
    import logging

    from adaptnav.apps.logs import setup_logging

    setup_logging("json", "info")
    try:
        logging.getLogger("adaptnav.io.zenoh.daemon").info("health: ...", extra={"health": {"input_rate": 3.0}})
        line = capsys.readouterr().err.strip().splitlines()[-1]
    finally:
        logging.getLogger("adaptnav").handlers.clear()
        logging.getLogger("adaptnav").propagate = True
    record = json.loads(line)
    assert record["level"] == "info" and record["msg"] == "health: ..." and record["health"] == {"input_rate": 3.0}
    assert record["ts"].endswith("+00:00")
