"""Short versions of the service benchmark's load runs (the long ones are ``adaptnav bench service``):
nothing is lost under load, and under overload nothing is lost uncounted: what the bounded queue
cannot take is shed, with a count."""

from __future__ import annotations

import json
import socket
import time

import zenoh
from bench_parts import run_load

from adaptnav.engine import Engine
from adaptnav.io.zenoh.config import client_config, open_session
from adaptnav.io.zenoh.daemon import Daemon, DaemonOptions


def test_ten_vehicles_three_sensors_at_100_hz_lose_nothing() -> None:
    result = run_load(vehicles=10, duration=3.0)
    assert result.sent == 10 * 3 * 300 and result.lost == 0
    assert result.p50_ms < 1000.0  # a sanity bound only: latency on a shared CI machine is the benchmark's
    start, largest, _ = result.rss_mb
    assert largest - start < 100.0  # MB over the run: no growth with the number of samples taken


def test_an_overloaded_daemon_sheds_with_a_count_and_loses_nothing_silently() -> None:
    """A worker that stalls longer than the link lease (a slow fit of the tuner) under a sustained
    overload: the callbacks never wait, so Zenoh keeps the link; every sample sent is estimated or
    counted shed (health ``shed_samples``, ``overload`` events with the count), none is lost uncounted
    and none of the shed ones is taken for a loss in transport. (Before: the callbacks waited for
    room, Zenoh closed the link after 1 s and most samples vanished, seen only as seq gaps.)"""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    daemon = Daemon(Engine(), endpoint, queue_size=100, options=DaemonOptions(health_interval_s=None))
    receive_many = daemon.ingest.receive_many

    def stalling(*args):  # each batch costs 1.2 s: longer than the 1 s link lease
        time.sleep(1.2)
        return receive_many(*args)

    daemon.ingest.receive_many = stalling  # type: ignore[method-assign]
    estimates: list[int] = []
    events: list[dict] = []
    rate, n = 450.0, 900
    with daemon, open_session(client_config(endpoint)) as session:
        subs = [session.declare_subscriber("adaptnav/*/estimate", lambda _s: estimates.append(1)),
                session.declare_subscriber("adaptnav/*/event",
                                           lambda s: events.append(json.loads(s.payload.to_bytes())))]
        list(session.get("adaptnav/*/state", timeout=2.0))
        publishers = [session.declare_publisher(f"adaptnav/v1/sensor/s{j}",
                                                congestion_control=zenoh.CongestionControl.BLOCK) for j in range(3)]
        start = time.monotonic()
        for k in range(n):
            delay = start + k / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            publishers[k % 3].put(json.dumps({"t": 1.0 + 1e-3 * k, "kind": "position", "value": [float(k)],
                                              "seq": k // 3}))
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (daemon.stats.inputs + daemon.stats.shed_samples < n
                                               or len(daemon._inbox) or daemon._shed_report):
            time.sleep(0.1)
        list(session.get("adaptnav/*/state", timeout=5.0))  # a barrier: everything before it is out
        time.sleep(0.3)
        for sub in subs:
            sub.undeclare()
        health = daemon.counters()
    accepted = daemon.engine.counters.accepted
    assert health["shed_samples"] > 0 and health["shed"] == health["shed_samples"]
    assert accepted + health["shed_samples"] == n, (accepted, health)  # estimated or counted shed: all of them
    assert len(estimates) == accepted and daemon.engine.counters.rejected == 0
    assert health["lost_samples"] == 0 and not [e for e in events if e["code"] == "seq_gap"]
    overload = [e for e in events if e["code"] == "overload"]
    assert overload and all(e["type"] == "alarm" for e in overload)
    assert sum(e["evidence"]["shed"] for e in overload) == health["shed_samples"]
    assert not [e for e in events if e["type"] == "sensor_left"]
