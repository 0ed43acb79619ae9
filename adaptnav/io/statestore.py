"""Snapshots of the daemon's learned state in a state directory, written atomically.

The daemon periodically (and on exit) takes :meth:`Engine.snapshot` (parameters, filter states,
the reorder history, the roles' state: plain JSON-able data) and hands it to a
:class:`SnapshotStore` (periodic ones through a :class:`BackgroundWriter`). A write goes to a
temporary file in the same directory, is flushed and fsync'ed, then renamed over the previous
snapshot and the directory fsync'ed: a crash at any point leaves either the old snapshot or the
new one, never a torn file. At start the daemon loads the snapshot of its own name and resumes with
:meth:`Engine.restore`; a snapshot that cannot be read (not JSON, nested too deeply, not a snapshot)
or does not fit the configuration is moved aside (``*.rejected``) with a logged reason, and the
daemon starts afresh. A snapshot in which only some vehicles are damaged (NaN, wrong shapes, a
covariance that is not positive semi-definite: :mod:`adaptnav.persistence`) is copied aside the same
way, those vehicles start afresh and the others resume. A write that fails (a read-only directory, a
full disk) is counted (:attr:`SnapshotStore.failures`, with the last error) and logged once until
writes succeed again.

Beside the snapshot, :class:`SeqReservations` keeps the estimate ``seq`` numbers each vehicle may have
published (``<name>.seq.json``, written before the numbers are used), so that a daemon killed between
two snapshots resumes above every number it may have published.

The directory is ``$STATE_DIRECTORY`` when systemd provides one (``StateDirectory=``), else
``$XDG_STATE_HOME/adaptnav``, else ``~/.local/state/adaptnav``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import shutil
import threading
import time
from pathlib import Path
from typing import Any

from adaptnav.types import is_name

log = logging.getLogger(__name__)

FORMAT = "adaptnav-daemon-snapshot"
VERSION = 1


def default_state_dir() -> Path:
    """Where snapshots go unless configured (see the module docstring)."""
    systemd = os.environ.get("STATE_DIRECTORY")
    if systemd:
        return Path(systemd.split(":")[0])
    xdg = os.environ.get("XDG_STATE_HOME")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".local" / "state"
    return base / "adaptnav"


def config_digest(config_json: str) -> str:
    """A short digest of a configuration's canonical JSON (a snapshot fits only its configuration)."""
    return hashlib.sha256(config_json.encode()).hexdigest()[:16]


class _AtomicFile:
    """One file of a daemon's state (``<directory>/<name><suffix>``), written whole or not at all:
    its writes and failures counted, each new reason for a failure logged once."""

    what = "state"
    """What the file holds, for the log."""

    def __init__(self, directory: str | os.PathLike[str], name: str, suffix: str) -> None:
        if not is_name(name):
            raise ValueError(f"bad daemon name {name!r} for a {self.what} file")
        self.directory = Path(directory)
        self.path = self.directory / f"{name}{suffix}"
        self.writes = 0
        self.failures = 0
        self.last_error: str | None = None
        """Why the last write failed, while writes fail (None once one succeeds)."""

    def _put(self, data: bytes) -> bool:
        """:func:`atomic_write` of ``data``, counted; False (logged once per reason) if refused."""
        error = atomic_write(self.directory, self.path, data)
        if error is not None:
            self.failures += 1
            if error != self.last_error:
                log.error("%s not written to %s: %s", self.what, self.path, error)
            self.last_error = error
            return False
        self.last_error = None
        self.writes += 1
        return True


class SnapshotStore(_AtomicFile):
    """The snapshot file of one daemon (``<directory>/<name>.snapshot.json``)."""

    what = "snapshot"

    def __init__(self, directory: str | os.PathLike[str], name: str) -> None:
        super().__init__(directory, name, ".snapshot.json")
        self.last_write_s: float | None = None
        """Wall time (s since the epoch) of the last successful write."""
        self.last_bytes = 0

    def save(self, envelope: dict[str, Any]) -> bool:
        """Write ``envelope`` atomically; False (logged, counted) if the file system refused."""
        return self.write(encode(envelope))

    def write(self, data: bytes) -> bool:
        """Write an encoded envelope atomically (temporary file, fsync, rename, fsync of the directory)."""
        recovering = self.last_error is not None
        if not self._put(data):
            return False
        if recovering:
            log.info("snapshot written to %s again (after %d failures)", self.path, self.failures)
        self.last_write_s = time.time()
        self.last_bytes = len(data)
        return True

    def load(self) -> dict[str, Any] | None:
        """The stored envelope, or None if there is none (or it is unreadable: then moved aside)."""
        try:
            text = self.path.read_bytes()
        except FileNotFoundError:
            return None
        except OSError as exc:
            log.error("snapshot %s not readable: %s", self.path, exc.strerror or exc)
            return None
        try:
            envelope = json.loads(text)
        except ValueError as exc:
            self.reject(f"not JSON ({exc})")
            return None
        except RecursionError:
            self.reject("not JSON (nested too deeply to read)")
            return None
        if not isinstance(envelope, dict) or envelope.get("format") != FORMAT:
            self.reject("not an adaptnav daemon snapshot")
            return None
        if envelope.get("version") != VERSION:
            self.reject(f"snapshot version {envelope.get('version')!r}, expected {VERSION}")
            return None
        return envelope

    def reject(self, reason: str) -> None:
        """Move the snapshot aside (``<file>.rejected``) so the daemon starts afresh, and say why."""
        target = self.path.with_name(self.path.name + ".rejected")
        log.warning("snapshot %s not used (snapshot_rejected): %s; moved to %s", self.path, reason, target.name)
        try:
            os.replace(self.path, target)
        except OSError as exc:
            log.error("cannot move %s aside: %s", self.path, exc.strerror or exc)

    def set_aside(self) -> None:
        """Copy the snapshot aside (``<file>.rejected``), keeping it: some of its vehicles were not usable
        (the others resumed from it, and it stays until the next snapshot replaces it)."""
        target = self.path.with_name(self.path.name + ".rejected")
        try:
            shutil.copyfile(self.path, target)
        except OSError as exc:
            log.error("cannot copy %s aside: %s", self.path, exc.strerror or exc)


