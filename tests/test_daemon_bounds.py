"""A flood of junk over Zenoh leaves the daemon as it was: no vehicle, no publisher, no error, and a
real vehicle is still served."""

from __future__ import annotations

import json
import socket
import time

from adaptnav.engine import Engine
from adaptnav.io.zenoh.config import client_config, open_session
from adaptnav.io.zenoh.daemon import Daemon


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def test_ten_thousand_junk_vehicles_leave_no_vehicle_and_no_publisher_behind():
    endpoint = _free_endpoint()
    events = []
    with Daemon(Engine(), endpoint) as daemon, open_session(client_config(endpoint)) as session:
        sub = session.declare_subscriber("adaptnav/*/event", lambda s: events.append(json.loads(s.payload.to_bytes())))
        list(session.get("adaptnav/*/state", timeout=2.0))
        for i in range(10_000):
            session.put(f"adaptnav/junk{i}/sensor/gps", b'{"t":true,"kind":"position","value":[1]}')
        session.put("adaptnav/real/sensor/gps", b'{"t":1.0,"kind":"position","value":[5.0]}')
        deadline = time.monotonic() + 30.0  # Zenoh orders puts per key only: wait for the last ones
        while time.monotonic() < deadline and (
                "real" not in daemon.engine.vehicles or daemon.engine.counters.by_code.get("bad_time", 0) < 10_000):
            time.sleep(0.05)
        assert set(daemon.engine.vehicles) == {"real"}
        assert set(daemon._publishers) <= {"adaptnav/real/estimate", "adaptnav/real/params", "adaptnav/real/event"}
        assert daemon.engine.counters.by_code == {"bad_time": 10_000} and daemon.stats.errors == 0
        sub.undeclare()
    assert sum(e["code"] == "bad_time" for e in events) > 9_000  # (the last ones may still be in flight)
