"""``adaptnav bench service``: the daemon under load, faults and restarts, on loopback.

Method (printed with the figures): every process is a real one on this machine, talking Zenoh over
tcp/127.0.0.1: ``adaptnav serve`` (one daemon, or two partitioning the fleet with their routers
linked), fleet publisher processes (:mod:`.fleet`: per vehicle a position meter, a velocity meter
and a second position meter, each at 100 Hz, congestion control BLOCK, a liveliness token per
sensor) and a listener client in this process. Latency is from the publisher's ``put`` to the
estimate's arrival at the listener (both stamped with the same wall clock), every estimate matched
to its sample by vehicle and sample time; the first second of each run is left out (connections
warming up). A sample is lost when no estimate of it arrived. Memory is the daemon's resident set
(VmRSS, sampled every 0.5 s); CPU is the daemon's user + system time over the run. The offline
baseline is the one ingest (parse, engine, encode) fed the same payloads in this process: the
rate one core reaches without Zenoh, the ceiling of one daemon's worker. The machine has 2 cores,
shared with the publishers, the listener and other jobs: rates are quoted with that ceiling.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adaptnav.apps.bench.service.measure import (
    N_SENSORS,
    DaemonProcess,
    EstimateListener,
    free_endpoint,
    latencies,
    start_fleet,
    workdir,
)
from adaptnav.apps.bench.service.schedule import SENSORS
from adaptnav.config import ADAPTIVE_ROLES, EngineConfig, with_adaptive_roles

P99_TARGET_MS = 10.0
RATE_HZ = 100.0


@dataclass
class LoadResult:
    """One run at a constant aggregate rate."""

    vehicles: int
    daemons: int
    duration: float
    sent: int
    estimated: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    rss_mb: tuple[float, float, float]
    """Daemon resident memory at the start, its largest, at the end (MB, summed over daemons)."""
    rss_track: tuple[float, ...]
    """Daemon resident memory at 0, 25, 50, 75 and 100 % of the run (MB, summed over daemons)."""
    cpu: float
    """Daemon CPU time / wall time (1.0 = one core busy), summed over daemons."""
    queue_max: int
    snapshot_pause_ms: float = 0.0
    """How long the worker spent on its last snapshot (taking and encoding it), when snapshots are on."""
    shed: int = 0
    """Samples the daemon(s) shed, counted, because the queue was full (part of ``lost``)."""
    lost_in_transport: int = 0
    """Samples the daemon(s) counted lost by seq gaps (part of ``lost``)."""

    @property
    def rate(self) -> float:
        return self.vehicles * N_SENSORS * RATE_HZ

    @property
    def lost(self) -> int:
        return self.sent - self.estimated

    @property
    def holds(self) -> bool:
        return self.lost == 0 and self.p99_ms < P99_TARGET_MS


def _wait_quiet(listener: EstimateListener, expected: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    last, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        n = len(listener.arrivals)
        if n >= expected:
            return
        if n != last:
            last, since = n, time.monotonic()
        elif time.monotonic() - since > 2.0:
            return
        time.sleep(0.1)


def _daemons(count: int, state: Path | None = None, config: Path | None = None
             ) -> tuple[list[DaemonProcess], list[str], list[str]]:
    """Started daemons, the endpoint of each, and each one's vehicle-name prefix. Two daemons split the
    fleet by name (``e-*``, ``w-*``), the second linked to the first, each trusting the other. ``config``:
    a configuration file for a single daemon."""
    extra = ["--health-interval", "5"] + (["--state-dir", str(state)] if state else ["--no-state"])
    if count == 1:
        endpoint = free_endpoint()
        files = ["--config", str(config)] if config is not None else []
        return [DaemonProcess(endpoint, *extra, *files).start()], [endpoint], ["v"]
    east, west = free_endpoint(), free_endpoint()
    trust = {peer: _TRUST_DIR / f"trust-{peer}-{os.getpid()}.toml" for peer in ("east", "west")}
    for peer, path in trust.items():
        path.write_text(f'[security]\ntrusted_daemons = ["{peer}"]\n')
    first = DaemonProcess(east, *extra, "--name", "east", "--vehicles", "e-$*", "--config", str(trust["west"]))
    second = DaemonProcess(west, *extra, "--name", "west", "--vehicles", "w-$*", "--connect", east,
                           "--config", str(trust["east"]))
    return [first.start(), second.start()], [east, west], ["e", "w"]


_TRUST = workdir()
"""Where the two daemons' trust files go (removed when the benchmark ends)."""
_TRUST_DIR = Path(_TRUST.name)


