"""Cross-spectral matrices of the detrended cell channels, accumulated online (Welch's method).

The cell means of one channel set (every axis at once) enter a pyramid of levels: level 0 holds the
base cells of length T, level j the means of 4^j of them (cell length 4^j T). Each level cuts its
detrended series (12.5) into Hann-tapered segments of :data:`SEGMENT` cells overlapping by half,
and keeps, per axis, the exponentially weighted sum of the periodogram matrices
I(w_j) = Y_j Y_j^H / sum(w^2) at a band of Fourier bins. The bands of the levels tile the frequency
axis without overlap, so no frequency is counted twice: the highest frequencies come from the base
cells' short segments (they track a change fast), the lowest from long cells (they see slow error
components and the motion, and remember long). Each level forgets with its own time constant,
``memory`` of its own segments.

Work per cell is O(1) amortised (one FFT of a 64-cell segment every 32 cells of a level, and 4^-j of
that for level j); memory is bounded (a 65-cell buffer and the matrices of a fixed band per level).

The periodogram ordinates of one segment are correlated (adjacent Hann bins by 2/3 in amplitude) and
so are overlapping segments (1/3): :func:`inflation` is the factor by which their count overstates the
information, used to weigh the Whittle likelihood and its standard errors honestly.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np

SEGMENT = 64
"""Cells per segment (of every level)."""
HOP = SEGMENT // 2
"""Segments start every HOP cells (half overlap)."""
DECIMATION = 4
"""Base cells per cell of the next level."""
MAX_LEVELS = 8
LOW_BIN = 4
"""The lowest bin of every level (bins 0-3 hold the unknown constants and their taper leakage)."""
FINEST_BINS = np.arange(LOW_BIN, SEGMENT // 2)
"""Bins of level 0, up to just below the Nyquist frequency."""
COARSER_BINS = np.arange(LOW_BIN, LOW_BIN * DECIMATION)
"""Bins of the other levels: their band ends where the finer level's begins."""


def hann() -> np.ndarray:
    """The periodic Hann taper of :data:`SEGMENT` points."""
    return 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(SEGMENT) / SEGMENT)


_TAPER = hann()
_TAPER_POWER = float((_TAPER**2).sum())


def level_bins(level: int) -> np.ndarray:
    return FINEST_BINS if level == 0 else COARSER_BINS


def level_omega(level: int) -> np.ndarray:
    """Frequencies (radians per cell of the level) of a level's bins."""
    return 2.0 * np.pi * level_bins(level) / SEGMENT


@cache
def _correlation_sums(level: int) -> tuple[float, float]:
    """Mean over the band's bins of sum |rho|^2 over the other bins of the same segment (incl. itself)
    and of the next segment, for white noise under the Hann taper."""
    w = _TAPER
    t = np.arange(SEGMENT)
    bins = level_bins(level)
    d = bins[:, None] - bins[None, :]
    rho0 = np.array([[abs((w * w * np.exp(2j * np.pi * k * t / SEGMENT)).sum()) for k in row] for row in d])
    overlap = w[HOP:] * w[:HOP]
    rho1 = np.array([[abs((overlap * np.exp(2j * np.pi * k * t[:HOP] / SEGMENT)).sum()) for k in row] for row in d])
    s0 = float(((rho0 / _TAPER_POWER) ** 2).sum(axis=1).mean())
    s1 = float(((rho1 / _TAPER_POWER) ** 2).sum(axis=1).mean())
    return s0, s1


def inflation(level: int, segments: float) -> float:
    """How many periodogram ordinates of a level's band count as one independent one, with
    ``segments`` (effective) overlapping segments averaged."""
    s0, s1 = _correlation_sums(level)
    pairs = max(segments - 1.0, 0.0) / max(segments, 1.0)
    return s0 + 2.0 * pairs * s1


