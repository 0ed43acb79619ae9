"""The deployment files: the systemd unit runs a valid ``adaptnav serve``; the example config loads."""

from __future__ import annotations

import configparser
import os
import runpy
import shlex
import signal
import socket
import subprocess
import sys
from pathlib import Path

from rerun.chunk import RrdReader

from adaptnav.config import EngineConfig
from adaptnav.io.zenoh.config import check_loopback_endpoint

REPO = Path(__file__).resolve().parents[1]
SERVICES = REPO / "services"


def _unit() -> configparser.ConfigParser:
    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.optionxform = str  # type: ignore[assignment,method-assign]  # systemd keys are case-sensitive
    unit.read(SERVICES / "adaptnavd.service")
    return unit


def test_example_config_is_a_valid_engine_config() -> None:
    config = EngineConfig.from_toml(SERVICES / "adaptnav.toml")
    assert config.axes_for("aircraft") == ("along", "cross")
    assert config.sensor_for("aircraft", "radio", "position").sigma2 == 1e6
    assert config.sensor_for("any", "doppler", "velocity").B2 == 0.01
    assert config.motion_for("aircraft").C2 == 100.0


def test_unit_runs_serve_on_loopback_with_the_example_config() -> None:
    service = _unit()["Service"]
    program, *argv = shlex.split(service["ExecStart"])
    assert program.endswith("/bin/adaptnav") and argv[0] == "serve"
    listen = argv[argv.index("--listen") + 1]
    check_loopback_endpoint(listen)
    config = argv.index("--config") + 1
    assert Path(argv[config]).name == "adaptnav.toml"
    # Run that command line for real, with the repository's config and a free port.
    argv[config] = str(SERVICES / "adaptnav.toml")
    argv[argv.index(listen)] = free = _free_endpoint()
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "adaptnav.apps.cli", *argv], env=env, stderr=subprocess.PIPE, text=True
    )
    try:
        assert proc.stderr is not None
        assert proc.stderr.readline().strip() == f"adaptnav serve: listening on {free}, prefix 'adaptnav'"
        proc.send_signal(getattr(signal, service["KillSignal"]))
        assert proc.wait(timeout=10) == 0
    finally:
        proc.kill()
        proc.wait()
    assert service["Restart"] == "on-failure"
    assert service["IPAddressDeny"] == "any" and service["IPAddressAllow"] == "localhost"
    assert _unit()["Install"]["WantedBy"] == "multi-user.target"


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def test_dashboard_script_writes_the_blueprint_of_a_scenario(tmp_path: Path) -> None:
    script = runpy.run_path(str(REPO / "dashboards" / "blueprint.py"))
    out = tmp_path / "adaptnav.rbl"
    assert script["main"](["--scenario", "multi_vehicle", "-o", str(out)]) == 0
    assert [b.application_id for b in RrdReader(out).blueprints()] == ["adaptnav"]
    assert script["main"](["--scenario", "no_such_scenario", "-o", str(out)]) == 2