def run_load(vehicles: int, duration: float, daemons: int = 1, publishers: int = 1,
             snapshots: bool = False, config: Path | None = None) -> LoadResult:
    """``vehicles`` x 3 sensors x 100 Hz for ``duration`` s through ``daemons`` daemons (with snapshots
    every 5 s into a temporary state directory when ``snapshots``; ``config``: one daemon's
    configuration file)."""
    state = workdir() if snapshots else None
    procs, endpoints, prefixes = _daemons(daemons, Path(state.name) if state else None, config)
    listener = EstimateListener(endpoints[0])
    try:
        with workdir() as tmp:
            names = [f"{prefixes[i % daemons]}-{i:03d}" for i in range(vehicles)]
            groups = max(publishers, daemons)
            connect = [endpoints[(i % groups) % daemons] for i in range(groups)]
            by_daemon = sorted(names, key=lambda n: prefixes.index(n.split("-")[0]))
            fleet = start_fleet(connect, by_daemon if daemons > 1 else names, RATE_HZ, duration, groups, Path(tmp))
            cpu0 = [p.cpu_s() for p in procs]
            started = time.time()
            fleet.wait(timeout=duration + 60)
            puts = fleet.puts()
            _wait_quiet(listener, len(puts), timeout=30)
            wall = time.time() - started
            cpu = sum(p.cpu_s() - c for p, c in zip(procs, cpu0, strict=True)) / wall
            health = listener.health()
        first_put = min(puts.values()) if puts else 0
        lat = latencies(puts, listener.arrivals, since_ns=first_put + 1_000_000_000) * 1e3
        matched = sum(1 for v, t, _ in listener.arrivals if (v, t) in puts)
        rss = [np.array(p.rss_kb or [0]) / 1024 for p in procs]
        track = tuple(sum(float(r[min(len(r) - 1, int(q * (len(r) - 1)))]) for r in rss)
                      for q in (0.0, 0.25, 0.5, 0.75, 1.0))
        return LoadResult(
            vehicles, daemons, duration, len(puts), matched,
            *(np.percentile(lat, [50, 99]).tolist() if lat.size else [np.nan, np.nan]),
            float(lat.max()) if lat.size else np.nan,
            (sum(r[0] for r in rss), sum(r.max() for r in rss), sum(r[-1] for r in rss)), track, cpu,
            max((h.get("queue_max", 0) for h in health), default=0),
            max((h.get("snapshot_pause_ms", 0.0) for h in health), default=0.0),
            sum(h.get("shed_samples", 0) for h in health), sum(h.get("lost_samples", 0) for h in health))
    finally:
        listener.close()
        for p in procs:
            p.stop()
        if state is not None:
            state.cleanup()


def offline_rate(vehicles: int = 10, seconds: float = 20.0, config: EngineConfig | None = None) -> float:
    """Samples per second of the one ingest (parse, engine, encode) on this core, no Zenoh, with the
    roles ``adaptnav serve`` plays by default (``config``: others)."""
    from adaptnav.wire.ingest import Ingest

    payloads = []
    for k in range(int(seconds * RATE_HZ)):
        for v in range(vehicles):
            for j, (name, kind) in enumerate(SENSORS):
                t = 1000.0 + k / RATE_HZ + j * 1e-4
                value = [10.0 * (t - 1000.0), -5.0 * (t - 1000.0)] if kind == "position" else [10.0, -5.0]
                payloads.append((f"adaptnav/v-{v:03d}/sensor/{name}", json.dumps(
                    {"t": t, "kind": kind, "value": value, "seq": k}).encode(), 0))
    ingest = Ingest(config, prefix="adaptnav")
    started = time.perf_counter()
    for i in range(0, len(payloads), 512):
        ingest.receive_many(payloads[i:i + 512])
    return len(payloads) / (time.perf_counter() - started)


