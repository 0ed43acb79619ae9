"""Structured logs of the long-running commands (``serve``, ``record``): text or JSON lines on stderr.

JSON lines carry ``ts`` (UTC, ISO 8601), ``level``, ``logger``, ``msg`` and any structured record
passed as ``extra={"health": {...}}`` (the daemon's health summaries), so a log collector can
index them without parsing prose.
"""

from __future__ import annotations

import json
import logging
import sys
from datetime import UTC, datetime

_STRUCTURED = ("health", "event")
"""``extra`` keys copied into a JSON log line."""


class JsonFormatter(logging.Formatter):
    """One JSON object per line."""

    def format(self, record: logging.LogRecord) -> str:
        line = {
            "ts": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname.lower(),
            "logger": record.name,
            "msg": record.getMessage(),
        }
        for key in _STRUCTURED:
            if hasattr(record, key):
                line[key] = getattr(record, key)
        if record.exc_info:
            line["exc"] = self.formatException(record.exc_info)
        return json.dumps(line, default=str)


def setup_logging(fmt: str = "text", level: str = "info") -> None:
    """Send the ``adaptnav`` loggers to stderr in ``fmt`` (``text`` or ``json``) at ``level``."""
    handler = logging.StreamHandler(sys.stderr)
    if fmt == "json":
        handler.setFormatter(JsonFormatter())
    else:
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger("adaptnav")
    root.handlers[:] = [handler]
    root.setLevel(level.upper())
    root.propagate = False
