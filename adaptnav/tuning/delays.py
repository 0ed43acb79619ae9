"""The time offset between two sensors' stamps, from the phase of their cross-spectrum.

Two sensors on one vehicle observe the same motion s(t) of each axis with independent errors
(ch. 2: the book's independent channels). A sensor whose stamps are late by ``d`` (transport latency,
unsynchronised clocks, a filter inside the sensor) reports at its stamp t the value the motion had at
t - d. Between a reference x and another sensor y the cross-spectrum then carries a linear phase:

    S_xy(f) = E[X(f) Y*(f)] = S_s(f) e^{i omega d},     omega = 2 pi f,

while the errors, independent of each other, add no phase of their own: they only lower the
coherence. The delay is the slope of that phase (the generalized cross-correlation of Knapp and
Carter, 1976), fitted by weighted least squares over the frequencies where the channels are coherent;
its standard error follows from the variance of a cross-spectral phase estimated from K averaged
segments, var(phi) = (1 - g^2) / (2 K g^2) (Bendat and Piersol, Random Data, 9.52), g^2 the coherence.

Channels of different kinds are brought to one kind first, so that their phases compare: a position is
differenced twice (second central difference, phase pi like (i omega)^2), a velocity once (central
difference, phase pi/2 like i omega), an acceleration not at all. This also whitens the steep spectra
of the motion (2.35)-(2.39), so that a Hann window's leakage does not carry the phase of the strong
low frequencies into the rest. An accelerometer's sample is its mean over the interval since its
previous one (2.72): its time is that interval's midpoint.

:class:`PairSpectrum` takes both sensors' samples as they come, cuts time into Hann windows of 128
intervals of the slower sensor with half overlap, takes each sensor's Fourier sums at its own sample
times (a non-uniform DFT: no interpolation, whose phase error would be one of its own), and keeps
exponentially forgotten sums of the windows' auto- and cross-spectra: bounded memory and O(1) work
per sample.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

SEGMENT = 128
"""Grid points per Welch segment (half overlap)."""
MEMORY = 256.0
"""Segments the sums remember (exponential forgetting): a clock offset that drifts is followed."""
MIN_SEGMENTS = 32
"""Segments behind an estimate before it is given at all."""
SEARCH_LIMIT = 0.5
"""Largest offset looked for (s), and at most a quarter of a segment."""
MIN_COHERENCE = 0.05
"""Frequencies whose bias-corrected coherence is below this carry no usable phase."""
GAP_INTERVALS = 2.5
"""A grid point whose neighbouring samples of either sensor are further apart than this many of its
sample intervals lies in a gap: the segment being filled starts again after it."""
MAX_POINTS = 1 << 17
"""Points a stream keeps for the windows still to come (a bound on memory, whatever the rates)."""
SE_FACTOR = math.sqrt(1.0 + 2.0 * ((2.0 / 3.0) ** 2 + (1.0 / 6.0) ** 2))
"""The phase-slope SE's widening by the correlation of a Hann window's neighbouring bins (2/3 and 1/6
for white data, Harris 1978): the weighted slope over correlated bins has the variance of independent
ones times about 1 + 2 (rho_1^2 + rho_2^2)."""


@dataclass(frozen=True)
class DelayEstimate:
    """The delay of y's stamps against x's (s; positive: y's stamps are late), its standard error and
    the effective number of segments behind it."""

    value: float
    se: float
    segments: float


class _Stream:
    """One sensor's samples as acceleration-like values at their times, kept for the segments that
    still need them."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.raw: deque[tuple[float, np.ndarray]] = deque(maxlen=3)
        self.points: deque[tuple[float, np.ndarray]] = deque(maxlen=MAX_POINTS)
        self.intervals: list[float] = []
        self.last_stamp: float | None = None

    def add(self, stamp: float, value: np.ndarray) -> None:
        t = stamp
        if self.last_stamp is not None:
            interval = stamp - self.last_stamp
            if len(self.intervals) < 32:
                self.intervals.append(interval)
            if self.kind == "acceleration":
                t = stamp - 0.5 * interval  # the interval mean belongs to the interval's midpoint (2.72)
        elif self.kind == "acceleration":
            self.last_stamp = stamp
            return  # the first mean's interval is unknown
        self.last_stamp = stamp
        point = _acceleration_like(self.raw, t, value, self.kind)
        if point is not None:
            self.points.append(point)

    @property
    def interval(self) -> float | None:
        return float(np.median(self.intervals)) if len(self.intervals) >= 8 else None

    def newest(self) -> float:
        return self.points[-1][0] if self.points else -math.inf

    def window(self, t0: float, t1: float, gap: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The points in [t0, t1) (times, values), None when a gap lies in it; drops the points before t0."""
        while self.points and self.points[0][0] < t0:
            self.points.popleft()
        chosen = [p for p in self.points if p[0] < t1]
        if len(chosen) < 4:
            return None
        times = np.array([p[0] for p in chosen])
        edges = np.concatenate(([t0], times, [t1]))
        if np.max(np.diff(edges)) > gap:
            return None
        return times, np.array([p[1] for p in chosen])


def _acceleration_like(raw: deque[tuple[float, np.ndarray]], t: float, value: np.ndarray,
                       kind: str) -> tuple[float, np.ndarray] | None:
    """The newest sample as an acceleration-like point: a position's second difference and a
    velocity's central difference at the middle of its last three samples (phase of (i omega)^n, n the
    differences), an acceleration as it is."""
    if kind == "acceleration":
        return t, value
    raw.append((t, value))
    if len(raw) < 3:
        return None
    (ta, a), (tb, b), (tc, c) = raw
    if kind == "velocity":
        return tb, (c - a) / (tc - ta)
    return tb, 2.0 * ((c - b) / (tc - tb) - (b - a) / (tb - ta)) / (tc - ta)


class PairSpectrum:
    """The cross-spectrum of a reference sensor x and another sensor y, accumulated as they come.

    Segments are windows of ``segment`` intervals of the slower sensor, with half overlap; each
    sensor's points in a window enter a Hann-weighted Fourier sum at their own times (a non-uniform
    DFT: no interpolation, so no phase error of one), at the window's harmonics below the slower
    sensor's Nyquist frequency."""

    def __init__(self, kind_x: str, kind_y: str, axes: int, segment: int = SEGMENT, memory: float = MEMORY,
                 min_segments: int = MIN_SEGMENTS) -> None:
        self.min_segments = min_segments
        self.kinds = (kind_x, kind_y)
        self.axes = axes
        self.segment = segment
        self.forget = 1.0 - 1.0 / memory
        self.streams = (_Stream(kind_x), _Stream(kind_y))
        self.step: float | None = None
        self.t0: float | None = None
        bins = int(0.8 * segment / 2)
        self.harmonics = np.arange(1, bins + 1)
        self.sxy = np.zeros((axes, bins), dtype=complex)
        self.sxx = np.zeros((axes, bins))
        self.syy = np.zeros((axes, bins))
        self.weight = 0.0
        self.weight2 = 0.0
        self.segments = 0

    def add(self, which: int, stamp: float, value: tuple[float, ...]) -> bool:
        """A sample of x (``which`` 0) or y (1); True when a new segment entered the sums."""
        self.streams[which].add(stamp, np.asarray(value, dtype=float))
        if self.step is None and not self._start():
            return False
        return self._advance()

    @property
    def length(self) -> float:
        assert self.step is not None
        return self.segment * self.step

    @property
    def omega(self) -> np.ndarray:
        return 2.0 * np.pi * self.harmonics / self.length

    def _start(self) -> bool:
        intervals = [s.interval for s in self.streams]
        if None in intervals or not all(s.points for s in self.streams):
            return False
        self.step = max(i for i in intervals if i is not None)
        self.t0 = max(s.points[0][0] for s in self.streams)
        return True

    def _advance(self) -> bool:
        assert self.step is not None and self.t0 is not None
        added = False
        length = self.length
        while self.t0 + length <= min(s.newest() for s in self.streams):
            t0, t1 = self.t0, self.t0 + length
            self.t0 = t0 + 0.5 * length
            parts = [s.window(t0, t1, GAP_INTERVALS * (s.interval or self.step)) for s in self.streams]
            if parts[0] is None or parts[1] is None:
                continue
            self._accumulate(t0, parts[0], parts[1])
            added = True
        return added

    def _transform(self, t0: float, part: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """Hann-weighted Fourier sums of one sensor's points in a window: axes x harmonics."""
        times, values = part
        u = (times - t0) / self.length
        spacing = np.gradient(times) if times.size > 1 else np.ones(1)
        weights = (np.sin(np.pi * u) ** 2 * spacing)[:, None]
        centred = values - np.average(values, axis=0, weights=weights[:, 0])
        phases = np.exp(-2j * np.pi * np.outer(u, self.harmonics))
        return (phases.T @ (centred * weights)).T

    def _accumulate(self, t0: float, x: tuple[np.ndarray, np.ndarray], y: tuple[np.ndarray, np.ndarray]) -> None:
        fx, fy = self._transform(t0, x), self._transform(t0, y)
        f = self.forget
        self.sxy = f * self.sxy + fx * np.conj(fy)
        self.sxx = f * self.sxx + np.abs(fx) ** 2
        self.syy = f * self.syy + np.abs(fy) ** 2
        self.weight = f * self.weight + 1.0
        self.weight2 = f * f * self.weight2 + 1.0
        self.segments += 1

    @property
    def effective_segments(self) -> float:
        """Effectively independent segments behind the sums (forgetting weights; half overlap)."""
        if self.weight2 <= 0.0:
            return 0.0
        return self.weight**2 / self.weight2 / OVERLAP_REDUNDANCY

    def estimate(self, max_delay: float = SEARCH_LIMIT) -> DelayEstimate | None:
        """The delay of y against x from the sums, or None before ``min_segments`` or without a
        coherent frequency."""
        if self.segments < self.min_segments or self.step is None:
            return None
        k = self.effective_segments
        omega = self.omega
        with np.errstate(divide="ignore", invalid="ignore"):
            coherence = np.nan_to_num(np.abs(self.sxy) ** 2 / (self.sxx * self.syy))
        corrected = np.clip((coherence * k - 1.0) / (k - 1.0), 0.0, 0.999)
        usable = corrected > MIN_COHERENCE
        if not usable.any():
            return None
        weight = np.where(usable, 2.0 * k * corrected / (1.0 - corrected), 0.0)
        delay = _coarse(self.sxy, weight, omega, min(max_delay, 0.25 * self.length), self.step)
        information = float(np.sum(weight * omega[None, :] ** 2))
        for _ in range(3):
            residual = np.angle(self.sxy * np.exp(-1j * omega[None, :] * delay))
            delay += float(np.sum(weight * omega[None, :] * residual)) / information
        residual = np.angle(self.sxy * np.exp(-1j * omega[None, :] * delay))
        bins = int(usable.sum())
        # phases that scatter more than their weights say (few segments, coherence overestimated) widen the SE
        scatter = float(np.sum(weight * residual**2)) / (bins - 1) if bins > 1 else 1.0
        se = SE_FACTOR * math.sqrt(max(scatter, 1.0) / information)
        return DelayEstimate(delay, se, k)


OVERLAP_REDUNDANCY = 1.0 / 0.95
"""Half-overlapped Hann segments: K of them average like about 0.95 K independent ones (Welch, 1967)."""


def _coarse(sxy: np.ndarray, weight: np.ndarray, omega: np.ndarray, limit: float, step: float) -> float:
    """The delay within +-limit that best aligns the coherent phases (the peak of the weighted,
    phase-normalised cross-correlation), on a grid fine enough for the refinement to converge."""
    grid_step = step / 16.0
    candidates = np.arange(-limit, limit + grid_step / 2, grid_step)
    unit = np.where(np.abs(sxy) > 0, sxy / np.maximum(np.abs(sxy), 1e-300), 0.0)
    weighted = (weight * unit).sum(axis=0)
    score = np.real(np.exp(-1j * np.outer(candidates, omega)) @ weighted)
    return float(candidates[int(np.argmax(score))])