def sweep(rates: list[int], duration: float) -> list[LoadResult]:
    """Runs at rising aggregate rates until one does not hold (p99 >= 10 ms or a sample lost)."""
    results = []
    for rate in rates:
        vehicles = max(1, round(rate / (N_SENSORS * RATE_HZ)))
        result = run_load(vehicles, duration, publishers=1 if rate <= 6000 else 2)
        results.append(result)
        _print_load(result)
        if not result.holds:
            break
    return results


# faults ----------------------------------------------------------------------------------------------

def liveliness_faults(trials: int) -> dict[str, list[float]]:
    """Seconds from SIGKILL / SIGSTOP of a sensor process to the daemon's ``sensor_left`` event."""
    from adaptnav.apps.bench.service.measure import _command, _env

    (daemon,), (endpoint,), _ = _daemons(1)
    listener = EstimateListener(endpoint)
    out: dict[str, list[float]] = {"SIGKILL": [], "SIGSTOP": [], "rejoin after SIGCONT": []}
    try:
        with workdir() as tmp:
            for trial in range(trials):
                for signame in ("SIGKILL", "SIGSTOP"):
                    vehicle = f"f{trial}{signame[3].lower()}"
                    import subprocess

                    proc = subprocess.Popen(_command(
                        "adaptnav.apps.bench.service.fleet", "--connect", endpoint, "--vehicles", vehicle,
                        "--duration", "30", "--t0", repr(float(round(time.time()))), "--out",
                        str(Path(tmp) / f"{vehicle}.npz")), env=_env())
                    time.sleep(2.5)
                    sent = time.time_ns()
                    proc.send_signal(getattr(signal, signame))
                    left = _wait_event(listener, "sensor_left", sent, 10.0)
                    out[signame].append(left)
                    if signame == "SIGSTOP":
                        resumed = time.time_ns()
                        proc.send_signal(signal.SIGCONT)
                        out["rejoin after SIGCONT"].append(_wait_event(listener, "sensor_joined", resumed, 10.0))
                    proc.kill()
                    proc.wait()
        lost = max((h.get("lost_samples", 0) for h in listener.health()), default=0)
        out["lost_samples_counted"] = [float(lost)]
    finally:
        listener.close()
        daemon.stop()
    return out


def _wait_event(listener: EstimateListener, kind: str, since_ns: int, timeout: float) -> float:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        hits = [ns for ns, e in list(listener.events) if e.get("type") == kind and ns >= since_ns]
        if hits:
            return (min(hits) - since_ns) / 1e9
        time.sleep(0.005)
    return float("nan")


@dataclass
class RestartResult:
    sent: int
    estimated: int
    kill_to_ready_s: float
    outage_s: float
    """From the kill to the first estimate after the restart, at the listener."""
    lost_while_down: int
    """Lost samples put between the kill and the first estimate after the restart."""
    snapshot_age_s: float
    """How old the snapshot the daemon resumed from was at the kill."""
    forgotten: int
    """Samples estimated after that snapshot and before the kill: their estimates were published but
    their effect on the filters is not in the resumed state."""
    resumed_normal: int
    vehicles: int
    var_ratio: float
    """Median over vehicles of the first predicted position variance after the restart over the last
    before the kill (1: the filters continued; a fresh start would be about 1e9 or more)."""


