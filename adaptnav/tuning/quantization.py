"""Quantised sensor channels: detect from the data that a channel's values lie on a lattice
offset + k q, estimate the step q with its standard error, and the white-noise floor it sets.

The book (§3.8, (3.165)): level quantisation with step Delta is discrete white noise of variance
Delta^2 / 12 per sample, the equivalent white intensity sigma2 = Delta^2 T / 12 at the sample period T
(sigma2 in unit^2 s, per-sample variance sigma2 / T as in :mod:`adaptnav.models.params`). A quantised
channel's white level is never below that floor (:mod:`.quanta`, :mod:`.policy`).

:class:`LatticeDetector` watches one channel (one sensor, one axis), fed one value at a time:

* It keeps the last :attr:`~LatticeDetector.buffer` samples. Until a lattice is found it searches their
  distinct values (:func:`.lattice.find_lattice`, the evidence rule there; then the values seen twice
  or more; then :func:`.lattice.find_levels`, few coarse levels) once ``min_samples`` samples have come,
  then after 2, 4, 8, ... times as many, the interval doubling up to :data:`MAX_INTERVAL` samples:
  a search costs O(buffer), so the work is amortised O(1) per sample.
* Once found, every sample is tested against the lattice (a residual within the tolerance is a hit);
  the share of hits, forgotten over ``window`` samples, must stay at least the rule's ``min_share``
  (a spike now and then does not matter; data that leave the lattice, e.g. the odd levels of a step
  taken twice too large, drop it and the search starts again). New levels refine the fit
  (:class:`.lattice.LevelFit`, the extreme levels), which gives q and its SE.

Memory is bounded by the buffer and the fit (about 1200 floats) whatever the length of the stream.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np

from adaptnav.tuning.lattice import EXTREME_LEVELS, Lattice, LatticeRule, LevelFit, find_lattice, find_levels, residuals

MAX_INTERVAL = 2048
"""The longest interval between two searches, in samples."""
SNAPSHOT_VERSION = 2


def quantisation_variance(q: float) -> float:
    """Per-sample variance of level quantisation with step q: q^2 / 12 (3.165)."""
    return q * q / 12.0


def floor_intensity(q: float, dt: float) -> float:
    """White intensity of quantisation with step q at sample period dt: q^2 dt / 12 (3.165)."""
    return quantisation_variance(q) * dt


def floor_intensity_se(q: float, q_se: float, dt: float) -> float:
    """SE of :func:`floor_intensity` from the SE of q (delta method: d(q^2/12)/dq = q/6)."""
    return abs(q) * q_se * dt / 6.0


class QuantizationEstimate(NamedTuple):
    """A detected lattice origin + k q."""

    q: float
    se: float
    """SE of q from the level fit (inf with fewer than three levels)."""
    origin: float
    levels: int
    """Distinct levels in the fit."""
    share: float
    """Share of the recent samples on the lattice."""
    log10_evidence: float
    """log10 of the chance that a continuous channel gave the hits of the search that found it."""

    def floor_intensity(self, dt: float) -> float:
        """The white intensity of the quantisation at sample period dt, q^2 dt / 12 (3.165)."""
        return floor_intensity(self.q, dt)

    def floor_intensity_se(self, dt: float) -> float:
        """Its SE, from the SE of q."""
        return floor_intensity_se(self.q, self.se, dt)


class LatticeDetector:
    """Streaming detector of a quantised channel (module docstring); one per sensor and axis."""

    def __init__(self, rule: LatticeRule | None = None, *, min_samples: int = 64, buffer: int = 1024,
                 window: int = 256, extremes: int = EXTREME_LEVELS) -> None:
        self.rule = rule or LatticeRule()
        self.min_samples = min_samples
        self.buffer = buffer
        self.window = window
        self.extremes = extremes
        self.samples = 0
        self.nonfinite = 0
        self.searches = 0
        self.lost = 0
        """Lattices dropped because the data left them."""
        self._recent: deque[float] = deque(maxlen=buffer)
        """The latest finite samples."""
        self.run = 0
        """Samples in a row equal to the one before."""
        self.repeat_share = 0.0
        """Share of the samples equal to the one before, forgotten over ``window`` samples."""
        self._interval = min_samples
        self._next_search = min_samples
        self._clear_lattice()

    def _clear_lattice(self) -> None:
        self._q: float | None = None
        self._origin = 0.0
        self._se = math.inf
        self._share = 0.0
        self._since_lock = 0
        self._evidence = 0.0
        self._fit = LevelFit(self.extremes)

    # -- streaming -----------------------------------------------------------------------------------
    def update(self, value: float) -> bool:
        """One sample of the channel; True when the detection changed (a lattice found or dropped)."""
        self.samples += 1
        x = float(value)
        if not math.isfinite(x):
            self.nonfinite += 1
            return False
        recent = self._recent
        same = bool(recent) and recent[-1] == x
        self.run = self.run + 1 if same else 0
        self.repeat_share += (same - self.repeat_share) / self.window
        recent.append(x)
        if self._q is not None:
            return self._watch(x)
        if self.samples >= self._next_search:
            return self._search()
        return False

    def extend(self, values: np.ndarray | list[float]) -> None:
        """Samples in order."""
        for v in np.asarray(values, dtype=float).ravel().tolist():
            self.update(v)

    def _watch(self, x: float) -> bool:
        q = self._q
        assert q is not None
        u = (x - self._origin) / q
        k = math.floor(u + 0.5)
        hit = abs(u - k) <= self.rule.tolerance
        f = 1.0 - 1.0 / self.window
        self._share = f * self._share + (1.0 - f) * hit
        self._since_lock += 1
        if hit and self._fit.add(k, x):
            self._refit()
        if self._since_lock >= self.window and self._share < self.rule.min_share:
            self.lost += 1
            self._clear_lattice()
            self._interval = self.min_samples
            self._next_search = self.samples + self.min_samples
            return True
        return False

    def _refit(self) -> None:
        q, origin, se, _ = self._fit.fit()
        if math.isfinite(q) and q > 0.0:
            self._q, self._origin, self._se = q, origin, se

    def _search(self) -> bool:
        self.searches += 1
        values, counts = np.unique(np.fromiter(self._recent, dtype=float, count=len(self._recent)),
                                   return_counts=True)
        lat = find_lattice(values, self.rule, tests=2)
        if lat is None:
            lat = find_lattice(values[counts >= 2], self.rule, tests=2)
        if lat is None:
            lat = find_levels(values, counts, self.rule)
        if lat is None:
            self._interval = min(2 * self._interval, MAX_INTERVAL)
            self._next_search = self.samples + self._interval
            return False
        self._lock(lat, values)
        return True

    def _lock(self, lat: Lattice, values: np.ndarray) -> None:
        """Take the lattice ``lat`` found on the distinct ``values``: its extreme levels start the fit."""
        self._clear_lattice()
        self._q, self._origin = lat.q, lat.origin
        k, r = residuals(values, lat.q, lat.origin)
        hit = np.abs(r) <= self.rule.tolerance
        order = np.argsort(k[hit])
        kh, xh = k[hit][order], values[hit][order]
        ends = np.r_[np.arange(min(self.extremes, len(kh))), np.arange(max(len(kh) - self.extremes, 0), len(kh))]
        for i in np.unique(ends):
            self._fit.add(int(kh[i]), float(xh[i]))
        self._refit()
        self._share = lat.hits / lat.distinct
        self._evidence = lat.log10_tail

    # -- results -------------------------------------------------------------------------------------
    @property
    def detected(self) -> bool:
        """Whether the channel is on a lattice (the evidence rule passed and the data stay on it)."""
        return self._q is not None

    @property
    def step(self) -> float | None:
        """q, or None when no lattice is detected."""
        return self._q

    @property
    def step_se(self) -> float | None:
        """SE of q, or None when no lattice is detected."""
        return self._se if self._q is not None else None

    def estimate(self) -> QuantizationEstimate | None:
        """The detected lattice with its step's SE, or None."""
        if self._q is None:
            return None
        return QuantizationEstimate(self._q, self._se, self._origin, len(self._fit), self._share, self._evidence)

    # -- persistence ---------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        """The whole state as plain JSON-able values (no inf or nan)."""
        return {
            "version": SNAPSHOT_VERSION, "rule": self.rule.to_dict(), "min_samples": self.min_samples,
            "buffer": self.buffer, "window": self.window, "extremes": self.extremes,
            "samples": self.samples, "nonfinite": self.nonfinite, "run": self.run,
            "repeat_share": self.repeat_share, "searches": self.searches, "lost": self.lost,
            "recent": list(self._recent), "interval": self._interval, "next_search": self._next_search,
            "q": self._q, "origin": self._origin, "se": self._se if math.isfinite(self._se) else None,
            "share": self._share, "since_lock": self._since_lock,
            "evidence": self._evidence if math.isfinite(self._evidence) else None, "fit": self._fit.snapshot(),
        }

    def restore(self, snap: dict) -> None:
        """The state of :meth:`snapshot` (its settings included)."""
        if snap.get("version") != SNAPSHOT_VERSION:
            raise ValueError(f"lattice detector snapshot version {snap.get('version')!r} is not {SNAPSHOT_VERSION}")
        self.rule = LatticeRule(**snap["rule"])
        self.min_samples, self.buffer = int(snap["min_samples"]), int(snap["buffer"])
        self.window, self.extremes = int(snap["window"]), int(snap["extremes"])
        self.samples, self.nonfinite = int(snap["samples"]), int(snap["nonfinite"])
        self.run, self.repeat_share = int(snap["run"]), float(snap["repeat_share"])
        self.searches, self.lost = int(snap["searches"]), int(snap["lost"])
        self._recent = deque((float(v) for v in snap["recent"]), maxlen=self.buffer)
        self._interval, self._next_search = int(snap["interval"]), int(snap["next_search"])
        self._clear_lattice()
        if snap["q"] is not None:
            self._q, self._origin = float(snap["q"]), float(snap["origin"])
            self._se = math.inf if snap["se"] is None else float(snap["se"])
            self._share, self._since_lock = float(snap["share"]), int(snap["since_lock"])
            self._evidence = -math.inf if snap["evidence"] is None else float(snap["evidence"])
            self._fit.restore(snap["fit"])

    @classmethod
    def from_snapshot(cls, snap: dict) -> LatticeDetector:
        d = cls()
        d.restore(snap)
        return d
