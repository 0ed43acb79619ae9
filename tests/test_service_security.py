"""Who reaches the daemon and what they may do: loopback by default, TLS and user/password off
loopback (certificates made here with openssl), commands only from the configured users, no forged
estimates, no admin space."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from zenoh_security import client_security, daemon_security, free_port, make_pki, open_client

from adaptnav.engine import Engine
from adaptnav.io.zenoh.config import check_endpoints, client_config, open_session
from adaptnav.io.zenoh.daemon import Daemon, DaemonOptions
from adaptnav.io.zenoh.security import AuthSettings, SecuritySettings, TlsSettings

SAMPLE = b'{"t": 1.0, "kind": "position", "value": [1.0]}'


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A CA, a daemon certificate for localhost / 127.0.0.1 signed by it, another CA, users."""
    return make_pki(tmp_path_factory.mktemp("pki"))


class Events:
    """A listener of a daemon's events and estimates."""

    def __init__(self, session: zenoh.Session) -> None:
        self.items: list[tuple[str, dict]] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber("adaptnav/**", self._on)
        list(session.get("adaptnav/*/state", timeout=2.0))

    def _on(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.items.append((str(sample.key_expr), json.loads(sample.payload.to_bytes())))

    def of(self, suffix: str) -> list[dict]:
        with self._lock:
            return [m for k, m in self.items if k.endswith(suffix)]


def _settle(session: zenoh.Session) -> None:
    list(session.get("adaptnav/*/state", timeout=2.0))
    time.sleep(0.3)


@pytest.fixture
def tls_daemon(pki: Path) -> Iterator[tuple[Daemon, str]]:
    """A daemon listening on every interface, TLS only, every session authenticated, commands only
    from ``operator``."""
    security = daemon_security(pki)
    port = free_port()
    with Daemon(Engine(), f"tls/0.0.0.0:{port}", options=DaemonOptions(security=security)) as daemon:
        yield daemon, f"tls/127.0.0.1:{port}"


def test_listening_off_loopback_needs_tls_or_authentication(pki: Path) -> None:
    for endpoint in ("tcp/0.0.0.0:7447", "tcp/192.0.2.7:7447", "tcp/[::]:7447"):
        with pytest.raises(ValueError, match="not a loopback TCP endpoint"):
            check_endpoints([endpoint])
    with pytest.raises(ValueError, match="tls listener needs"):
        check_endpoints(["tls/127.0.0.1:7447"])
    with pytest.raises(ValueError, match=r"needs \[security\.tls\] root_ca"):
        check_endpoints([], ["tls/192.0.2.7:7447"])
    check_endpoints(["tcp/127.0.0.1:7447", "tcp/[::1]:7447"])
    check_endpoints(["tcp/0.0.0.0:7447"], security=SecuritySettings(auth=AuthSettings(users_file=pki / "users.txt")))
    check_endpoints(["tls/0.0.0.0:7447"], security=SecuritySettings(
        tls=TlsSettings(certificate=pki / "daemon.pem", private_key=pki / "daemon.key")))


def test_tls_with_the_right_ca_and_password_is_served(pki: Path, tls_daemon: tuple[Daemon, str]) -> None:
    _daemon, endpoint = tls_daemon
    with open_client(endpoint, client_security(pki, "sensor")) as sensor, \
            open_client(endpoint, client_security(pki, "operator")) as tool:
        events = Events(tool)
        sensor.put("adaptnav/v1/sensor/gps", SAMPLE)
        _settle(tool)
        assert [e["t"] for e in events.of("/v1/estimate")] == [1.0]
        (state,) = tool.get("adaptnav/v1/state", timeout=2.0)
        assert json.loads(state.ok.payload.to_bytes())["known"] is True


@pytest.mark.parametrize("ca, user", [(None, "sensor"), ("other-ca.pem", "sensor"), ("ca.pem", "intruder"),
                                      ("ca.pem", None)])
def test_tls_without_the_ca_or_without_a_known_user_is_refused(pki: Path, tls_daemon: tuple[Daemon, str],
                                                              ca: str | None, user: str | None) -> None:
    _, endpoint = tls_daemon
    # without a CA adaptnav refuses to try (ValueError); with the wrong CA or user Zenoh refuses
    with pytest.raises(ValueError if ca is None else zenoh.ZError):
        open_client(endpoint, client_security(pki, user, ca))


def test_plain_tcp_is_not_served_by_a_tls_daemon(pki: Path, tls_daemon: tuple[Daemon, str]) -> None:
    _, endpoint = tls_daemon
    with pytest.raises(zenoh.ZError):
        open_client(endpoint.replace("tls/", "tcp/"), SecuritySettings(auth=client_security(pki, "sensor").auth))


def test_only_the_command_users_commands_are_taken(pki: Path, tls_daemon: tuple[Daemon, str]) -> None:
    daemon, endpoint = tls_daemon
    with open_client(endpoint, client_security(pki, "sensor")) as sensor, \
            open_client(endpoint, client_security(pki, "operator")) as tool:
        events = Events(tool)
        sensor.put("adaptnav/v1/sensor/gps", SAMPLE)
        _settle(tool)
        sensor.put("adaptnav/v1/command", b'{"type": "reset"}')  # not an operator: never reaches the daemon
        _settle(tool)
        assert daemon.engine.vehicles["v1"].seq > 0 and events.of("/v1/event")[-1]["code"] != "reset"
        tool.put("adaptnav/v1/command", b'{"type": "reset"}')
        _settle(tool)
        assert events.of("/v1/event")[-1]["code"] == "reset"


def test_nobody_forges_outputs_or_reads_the_admin_space(pki: Path, tls_daemon: tuple[Daemon, str]) -> None:
    _daemon, endpoint = tls_daemon
    with open_client(endpoint, client_security(pki, "sensor")) as forger, \
            open_client(endpoint, client_security(pki, "operator")) as tool:
        events = Events(tool)
        for kind in ("estimate", "params", "event"):
            forger.put(f"adaptnav/v1/{kind}", b'{"forged": true}')
        forger.put("adaptnav/_daemon/adaptnavd/health", b'{"forged": true}')
        forger.put("adaptnav/v1/sensor/gps", SAMPLE)  # a real sample still goes through
        _settle(tool)
        assert not [m for _, m in events.items if m.get("forged")]
        assert len(events.of("/v1/estimate")) == 1
        admin = [r for r in tool.get("@/**", timeout=1.0) if r.ok is not None]
        assert not [r for r in admin if not str(r.ok.key_expr).startswith(f"@/{tool.zid()}")]  # only its own


def test_loopback_daemon_refuses_forged_estimates_too() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with Daemon(Engine(), endpoint), open_session(client_config(endpoint)) as forger, \
            open_session(client_config(endpoint)) as tool:
        events = Events(tool)
        forger.put("adaptnav/v1/estimate", b'{"forged": true}')
        forger.put("adaptnav/v1/sensor/gps", SAMPLE)
        _settle(tool)
        assert [m.get("forged") for m in events.of("/v1/estimate")] == [None]


def test_command_keys_restrict_which_commands_are_heard() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    options = DaemonOptions(command_keys=("adaptnav/v2/command",))
    with Daemon(Engine(), endpoint, options=options) as daemon, open_session(client_config(endpoint)) as tool:
        events = Events(tool)
        for vehicle in ("v1", "v2"):
            tool.put(f"adaptnav/{vehicle}/sensor/gps", SAMPLE)
            tool.put(f"adaptnav/{vehicle}/command", b'{"type": "reset"}')
        _settle(tool)
        assert [e["code"] for e in events.of("/v1/event")].count("reset") == 0
        assert [e["code"] for e in events.of("/v2/event")].count("reset") == 1
        assert daemon.stats.errors == 0
