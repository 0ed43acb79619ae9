"""Nobody but a daemon reaches a client as the daemon, on a real router on loopback.

Forged estimates, events and health are put on every wildcard form of the output keys, and forged
``state`` queryables are declared on every wildcard form of the state key, in the default and in the
secure configuration (by the authenticated users ``sensor`` and ``operator``): the daemon's router
refuses them all. With the router's access control off, the clients themselves (``adaptnav state``,
``adaptnav record``, the demo's collector) tell a daemon's samples and replies from the others'.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh
from zenoh_security import client_security, client_toml, daemon_security, free_port, make_pki, open_client

from adaptnav.apps.cli import main
from adaptnav.apps.record import Recorder
from adaptnav.engine import Engine
from adaptnav.io.zenoh import daemon as daemon_module
from adaptnav.io.zenoh.collector import EstimateCollector
from adaptnav.io.zenoh.daemon import Daemon, DaemonOptions
from adaptnav.io.zenoh.origin import DaemonOrigins
from adaptnav.io.zenoh.security import SecuritySettings, daemon_zenoh_id

SAMPLE = b'{"t": %d.0, "kind": "position", "value": [1.0]}'
FORGED = json.dumps({"forged": True, "known": True, "t": 1e9, "mode": "normal"}).encode()
WATCHED = ("adaptnav/aircraft/estimate", "adaptnav/aircraft/event", "adaptnav/_daemon/adaptnavd/health")
"""The keys a listener subscribes to exactly (what a forged put on a wider key must not reach)."""
PUT_KEYS = ("adaptnav/aircraft/*", "adaptnav/**/estimate", "adaptnav/**", "**", "adaptnav/aircraft/estimate",
            "adaptnav/aircraft/event", "adaptnav/_daemon/adaptnavd/health")
QUERYABLE_KEYS = ("adaptnav/aircraft/*", "**", "adaptnav/aircraft/state")
CASES = [("default", None), ("secure", "sensor"), ("secure", "operator")]
"""The configuration and the user the forger authenticates as."""


@dataclass
class Served:
    """A running daemon and how its clients reach it."""

    daemon: Daemon
    endpoint: str
    pki: Path | None

    def security(self, user: str | None) -> SecuritySettings | None:
        return None if self.pki is None else client_security(self.pki, user)

    def cli(self, user: str) -> list[str]:
        """The connection options of a command-line client authenticating as ``user``."""
        extra = [] if self.pki is None else ["--security", str(client_toml(self.pki, user))]
        return ["--connect", self.endpoint, *extra]


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Served]]:
    """Both configurations' daemons, each knowing the vehicle ``aircraft``."""
    pki = make_pki(tmp_path_factory.mktemp("pki"))
    with ExitStack() as stack:
        out = {}
        for name, security, host in (("default", None, "tcp"), ("secure", daemon_security(pki), "tls")):
            port = free_port()
            daemon = stack.enter_context(Daemon(Engine(), f"{host}/127.0.0.1:{port}",
                                                options=DaemonOptions(security=security)))
            out[name] = Served(daemon, f"{host}/127.0.0.1:{port}", pki if security else None)
            with open_client(out[name].endpoint, out[name].security("sensor")) as sensor:
                sensor.put("adaptnav/aircraft/sensor/gps", SAMPLE % 1)
                _settle(sensor)
        yield out


def _settle(session: zenoh.Session) -> None:
    """A round trip through the daemon's worker, then a little time for the last samples to land."""
    list(session.get("adaptnav/aircraft/state", timeout=2.0))
    time.sleep(0.3)


