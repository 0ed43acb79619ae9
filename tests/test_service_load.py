"""Short versions of the service benchmark's load runs (the long ones are ``adaptnav bench service``):
nothing is lost under load or overload, and the queue bounds the memory by slowing the publishers."""

from __future__ import annotations

import json
import socket
import threading

import zenoh
from bench_parts import run_load

from adaptnav.engine import Engine
from adaptnav.io.zenoh.config import client_config, open_session
from adaptnav.io.zenoh.daemon import Daemon


def test_ten_vehicles_three_sensors_at_100_hz_lose_nothing() -> None:
    result = run_load(vehicles=10, duration=3.0)
    assert result.sent == 10 * 3 * 300 and result.lost == 0
    assert result.p50_ms < 1000.0  # a sanity bound only: latency on a shared CI machine is the benchmark's
    start, largest, _ = result.rss_mb
    assert largest - start < 100.0  # MB over the run: no growth with the number of samples taken


def test_an_overloaded_daemon_slows_its_publishers_instead_of_dropping() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    n = 4000
    estimates = []
    done = threading.Event()

    def count(_sample: object) -> None:
        estimates.append(1)
        if len(estimates) == n:
            done.set()

    with Daemon(Engine(), endpoint, queue_size=50) as daemon, open_session(client_config(endpoint)) as session:
        sub = session.declare_subscriber("adaptnav/*/estimate", count)
        list(session.get("adaptnav/*/state", timeout=2.0))
        publishers = [session.declare_publisher(f"adaptnav/v{k}/sensor/gps",
                                                congestion_control=zenoh.CongestionControl.BLOCK) for k in range(4)]
        for i in range(n // 4):  # as fast as the client can put: far faster than the estimator
            for k, publisher in enumerate(publishers):
                publisher.put(json.dumps({"t": 1.0 + 0.01 * i, "kind": "position", "value": [float(i + k)]}))
        assert done.wait(60), f"{len(estimates)} of {n} estimates"
        sub.undeclare()
        stats = daemon._inbox.stats
        assert stats.max_depth <= 50 and stats.blocked > 0  # full at times; the callbacks then waited
        assert daemon.engine.counters.accepted == n and daemon.engine.counters.rejected == 0