def atomic_write(directory: Path, path: Path, data: bytes) -> str | None:
    """Write ``data`` to ``path`` atomically (temporary file in ``directory``, fsync, rename, fsync of
    the directory); None when done, else why not (the temporary file removed)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        _fsync_directory(directory)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        return str(exc.strerror or exc)
    return None


class SeqReservations(_AtomicFile):
    """The estimate ``seq`` numbers reserved per vehicle (``<directory>/<name>.seq.json``).

    Before a daemon publishes an estimate whose ``seq`` is beyond what is reserved for its vehicle, it
    reserves the next :attr:`block` numbers and writes that down (atomically, fsync'ed). Killed at any
    point, it has published nothing above what the file says, so the next daemon goes on above it:
    a consumer never sees a ``seq`` again. Vehicles are bounded by the engine's ``max_vehicles``; the
    file holds those the engine knows and those that were resumed."""

    what = "seq reservations"

    def __init__(self, directory: str | os.PathLike[str], name: str, block: int = 10_000) -> None:
        super().__init__(directory, name, ".seq.json")
        self.block = block
        self.reserved: dict[str, int] = {}

    def load(self) -> dict[str, int]:
        """The reservations on disk (an unreadable or damaged file: none, logged)."""
        try:
            data = json.loads(self.path.read_bytes())
        except FileNotFoundError:
            return {}
        except (OSError, ValueError, RecursionError) as exc:
            log.error("seq reservations %s not readable (%s): estimate seq numbers may repeat once", self.path,
                      getattr(exc, "strerror", None) or exc)
            return {}
        vehicles = data.get("vehicles") if isinstance(data, dict) else None
        if not isinstance(vehicles, dict):
            log.error("seq reservations %s: not a seq file; estimate seq numbers may repeat once", self.path)
            return {}
        self.reserved = {str(v): n for v, n in vehicles.items() if type(n) is int and n >= 0 and is_name(str(v))}
        return dict(self.reserved)

    def cover(self, highest: dict[str, int]) -> bool:
        """Make sure every ``seq`` up to ``highest[vehicle]`` is reserved (writing the file when it is
        not yet); False if the file could not be written (logged once, counted)."""
        short = {v: n for v, n in highest.items() if n > self.reserved.get(v, -1)}
        if not short and self.last_error is None:
            return True
        for vehicle, n in short.items():
            self.reserved[vehicle] = n + self.block
        return self._write()  # (after a failure, tried again with every batch until it is written)

    def settle(self, exact: dict[str, int]) -> bool:
        """At a clean stop: the numbers actually used (the next daemon goes on right after them)."""
        self.reserved = dict(exact)
        return self._write()

    def forget(self, vehicles: set[str]) -> None:
        """Vehicles released (their next life starts at 1): kept no longer (written with the next change)."""
        for vehicle in vehicles:
            self.reserved.pop(vehicle, None)

    def _write(self) -> bool:
        return self._put(json.dumps({"format": "adaptnav-seq-reservations", "vehicles": self.reserved},
                                    separators=(",", ":")).encode())


def encode(envelope: dict[str, Any]) -> bytes:
    """The bytes of a snapshot file (JSON; floats written exactly, infinities as JSON5 does)."""
    return json.dumps(envelope, separators=(",", ":")).encode()


class BackgroundWriter:
    """Writes snapshots on a thread of its own: the file system's time (the fsyncs) is not the
    worker's. At most one write is in flight; a snapshot handed in meanwhile is skipped (the next
    one comes an interval later), so nothing queues up."""

    def __init__(self, store: SnapshotStore) -> None:
        self.store = store
        self.skipped = 0
        self._busy = threading.Lock()
        self._thread: threading.Thread | None = None

    def submit(self, data: bytes) -> bool:
        """Start writing ``data``; False if the previous write is still going."""
        if not self._busy.acquire(blocking=False):
            self.skipped += 1
            return False
        self._thread = threading.Thread(target=self._write, args=(data,), name="adaptnav-snapshot", daemon=True)
        self._thread.start()
        return True

    def _write(self, data: bytes) -> None:
        try:
            self.store.write(data)
        finally:
            self._busy.release()

    def wait(self) -> None:
        """Until the write in flight, if any, is done."""
        if self._thread is not None:
            self._thread.join()


def _fsync_directory(directory: Path) -> None:
    """Make a rename in ``directory`` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
