"""What a new user meets on the command line (issue 15 A): plain help, the subcommand's own usage
errors, quiet broken pipes, one-line failures without Rust source paths, a readable ``state``, and
``simulate``'s ``--duration``, ``--list`` and progress, ``replay``'s truth count, ``design``'s units."""

from __future__ import annotations

import io
import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from adaptnav.apps.cli import main
from adaptnav.apps.simulate_zenoh import Progress
from adaptnav.engine import Engine
from adaptnav.io.mcap.recording import read_recording
from adaptnav.io.zenoh.config import zenoh_reason
from adaptnav.io.zenoh.daemon import Daemon

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO)}


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "adaptnav.apps.cli", *args], env=ENV, capture_output=True,
                          text=True, timeout=timeout)


def _clean(stderr: str) -> None:
    assert "Traceback" not in stderr and ".rs:" not in stderr, stderr


@pytest.fixture
def daemon() -> Iterator[str]:
    endpoint = _endpoint()
    with Daemon(Engine(), endpoint):
        yield endpoint


def test_top_level_help_is_plain_text() -> None:
    result = _run("--help")
    assert result.returncode == 0
    assert "``" not in result.stdout and "Exit codes" in result.stdout and "130" in result.stdout


@pytest.mark.parametrize("argv", [["evaluate", "a.mcap", "b.mcap", "--bogus"], ["simulate", "--bogus"],
                                  ["state", "v1", "--bogus"]])
def test_an_unknown_option_shows_the_subcommands_usage(argv: list[str]) -> None:
    result = _run(*argv)
    assert result.returncode == 2
    assert f"usage: adaptnav {argv[0]}" in result.stderr and "unrecognized arguments: --bogus" in result.stderr
    _clean(result.stderr)


def _with_reader_gone(*args: str) -> subprocess.CompletedProcess[str]:
    """Run with stdout a pipe whose reader has gone before anything was read (``| head`` done)."""
    read, write = os.pipe()
    os.close(read)
    try:
        proc = subprocess.run([sys.executable, "-m", "adaptnav.apps.cli", *args], env=ENV, stdout=write,
                              stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write)
    return proc


def test_a_reader_that_goes_away_ends_the_command_quietly(daemon: str) -> None:
    for args in (("simulate", "--list"), ("state", "--health", "--pretty", "--connect", daemon)):
        result = _with_reader_gone(*args)
        assert result.returncode == 0, result.stderr
        assert result.stderr == "", result.stderr  # no BrokenPipeError, not even "Exception ignored"


def test_state_without_a_daemon_says_how_to_start_one_in_one_line() -> None:
    result = _run("state", "--health", "--connect", _endpoint(), "--timeout", "0.5")
    assert result.returncode == 1
    assert len(result.stderr.strip().splitlines()) == 1 and "adaptnav serve" in result.stderr
    _clean(result.stderr)


def test_a_second_serve_on_a_taken_port_says_so_in_one_line(daemon: str, tmp_path: Path) -> None:
    result = _run("serve", "--listen", daemon, "--no-state", timeout=60)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "already in use" in lines[0] and "adaptnav serve" in lines[0], lines
    _clean(result.stderr)


def test_zenoh_errors_lose_their_rust_source_locations() -> None:
    taken = ("Can not create a new TCP listener bound to tcp/127.0.0.1:1: [127.0.0.1:1: Address already in use "
             "(os error 98) at /root/.cargo/git/checkouts/zenoh/io/zenoh-link-commons/src/tcp.rs:61.] at "
             "/root/.cargo/x/unicast.rs:338.")
    assert zenoh_reason(RuntimeError(taken)) == "the address is already in use"
    assert zenoh_reason(RuntimeError("Unable to connect to any of [x]! at /a/orchestrator.rs:447.")) == \
        "nothing answers there"
    assert zenoh_reason(RuntimeError("Something odd at /a/b.rs:1.\nmore")) == "Something odd"


