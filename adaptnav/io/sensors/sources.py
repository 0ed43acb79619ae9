"""Where sensor lines come from: a file, standard input, a serial device, or gpsd over TCP.

* a regular file is read line by line (``-`` is standard input);
* a character device (``/dev/ttyUSB0``) is put in raw mode at ``baud`` with ``termios`` (8N1, no
  flow control) and read line by line as the receiver sends;
* gpsd: a TCP connection to ``HOST:PORT`` (default ``127.0.0.1:2947``) that asks for JSON reports
  (``?WATCH={"enable":true,"json":true}``) and yields them one per line.

Bytes that are not ASCII (line noise on a serial port) are replaced, never raised.
"""

from __future__ import annotations

import errno
import os
import socket
import stat
import sys
from collections.abc import Iterator

_BAUDS = (4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)


def lines_from(source: str, baud: int = 9600) -> Iterator[str]:
    """The lines of a file, ``-`` (stdin) or a serial device (see the module docstring)."""
    if source == "-":
        yield from sys.stdin
        return
    if baud not in _BAUDS:
        raise ValueError(f"baud {baud}: one of {', '.join(map(str, _BAUDS))}")
    fd = os.open(source, os.O_RDONLY | os.O_NOCTTY)
    try:
        if stat.S_ISCHR(os.fstat(fd).st_mode):
            _raw_mode(fd, baud)
            with os.fdopen(fd, "rb", buffering=0, closefd=False) as raw:
                yield from _split_lines(_reads(raw))
        else:
            with os.fdopen(fd, encoding="ascii", errors="replace", newline="", closefd=False) as f:
                yield from f
    finally:
        os.close(fd)


def serial_lines(device: str, baud: int = 9600) -> Iterator[str]:
    """Lines from a serial device in raw mode at ``baud`` (8N1)."""
    yield from lines_from(device, baud)


def _raw_mode(fd: int, baud: int) -> None:
    """Raw mode, 8 data bits, no parity, one stop bit, no flow control, at ``baud``."""
    import termios
    import tty

    tty.setraw(fd)
    attrs = termios.tcgetattr(fd)
    attrs[4] = attrs[5] = getattr(termios, f"B{baud}")  # ispeed, ospeed
    attrs[2] = (attrs[2] & ~(termios.PARENB | termios.CSTOPB | termios.CSIZE)) | termios.CS8 | termios.CLOCAL \
        | termios.CREAD
    termios.tcsetattr(fd, termios.TCSANOW, attrs)


def _reads(raw: object) -> Iterator[bytes]:
    """Chunks read from a device until it ends (a hung-up terminal reports EIO rather than EOF)."""
    while True:
        try:
            chunk = raw.read(4096)  # type: ignore[attr-defined]
        except OSError as exc:
            if exc.errno == errno.EIO:
                return
            raise
        if not chunk:
            return
        yield chunk


def gpsd_lines(address: str = "127.0.0.1:2947", timeout: float = 10.0) -> Iterator[str]:
    """gpsd's JSON reports, one per line, from a gpsd at ``HOST:PORT``."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"gpsd address {address!r} is not HOST:PORT")
    with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout) as sock:
        sock.sendall(b'?WATCH={"enable":true,"json":true}\n')
        sock.settimeout(None)
        yield from _split_lines(iter(lambda: sock.recv(65536), b""))


def _split_lines(chunks: Iterator[bytes]) -> Iterator[str]:
    pending = b""
    for chunk in chunks:
        pending += chunk
        *lines, pending = pending.split(b"\n")
        for line in lines:
            yield line.decode("ascii", errors="replace").rstrip("\r")
        if len(pending) > 1 << 16:  # no newline in 64 KiB: noise
            pending = b""
    if pending:
        yield pending.decode("ascii", errors="replace")
