"""Scores of estimates against the truth over a segment, with the number of effectively independent samples.

The yardsticks are those of docs/design.md ("How we measure"): the MSE (efficiency = MSE of the ideal
filter / MSE), calibration mean(err^2 / var) of the predicted variance (1 is honest) and the share of
errors inside the predicted 2-sigma band (95.45 % for Gaussian errors). Navigation errors are correlated
over the filter's time constants (tens to thousands of seconds), so the number of samples says little
about how well these figures are known: each figure comes with n_eff, the number of effectively
independent samples.

n_eff (Sokal's integrated autocorrelation time): with z = err / sqrt(var) the normalised error, pooled over
all contiguous pieces of the segment (runs, axes, windows),

    rho(k) = sum z_i z_{i+k} / pairs(k)  /  (sum z_i^2 / n),   tau = 1 + 2 sum_{k=1}^{M} rho(k),

with the window M the smallest lag such that M >= 5 tau (Sokal 1997); tau is in samples (estimates of a
vehicle, one per sample, in time order), and in seconds through the pieces' mean sample spacing. Each
piece of N samples then counts min(N, max(1, N / tau)) independent samples. The autocorrelation is taken
about zero, not about the piece's mean: a slowly varying error is correlation, not an offset to
remove. When the window cannot close within the lags available (errors correlated over more than a
fifth of the longest piece), tau is the longest piece: each piece counts as one sample.

Standard errors: SE(mean z^2) = sd(z^2) / sqrt(n_eff), SE(coverage) = sqrt(p (1 - p) / n_eff) with p not
below its Gaussian value's distance from 0 or 1 (so a coverage of exactly 1 still has an SE).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from adaptnav.evaluation.metrics import TWO_SIGMA_COVERAGE

SOKAL_WINDOW = 5.0
MAX_LAG = 8192
"""Lags (samples) of the autocorrelation kept: errors correlated over more than this are counted as
correlated over the whole piece."""
_TINY_VARIANCE = 1e-300
_Z_CLIP = 1e6


@dataclass(frozen=True)
class Score:
    """The figures of one estimator over one segment (all axes pooled)."""

    n: int
    """Estimates x axes scored."""
    n_eff: float
    """Effectively independent samples behind the figures."""
    tau: float
    """Correlation time of the normalised error (s)."""
    duration: float
    """Total length of the pieces scored (s, summed over runs and axes)."""
    mse: float
    rmse: float
    nees: float
    """mean(err^2 / var); 1 when the predicted variance is honest."""
    nees_se: float
    coverage: float
    """share of |err| < 2 sqrt(var)."""
    coverage_se: float


def pieces(inside: np.ndarray) -> list[slice]:
    """The contiguous runs of True in a boolean array, as slices."""
    inside = np.asarray(inside, dtype=bool)
    if not inside.any():
        return []
    edges = np.diff(np.concatenate(([0], inside.astype(np.int8), [0])))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [slice(int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


def _normalised(err: np.ndarray, var: np.ndarray) -> np.ndarray:
    err = np.where(np.isfinite(err), err, np.inf)
    var = np.where(np.isfinite(var) & (var > 0.0), var, _TINY_VARIANCE)
    return err / np.sqrt(var)


class ScoreAccumulator:
    """Collects contiguous pieces of (time, error, predicted variance) and scores them together."""

    def __init__(self, max_lag: int = MAX_LAG) -> None:
        self.max_lag = max_lag
        self.n = 0
        self.sum_e2 = 0.0
        self.sum_z2 = 0.0
        self.sum_z4 = 0.0
        self.inside = 0
        self.lengths: list[int] = []
        self.spans = 0.0
        self.steps = 0
        self._acov = np.zeros(0)
        self._pairs = np.zeros(0)

    def add(self, t: np.ndarray, err: np.ndarray, var: np.ndarray) -> None:
        """One contiguous piece: times (N,), errors and predicted variances (N,) or (N, axes); every axis
        is an independent series."""
        t = np.asarray(t, dtype=float)
        err = np.asarray(err, dtype=float).reshape(t.size, -1)
        var = np.asarray(var, dtype=float).reshape(t.size, -1)
        N, A = err.shape
        if N == 0:
            return
        z = _normalised(err, var)
        z2 = z * z
        e2 = err * err
        self.n += N * A
        self.sum_e2 += float(e2.sum()) if np.isfinite(e2).all() else math.inf
        self.sum_z2 += float(z2.sum()) if np.isfinite(z2).all() else math.inf
        self.sum_z4 += float((z2 * z2).sum()) if np.isfinite(z2).all() else math.inf
        self.inside += int((z2 < 4.0).sum())
        self.lengths += [N] * A
        self.spans += A * float(t[-1] - t[0])
        self.steps += A * (N - 1)
        self._add_autocovariance(np.clip(z, -_Z_CLIP, _Z_CLIP))

    def _add_autocovariance(self, z: np.ndarray) -> None:
        N = z.shape[0]
        L = min(N, self.max_lag + 1)
        size = 1 << int(2 * N - 1).bit_length()
        f = np.fft.rfft(z, n=size, axis=0)
        acov = np.fft.irfft((f * f.conj()).real, n=size, axis=0)[:L].sum(axis=1)
        pairs = (N - np.arange(L)) * z.shape[1]
        if self._acov.size < L:
            self._acov = np.concatenate((self._acov, np.zeros(L - self._acov.size)))
            self._pairs = np.concatenate((self._pairs, np.zeros(L - self._pairs.size)))
        self._acov[:L] += acov
        self._pairs[:L] += pairs

    @property
    def mse(self) -> float:
        return self.sum_e2 / self.n if self.n else math.nan

    def tau_samples(self) -> float:
        """Integrated autocorrelation time of the normalised error, in samples (see the module docstring)."""
        if not self._acov.size or not self._acov[0] > 0.0 or not math.isfinite(self._acov[0]):
            return 1.0
        rho = (self._acov / np.maximum(self._pairs, 1.0)) / (self._acov[0] / self._pairs[0])
        tau = 1.0 + 2.0 * np.cumsum(rho[1:])
        lags = np.arange(1, rho.size)
        closed = np.flatnonzero(lags >= SOKAL_WINDOW * tau)
        if closed.size == 0:
            return float(max(self.lengths))
        return float(max(tau[closed[0]], 1.0))

    def score(self) -> Score | None:
        """The figures of everything added (None if nothing was)."""
        if not self.n:
            return None
        tau = self.tau_samples()
        n_eff = float(sum(min(N, max(1.0, N / tau)) for N in self.lengths))
        dt = self.spans / self.steps if self.steps else 0.0
        nees = self.sum_z2 / self.n
        z4 = self.sum_z4 / self.n
        nees_se = math.sqrt(max(z4 - nees * nees, 0.0) / n_eff) if math.isfinite(z4) else math.inf
        coverage = self.inside / self.n
        p = min(max(coverage, 1.0 - TWO_SIGMA_COVERAGE), TWO_SIGMA_COVERAGE)
        return Score(
            n=self.n, n_eff=n_eff, tau=tau * dt, duration=self.spans,
            mse=self.mse, rmse=math.sqrt(self.mse), nees=nees, nees_se=nees_se,
            coverage=coverage, coverage_se=math.sqrt(p * (1.0 - p) / n_eff),
        )


NEES_BAND = (0.85, 1.2)
"""Calibration target: mean(err^2 / predicted variance) of an honest accuracy indication."""
COVERAGE_BAND = (0.93, 0.97)
"""Calibration target: the share of errors inside the predicted 2-sigma band (0.954 when honest)."""


def verdict(score: Score) -> str:
    """``ok`` inside both bands; ``OFF`` when NEES or coverage misses its band by more than 2 SE; else ``few``."""
    def judge(value: float, se: float, band: tuple[float, float]) -> str:
        if band[0] <= value <= band[1]:
            return "ok"
        distance = band[0] - value if value < band[0] else value - band[1]
        return "OFF" if not math.isfinite(se) or distance > 2.0 * se else "few"

    calls = (judge(score.nees, score.nees_se, NEES_BAND), judge(score.coverage, score.coverage_se, COVERAGE_BAND))
    return "OFF" if "OFF" in calls else ("few" if "few" in calls else "ok")


def ratio_with_se(numerators: Sequence[float], denominators: Sequence[float]) -> tuple[float, float]:
    """sum(a) / sum(b) over runs, and its standard error from the per-run spread (the ratio estimator's
    linearisation: SE = sqrt(sum (a_i - R b_i)^2 / (n (n - 1))) / mean(b)); the SE is NaN for one run.

    With a the ideal filter's per-run MSE and b an estimator's, this is the efficiency
    sum MSE_ideal / sum MSE."""
    a = np.asarray(numerators, dtype=float)
    b = np.asarray(denominators, dtype=float)
    if a.size == 0 or a.shape != b.shape:
        raise ValueError("need as many numerators as denominators, at least one")
    total = float(b.sum())
    if not total > 0.0 or not math.isfinite(total):
        return (0.0 if total == math.inf else math.nan), math.nan
    R = float(a.sum()) / total
    if a.size < 2:
        return R, math.nan
    se = math.sqrt(float(((a - R * b) ** 2).sum()) / (a.size * (a.size - 1))) / float(b.mean())
    return R, se