def test_state_and_estimate_modes_are_told_apart_in_the_view() -> None:
    from adaptnav.apps.state import format_state

    state = {"known": True, "vehicle": "aircraft", "daemon": "d", "mode": "memory", "axes": ["along", "cross"],
             "estimate": {"t": 59.8, "seq": 360, "position": [1.0, 2.0], "velocity": [3.0, 4.0],
                          "var_position": [16.0, 16.0], "var_velocity": [0.25, 0.25], "sensors": ["radio"],
                          "mode": "normal"},
             "sensors": {"radio": {"params": [{"kind": "position", "sigma2": 1e6}], "in_use": False, "alive": False,
                                   "commanded_on": True, "isolated": False, "samples": 60, "last_t": 59.0}},
             "states": ["s", "u"]}
    view = format_state(state)
    assert view.startswith("aircraft (daemon d): mode memory (since the last estimate, which was normal")
    assert "along    position 1 m (1 sigma 4 m), velocity 3 m/s (1 sigma 0.5 m/s)" in view
    assert "gone (its liveliness token went)" in view
    assert "mode normal" not in format_state({**state, "mode": "normal"}).splitlines()[0][30:]


def test_simulate_output_honours_duration(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "short.mcap"
    assert main(["simulate", "aircraft_pos_vel", "--duration", "60", "--output", str(out)]) == 0
    assert "360 sensor samples over 60 s" in capsys.readouterr().out
    times = [m.log_time_ns / 1e9 for m in read_recording(out)]
    assert max(times) < 60.0 and len([t for t in times if t < 1.0]) > 0
    assert main(["simulate", "aircraft_pos_vel", "--duration", "-1", "--output", str(out)]) == 2


def test_simulate_list_shows_durations_and_rates(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--list"]) == 0
    line = next(li for li in capsys.readouterr().out.splitlines() if li.startswith("aircraft_pos_vel "))
    assert "600 s" in line and "radio 1 Hz" in line and "doppler 5 Hz" in line


class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_simulate_zenoh_progress_lines_and_in_place_updates() -> None:
    clock = _Clock()
    stream = io.StringIO()
    progress = Progress(stream, ["aircraft"], 600.0, clock=clock, tty=False)
    for i in range(100):
        clock.now = 0.1 * i
        progress.update(10 * i, 0.2 * i)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 1 and "samples sent" in lines[0] and "samples/s" in lines[0]  # every 5 s: at t = 5 s
    assert "vehicles aircraft" in lines[0] and "of 600 s" in lines[0]
    tty = io.StringIO()
    progress = Progress(tty, ["a", "b"], 60.0, clock=clock, tty=True)
    for i in range(30):
        clock.now += 0.1
        progress.update(i, float(i))
    progress.close()
    assert tty.getvalue().count("\r\x1b[K") >= 5 and "\n" not in tty.getvalue()  # redrawn in place


def test_simulate_zenoh_says_how_far_it_is(daemon: str) -> None:
    """Not a terminal: a line every 5 s (this run takes about 6.5 s of real time)."""
    result = _run("simulate", "aircraft_pos_vel", "--zenoh", "--connect", daemon, "--speed", "1",
                  "--duration", "6.5")
    assert result.returncode == 0, result.stderr
    assert "published 40 samples" in result.stdout
    progress = [li for li in result.stderr.splitlines() if "samples sent" in li]
    assert len(progress) == 1 and "samples/s" in progress[0] and "vehicles aircraft" in progress[0]
    _clean(result.stderr)


def test_replay_names_the_truth_messages(tmp_path: Path) -> None:
    src = tmp_path / "in.mcap"
    assert _run("simulate", "aircraft_pos_vel", "--duration", "30", "--output", str(src)).returncode == 0
    result = _run("replay", str(src), "--output", str(tmp_path / "out.mcap"))
    assert result.returncode == 0, result.stderr
    assert "150 truth messages (not estimator input)" in result.stderr and "ignored" not in result.stderr


def test_design_units_and_the_book_values_it_promises(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", "--sensor", "position:sigma2=1e6", "--sensor", "velocity:sigma2=1"]) == 0
    out = capsys.readouterr().out
    assert "velocity variance D_v = 0.446214 m²/s²" in out and "m/s^2" not in out
    assert "in brackets" not in out  # no closed form for two sensors: no promise of one
    assert main(["design", "--sensor", "position:sigma2=1e6"]) == 0
    out = capsys.readouterr().out
    assert "in brackets the book's" in out and "[+17.4%]" in out
