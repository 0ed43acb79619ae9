"""The tools around the daemon: ``record`` (crash-safe), ``replay --zenoh``, ``simulate --zenoh``,
``state``, ``--version``, the defaults in ``--help`` and the exit codes."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from mcap.reader import make_reader

from adaptnav import __version__
from adaptnav.apps.cli import main
from adaptnav.apps.simulate import write_simulation
from adaptnav.engine import Engine
from adaptnav.io.mcap.recording import RecordingWriter, read_recording
from adaptnav.io.zenoh.config import client_config, open_session
from adaptnav.io.zenoh.daemon import Daemon
from adaptnav.sim import load_scenario, simulate

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO)}


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "adaptnav.apps.cli", *args]


@pytest.fixture
def daemon() -> Iterator[tuple[Daemon, str]]:
    endpoint = _endpoint()
    with Daemon(Engine(), endpoint) as d:
        yield d, endpoint


def _sample(i: int) -> bytes:
    return json.dumps({"t": 10.0 + 0.01 * i, "kind": "position", "value": [float(i)], "seq": i}).encode()


def _start_recorder(output: Path, endpoint: str, *extra: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen(_cli("record", str(output), "--connect", endpoint, *extra), env=ENV,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    line = proc.stderr.readline()
    assert line.startswith("adaptnav record: recording"), line
    return proc


def _standard_reader_count(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages())


@pytest.mark.parametrize("rate, n", [(40, 80), (3000, 3000)])
def test_a_recorder_killed_with_sigkill_leaves_a_file_every_reader_reads(
        daemon: tuple[Daemon, str], tmp_path: Path, rate: int, n: int) -> None:
    _, endpoint = daemon
    output = tmp_path / "live.mcap"
    proc = _start_recorder(output, endpoint, "--flush-interval", "0.2")
    try:
        with open_session(client_config(endpoint)) as session:
            list(session.get("adaptnav/*/state", timeout=2.0))
            time.sleep(0.5)  # the recorder's subscription has reached the router
            for i in range(n):
                session.put("adaptnav/v1/sensor/gps", _sample(i))
                time.sleep(1.0 / rate)
            list(session.get("adaptnav/*/state", timeout=5.0))  # the daemon has answered all of them
        time.sleep(1.0)  # a checkpoint after the last message
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    samples = [m for m in read_recording(output) if m.topic.endswith("/sensor/gps")]
    assert [json.loads(m.data)["seq"] for m in samples] == list(range(n))
    assert all(m.publish_time_ns == round((10.0 + 0.01 * i) * 1e9) for i, m in enumerate(samples))
    assert _standard_reader_count(output) == len(list(read_recording(output))) >= 2 * n  # samples and estimates
    replayed = subprocess.run(_cli("replay", str(output), "-o", str(tmp_path / "out.mcap")), env=ENV,
                              capture_output=True, text=True, timeout=60)
    assert replayed.returncode == 0, replayed.stderr
    estimates = [m for m in read_recording(tmp_path / "out.mcap") if m.topic.endswith("/estimate")]
    assert len(estimates) == n


def test_a_recorder_killed_mid_stream_keeps_what_it_flushed(daemon: tuple[Daemon, str], tmp_path: Path) -> None:
    _, endpoint = daemon
    output = tmp_path / "live.mcap"
    proc = _start_recorder(output, endpoint, "--flush-interval", "0.2")
    stop = threading.Event()

    def publish() -> None:
        with open_session(client_config(endpoint)) as session:
            time.sleep(0.5)  # the recorder's subscription has reached the router
            i = 0
            while not stop.is_set():
                session.put("adaptnav/v1/sensor/gps", _sample(i))
                i += 1
                time.sleep(0.001)

    thread = threading.Thread(target=publish)
    thread.start()
    try:
        time.sleep(2.5)
        proc.send_signal(signal.SIGKILL)  # while messages keep coming
        proc.wait()
    finally:
        stop.set()
        thread.join()
    seqs = [json.loads(m.data)["seq"] for m in read_recording(output) if m.topic.endswith("/sensor/gps")]
    # a contiguous run of the stream up to the last flush, nothing torn or missing inside
    assert len(seqs) > 100 and seqs == list(range(seqs[0], seqs[0] + len(seqs)))


def test_a_recorder_stopped_by_sigterm_finishes_the_file(daemon: tuple[Daemon, str], tmp_path: Path) -> None:
    _, endpoint = daemon
    output = tmp_path / "live.mcap"
    proc = _start_recorder(output, endpoint)
    with open_session(client_config(endpoint)) as session:
        time.sleep(0.5)
        for i in range(20):
            session.put("adaptnav/v1/sensor/gps", _sample(i))
        list(session.get("adaptnav/*/state", timeout=2.0))
        time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=20) == 0
    assert "20 sensor" in (proc.stderr.read() if proc.stderr else "")
    with open(output, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.chunk_indexes  # the full summary of a finished file
    counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert counts["adaptnav/v1/sensor/gps"] == counts["adaptnav/v1/estimate"] == 20


def test_replay_zenoh_puts_a_recording_on_the_wire(daemon: tuple[Daemon, str], tmp_path: Path) -> None:
    d, endpoint = daemon
    sim = simulate(load_scenario("aircraft_pos_vel"), seed=4)
    recording = tmp_path / "in.mcap"
    with RecordingWriter(recording) as writer:
        write_simulation(sim, writer)
    n = sum(1 for m in read_recording(recording) if "/sensor/" in m.topic and m.log_time_ns < 100e9)
    trimmed = tmp_path / "trimmed.mcap"
    with RecordingWriter(trimmed) as writer:
        for m in read_recording(recording):
            if m.log_time_ns < 100e9:
                writer.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
    result = subprocess.run(_cli("replay", str(trimmed), "--zenoh", "--connect", endpoint, "--speed", "50"),
                            env=ENV, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    deadline = time.monotonic() + 10
    while d.engine.counters.accepted < n and time.monotonic() < deadline:
        time.sleep(0.05)
    assert d.engine.counters.accepted == n and d.engine.counters.rejected == 0
    assert "put" in result.stderr


def test_simulate_zenoh_publishes_one_sensor_with_its_token(daemon: tuple[Daemon, str]) -> None:
    d, endpoint = daemon
    result = subprocess.run(_cli("simulate", "aircraft_pos_vel", "--zenoh", "--connect", endpoint, "--speed", "0",
                                 "--duration", "30", "--sensor", "aircraft/radio"), env=ENV, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "published 30 samples, 0 truth and 0 command messages" in result.stdout
    deadline = time.monotonic() + 10
    while d.engine.counters.accepted < 30 and time.monotonic() < deadline:
        time.sleep(0.05)
    state = d.engine.state("aircraft")
    assert set(state["sensors"]) == {"radio"} and state["sensors"]["radio"]["samples"] == 30


def test_state_asks_the_daemon(daemon: tuple[Daemon, str]) -> None:
    _, endpoint = daemon
    with open_session(client_config(endpoint)) as session:
        session.put("adaptnav/v1/sensor/gps", _sample(0))
        list(session.get("adaptnav/*/state", timeout=2.0))
        time.sleep(0.2)
    known = subprocess.run(_cli("state", "v1", "--connect", endpoint, "--json"), env=ENV, capture_output=True,
                           text=True, timeout=60)
    assert known.returncode == 0, known.stderr
    state = json.loads(known.stdout)
    assert state["known"] and state["estimate"]["t"] == 10.0 and state["daemon"] == "adaptnavd"
    pretty = subprocess.run(_cli("state", "v1", "--connect", endpoint, "--pretty"), env=ENV, capture_output=True,
                            text=True, timeout=60)
    assert json.loads(pretty.stdout) == state and pretty.stdout.count("\n") > 5  # --pretty: indented JSON
    view = subprocess.run(_cli("state", "v1", "--connect", endpoint), env=ENV, capture_output=True, text=True,
                          timeout=60)
    assert view.returncode == 0 and view.stdout.startswith("v1 (daemon adaptnavd): mode "), view.stdout
    assert "last estimate at t = 10 s" in view.stdout and "gps" in view.stdout and "{" not in view.stdout
    unknown = subprocess.run(_cli("state", "nobody", "--connect", endpoint), env=ENV, capture_output=True,
                             text=True, timeout=60)
    assert unknown.returncode == 1 and "no daemon knows vehicle 'nobody'" in unknown.stderr
    health = subprocess.run(_cli("state", "--health", "--connect", endpoint, "--json"), env=ENV,
                            capture_output=True, text=True, timeout=60)
    assert health.returncode == 0 and json.loads(health.stdout)["accepted"] == 1
    line = subprocess.run(_cli("state", "--health", "--connect", endpoint), env=ENV, capture_output=True,
                          text=True, timeout=60)
    assert line.returncode == 0 and line.stdout.startswith("adaptnavd: health: ") and len(line.stdout.splitlines()) == 1


def test_state_without_a_daemon_fails_with_one_line() -> None:
    result = subprocess.run(_cli("state", "v1", "--connect", _endpoint(), "--timeout", "0.5"), env=ENV,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 1 and len(result.stderr.strip().splitlines()) == 1


def test_version_and_defaults_in_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0 and capsys.readouterr().out.strip() == f"adaptnav {__version__}"
    for command, default in (("serve", "(default: tcp/127.0.0.1:7447)"), ("record", "(default: 1.0)"),
                             ("state", "(default: 2.0)"), ("demo", "(default: aircraft_pos_vel)"),
                             ("simulate", "(default: 1.0)"), ("replay", "(default: 1.0)")):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert default in " ".join(capsys.readouterr().out.split()), command
    with pytest.raises(SystemExit):
        main(["sensor", "nmea", "--help"])
    assert "(default: 9600)" in " ".join(capsys.readouterr().out.split())


def test_usage_errors_exit_2() -> None:
    assert main(["replay", "in.mcap"]) == 2  # neither --output nor --zenoh
    assert main(["state", "bad name!"]) == 2
    assert main(["record", "x.mcap", "--connect", "udp/1.2.3.4:5"]) == 2
    assert main(["simulate", "aircraft_pos_vel", "--zenoh", "--sensor", "nobody/radio"]) == 2
