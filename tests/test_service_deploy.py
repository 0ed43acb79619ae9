"""The deployment files: the systemd unit runs a valid ``adaptnav serve``; the example configurations
load; the Zenoh configuration shipped for reference is the one the daemon builds."""

from __future__ import annotations

import configparser
import json
import os
import runpy
import shlex
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from adaptnav.apps.serve_config import ServiceConfig
from adaptnav.config import EngineConfig

REPO = Path(__file__).resolve().parents[1]
SERVICES = REPO / "services"
ENV = {**os.environ, "PYTHONPATH": str(REPO)}


def _unit() -> configparser.ConfigParser:
    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.optionxform = str  # type: ignore[assignment,method-assign]  # systemd keys are case-sensitive
    unit.read(SERVICES / "adaptnavd.service")
    return unit


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def test_example_config_holds_the_daemon_and_the_estimator() -> None:
    config = ServiceConfig.from_toml(SERVICES / "adaptnav.toml")
    assert config.zenoh.listen == ("tcp/127.0.0.1:7447",) and config.state.enabled
    assert config.state.snapshot_interval_s == 5.0 and config.daemon.queue_size == 10_000
    engine = config.engine
    assert engine.axes_for("aircraft") == ("along", "cross")
    assert engine.sensor_for("aircraft", "radio", "position").sigma2 == 1e6
    assert engine.sensor_for("any", "doppler", "velocity").B2 == 0.01
    assert engine.motion_for("aircraft").C2 == 100.0 and engine.limits.max_vehicles == 1000


def test_a_bare_estimator_config_is_a_service_config_too(tmp_path: Path) -> None:
    path = tmp_path / "engine.toml"
    path.write_text("gate_sigma = 6.0\n[sensors.gnss]\nkind = 'position'\nsigma2 = 4.0\n")
    assert ServiceConfig.from_toml(path).engine == EngineConfig.from_toml(path)


def test_fleet_and_secure_examples_validate(tmp_path: Path) -> None:
    east, west = (ServiceConfig.from_toml(SERVICES / f"fleet-{side}.toml") for side in ("east", "west"))
    assert east.zenoh.vehicles == ("east-$*",) and west.zenoh.connect == ("tcp/127.0.0.1:7447",)
    assert east.security.trusted_daemons == ("west",)
    # the secure example names files that exist only on a deployed host: refused here, for that reason
    with pytest.raises(ValueError, match=r"security\.tls\.certificate"):
        ServiceConfig.from_toml(SERVICES / "adaptnav-secure.toml")


@pytest.mark.parametrize("text, message", [
    ("[zenoh]\nlisten = ['tcp/0.0.0.0:7447']\n", "not a loopback TCP endpoint"),
    ("[zenoh]\nlisten = ['udp/127.0.0.1:7447']\n", "zenoh.listen"),
    ("[zenoh]\nvehicles = ['east/**']\n", "bad vehicle chunk"),
    ("[state]\nsnapshot_interval_s = -1\n", "state.snapshot_interval_s"),
    ("[daemon]\nqueue_size = 'big'\n", "daemon.queue_size"),
    ("[engine]\ntuning = 'nonsense'\n", "engine.tuning"),
    ("[zenoh]\nprefix = 'a/*'\n", "bad prefix"),
    ("[nonsense]\nx = 1\n[zenoh]\n", "nonsense"),
    ("[security]\ncommand_users = ['op']\n", "users_file"),
    ("not toml [", "cannot read configuration"),
])
def test_a_bad_config_is_refused_in_one_line_without_links(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        ServiceConfig.from_toml(path)
    reason = str(info.value)
    assert message in reason and "\n" not in reason and "http" not in reason, reason


def test_the_shipped_zenoh_config_is_the_one_the_daemon_builds() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "adaptnav.apps.cli", "serve", "--config", str(SERVICES / "adaptnav.toml"),
         "--no-state", "--print-zenoh-config"], env=ENV, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    shipped = "\n".join(line for line in (SERVICES / "zenoh-router.json5").read_text().splitlines()
                        if not line.startswith("//"))
    assert json.loads(result.stdout) == json.loads(shipped)
    settings = json.loads(result.stdout)
    assert settings["adminspace"]["enabled"] is False and settings["access_control"]["enabled"] is True
    assert settings["scouting"]["multicast"]["enabled"] is False and settings["transport"]["link"]["tx"][
        "lease"] == 1000


def test_unit_runs_serve_with_the_example_config_and_snapshots_on_sigterm(tmp_path: Path) -> None:
    service = _unit()["Service"]
    program, *argv = shlex.split(service["ExecStart"])
    assert program.endswith("/bin/adaptnav") and argv[0] == "serve"
    config = argv.index("--config") + 1
    assert Path(argv[config]).name == "adaptnav.toml"
    # Run that command line for real, with the repository's config, a free port and a state directory
    # as systemd would give it ($STATE_DIRECTORY).
    argv[config] = str(SERVICES / "adaptnav.toml")
    free = _free_endpoint()
    env = {**ENV, "STATE_DIRECTORY": str(tmp_path / "state")}
    proc = subprocess.Popen([sys.executable, "-m", "adaptnav.apps.cli", *argv, "--listen", free], env=env,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        lines = [proc.stderr.readline() for _ in range(2)]
        assert f"adaptnav serve: listening on {free}, prefix 'adaptnav'\n" in lines, lines
        proc.send_signal(getattr(signal, service["KillSignal"]))
        assert proc.wait(timeout=20) == 0
    finally:
        proc.kill()
        proc.wait()
    assert (tmp_path / "state" / "adaptnavd.snapshot.json").is_file()
    assert service["Restart"] == "on-failure" and service["StateDirectory"] == "adaptnav"
    assert service["IPAddressDeny"] == "any" and service["IPAddressAllow"] == "localhost"
    assert _unit()["Install"]["WantedBy"] == "multi-user.target"


def test_dashboard_script_writes_the_blueprint_of_a_scenario(tmp_path: Path) -> None:
    script = runpy.run_path(str(REPO / "dashboards" / "blueprint.py"))
    out = tmp_path / "adaptnav.rbl"
    assert script["main"](["--scenario", "multi_vehicle", "-o", str(out)]) == 0
    assert [b.application_id for b in RrdReader(out).blueprints()] == ["adaptnav"]
    assert script["main"](["--scenario", "no_such_scenario", "-o", str(out)]) == 2


def test_command_line_options_override_the_file(tmp_path: Path) -> None:
    from argparse import Namespace

    from adaptnav.apps.serve import service_config

    path = tmp_path / "s.toml"
    path.write_text('[zenoh]\nlisten = ["tcp/127.0.0.1:7000"]\nprefix = "fleet"\n[daemon]\nqueue_size = 5\n'
                    '[engine]\ngate_sigma = 6.0\n')
    config = service_config(Namespace(config=str(path), queue_size=7, no_state=True, listen=None))
    assert config.daemon.queue_size == 7 and not config.state.enabled  # the options win
    assert config.zenoh.listen == ("tcp/127.0.0.1:7000",) and config.zenoh.prefix == "fleet"  # the file stays
    assert config.engine.gate_sigma == 6.0 and "gate_sigma" in config.engine.model_fields_set
    with pytest.raises(ValueError, match=r"daemon\.queue_size"):
        service_config(Namespace(config=str(path), queue_size=0))