def restart(vehicles: int, duration: float, kill_at: float) -> RestartResult:
    """SIGKILL the daemon ``kill_at`` s into a run of ``vehicles`` x 3 x 100 Hz, restart it at once."""
    with workdir() as tmp:
        state = Path(tmp) / "state"
        (daemon,), (endpoint,), _ = _daemons(1, state)
        listener = EstimateListener(endpoint)
        estimates: list[tuple[str, int, dict]] = []

        def keep(sample: object) -> None:
            estimates.append((str(sample.key_expr).split("/")[-2], time.time_ns(),  # type: ignore[attr-defined]
                              json.loads(sample.payload.to_bytes())))  # type: ignore[attr-defined]

        full = listener.session.declare_subscriber("adaptnav/*/estimate", keep)
        try:
            names = [f"v-{i:03d}" for i in range(vehicles)]
            fleet = start_fleet(endpoint, names, RATE_HZ, duration, 1, Path(tmp), start_delay=2.0)
            time.sleep(2.0 + kill_at)
            snapshot = state / f"{_daemon_name()}.snapshot.json"
            age = time.time() - snapshot.stat().st_mtime if snapshot.exists() else float("nan")
            snapshot_ns = int(snapshot.stat().st_mtime_ns) if snapshot.exists() else 0
            kill_ns = time.time_ns()
            daemon.kill()
            daemon = DaemonProcess(endpoint, *daemon.command[daemon.command.index("--listen") + 2:]).start()
            ready_ns = time.time_ns()
            fleet.wait(timeout=duration + 60)
            puts = fleet.puts()
            _wait_quiet(listener, len(puts), timeout=30)
        finally:
            full.undeclare()
            listener.close()
            daemon.stop()
    # the first estimate of a sample put after the kill (estimates in flight at the kill do not count)
    after = [ns for v, ns, e in estimates if puts.get((v, e["t"]), 0) > kill_ns]
    first_after = min(after) if after else ready_ns
    matched = {(v, e["t"]) for v, _, e in estimates} & set(puts)
    lost_window = sum(1 for key, ns in puts.items() if kill_ns <= ns < first_after and key not in matched)
    forgotten = sum(1 for v, ns, _ in estimates if snapshot_ns <= ns < kill_ns)
    last_before: dict[str, dict] = {}
    first_post: dict[str, dict] = {}
    for v, ns, e in estimates:
        if ns < kill_ns:
            last_before[v] = e
        elif v not in first_post:
            first_post[v] = e
    ratios = [first_post[v]["var_position"][0] / last_before[v]["var_position"][0]
              for v in first_post if v in last_before]
    return RestartResult(len(puts), len(matched), (ready_ns - kill_ns) / 1e9, (first_after - kill_ns) / 1e9,
                         lost_window, age, forgotten, sum(1 for e in first_post.values() if e["mode"] == "normal"),
                         vehicles, float(np.median(ratios)) if ratios else float("nan"))


def _daemon_name() -> str:
    from adaptnav.io.zenoh.partition import daemon_name

    return daemon_name("adaptnav", ("*",))


# printing ----------------------------------------------------------------------------------------------

def _print_load(r: LoadResult) -> None:
    print(f"  {r.rate:7.0f}/s  {r.vehicles:3d} veh x {N_SENSORS} x 100 Hz, {r.daemons} daemon(s), {r.duration:.0f} s: "
          f"sent {r.sent}, lost {r.lost} ({r.shed} shed with a count, {r.lost_in_transport} seq gaps), "
          f"latency p50 {r.p50_ms:.2f} ms p99 {r.p99_ms:.2f} ms max {r.max_ms:.1f} ms, "
          f"daemon CPU {r.cpu:.2f} core ({1e6 * r.cpu / r.rate:.0f} µs per sample), RSS "
          f"{'/'.join(f'{x:.0f}' for x in r.rss_track)} MB at 0/25/50/75/100 % of the run, queue max {r.queue_max}"
          f"  {'holds' if r.holds else 'does NOT hold'}", flush=True)


