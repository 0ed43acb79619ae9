"""The daemon's health summary: rates, latency, queue depth, inputs shed, rejections by code, losses.

The worker calls :meth:`HealthMonitor.processed` once per input with the time it was received
(stamped on the Zenoh thread) and the time its outputs had been handed to Zenoh; every
``interval_s`` :meth:`HealthMonitor.summary` turns the window into one JSON-able record, which the
daemon logs and publishes on ``<prefix>/_daemon/<name>/health``. Memory is bounded: a window keeps
at most :data:`MAX_LATENCIES` latencies (a uniform sample of the window beyond that).
"""

from __future__ import annotations

import random
from collections.abc import Mapping
from typing import Any

import numpy as np

MAX_LATENCIES = 100_000
"""Latencies kept per window (reservoir sampling beyond)."""


class HealthMonitor:
    """Accumulates one window of the daemon's activity (worker thread only)."""

    def __init__(self, started_ns: int) -> None:
        self._window_start = started_ns
        self._latencies: list[float] = []
        self._seen = 0
        self._inputs = 0
        self._outputs = 0
        self._rng = random.Random(0)

    def processed(self, receive_ns: int, done_ns: int, outputs: int) -> None:
        """One input whose outputs were all published at ``done_ns``."""
        self._inputs += 1
        self._outputs += outputs
        latency = (done_ns - receive_ns) / 1e9
        self._seen += 1
        if len(self._latencies) < MAX_LATENCIES:
            self._latencies.append(latency)
        else:
            k = self._rng.randrange(self._seen)
            if k < MAX_LATENCIES:
                self._latencies[k] = latency

    def summary(self, now_ns: int, counters: Mapping[str, Any]) -> dict[str, Any]:
        """The window's record, merged with the daemon's running ``counters``; starts a new window."""
        span = max((now_ns - self._window_start) / 1e9, 1e-9)
        record: dict[str, Any] = {
            "window_s": round(span, 3),
            "input_rate": round(self._inputs / span, 1),
            "output_rate": round(self._outputs / span, 1),
            "latency_ms": latency_summary(self._latencies),
            **counters,
        }
        self._window_start = now_ns
        self._latencies = []
        self._seen = self._inputs = self._outputs = 0
        return record


def latency_summary(latencies_s: list[float]) -> dict[str, float] | None:
    """p50, p99 and max of latencies in milliseconds (None without any)."""
    if not latencies_s:
        return None
    ms = np.asarray(latencies_s, dtype=np.float64) * 1e3
    p50, p99 = np.percentile(ms, [50, 99])
    return {"p50": round(float(p50), 3), "p99": round(float(p99), 3), "max": round(float(ms.max()), 3),
            "n": len(latencies_s)}


def health_line(record: Mapping[str, Any]) -> str:
    """The one-line text form of a health record, for the log."""
    latency = record.get("latency_ms")
    lat = "no input" if latency is None else f"latency p50 {latency['p50']:.2f} ms p99 {latency['p99']:.2f} ms"
    rejected = record.get("rejected_by_code") or {}
    rej = ", ".join(f"{code} {n}" for code, n in sorted(rejected.items())) or "none"
    return (f"health: {record['input_rate']:.0f} inputs/s, {record['output_rate']:.0f} outputs/s, {lat}, "
            f"queue {record.get('queue_depth', 0)} (max {record.get('queue_max', 0)}, "
            f"shed {record.get('shed', 0)}), vehicles {record.get('vehicles', 0)}, "
            f"lost {record.get('lost_samples', 0)}, rejected: {rej}"
            + (f", snapshot failures {record['snapshot_failures']}" if record.get("snapshot_failures") else ""))
