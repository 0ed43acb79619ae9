"""The service benchmark's instruments: the daemon and fleet processes, and a listener.

:class:`DaemonProcess` runs ``adaptnav serve`` as a process of its own and samples its resident
memory (``VmRSS``) and CPU time (``utime + stime``) from ``/proc``. :func:`start_fleet` starts fleet
publishers (:mod:`.fleet`). :class:`EstimateListener` is a Zenoh client that stamps every estimate
on arrival (``time.time_ns``, the clock the publishers stamp their puts with: one machine) and keeps
the events; :func:`latencies` matches each estimate to the put of its sample.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import msgspec
import numpy as np

from adaptnav.apps.bench.service.schedule import SENSORS, sample_time

_CLK_TCK = os.sysconf("SC_CLK_TCK")


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _command(*args: str) -> list[str]:
    return [sys.executable, "-m", *args]


def _env() -> dict[str, str]:
    root = str(Path(__file__).resolve().parents[4])
    return {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}


class DaemonProcess:
    """``adaptnav serve`` in a process of its own, ready when it says it is listening."""

    def __init__(self, listen: str, *extra: str) -> None:
        self.listen = listen
        self.command = _command("adaptnav.apps.cli", "serve", "--listen", listen, "--log-level", "warning", *extra)
        self.rss_kb: list[int] = []
        self._process: subprocess.Popen[str] | None = None
        self._sampler: threading.Thread | None = None
        self._stop = threading.Event()

    def start(self, timeout: float = 30.0) -> DaemonProcess:
        self._process = subprocess.Popen(self.command, env=_env(), stderr=subprocess.PIPE, text=True)
        assert self._process.stderr is not None
        deadline = time.monotonic() + timeout
        for line in self._process.stderr:
            if line.startswith("adaptnav serve: listening on"):
                break
            if time.monotonic() > deadline:
                raise RuntimeError("the daemon did not start")
        else:
            raise RuntimeError(f"the daemon exited ({self._process.wait()})")
        threading.Thread(target=self._drain, daemon=True).start()
        self._stop.clear()
        self._sampler = threading.Thread(target=self._sample, daemon=True)
        self._sampler.start()
        return self

    def _drain(self) -> None:
        assert self._process is not None and self._process.stderr is not None
        for _ in self._process.stderr:
            pass

    def _sample(self) -> None:
        while not self._stop.wait(0.5):
            rss = self.rss()
            if rss is not None:
                self.rss_kb.append(rss)

    @property
    def pid(self) -> int:
        assert self._process is not None
        return self._process.pid

    def rss(self) -> int | None:
        try:
            for line in Path(f"/proc/{self.pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
        except OSError:
            return None
        return None

    def cpu_s(self) -> float:
        """CPU time used so far (user + system), seconds."""
        try:
            fields = Path(f"/proc/{self.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            return float("nan")
        return (int(fields[11]) + int(fields[12])) / _CLK_TCK

    def kill(self) -> None:
        assert self._process is not None
        self._process.send_signal(signal.SIGKILL)
        self._process.wait()
        self._stop.set()

    def stop(self) -> int:
        self._stop.set()
        if self._process is None or self._process.poll() is not None:
            return self._process.returncode if self._process else 0
        self._process.terminate()
        try:
            return self._process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self._process.kill()
            return self._process.wait()


@dataclass
class Fleet:
    processes: list[subprocess.Popen[bytes]]
    outputs: list[Path]
    vehicles: list[list[str]]
    t0: float
    rate: float

    def wait(self, timeout: float) -> None:
        for p in self.processes:
            p.wait(timeout=timeout)

    def puts(self) -> dict[tuple[str, float], int]:
        """(vehicle, sample time) -> put time (ns) of every sample put."""
        out: dict[tuple[str, float], int] = {}
        for path in self.outputs:
            with np.load(path) as data:
                names = [str(v) for v in data["vehicles"]]
                for vi, j, k, ns in zip(data["vehicle"].tolist(), data["sensor"].tolist(), data["seq"].tolist(),
                                        data["put_ns"].tolist(), strict=True):
                    out[names[vi], sample_time(self.t0, k, self.rate, j)] = ns
        return out


def start_fleet(connect: str | list[str], vehicles: list[str], rate: float, duration: float, processes: int,
                workdir: Path, start_delay: float = 2.0) -> Fleet:
    """Fleet publishers, the vehicles shared among ``processes`` of them; the first tick in ``start_delay`` s.
    ``connect``: one endpoint for all, or one per process."""
    t0 = float(round(time.time()))
    start_at = time.time() + start_delay
    groups = [vehicles[i::processes] for i in range(processes)]
    endpoints = [connect] * processes if isinstance(connect, str) else connect
    procs, outs = [], []
    for i, group in enumerate(groups):
        out = workdir / f"puts{i}.npz"
        procs.append(subprocess.Popen(
            _command("adaptnav.apps.bench.service.fleet", "--connect", endpoints[i], "--vehicles", ",".join(group),
                     "--rate", str(rate), "--duration", str(duration), "--t0", repr(t0), "--start-at",
                     repr(start_at), "--out", str(out)), env=_env()))
        outs.append(out)
    return Fleet(procs, outs, groups, t0, rate)


class _Stamp(msgspec.Struct):
    t: float


_decode_t = msgspec.json.Decoder(_Stamp).decode


@dataclass
class EstimateListener:
    """A Zenoh client stamping estimates on arrival and keeping events (thread-safe appends)."""

    connect: str
    prefix: str = "adaptnav"
    arrivals: list[tuple[str, float, int]] = field(default_factory=list)
    events: list[tuple[int, dict]] = field(default_factory=list)

    def __post_init__(self) -> None:
        from adaptnav.io.zenoh.config import client_config, open_session

        self.session = open_session(client_config(self.connect))
        self._subs = [self.session.declare_subscriber(f"{self.prefix}/*/estimate", self._on_estimate),
                      self.session.declare_subscriber(f"{self.prefix}/*/event", self._on_event)]

    def _on_estimate(self, sample: object) -> None:
        now = time.time_ns()
        key = str(sample.key_expr)  # type: ignore[attr-defined]
        self.arrivals.append((key.split("/")[-2], _decode_t(sample.payload.to_bytes()).t, now))  # type: ignore

    def _on_event(self, sample: object) -> None:
        self.events.append((time.time_ns(), json.loads(sample.payload.to_bytes())))  # type: ignore[attr-defined]

    def health(self, timeout: float = 2.0) -> list[dict]:
        replies = self.session.get(f"{self.prefix}/_daemon/*/health", timeout=timeout)
        return [json.loads(r.ok.payload.to_bytes()) for r in replies if r.ok is not None]

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self.session.close()


def latencies(puts: dict[tuple[str, float], int], arrivals: list[tuple[str, float, int]],
              since_ns: int = 0) -> np.ndarray:
    """Seconds from each put to the arrival of its estimate (puts at or after ``since_ns``)."""
    out = [(ns - puts[v, t]) / 1e9 for v, t, ns in arrivals if (v, t) in puts and puts[v, t] >= since_ns]
    return np.array(out, dtype=np.float64)


def workdir() -> tempfile.TemporaryDirectory[str]:
    return tempfile.TemporaryDirectory(prefix="adaptnav-bench-")


N_SENSORS = len(SENSORS)
