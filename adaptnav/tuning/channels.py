"""The statistics of one channel set (the sensors complete together in a run of cells).

For each base cell of the set it keeps, with O(1) work per cell and bounded memory:

* the Welch pyramid of cross-spectral matrices (:mod:`.welch`), for the spectral fit;
* the highest-frequency residual of each channel, e_k (second difference of a differenced channel's
  cell means, first difference of the others), whose variance is 6 sigma2 / T or 2 sigma2 / T plus
  a little signal: the data behind the fast first guess (:mod:`.start`);
* a two-sided CUSUM per axis and channel on e_k^2 against its reference level, which says when a
  channel's noise level has stepped (a jammer, a 30x jump of sigma) and since which cell, so that the
  statistics from before the change stop counting (§12.4: retune when sigma changes).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from adaptnav.tuning.grubbs import DIFFERENCE_RHO, bartlett_factor
from adaptnav.tuning.spectra import Channel
from adaptnav.tuning.welch import HOP, Pyramid

RESIDUAL_WEIGHT = {True: 6.0, False: 2.0}
"""Var e_k = weight * sigma2 / T for white noise: second differences (1 + 4 + 1), first (1 + 1)."""
MAX_FILLED_GAP = 3
"""Gaps of up to this many cells (two missing) are filled by interpolation; longer ones break the series."""
BLOCK = 16
"""Cells taken at once for the residuals and the change detection (the detection delay is at most this)."""
RECENT = 64
"""Residuals kept per channel for the estimate after a change."""
Z_CAP = 30.0
"""A single residual moves the CUSUM by at most this many reference variances (one outlier is not a
change of level)."""


class ChangeDetector:
    """Page's two-sided CUSUM for a change of variance by ``ratio`` (and by 1/ratio) of e_k per axis and
    channel, against a reference variance learned from the data before.

    It works on blocks of cells: for a block of m residuals with mean z = mean(e^2) / V (V the reference
    variance) and nu = m / b effective samples (b: Bartlett's factor of the differencing,
    :func:`~adaptnav.tuning.grubbs.bartlett_factor`), the log-likelihood ratio of a variance r V against
    V is nu (z (1 - 1/r) - ln r) / 2, and g = max(0, g + llr) raises an alarm above ``threshold``. The
    reference is the mean of the first ``reference_cells`` residuals, then follows slowly while
    nothing is going on. With the defaults (ratio 4, threshold 16, 128 reference cells) a stationary
    channel raises about one false alarm in 10^5 cells; a 30x step of sigma is caught in one block."""

    def __init__(self, shape: tuple[int, int], ratio: float, threshold: float, reference_cells: int,
                 bartlett: np.ndarray) -> None:
        self.threshold = threshold
        self.reference_cells = reference_cells
        self.bartlett = bartlett
        self.ref = np.zeros(shape)
        self.n_ref = np.zeros(shape)
        self.g = np.zeros((2, *shape))
        """The CUSUM statistics for a rise (0) and a fall (1) of the variance."""
        self.run = np.zeros((2, *shape))
        """Cells since each statistic last left zero."""
        r = ratio
        self._a = np.array([0.5 * (1.0 - 1.0 / r), 0.5 * (1.0 - r)])[:, None, None]
        self._b = np.array([0.5 * math.log(r), -0.5 * math.log(r)])[:, None, None]
        self._armed = False

    def reset(self, ref: np.ndarray | None = None, n_ref: float = 0.0) -> None:
        self.g[:] = 0.0
        self.run[:] = 0.0
        self._armed = False
        if ref is None:
            self.ref[:] = 0.0
            self.n_ref[:] = 0.0
        else:
            self.ref = ref.copy()
            self.n_ref[:] = n_ref

    def step(self, e2: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """A block of squared residuals (m, axes, C); returns (alarm mask, cells since the change) or None."""
        m = e2.shape[0]
        if m == 0:
            return None
        mean = e2.mean(axis=0)
        if not self._armed:
            learning = self.n_ref < self.reference_cells
            total = self.n_ref + m
            self.ref = np.where(learning, (self.ref * self.n_ref + mean * m) / total, self.ref)
            self.n_ref = np.where(learning, total, self.n_ref)
            self._armed = not learning.any() and bool((self.ref > 0.0).all())
            return None
        z = np.minimum(e2 / self.ref, Z_CAP).mean(axis=0)
        nu = m / self.bartlett
        g = np.maximum(0.0, self.g + nu * (self._a * z - self._b))
        self.run = np.where(g > 0.0, self.run + m, 0.0)
        self.g = g
        fired = g > self.threshold
        quiet = ~(g > 0.0).any(axis=0)
        if quiet.any():
            self.ref = np.where(quiet, self.ref + (mean - self.ref) * (m / (4.0 * self.reference_cells)), self.ref)
        if not fired.any():
            return None
        alarm = fired.any(axis=0)
        since = np.where(fired[0], self.run[0], self.run[1])
        return alarm, since

    def snapshot(self) -> dict:
        return {"ref": self.ref.tolist(), "n_ref": self.n_ref.tolist(), "g": self.g.tolist(),
                "run": self.run.tolist(), "armed": self._armed}

    def restore(self, snap: dict) -> None:
        self.ref = np.array(snap["ref"], dtype=float)
        self.n_ref = np.array(snap["n_ref"], dtype=float)
        self.g = np.array(snap["g"], dtype=float)
        self.run = np.array(snap["run"], dtype=float)
        self._armed = bool(snap["armed"])


class ChannelSet:
    """Statistics of the cells in which exactly ``channels`` were complete, on one grid plan."""

    def __init__(self, channels: tuple[Channel, ...], T: float, axes: int, memory: float,
                 change_ratio: float, change_threshold: float, reference_cells: int) -> None:
        self.channels = channels
        self.T = T
        self.axes = axes
        C = len(channels)
        self.differenced = np.array([c.differenced for c in channels])
        self.weight = np.array([RESIDUAL_WEIGHT[bool(d)] for d in self.differenced])
        self.pyramid = Pyramid(T, self.differenced, axes, memory)
        bartlett = np.array([bartlett_factor(DIFFERENCE_RHO[2 if d else 1]) for d in self.differenced])
        self.detector = ChangeDetector((axes, C), change_ratio, change_threshold, reference_cells, bartlett)
        self._pending: list[list[list[float]]] = []
        self._spectra_pending: list[np.ndarray] = []
        self._count = 0
        self._filled = 0
        """Cells filled in by interpolation (at most :data:`MAX_FILLED_GAP` - 1 in a row)."""
        self._last_k: int | None = None
        self._history: np.ndarray | None = None
        self.recent: deque[np.ndarray] = deque(maxlen=RECENT)
        """The latest residuals e_k (axes, C)."""
        self.moments = np.zeros((axes, C, C))
        """Sum of e e^T since the statistics were last cleared."""
        self.n_moments = 0

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.channels)

    @property
    def cells(self) -> int:
        """Cells behind the statistics (since they were last cleared)."""
        return self._count

    def add(self, k: int, means: list[list[float]]) -> tuple[np.ndarray, np.ndarray] | None:
        """One cell (means[axis][channel]); returns a change alarm (mask, cells since) if one fires."""
        alarm = None
        gap = None if self._last_k is None else k - self._last_k
        if gap is not None and 1 < gap <= MAX_FILLED_GAP and self._pending:
            # a cell or two left out (a sample the structure policy did not use): filled by linear
            # interpolation rather than breaking every level's segments
            last = self._pending[-1]
            for j in range(1, gap):
                w = j / gap
                self._pending.append([[(1 - w) * x + w * y for x, y in zip(ra, rb, strict=True)]
                                      for ra, rb in zip(last, means, strict=True)])
                self._count += 1
            self._filled += gap - 1
        elif gap != 1:
            alarm = self._flush(final=True)
            self.pyramid.break_series()
            self._history = None
        self._last_k = k
        self._count += 1
        self._pending.append(means)
        if len(self._pending) >= BLOCK:
            alarm = self._flush() or alarm
        return alarm

    def _flush(self, final: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
        """Take the pending cells: residuals, change detection, and the spectra every HOP cells (all
        of them when ``final``). Values so large that their squares overflow are left out."""
        with np.errstate(all="ignore"):
            return self._take_pending(final)

    def _take_pending(self, final: bool) -> tuple[np.ndarray, np.ndarray] | None:
        if not self._pending:
            if final and self._spectra_pending:
                self.pyramid.push(np.concatenate(self._spectra_pending))
                self._spectra_pending = []
            return None
        cells = np.array(self._pending)
        self._pending = []
        if not np.all(np.isfinite(cells)):
            self.pyramid.break_series()
            self._history = None
            self._spectra_pending = []
            return None
        self._spectra_pending.append(cells)
        if final or sum(c.shape[0] for c in self._spectra_pending) >= HOP:
            self.pyramid.push(np.concatenate(self._spectra_pending))
            self._spectra_pending = []
        joined = cells if self._history is None else np.concatenate([self._history, cells])
        self._history = joined[-2:]
        if joined.shape[0] < 3:
            return None
        first = joined[1:] - joined[:-1]
        e = np.where(self.differenced[None, None, :], first[1:] - first[:-1], first[1:])
        if not np.all(np.isfinite(e * e)):
            return None
        self.recent.extend(e[-RECENT:])
        self.moments += np.einsum("nai,naj->aij", e, e)
        self.n_moments += e.shape[0]
        return self.detector.step(e * e)

    def flush(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Take the pending cells now (before a fit); returns a change alarm if one fires."""
        return self._flush(final=True)

    def clear(self, keep_recent: int = 0) -> None:
        """Forget the statistics (a change); the newest ``keep_recent`` residuals seed the new ones."""
        self._pending = []
        self._spectra_pending = []
        self._count = 0
        self.pyramid.clear()
        kept = list(self.recent)[-keep_recent:] if keep_recent > 0 else []
        self.moments = np.zeros_like(self.moments)
        self.n_moments = 0
        for e in kept:
            self.moments += e[:, :, None] * e[:, None, :]
            self.n_moments += 1
        ref = None
        if kept:
            ref = np.mean([e * e for e in kept], axis=0)
        self.detector.reset(ref, float(len(kept)))

    def residual_covariance(self) -> np.ndarray | None:
        """(axes, C, C) mean of e e^T since the last clearing, None before any."""
        if self.n_moments == 0:
            return None
        return self.moments / self.n_moments

    # -- persistence ---------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        return {
            "pyramid": self.pyramid.snapshot(), "detector": self.detector.snapshot(),
            "pending": self._pending, "spectra_pending": [c.tolist() for c in self._spectra_pending],
            "last_k": self._last_k, "history": None if self._history is None else self._history.tolist(),
            "count": self._count,
            "recent": [r.tolist() for r in self.recent],
            "moments": self.moments.tolist(), "n_moments": self.n_moments,
        }

    def restore(self, snap: dict) -> None:
        self.pyramid.restore(snap["pyramid"])
        self.detector.restore(snap["detector"])
        self._pending = [list(map(list, p)) for p in snap["pending"]]
        self._spectra_pending = [np.array(c, dtype=float) for c in snap["spectra_pending"]]
        self._last_k = snap["last_k"]
        self._count = int(snap["count"])
        self._history = None if snap["history"] is None else np.array(snap["history"], dtype=float)
        self.recent = deque((np.array(r, dtype=float) for r in snap["recent"]), maxlen=RECENT)
        self.moments = np.array(snap["moments"], dtype=float)
        self.n_moments = int(snap["n_moments"])
