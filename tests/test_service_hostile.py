"""What a hostile or broken input does: it stays that input's (or that vehicle's) trouble, said with a
code, and nothing accepted before it is lost.

* one vehicle's failure in a batch is that vehicle's event; the others of the batch get their estimates;
* a damaged snapshot (NaN or Inf, a covariance not positive semi-definite, wrong shapes, deep nesting)
  is set aside, the damaged vehicle starts afresh, the others resume, and no variance 0 is published;
* one time stamp far ahead does not become its sensor's clock;
* estimate ``seq`` numbers are never used twice, even across a SIGKILL;
* a client given a ``tls/`` endpoint without ``--security`` says so in one line; a snapshot that
  cannot be written is counted and makes the daemon's exit code 1; a backlog of late samples gives
  two ``late`` alarms, not hundreds; ``[limits] max_payload`` is taken.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from adaptnav.apps.serve_config import ServiceConfig
from adaptnav.config import EngineConfig, VehicleConfig
from adaptnav.engine import Engine
from adaptnav.io.statestore import FORMAT, VERSION, SnapshotStore
from adaptnav.io.zenoh.config import client_config, open_session
from adaptnav.io.zenoh.daemon import Daemon, DaemonOptions
from adaptnav.models.params import SensorParams
from adaptnav.types import Code, Estimate, Event, SensorSample
from adaptnav.wire.ingest import Ingest

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO)}
CONFIG = EngineConfig(sensors={"gps": SensorParams(kind="position", sigma2=25.0, period=0.1),
                               "dvl": SensorParams(kind="velocity", sigma2=0.04, period=0.1)})


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _sample(vehicle: str, i: int, t0: float = 1000.0, sensor: str | None = None) -> tuple[str, bytes]:
    """Sample ``i`` of a vehicle at 10 m/s seen by a position and a velocity meter, alternately."""
    sensor = sensor or ("gps" if i % 2 == 0 else "dvl")
    t = t0 + 0.05 * i
    noise = ((i * 7919) % 13 - 6) / 3.0
    if sensor == "gps":
        payload = {"t": t, "kind": "position", "value": [10.0 * (t - t0) + noise, -noise], "seq": i // 2}
    else:
        payload = {"t": t, "kind": "velocity", "value": [10.0 + noise / 10, 0.0], "seq": i // 2}
    return f"adaptnav/{vehicle}/sensor/{sensor}", json.dumps(payload).encode()


def _estimates(published, vehicle: str | None = None) -> list[Estimate]:
    return [p.output for p in published if type(p.output) is Estimate and vehicle in (None, p.output.vehicle)]


def _events(published, code: str | None = None) -> list[Event]:
    return [p.output for p in published if type(p.output) is Event and code in (None, p.output.code)]


# B.3: one vehicle's failure ----------------------------------------------------------------------------

def test_one_vehicles_failure_in_a_batch_is_its_own_event_and_the_others_get_every_estimate() -> None:
    ingest = Ingest(CONFIG, prefix="adaptnav")
    for i in range(20):
        for vehicle in ("good", "bad"):
            ingest.receive(*_sample(vehicle, i), 0)
    bad = ingest.engine().vehicles["bad"]
    f = bad.bank.filters[0]
    f.x = f.x[:-1]  # what a damaged snapshot did (x with 3 rows instead of its model's 5): one row short
    batch = [(*_sample(vehicle, i), 0) for i in range(20, 100) for vehicle in ("good", "bad")]
    published = [p for outputs in ingest.receive_many(batch) for p in outputs]
    assert len(_estimates(published, "good")) == 80  # (before: 0 of 80, the whole batch lost)
    (failure,) = _events(published, "internal_error")
    assert failure.vehicle == "bad" and failure.type == "alarm" and "restarts from its priors" in failure.detail
    assert len(_estimates(published, "bad")) == 80  # restarted at once, the failing sample taken again
    seqs = [e.seq for e in _estimates(published, "bad")]
    assert seqs == sorted(seqs) and seqs[0] > 20  # its seq goes on
    assert ingest.engine().counters.accepted == 200 and ingest.engine().counters.rejected == 0


# B.4: damaged snapshots ----------------------------------------------------------------------------------

def _engine_with(vehicles: tuple[str, ...], n: int = 40) -> Engine:
    engine = Engine(CONFIG)
    ingest = Ingest(prefix="adaptnav", engine=engine)
    for i in range(n):
        for vehicle in vehicles:
            ingest.receive(*_sample(vehicle, i), int(1e9 * (1000.0 + 0.05 * i)))
    return engine


def _damage(kind: str, vsnap: dict) -> None:
    f = vsnap["bank"]["filters"][0]
    if kind == "nan_in_P":
        f["P"][1][1] = math.nan
    elif kind == "inf_in_x":
        f["x"][0][0] = math.inf
    elif kind == "negative_P":
        f["P"][0][0] = -25.0
    elif kind == "not_psd_P":
        f["P"][0][1] = f["P"][1][0] = 10.0 * math.sqrt(abs(f["P"][0][0] * f["P"][1][1])) + 1.0
    elif kind == "x_short":
        f["x"] = f["x"][:-1]
    elif kind == "P_wrong_shape":
        f["P"] = [row[:-1] for row in f["P"]]
    elif kind == "not_a_number":
        f["P"][0][0] = "many"
    elif kind == "seq_negative":
        vsnap["seq"] = -4


DAMAGE = ["nan_in_P", "inf_in_x", "negative_P", "not_psd_P", "x_short", "P_wrong_shape", "not_a_number",
          "seq_negative"]


def _daemon(state: Path, endpoint: str | None = None) -> Daemon:
    return Daemon(Engine(CONFIG), endpoint or _endpoint(),
                  options=DaemonOptions(snapshots=SnapshotStore(state, "d1"), health_interval_s=None))


def _write_snapshot(daemon: Daemon, engine_snapshot: dict) -> None:
    envelope = {"format": FORMAT, "version": VERSION, **daemon._identity(), "written_unix": time.time(),
                "stats": {}, "engine": engine_snapshot}
    daemon.options.snapshots.path.write_text(json.dumps(envelope))  # type: ignore[union-attr]


@pytest.mark.parametrize("kind", DAMAGE)
def test_a_damaged_vehicle_in_a_snapshot_starts_afresh_and_the_others_resume(tmp_path: Path, caplog,
                                                                            kind: str) -> None:
    snap = json.loads(json.dumps(_engine_with(("good", "bad")).snapshot(history=False)))
    last_seq = snap["vehicles"]["bad"]["seq"]
    _damage(kind, snap["vehicles"]["bad"])
    daemon = _daemon(tmp_path)
    _write_snapshot(daemon, snap)
    caplog.set_level(logging.WARNING, logger="adaptnav")
    daemon._resume()
    assert set(daemon.engine.vehicles) == {"good"} and daemon.stats.rejected_vehicles == 1
    lines = [r.getMessage() for r in caplog.records if "snapshot_rejected" in r.getMessage()]
    assert len(lines) == 1 and "vehicle bad" in lines[0]  # one line, with the code
    (event,) = [p.output for p in daemon._startup_events]
    assert event.vehicle == "bad" and event.code == "snapshot_rejected" and event.type == "structure"
    assert (tmp_path / "d1.snapshot.json.rejected").exists()  # set aside for a look
    # the damaged vehicle starts from its priors: an honest (large) variance, never 0 from a negative P
    published = daemon.ingest.receive(*_sample("bad", 200), int(1e9 * 1010.0))
    (estimate,) = _estimates(published)
    assert min(estimate.var_position) > 1.0 and estimate.seq > (last_seq if kind != "seq_negative" else 0)
    (good,) = _estimates(daemon.ingest.receive(*_sample("good", 200), int(1e9 * 1010.0)))
    assert good.seq == snap["vehicles"]["good"]["seq"] + 1 and max(good.var_position) < 1e3  # resumed


NOT_SNAPSHOTS = {
    "deep_list": lambda identity: b"[" * 100_000,  # nested too deeply for any JSON reader: RecursionError
    "deep_engine": lambda identity: _envelope_bytes(identity, b'{"a": ' * 50_000 + b"1" + b"}" * 50_000),
    "engine_a_list": lambda identity: _envelope_bytes(identity, b"[1, 2]"),
    "vehicles_a_number": lambda identity: _envelope_bytes(identity, b'{"version": 1, "vehicles": 7}'),
    "binary": lambda identity: b"\xff\xfe\x00garbage",
}


def _envelope_bytes(identity: dict, engine: bytes) -> bytes:
    head = json.dumps({"format": FORMAT, "version": VERSION, **identity}).encode()
    return head[:-1] + b', "engine": ' + engine + b"}"


@pytest.mark.parametrize("kind", sorted(NOT_SNAPSHOTS))
def test_a_snapshot_file_that_is_no_snapshot_at_all_is_moved_aside(tmp_path: Path, kind: str) -> None:
    daemon = _daemon(tmp_path)
    store = daemon.options.snapshots
    assert store is not None
    store.path.write_bytes(NOT_SNAPSHOTS[kind](daemon._identity()))
    daemon._resume()  # (before: a RecursionError took the daemon down at start)
    assert daemon.engine.vehicles == {}
    assert not store.path.exists() and store.path.with_name("d1.snapshot.json.rejected").exists()


# B.5: a lone leap of the clock ------------------------------------------------------------------------------

def test_one_time_stamp_far_ahead_does_not_capture_its_sensors_clock() -> None:
    e = Engine(CONFIG)
    for k in range(20):
        e.feed("v1", "gps", SensorSample(100.0 + 0.1 * k, "position", (1.0 * k,)), receive_t=5000.0 + 0.1 * k)
    leap = e.feed("v1", "gps", SensorSample(100.0 + 2.0 + 3000.0, "position", (20.0,)), receive_t=5002.0)
    assert [(o.type, o.code) for o in leap] == [("input_rejected", "time_implausible")]
    for k in range(21, 40):  # the good samples after it are taken (before: all not_increasing)
        out = e.feed("v1", "gps", SensorSample(100.0 + 0.1 * k, "position", (1.0 * k,)), receive_t=5000.0 + 0.1 * k)
        assert [o for o in out if type(o) is Estimate], out
    # a second sensor's lone leap does not move the vehicle's clock either
    other = e.feed("v1", "dvl", SensorSample(100.0 + 4.0 + 3000.0, "velocity", (1.0,)), receive_t=5004.0)
    assert [o.code for o in other] == ["time_implausible"]
    (est,) = [o for o in e.feed("v1", "gps", SensorSample(104.05, "position", (40.0,)), receive_t=5004.05)
              if type(o) is Estimate]
    assert est.t == 104.05 and e.vehicles["v1"].bank.t == 104.05


def test_an_absurd_first_sample_does_not_capture_a_new_vehicles_clock() -> None:
    """The first sample of a vehicle sets its clock alone: one far ahead is followed by samples that agree
    with each other and not with it; once three do, the vehicle restarts on their time base."""
    ingest = Ingest(CONFIG, prefix="adaptnav")
    first = ingest.receive("adaptnav/v1/sensor/gps", b'{"t": 1e11, "kind": "position", "value": [1.0, 2.0]}', 0)
    assert _estimates(first)  # nothing to tell it from yet
    outputs = [ingest.receive(*_sample("v1", i), int(1e9 * 0.05 * i)) for i in range(40)]
    rejected = [i for i, out in enumerate(outputs) if not _estimates(out)]
    assert rejected == [0, 1]  # until three agree (before: every gps sample not_increasing, for ever)
    assert [e.code for e in _events(outputs[2], "gap")] == ["gap"]
    assert all(len(_estimates(out)) == 1 for out in outputs[2:])
    assert ingest.engine().vehicles["v1"].bank.t == 1000.0 + 0.05 * 39


def test_a_real_jump_of_a_few_thousand_seconds_is_still_taken_once_samples_agree() -> None:
    e = Engine(CONFIG)
    for k in range(10):
        e.feed("v1", "gps", SensorSample(float(k), "position", (1.0,)), receive_t=float(k))
    outs = [e.feed("v1", "gps", SensorSample(3000.0 + k, "position", (1.0,)), receive_t=10.0 + k) for k in range(3)]
    assert [o[0].code for o in outs[:2]] == ["time_implausible"] * 2
    assert [o for o in outs[2] if type(o) is Estimate]


# B.6: seq never used twice -------------------------------------------------------------------------------

def _serve(endpoint: str, state: Path, *extra: str) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "adaptnav.apps.cli", "serve", "--listen", endpoint, "--state-dir", str(state),
               "--log-level", "warning", *extra]
    proc = subprocess.Popen(command, env=ENV, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    for line in proc.stderr:
        if line.startswith("adaptnav serve: listening on"):
            threading.Thread(target=lambda: [None for _ in proc.stderr], daemon=True).start()  # type: ignore[union-attr]
            return proc
    raise AssertionError(f"serve did not start ({proc.wait()})")


class _Listener:
    def __init__(self, session) -> None:
        self.estimates: list[dict] = []
        self.events: list[dict] = []
        self._lock = threading.Lock()
        self._subs = [session.declare_subscriber("adaptnav/*/estimate", lambda s: self._add(self.estimates, s)),
                      session.declare_subscriber("adaptnav/*/event", lambda s: self._add(self.events, s))]
        list(session.get("adaptnav/*/state", timeout=2.0))

    def _add(self, into: list, sample) -> None:
        with self._lock:
            into.append(json.loads(sample.payload.to_bytes()))

    def wait(self, n: int, timeout: float = 15.0) -> list[dict]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if len(self.estimates) >= n:
                    return list(self.estimates)
            time.sleep(0.02)
        raise AssertionError(f"{len(self.estimates)} estimates of {n}")


def _send(endpoint: str, first: int, n: int) -> list[dict]:
    with open_session(client_config(endpoint)) as session:
        listener = _Listener(session)
        for i in range(first, first + n):
            session.put(*_sample("v1", i))
        return listener.wait(n)


def test_estimate_seq_is_never_used_twice_across_a_sigkill(tmp_path: Path) -> None:
    endpoint = _endpoint()
    extra = ("--snapshot-interval", "3600")  # no periodic snapshot: the one on disk is the clean stop's
    first = _serve(endpoint, tmp_path, *extra)
    try:
        a = _send(endpoint, 0, 40)
    finally:
        first.terminate()
        assert first.wait(timeout=20) == 0
    second = _serve(endpoint, tmp_path, *extra)
    try:
        b = _send(endpoint, 40, 60)  # published, but in no snapshot: the daemon is killed before one
    finally:
        second.send_signal(signal.SIGKILL)
        second.wait()
    third = _serve(endpoint, tmp_path, *extra)
    try:
        c = _send(endpoint, 100, 20)
    finally:
        third.terminate()
        assert third.wait(timeout=20) == 0
    seqs = [e["seq"] for e in a + b + c]
    assert b[0]["seq"] == a[-1]["seq"] + 1  # after a clean stop: right after the last one
    assert c[0]["seq"] > b[-1]["seq"]  # after a SIGKILL: above every one that may have gone out (before: reused)
    assert len(set(seqs)) == len(seqs) and seqs == sorted(seqs)


# B.7: the smaller ones -----------------------------------------------------------------------------------

@pytest.mark.parametrize("command", [
    ["state", "v1"],
    ["record", "out.mcap"],
    ["simulate", "aircraft_position", "--zenoh"],
    ["sensor", "csv", "in.csv", "--kind", "position", "--columns", "t,x", "--vehicle", "v1", "--sensor", "s"],
])
def test_a_tls_endpoint_without_security_is_one_line_not_a_traceback(tmp_path: Path, command: list[str]) -> None:
    (tmp_path / "in.csv").write_text("t,x\n1.0,2.0\n")
    proc = subprocess.run([sys.executable, "-m", "adaptnav.apps.cli", *command, "--connect", "tls/127.0.0.1:7447"],
                          env=ENV, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and "--security" in proc.stderr and "root_ca" in proc.stderr


def test_a_snapshot_that_cannot_be_written_is_counted_and_the_exit_code_says_so(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("a file where the state directory should be")  # as root, chmod stops nothing
    endpoint = _endpoint()
    proc = _serve(endpoint, tmp_path / "file" / "state", "--snapshot-interval", "0.3")
    try:
        _send(endpoint, 0, 10)
        time.sleep(1.0)
        with open_session(client_config(endpoint)) as session:
            (reply,) = session.get("adaptnav/_daemon/*/health", timeout=2.0)
            health = json.loads(reply.ok.payload.to_bytes())
    finally:
        proc.terminate()
        code = proc.wait(timeout=20)
    assert health["snapshots"] == 0 and health["snapshot_age_s"] is None  # (before: snapshots 2, age null)
    assert health["snapshot_failures"] >= 2 and health["snapshot_error"]
    assert health["seq_reservation_failures"] >= 1  # the seq numbers could not be reserved either: said too
    assert code == 1  # (before: 0, silently)


def test_a_snapshot_that_cannot_be_written_makes_serve_say_so_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    endpoint = _endpoint()
    command = [sys.executable, "-m", "adaptnav.apps.cli", "serve", "--listen", endpoint, "--state-dir",
               str(tmp_path / "file" / "state"), "--log-level", "error"]
    proc = subprocess.Popen(command, env=ENV, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    for line in proc.stderr:
        if line.startswith("adaptnav serve: listening on"):
            break
    proc.terminate()
    rest = proc.stderr.read()
    assert proc.wait(timeout=20) == 1
    assert "Traceback" not in rest and "last snapshot could not be written" in rest.splitlines()[-1]


def test_a_hung_publishers_backlog_gives_two_late_alarms_not_hundreds() -> None:
    e = Engine(CONFIG.model_copy(update={"vehicles": {"v1": VehicleConfig(axes=("x",))}}))
    outputs = []
    for k in range(100):  # both sensors at 10 Hz
        outputs += e.feed("v1", "gps", SensorSample(100.0 + 0.1 * k, "position", (1.0 * k,)))
        outputs += e.feed("v1", "dvl", SensorSample(100.05 + 0.1 * k, "velocity", (10.0,)))
    for k in range(100, 400):  # dvl hung for 30 s (SIGSTOP), gps goes on
        outputs += e.feed("v1", "gps", SensorSample(100.0 + 0.1 * k, "position", (1.0 * k,)))
    backlog = []
    for k in range(100, 400):  # SIGCONT: dvl's backlog arrives at once, all but the last 2 s older than the window
        backlog += e.feed("v1", "dvl", SensorSample(100.05 + 0.1 * k, "velocity", (10.0,)))
    late = [o for o in backlog if type(o) is Event and o.code == "late"]
    assert len([o for o in backlog if type(o) is Estimate]) == 300  # every sample still has its estimate
    assert len(late) == 2  # the first, and one with the count (before: one per sample, hundreds)
    assert 250 <= late[1].evidence["count"] < 300  # the others older than the reorder window (2 s)


def test_limits_max_payload_is_taken_in_the_service_configuration(tmp_path: Path) -> None:
    for table in ("[limits]", "[engine.limits]"):
        path = tmp_path / "adaptnav.toml"
        path.write_text(f'[zenoh]\nprefix = "adaptnav"\n{table}\nmax_payload = 200\n')
        config = ServiceConfig.from_toml(path)  # (before: "limits: Extra inputs are not permitted")
        assert config.engine.limits.max_payload == 200
        ingest = Ingest(config.engine, prefix="adaptnav")
        big = json.dumps({"t": 1.0, "kind": "position", "value": [1.0], "pad": "x" * 300}).encode()
        assert [p.output.code for p in ingest.receive("adaptnav/v1/sensor/gps", big, 0)] == [Code.TOO_LARGE]
        small = b'{"t": 1.0, "kind": "position", "value": [1.0]}'
        assert _estimates(ingest.receive("adaptnav/v1/sensor/gps", small, 0))
    path.write_text("[zenoh]\n[limits]\nmax_payload = 200\n[engine.limits]\nmax_payload = 300\n")
    with pytest.raises(ValueError, match=r"limits\.max_payload"):
        ServiceConfig.from_toml(path)