class Level:
    """One level of the pyramid: its cell length, buffer, and the accumulated periodograms per axis."""

    def __init__(self, index: int, T: float, differenced: np.ndarray, axes: int, memory: float) -> None:
        self.index = index
        self.T = T
        self.differenced = differenced
        self.bins = level_bins(index)
        C = differenced.size
        self.P = np.zeros((self.bins.size, axes, C, C), dtype=complex)
        self.weight = 0.0
        self.weight2 = 0.0
        self.segments = 0
        """Segments ever taken (not forgotten), for the fit schedule."""
        self.forget = math.exp(-1.0 / memory) if memory > 0 and math.isfinite(memory) else 1.0
        self._buf = np.zeros((0, axes, C))
        self._since = 0
        """Cells since the buffer was last reset (a gap or a change)."""
        self._decimate = np.zeros((0, axes, C))

    @property
    def effective_segments(self) -> float:
        return self.weight * self.weight / self.weight2 if self.weight2 > 0.0 else 0.0

    def mean_periodogram(self) -> np.ndarray:
        """(bins, axes, C, C): the weighted mean periodogram."""
        return self.P / self.weight if self.weight > 0.0 else self.P

    def break_series(self) -> None:
        """A gap: the next segment starts afresh (what was accumulated stays)."""
        self._buf = self._buf[:0]
        self._since = 0
        self._decimate = self._decimate[:0]

    def clear(self) -> None:
        """Forget everything (a change of the channels' statistics)."""
        self.break_series()
        self.P = np.zeros_like(self.P)
        self.weight = self.weight2 = 0.0
        self.segments = 0

    def push(self, cells: np.ndarray) -> np.ndarray:
        """Take consecutive cells (n, axes, C); return the complete cells of the next level they make."""
        n = cells.shape[0]
        if n == 0:
            return cells
        buf = np.concatenate([self._buf, cells]) if self._buf.size else cells
        start = self._since
        self._since += n
        first = SEGMENT + 1
        # segment ends (cell counts since the reset) that fall in this chunk
        lo = max(first, start + 1)
        k0 = math.ceil((lo - first) / HOP)
        end = first + k0 * HOP
        while end <= self._since:
            stop = buf.shape[0] - (self._since - end)
            self._take(buf[stop - first: stop])
            end += HOP
        self._buf = buf[-first:]
        dec = np.concatenate([self._decimate, cells]) if self._decimate.size else cells
        whole = (dec.shape[0] // DECIMATION) * DECIMATION
        self._decimate = dec[whole:]
        if whole == 0:
            return dec[:0]
        return dec[:whole].reshape(whole // DECIMATION, DECIMATION, *dec.shape[1:]).mean(axis=1)

    def _take(self, seg: np.ndarray) -> None:
        """One segment of SEGMENT + 1 undifferenced cells (left out if its periodogram overflows)."""
        with np.errstate(all="ignore"):
            self._take_segment(seg)

    def _take_segment(self, seg: np.ndarray) -> None:
        diff = self.differenced
        y = np.where(diff[None, None, :], seg[1:] - seg[:-1], seg[1:])
        Y = np.fft.rfft(_TAPER[:, None, None] * y, axis=0)[self.bins]
        I = Y[..., :, None] * np.conj(Y[..., None, :]) / _TAPER_POWER
        if not np.all(np.isfinite(I)):
            return
        f = self.forget
        self.P = f * self.P + I
        self.weight = f * self.weight + 1.0
        self.weight2 = f * f * self.weight2 + 1.0
        self.segments += 1

    # -- persistence ---------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        return {
            "P": [self.P.real.tolist(), self.P.imag.tolist()], "weight": self.weight, "weight2": self.weight2,
            "segments": self.segments, "buf": self._buf.tolist(), "since": self._since,
            "decimate": self._decimate.tolist(),
        }

    def restore(self, snap: dict) -> None:
        axes, C = self.P.shape[1], self.P.shape[2]
        self.P = np.array(snap["P"][0], dtype=float) + 1j * np.array(snap["P"][1], dtype=float)
        self.weight, self.weight2 = float(snap["weight"]), float(snap["weight2"])
        self.segments = int(snap["segments"])
        self._buf = np.array(snap["buf"], dtype=float).reshape(-1, axes, C)
        self._since = int(snap["since"])
        self._decimate = np.array(snap["decimate"], dtype=float).reshape(-1, axes, C)


class Pyramid:
    """The levels of one channel set, fed with consecutive base cells."""

    def __init__(self, T: float, differenced: np.ndarray, axes: int, memory: float) -> None:
        self.T = T
        self.differenced = np.asarray(differenced, dtype=bool)
        self.axes = axes
        self.memory = memory
        self.levels: list[Level] = [Level(0, T, self.differenced, axes, memory)]
        self.cells = 0
        """Base cells taken since the statistics were last cleared."""

    def push(self, cells: np.ndarray) -> None:
        """Consecutive base cells (n, axes, C)."""
        self.cells += cells.shape[0]
        j = 0
        while cells.shape[0] and j < MAX_LEVELS:
            if j == len(self.levels):
                self.levels.append(Level(j, self.T * DECIMATION**j, self.differenced, self.axes, self.memory))
            cells = self.levels[j].push(cells)
            j += 1

    def break_series(self) -> None:
        for level in self.levels:
            level.break_series()

    def clear(self) -> None:
        for level in self.levels:
            level.clear()
        self.cells = 0

    def used_levels(self) -> list[Level]:
        return [level for level in self.levels if level.weight > 0.0]

    def snapshot(self) -> dict:
        return {"cells": self.cells, "levels": [level.snapshot() for level in self.levels]}

    def restore(self, snap: dict) -> None:
        self.cells = int(snap["cells"])
        self.levels = []
        for j, lsnap in enumerate(snap["levels"]):
            level = Level(j, self.T * DECIMATION**j, self.differenced, self.axes, self.memory)
            level.restore(lsnap)
            self.levels.append(level)