def run(args: argparse.Namespace) -> int:
    """``adaptnav bench service [--quick]``."""
    quick = bool(getattr(args, "quick", False))
    print("service: the daemon on loopback under load, faults and restarts")
    print(__doc__.split("Method (printed with the figures): ", 1)[1].strip())
    print(f"machine: {os.cpu_count()} cores, load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} at start")
    base = offline_rate(seconds=5.0 if quick else 20.0)
    print(f"\noffline ingest on one core (parse + engine + encode, no Zenoh): {base:.0f} samples/s")
    adaptive = offline_rate(config=with_adaptive_roles())
    roles = ", ".join(ADAPTIVE_ROLES.values())
    print(f"  the same with the roles replay plays and services/adaptnav.toml names ({roles}): "
          f"{adaptive:.0f} samples/s ({adaptive / base:.2f} x); the daemon's capacity scales with it")

    print("\n1. sustained load: 10 vehicles x 3 sensors x 100 Hz (3000 samples/s)")
    load = run_load(10, 10.0 if quick else 60.0)
    _print_load(load)
    with workdir() as tmp:
        shipped = Path(tmp) / "adaptnav.toml"
        shipped.write_text("[engine]\n" + "".join(f'{role} = "{name}"\n' for role, name in ADAPTIVE_ROLES.items()))
        learning = run_load(10, 10.0 if quick else 60.0, config=shipped)
    print(f"  the same with the roles services/adaptnav.toml names ({roles}), every vehicle learning from "
          "its first sample (a cold start):")
    _print_load(learning)
    snap = run_load(10, 10.0 if quick else 30.0, snapshots=True)
    _print_load(snap)
    print(f"  with snapshots every 5 s (the default): each stops the worker {snap.snapshot_pause_ms:.0f} ms (the "
          "engine's snapshot and its JSON; the file is written on another thread)")

    print(f"\n2. highest aggregate rate one daemon holds (no loss, p99 < {P99_TARGET_MS:g} ms), "
          f"{'4' if quick else '15'} s per step")
    rates = [3000, 6000] if quick else [3000, 4500, 6000, 7500, 9000, 10500, 12000]
    steps = sweep(rates, 4.0 if quick else 15.0)
    held = [r for r in steps if r.holds]
    best = max((r.rate for r in held), default=0.0)
    print(f"  => {best:.0f} samples/s held by one daemon = {best / base:.2f} x the offline ingest of one core"
          + (f"; the next step ({steps[-1].rate:.0f}/s) did not hold" if steps and not steps[-1].holds else ""))

    print("\n3. two daemons partitioning a fleet (routers linked; each publisher on its daemon's router)")
    share = max(held[-1].rate if held else 3000.0, 3000.0)
    pairs = []
    for aggregate in (share, 2 * share):
        pair = run_load(max(2, round(aggregate / (N_SENSORS * RATE_HZ))), 4.0 if quick else 15.0, daemons=2,
                        publishers=2)
        _print_load(pair)
        pairs.append(pair)
    best_pair = max((p.rate for p in pairs if p.holds), default=0.0)
    print(f"  => two daemons held {best_pair:.0f} samples/s in aggregate; two daemons, two publishers and the "
          "listener share the 2 cores")

    print("\n4. sensor processes killed and hung (liveliness lease 1000 ms)")
    faults = liveliness_faults(1 if quick else 3)
    for name, values in faults.items():
        if name == "lost_samples_counted":
            print(f"  samples the hung publisher could not deliver, counted by seq gaps: {values[0]:.0f}")
        else:
            print(f"  {name:22s}: " + ", ".join(f"{v:.3f} s" for v in values))

    print("\n5. the daemon killed with SIGKILL mid-stream and restarted with the same command line")
    r = restart(10, 12.0 if quick else 30.0, kill_at=6.0 if quick else 15.0)
    print(f"  sent {r.sent}, estimated {r.estimated}, lost {r.sent - r.estimated}, {r.lost_while_down} of them put "
          f"between the kill and the first estimate after the restart ({r.outage_s:.2f} s; the new daemon was "
          f"ready {r.kill_to_ready_s:.2f} s after the kill, its sensors and the listener reconnect within 1 s)")
    print(f"  resumed from a snapshot {r.snapshot_age_s:.1f} s old: {r.forgotten} samples estimated after it are "
          f"not in the resumed filters; {r.resumed_normal}/{r.vehicles} vehicles resumed in mode normal, first "
          f"variance after / last before = {r.var_ratio:.2f} (a fresh start: >1e6)")
    return 0
