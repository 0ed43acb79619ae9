"""The synthetic fleet's sensors and sample times, shared by the publishers and the benchmark."""

from __future__ import annotations

SENSORS = (("gps", "position"), ("dvl", "velocity"), ("baro", "position"))
"""Per vehicle: a position meter, a velocity meter and a second position meter."""


def sample_time(t0: float, k: int, rate: float, j: int) -> float:
    """The time of sample ``k`` of sensor ``j`` (sensors a tenth of a millisecond apart), computed the same
    way by the publisher and by the benchmark, so that an estimate's ``t`` names its sample exactly."""
    return t0 + k / rate + j * 1e-4
