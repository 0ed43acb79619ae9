"""Screenshots of the dashboards without a display: Rerun's native viewer, headless, on Vulkan.

:class:`HeadlessViewer` starts the viewer binary that ships in the ``rerun-sdk`` wheel with
``--headless --renderer vulkan``, bound to loopback on a free port, and drives it through Rerun's
viewer-control client: it opens a recording, waits until the viewer reports that nothing is still
loading (``--screenshot-to`` alone may shoot before the data has arrived), and then captures the
whole window or one view as a PNG. It needs a Vulkan driver; on a machine without a GPU, Mesa's
software one (``apt-get install mesa-vulkan-drivers``). The viewer process is always stopped.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

VULKAN_ICD_DIRS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d")


def viewer_binary() -> str | None:
    """The native viewer executable of the installed ``rerun-sdk`` (not the Python wrapper), if any."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.submodule_search_locations:
        candidate = Path(next(iter(spec.submodule_search_locations))) / "rerun"
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return str(candidate)
    return shutil.which("rerun")


def vulkan_available() -> bool:
    """Whether a Vulkan driver (ICD) is installed, e.g. Mesa's lavapipe."""
    return any(Path(d).is_dir() and any(Path(d).glob("*.json")) for d in VULKAN_ICD_DIRS)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class HeadlessViewer:
    """A headless native viewer on loopback (use as a context manager)."""

    def __init__(self, size: tuple[int, int] = (1600, 1000), timeout_s: float = 60.0) -> None:
        binary = viewer_binary()
        if binary is None:
            raise RuntimeError("the Rerun viewer binary is not installed (pip install rerun-sdk)")
        self.port = _free_port()
        self.timeout_s = timeout_s
        self._process = subprocess.Popen(
            [binary, "--headless", "--renderer", "vulkan", "--bind", "127.0.0.1", "--port", str(self.port),
             "--window-size", f"{size[0]}x{size[1]}", "--hide-welcome-screen"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            env={**os.environ, "RERUN_ANALYTICS": "0"})
        try:
            self.client = self._connect()
        except BaseException:
            self.close()
            raise

    def _connect(self) -> Any:
        from rerun.experimental import ViewerClient

        deadline = time.monotonic() + self.timeout_s
        while True:
            if self._process.poll() is not None:
                err = self._process.stderr.read().decode(errors="replace") if self._process.stderr else ""
                lines = [line for line in err.splitlines() if "ERROR" in line or "panic" in line] or err.splitlines()
                raise RuntimeError(f"the headless viewer stopped (exit {self._process.returncode}): "
                                   f"{lines[-1] if lines else 'no message'}")
            try:
                client = ViewerClient(f"rerun+http://127.0.0.1:{self.port}/proxy")
                client.get_state()
                return client
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)

    def __enter__(self) -> HeadlessViewer:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def open(self, *paths: str | os.PathLike[str]) -> Any:
        """Open recordings (and ``.rbl`` blueprints); wait until they are loaded; the viewer state."""
        self.client.open([str(Path(p).resolve()) for p in paths])
        deadline = time.monotonic() + self.timeout_s
        while True:
            state = self.client.get_state()
            if not state.loading and state.recordings:
                return state
            if time.monotonic() > deadline:
                raise TimeoutError(f"the viewer is still loading after {self.timeout_s:g} s")
            time.sleep(0.2)

    def screenshot(self, view_id: str | None = None, settle_s: float = 1.0) -> bytes:
        """A PNG of the whole viewer, or of one view, after ``settle_s`` for the plots to be drawn."""
        time.sleep(settle_s)
        return self.client.take_screenshot(view_id)

    def close(self) -> None:
        stop_process(self._process)
        if self._process.stderr is not None:
            self._process.stderr.close()


def stop_process(process: subprocess.Popen) -> None:
    """Stop a viewer process: terminate, and kill it if it has not gone within 10 s."""
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def render(rrd: str | os.PathLike[str], png: str | os.PathLike[str], size: tuple[int, int] = (1600, 1000),
           blueprint: str | os.PathLike[str] | None = None) -> list[Any]:
    """Write a screenshot of ``rrd`` (with its own dashboards, or ``blueprint``) to ``png``; the views."""
    with HeadlessViewer(size) as viewer:
        state = viewer.open(rrd, *([blueprint] if blueprint else []))
        Path(png).write_bytes(viewer.screenshot())
        return list(state.views)
