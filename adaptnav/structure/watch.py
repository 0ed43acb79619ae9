"""What the fault-detection policy knows of one sensor: its tests' states, its status, its thresholds.

The *signal* part (:class:`Signal`, immutable values) is what judging a sample changes; the vehicle
keeps it to go back in time with its reorder history. The *status* (in use or in quarantine, why,
since when, a decision waiting for the sensor's next sample) is never taken back, like the vehicle's
own record of an isolated sensor: a decision stays made.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

from adaptnav.settings.structure import StructureSettings
from adaptnav.structure import thresholds as th
from adaptnav.structure.detectors import cusum, scale, stuck, window
from adaptnav.types import Event


class Signal(NamedTuple):
    """The states of one sensor's own tests, on its innovations in the vehicle's filter."""

    scale: scale.Scale
    window: window.Window
    stuck: stuck.Stuck
    cusum: cusum.Cusum
    """Mean-shift CUSUM: for a sensor nothing can be compared with."""
    period: float = 0.0
    """Its sample period as learned from on-grid intervals (:mod:`.detectors.timing`; 0: unknown)."""


def fresh_signal(axes: int, level: scale.Scale | None = None, period: float = 0.0) -> Signal:
    return Signal(level if level is not None else scale.initial(axes), window.EMPTY, stuck.EMPTY,
                  cusum.initial(axes), period)


class Thresholds(NamedTuple):
    """One sensor's test thresholds for its sample rate, its number of partners and axes."""

    k: float
    """CUSUM reference value (half the shift it is tuned to)."""
    pair_h: float
    """CUSUM threshold of the sensor's stream in each of its pairs."""
    own_h: float
    """CUSUM threshold on its innovations in the vehicle's filter (lone sensor, quarantine)."""
    spike: float
    """|z| beyond which a single sample is an outlier."""
    window: float
    """Sliding-window NIS threshold."""
    rate: float
    """The sample rate (Hz) they were derived for."""
    partners: int


CONFLICT_SIGMAS = 4.0
"""How many standard deviations of the difference of two sensors' NIS sums (no fault) the faulty
one's must exceed the other's by before a conflict is resolved in the other's favour."""


def conflict_margin(n: int, axes: int) -> float:
    """The margin for sums of ``n`` samples: under no fault each sum is chi2(n axes) (variance 2 n axes),
    so their difference has standard deviation 2 sqrt(n axes)."""
    return CONFLICT_SIGMAS * 2.0 * (n * axes) ** 0.5


def derive(settings: StructureSettings, rate: float, partners: int, axes: int) -> Thresholds:
    """Thresholds for ``rate`` samples per second on ``axes`` axes, the sensor compared with
    ``partners`` others: each test's share of the stated false-alarm rate
    (:data:`~adaptnav.structure.thresholds.BUDGET`) becomes its ARL or per-sample probability."""
    f = th.quantized_rate(rate)
    lam = settings.false_alarms_per_hour
    k = 0.5 * settings.cusum_shift
    dof = th.ewma_dof(settings.scale_memory)
    # A pair's alarm can isolate both its sensors: each of the sensor's pairs gets an equal part of
    # the pairs' share, and that part is split between the pair's two streams.
    per_stream = lam * th.BUDGET["pairs"] / (2.0 * max(partners, 1))
    pair_h = th.cusum_threshold(k, axes * th.arl_samples(per_stream, f), dof)
    own_h = th.cusum_threshold(k, axes * th.arl_samples(lam * th.BUDGET["lone"], f), dof)
    per_sample = 1.0 / (f * th.SECONDS_PER_HOUR)
    spike = th.spike_threshold(lam * th.BUDGET["spike"] * per_sample / axes, dof)
    c = th.window_threshold(lam * th.BUDGET["nis"] * per_sample, settings.nis_window, axes, dof)
    return Thresholds(k, pair_h, own_h, spike, c, f, partners)


@dataclass
class SensorWatch:
    """One sensor of one vehicle, as the policy follows it."""

    name: str
    kind: str
    axes: int
    signal: Signal
    isolated: bool = False
    cause: str = ""
    """The code of the test that isolated it."""
    isolated_at: float | None = None
    isolation_onset: float | None = None
    """The onset of the fault it was isolated for."""
    agree_since: float | None = None
    """In quarantine: since when it agrees with the estimate."""
    pending: tuple[float, tuple[Event, ...], float] | None = None
    """An isolation decided while judging another sample: (onset, events, time of the decision),
    applied at the sensor's next sample after that time."""
    conflict: tuple[str, ...] = ()
    """The sensors of the unresolved conflict it was isolated in."""
    conflict_nis: tuple[float, int] = (0.0, 0)
    """In an unresolved conflict: the sum of its squared normalised innovations against the memory of
    the conflict's pair, and their number (the evidence of :func:`conflict_margin`)."""
    pair_since: float | None = None
    """In an unresolved conflict: since when the conflict's pair (both sensors) is consistent again."""
    last_t: float | None = None
    """The time of the newest of its samples judged (an older or equal one is judged again, in a
    rewind: it decides nothing new)."""
    lone_alarm_t: float | None = None
    """When the last alarm about it, while nothing could be compared with it, was raised (such an
    alarm is said at most once per ``readmit_after``)."""
    thresholds: Thresholds | None = field(default=None, repr=False)

    def thresholds_for(self, settings: StructureSettings, rate: float, partners: int) -> Thresholds:
        """The thresholds for this rate and number of partners (derived again when either changes)."""
        current = self.thresholds
        if current is None or current.partners != partners or current.rate != th.quantized_rate(rate):
            current = self.thresholds = derive(settings, rate, partners, self.axes)
        return current

    def status(self) -> dict[str, Any]:
        """Plain data of the status (the part that is never taken back)."""
        return {"isolated": self.isolated, "cause": self.cause, "isolated_at": self.isolated_at,
                "isolation_onset": self.isolation_onset,
                "agree_since": self.agree_since, "conflict": list(self.conflict),
                "last_t": self.last_t, "conflict_nis": list(self.conflict_nis), "pair_since": self.pair_since,
                "lone_alarm_t": self.lone_alarm_t,
                "pending": None if self.pending is None else [self.pending[0], [list(e) for e in self.pending[1]],
                                                              self.pending[2]]}
