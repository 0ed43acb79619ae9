"""Where an adapter's samples go: onto Zenoh as a live sensor, or into a wire-v1 MCAP recording.

:class:`ZenohSink` declares each sensor's liveliness token before its first sample and puts every
sample on ``<prefix>/<vehicle>/sensor/<sensor>`` (congestion control BLOCK), paced by the sample
times (``speed`` 1: as they were taken; 0: as fast as possible; live sources need no pacing).
:class:`McapSink` writes a recording whose ``log_time`` and ``publish_time`` are the sample time,
as for a simulated recording, so that ``adaptnav replay`` runs the estimator over it.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Protocol

from adaptnav.io.mcap.recording import RecordingWriter, seconds_to_ns
from adaptnav.io.zenoh.publisher import Pacer, WirePublisher
from adaptnav.io.zenoh.security import SecuritySettings
from adaptnav.types import SensorSample
from adaptnav.wire.encode import encode_sample
from adaptnav.wire.keys import topic


class SampleSink(Protocol):
    def send(self, sensor: str, sample: SensorSample) -> None: ...
    def close(self) -> None: ...


class ZenohSink:
    """Samples of one vehicle's sensors, live on Zenoh."""

    def __init__(self, connect: str, vehicle: str, prefix: str = "adaptnav", speed: float = 0.0,
                 security: SecuritySettings | None = None) -> None:
        topic(prefix, vehicle, "estimate")  # ValueError on a bad prefix or vehicle name
        self.vehicle = vehicle
        self.sent = 0
        self._pacer = Pacer(speed)
        self._publisher = WirePublisher(connect, prefix, security)

    def send(self, sensor: str, sample: SensorSample) -> None:
        self._pacer.wait(sample.t)
        self._publisher.set_alive(self.vehicle, sensor, True)
        self._publisher.put(topic(self._publisher.prefix, self.vehicle, "sensor", sensor), encode_sample(sample))
        self.sent += 1

    def close(self) -> None:
        self._publisher.close()


class McapSink:
    """Samples of one vehicle's sensors, into a recording (axis names in its metadata)."""

    def __init__(self, path: str | os.PathLike[str], vehicle: str, axes: Sequence[str] | None = None,
                 prefix: str = "adaptnav") -> None:
        topic(prefix, vehicle, "estimate")
        self.vehicle, self.prefix = vehicle, prefix
        self.sent = 0
        self._writer = RecordingWriter(path, axes={vehicle: list(axes)} if axes else None)

    def send(self, sensor: str, sample: SensorSample) -> None:
        t_ns = seconds_to_ns(sample.t)
        self._writer.write(topic(self.prefix, self.vehicle, "sensor", sensor), encode_sample(sample), t_ns, t_ns)
        self.sent += 1

    def close(self) -> None:
        self._writer.close()
