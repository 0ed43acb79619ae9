"""Snapshots of the daemon's learned state in a state directory, written atomically.

The daemon periodically (and on exit) takes :meth:`Engine.snapshot` (parameters, filter states,
the reorder history, the roles' state: plain JSON-able data) and hands it to a
:class:`SnapshotStore` (periodic ones through a :class:`BackgroundWriter`). A write goes to a
temporary file in the same directory, is flushed and fsync'ed, then renamed over the previous
snapshot and the directory fsync'ed: a crash at any point leaves either the old snapshot or the
new one, never a torn file. At start the daemon loads the snapshot of its own name and resumes with
:meth:`Engine.restore`; a snapshot that cannot be read or does not fit the configuration is moved
aside (``*.rejected``) with a logged reason, and the daemon starts afresh.

The directory is ``$STATE_DIRECTORY`` when systemd provides one (``StateDirectory=``), else
``$XDG_STATE_HOME/adaptnav``, else ``~/.local/state/adaptnav``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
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


class SnapshotStore:
    """The snapshot file of one daemon (``<directory>/<name>.snapshot.json``)."""

    def __init__(self, directory: str | os.PathLike[str], name: str) -> None:
        if not is_name(name):
            raise ValueError(f"bad daemon name {name!r} for a snapshot file")
        self.directory = Path(directory)
        self.path = self.directory / f"{name}.snapshot.json"
        self.writes = 0
        self.failures = 0
        self.last_write_s: float | None = None
        """Wall time (s since the epoch) of the last successful write."""
        self.last_bytes = 0

    def save(self, envelope: dict[str, Any]) -> bool:
        """Write ``envelope`` atomically; False (logged, counted) if the file system refused."""
        return self.write(encode(envelope))

    def write(self, data: bytes) -> bool:
        """Write an encoded envelope atomically (temporary file, fsync, rename, fsync of the directory)."""
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            with open(tmp, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
            _fsync_directory(self.directory)
        except OSError as exc:
            self.failures += 1
            log.error("snapshot not written to %s: %s", self.path, exc.strerror or exc)
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)
            return False
        self.writes += 1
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
        log.warning("snapshot %s not used: %s; moved to %s", self.path, reason, target.name)
        try:
            os.replace(self.path, target)
        except OSError as exc:
            log.error("cannot move %s aside: %s", self.path, exc.strerror or exc)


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