class Raw:
    """Exact-key subscribers that keep every payload (no check of where it came from)."""

    def __init__(self, session: zenoh.Session, keys: tuple[str, ...] = WATCHED) -> None:
        self.payloads: list[tuple[str, bytes]] = []
        self._lock = threading.Lock()
        self._subs = [session.declare_subscriber(key, self._on) for key in keys]

    def _on(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.payloads.append((str(sample.key_expr), sample.payload.to_bytes()))

    def forged(self) -> list[str]:
        with self._lock:
            return [key for key, data in self.payloads if b"forged" in data]


def _state(served: Served, user: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, list[dict], str]:
    """``adaptnav state aircraft``: its exit code, the replies it printed, its stderr."""
    code = main(["state", "aircraft", *served.cli(user), "--timeout", "1", "--json"])
    out, err = capsys.readouterr()
    return code, [json.loads(line) for line in out.splitlines() if line.strip()], err


@pytest.mark.parametrize("config, user", CASES)
@pytest.mark.parametrize("key", PUT_KEYS)
def test_a_forged_put_reaches_no_listener(served: dict[str, Served], config: str, user: str | None,
                                          key: str) -> None:
    s = served[config]
    with open_client(s.endpoint, s.security(user)) as forger, \
            open_client(s.endpoint, s.security("operator")) as listener, \
            open_client(s.endpoint, s.security("sensor")) as sensor:
        raw = Raw(listener)
        _settle(listener)
        forger.put(key, FORGED)
        seq = s.daemon.engine.vehicles["aircraft"].seq
        sensor.put("adaptnav/aircraft/sensor/gps", SAMPLE % (seq + 2))  # a genuine sample still goes through
        _settle(listener)
        assert raw.forged() == []
        assert any(k.endswith("/estimate") for k, _ in raw.payloads)


@pytest.mark.parametrize("config, user", CASES)
@pytest.mark.parametrize("key", QUERYABLE_KEYS)
def test_a_forged_queryable_does_not_answer_state(served: dict[str, Served], config: str, user: str | None,
                                                  key: str, capsys: pytest.CaptureFixture[str]) -> None:
    s = served[config]
    with open_client(s.endpoint, s.security(user)) as forger:
        queryable = forger.declare_queryable(key, lambda q: q.reply("adaptnav/aircraft/state", FORGED))
        time.sleep(0.3)
        code, replies, _ = _state(s, "operator", capsys)
        queryable.undeclare()
    assert code == 0
    assert [r.get("daemon") for r in replies] == ["adaptnavd"]
    assert not [r for r in replies if r.get("forged")]


@pytest.mark.parametrize("config, user", CASES)
@pytest.mark.parametrize("key", ("adaptnav/_daemon/impostor", "adaptnav/_daemon/*", "adaptnav/**", "**"))
def test_nobody_holds_a_daemons_token(served: dict[str, Served], config: str, user: str | None, key: str) -> None:
    s = served[config]
    with open_client(s.endpoint, s.security(user)) as forger, \
            open_client(s.endpoint, s.security("operator")) as listener:
        token = forger.liveliness().declare_token(key)
        time.sleep(0.2)
        origins = DaemonOrigins(listener, "adaptnav")
        token.undeclare()
        assert origins.daemons == {daemon_zenoh_id("adaptnavd")}


def test_only_the_sensor_users_put_samples(served: dict[str, Served]) -> None:
    s = served["secure"]
    with open_client(s.endpoint, s.security("operator")) as operator:
        operator.put("adaptnav/intruded/sensor/gps", SAMPLE % 1)
        operator.liveliness().declare_token("adaptnav/intruded/alive/gps")
        _settle(operator)
    assert "intruded" not in s.daemon.engine.vehicles


@pytest.fixture(scope="module")
def unguarded() -> Iterator[Served]:
    """A daemon whose router has no access control: only the clients' own checks stand."""
    port = free_port()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(daemon_module, "access_control", lambda *_args: {"enabled": False})
        daemon = Daemon(Engine(), f"tcp/127.0.0.1:{port}", options=DaemonOptions(health_interval_s=0.2))
    with daemon:
        yield Served(daemon, f"tcp/127.0.0.1:{port}", None)


def test_clients_drop_what_a_daemon_did_not_send(unguarded: Served, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    s = unguarded
    recorder = Recorder(str(tmp_path / "rec.mcap"), s.endpoint, ["adaptnav/**"])
    try:
        with EstimateCollector(s.endpoint, "adaptnav") as collector, open_client(s.endpoint, None) as forger:
            raw = Raw(collector.session)
            health: list[bool] = []  # whether each health sample is taken as a daemon's
            collector.session.declare_subscriber("adaptnav/_daemon/*/health",
                                                 lambda sample: health.append(collector.origins.accepts(sample)))
            queryable = forger.declare_queryable("**", lambda q: q.reply("adaptnav/aircraft/state", FORGED))
            _settle(forger)
            forger.put("adaptnav/aircraft/sensor/gps", SAMPLE % 1)
            for key in ("adaptnav/**", "adaptnav/aircraft/estimate", "adaptnav/aircraft/event",
                        "adaptnav/_daemon/adaptnavd/health"):
                forger.put(key, FORGED)
            _settle(forger)
            code, replies, err = _state(s, "operator", capsys)
            queryable.undeclare()
            assert len(raw.forged()) >= 4  # nothing in the router stopped them
            assert True in health and False in health
            assert len(collector.estimates) == 1 and collector.origins.forged >= 3
    finally:
        recorder.stop()
    assert code == 0 and [r.get("daemon") for r in replies] == ["adaptnavd"]
    assert "ignored 1 reply that no daemon sent" in err
    assert recorder.counts["estimate"] == 1 and recorder.origins.forged >= 3
