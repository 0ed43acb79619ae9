"""Each sensor's time offset against the vehicle's time reference, learned online and retuned by the
same significance rule as the spectral parameters.

Every pair of sensors fast enough to show a delay keeps :class:`~adaptnav.tuning.delays.PairSpectrum`
sums of their samples at their own stamps, at the :data:`RESOLUTIONS`. The time reference is the
sensor the settings name (``time_reference``), else the most precise: the one whose white level,
brought to acceleration units at 1 Hz (a position's sigma2 omega^4, a velocity's sigma2 omega^2,
(2.62)), is lowest when the first estimate is ready; it stays the reference from then on. Each
pair's phase slope is the difference of its two sensors' offsets; the offsets against the reference
follow from all pairs at once by weighted least squares (:func:`offsets`: an accelerometer whose own
pair with a position reference is weak is placed through a second accelerometer), plus the
reference's own configured offset.

A new offset is proposed when it differs from the one in use by more than ``z_retune`` standard
errors, or a learned one is known at least twice as precisely now, and by more than
:data:`MIN_DELAY_CHANGE`. A pair is looked at on the spectral fits' schedule: when its segments
have grown by ``fit_growth`` since the last look, or by :data:`MAX_LOOK_SEGMENTS` (each look is a
test: looking at every new segment would multiply the chance of a false offset).
Its SE must be below :data:`MAX_SE_SHARE` of the sensor's sample interval.
"""

from __future__ import annotations

import math

import numpy as np

from adaptnav.models.state import DELAY, ParamState
from adaptnav.settings.tuning import TuningSettings
from adaptnav.tuning.delays import DelayEstimate, PairSpectrum
from adaptnav.tuning.seam import ParamProposal

RESOLUTIONS = ((32, 16), (128, 32))
"""(intervals per Welch segment, segments before an estimate) of the two spectra every pair keeps: the
short segments give a first estimate within seconds (a 10 s recording at 50 Hz holds 30 of them), the
long ones, used once they are ready, reach the low frequencies where a position meter's phase lies
(a pair with a position meter keeps only the long ones)."""
MAX_INTERVAL = 0.5
"""Sensors sampled more sparsely than this (s) take no part: a Welch segment of 128 of their intervals
would take minutes, and their phase could not show milliseconds."""
MIN_DELAY_CHANGE = 2e-4
"""The smallest change of an offset worth a retune (s); above it the significance test alone decides."""
MAX_SE_SHARE = 0.1
"""An offset whose SE exceeds this share of its sensor's sample interval is not proposed: the phases
that carry it are too weak to rule out a slope off by a whole cycle at some frequency."""
REFRESH_SHARE = 0.5
"""A learned offset is also replaced when a new estimate's SE is below this share of its own."""
MAX_LOOK_SEGMENTS = 128
"""New segments of a pair after which it is looked at whatever its growth."""
PRECISION_OMEGA = 2.0 * math.pi
"""The angular frequency (1 Hz) at which sensors' white levels are compared to choose the reference."""
_ORDER = {"position": 4, "velocity": 2, "acceleration": 0}
"""The power of omega that brings a kind's white level to acceleration units."""


def acceleration_level(kind: str, sigma2: float) -> float:
    """A white level of a sensor of ``kind`` as an acceleration spectral level at :data:`PRECISION_OMEGA`."""
    return sigma2 * PRECISION_OMEGA ** _ORDER[kind]


class DelayLearner:
    """The time offsets of one vehicle's sensors (see the module docstring)."""

    def __init__(self, settings: TuningSettings) -> None:
        self.settings = settings
        self.reference: str | None = settings.time_reference
        self.kinds: dict[str, str] = {}
        self.intervals: dict[str, float] = {}
        self._last: dict[str, float] = {}
        self.pairs: dict[tuple[str, str], tuple[PairSpectrum, ...]] = {}
        self._looked: dict[tuple[str, str], int] = {}
        """pair -> its spectra's segments, summed, at its last look."""
        self.pair_estimates: dict[tuple[str, str], DelayEstimate] = {}
        """(x, y) -> y's offset against x's, from their pair's latest look."""
        self.estimates: dict[str, DelayEstimate] = {}
        """sensor -> its latest estimated offset against the reference (the reference's own excluded)."""

    def observe(self, sensor: str, kind: str, stamp: float, value: tuple[float, ...],
                params: ParamState) -> ParamProposal | None:
        """One sample (used or left out) at its original stamp; a proposal when an offset is due for a
        retune."""
        if sensor not in self.kinds:
            self.kinds[sensor] = kind
        previous = self._last.get(sensor)
        self._last[sensor] = stamp
        if previous is not None and sensor not in self.intervals and stamp > previous:
            self.intervals[sensor] = stamp - previous
            self._pair_up(sensor, len(value))
        proposal = None
        for key, spectra in self.pairs.items():
            if sensor not in key:
                continue
            which = key.index(sensor)
            added = [spectrum.add(which, stamp, value) for spectrum in spectra]
            if any(added):
                proposal = self._look(key, spectra, params) or proposal
        return proposal

    def _pair_up(self, sensor: str, axes: int) -> None:
        if self.intervals[sensor] > MAX_INTERVAL:
            return
        for other, interval in self.intervals.items():
            if other != sensor and interval <= MAX_INTERVAL:
                x, y = sorted((sensor, other))
                # a position meter's phase lies at the lowest frequencies, which short segments miss
                resolutions = RESOLUTIONS[1:] if "position" in (self.kinds[x], self.kinds[y]) else RESOLUTIONS
                self.pairs[(x, y)] = tuple(PairSpectrum(self.kinds[x], self.kinds[y], axes, segment=segment,
                                                        min_segments=least) for segment, least in resolutions)

    def _choose_reference(self, params: ParamState) -> str | None:
        candidates = [s for s in self.intervals if s in params.sensors and self.intervals[s] <= MAX_INTERVAL]
        if not candidates:
            return None
        return min(candidates, key=lambda s: acceleration_level(self.kinds[s], params.sensors[s][0].sigma2))

    def _look(self, key: tuple[str, str], spectra: tuple[PairSpectrum, ...],
              params: ParamState) -> ParamProposal | None:
        segments = sum(s.segments for s in spectra)
        last = self._looked.get(key)
        if last is not None and segments < min(last * self.settings.fit_growth, last + MAX_LOOK_SEGMENTS):
            return None
        # the longest segments ready: they reach the lowest frequencies
        estimate = next((e for e in (s.estimate() for s in reversed(spectra)) if e is not None), None)
        if estimate is None:
            return None
        self._looked[key] = segments
        self.pair_estimates[key] = estimate
        if self.reference is None:
            self.reference = self._choose_reference(params)
        reference = self.reference
        if reference is None or reference not in params.sensors:
            return None
        self.estimates = {s: e for s, e in offsets(self.pair_estimates, reference).items() if s in params.sensors}
        best: tuple[float, str] | None = None
        for sensor, e in self.estimates.items():
            if e.se > MAX_SE_SHARE * self.intervals[sensor]:
                continue  # a phase slope this uncertain may have slipped by a cycle
            change = abs(params.delay(reference) + e.value - params.delay(sensor))
            in_use_se = params.se.get((sensor, DELAY), (math.inf,))[0]
            better = e.se < REFRESH_SHARE * in_use_se and in_use_se < math.inf  # (a learned value known better now)
            if change > MIN_DELAY_CHANGE and (change > self.settings.z_retune * e.se or better):
                z = change / e.se
                best = max(best, (z, sensor)) if best else (z, sensor)
        if best is None:
            return None
        sensor = best[1]
        e = self.estimates[sensor]
        return _proposal(sensor, params.delay(reference) + e.value, e, reference, params)


def offsets(pairs: dict[tuple[str, str], DelayEstimate], reference: str) -> dict[str, DelayEstimate]:
    """Every sensor's offset against ``reference`` from the pairs' offsets (key (x, y): y's against
    x's), by weighted least squares over the graph of pairs: d_y - d_x = d_xy, d_reference = 0; only
    the sensors a chain of pairs joins to the reference. Its SE from the normal equations (pairs that
    share a sensor are taken as independent)."""
    joined = {reference}
    grew = True
    while grew:
        grew = False
        for x, y in pairs:
            if (x in joined) != (y in joined):
                joined |= {x, y}
                grew = True
    names = sorted(joined - {reference})
    if not names:
        return {}
    index = {name: i for i, name in enumerate(names)}
    rows, rhs, weights, segments = [], [], [], []
    for (x, y), e in pairs.items():
        if x not in joined or y not in joined or not e.se > 0.0:
            continue
        row = np.zeros(len(names))
        if x != reference:
            row[index[x]] -= 1.0
        if y != reference:
            row[index[y]] += 1.0
        rows.append(row)
        rhs.append(e.value)
        weights.append(1.0 / e.se**2)
        segments.append(e.segments)
    A, b, w = np.array(rows), np.array(rhs), np.array(weights)
    normal = A.T @ (w[:, None] * A)
    covariance = np.linalg.inv(normal)
    solution = covariance @ (A.T @ (w * b))
    n = min(segments)
    return {name: DelayEstimate(float(solution[i]), float(math.sqrt(covariance[i, i])), n)
            for name, i in index.items()}


def _proposal(sensor: str, delay: float, estimate: DelayEstimate, reference: str, params: ParamState) -> ParamProposal:
    """The offset ``delay`` of ``sensor``, with its standard error and evidence."""
    axes = len(params.sensors[sensor])
    evidence = {"test": "cross-spectral phase", "reference": reference, "delay": delay, "se": estimate.se,
                "segments": estimate.segments, "in_use": params.delay(sensor)}
    reason = f"time offset of {sensor}: {delay * 1e3:.2f} ms (SE {estimate.se * 1e3:.2f} ms) against {reference}"
    return ParamProposal(delays={sensor: delay}, se={(sensor, DELAY): (estimate.se,) * axes},
                         n={(sensor, DELAY): int(estimate.segments)}, reason=reason, evidence=evidence)
