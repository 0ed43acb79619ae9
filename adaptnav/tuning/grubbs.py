"""Cross-correlation estimators of the channels' noise levels with their standard errors (book §12.2;
Grubbs 1948): channels that measure one common signal with mutually independent errors.

* Two channels, the book's auto-minus-cross: with y_i = s + e_i, sigma_1^2 = c11 - c12 (c12 is the
  signal's variance). Its variance for n white samples is
  [2 s1^4 + s1^2 s2^2 + ss^2 (s1^2 + s2^2)] / (n - 1): a strong signal spoils the noise estimate.
* Three or more channels, the N-cornered hat: the pairwise differences y_i - y_j are signal-free,
  V_ij = sigma_i^2 + sigma_j^2, solved exactly for N = 3 (sigma_1^2 = (V12 + V13 - V23) / 2, with
  variance [2 s1^4 + s1^2 s2^2 + s1^2 s3^2 + s2^2 s3^2] / (n - 1)) and by least squares beyond, its
  covariance from the Wishart covariance of the sample differences.
* Coloured samples (the cell residuals of :mod:`.channels` are differences of white noise): Bartlett's
  formula multiplies these variances by sum_k rho(k)^2 over the common normalised autocorrelation rho
  of the errors (:func:`bartlett_factor`), n staying the number of samples.

All work on a sample covariance matrix, which :class:`CrossCovariance` accumulates in O(N^2) per sample.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np


class NoiseEstimate(NamedTuple):
    """Noise variances per channel with their standard errors (same units), and the signal's."""

    variance: np.ndarray
    se: np.ndarray
    signal: float | None = None
    signal_se: float | None = None


def bartlett_factor(rho: np.ndarray) -> float:
    """sum over all lags k of rho(k)^2, for rho given at lags 0, 1, 2, ... (rho(0) = 1)."""
    r = np.asarray(rho, dtype=float)
    return float(r[0] ** 2 + 2.0 * (r[1:] ** 2).sum())


DIFFERENCE_RHO = {1: np.array([1.0, -0.5]), 2: np.array([1.0, -2.0 / 3.0, 1.0 / 6.0])}
"""Autocorrelation of first and second differences of white noise (kernels (1, -1) and (1, -2, 1))."""


def two_channel(cov: np.ndarray, n: int, factor: float = 1.0) -> NoiseEstimate:
    """Auto-minus-cross of two channels from their sample covariance ``cov`` (2 x 2) over ``n``
    samples; ``factor`` is Bartlett's for coloured samples (1 for white)."""
    c = np.asarray(cov, dtype=float)
    s1, s2, ss = c[0, 0] - c[0, 1], c[1, 1] - c[0, 1], c[0, 1]
    dof = max(n - 1, 1)
    p1, p2, pss = max(s1, 0.0), max(s2, 0.0), max(ss, 0.0)
    v1 = (2 * p1 * p1 + p1 * p2 + pss * (p1 + p2)) / dof * factor
    v2 = (2 * p2 * p2 + p1 * p2 + pss * (p1 + p2)) / dof * factor
    vs = ((pss + p1) * (pss + p2) + pss * pss) / dof * factor
    return NoiseEstimate(np.array([s1, s2]), np.sqrt([v1, v2]), ss, float(np.sqrt(vs)))


def cornered_hat(cov: np.ndarray, n: int, factor: float = 1.0) -> NoiseEstimate:
    """N-cornered hat (N >= 3) from the sample covariance ``cov`` (N x N) over ``n`` samples."""
    c = np.asarray(cov, dtype=float)
    N = c.shape[0]
    if N < 3:
        raise ValueError("the cornered hat needs at least three channels")
    pairs = list(itertools.combinations(range(N), 2))
    A = np.zeros((len(pairs), N))
    V = np.zeros(len(pairs))
    for r, (i, j) in enumerate(pairs):
        A[r, i] = A[r, j] = 1.0
        V[r] = c[i, i] + c[j, j] - 2.0 * c[i, j]
    pinv = np.linalg.pinv(A)
    var = pinv @ V
    # Cov(V_ij, V_kl) = 2 Cov(d_ij, d_kl)^2 / (n - 1), with d_ij = e_i - e_j and the plug-in variances
    s = np.maximum(var, 0.0)
    D = np.zeros((len(pairs), len(pairs)))
    for r, (i, j) in enumerate(pairs):
        for q, (k, l) in enumerate(pairs):
            cov_d = s[i] * ((i == k) - (i == l)) - s[j] * ((j == k) - (j == l))
            D[r, q] = 2.0 * cov_d * cov_d
    C = pinv @ D @ pinv.T / max(n - 1, 1) * factor
    return NoiseEstimate(var, np.sqrt(np.maximum(np.diag(C), 0.0)))


class CrossCovariance:
    """Running sample covariance of N channels (O(N^2) per sample, bounded memory), optionally with
    exponential forgetting (``memory`` samples)."""

    def __init__(self, channels: int, memory: float | None = None) -> None:
        self.forget = 1.0 if memory is None else float(np.exp(-1.0 / memory))
        self.w = 0.0
        self.w2 = 0.0
        self.s = np.zeros(channels)
        self.ss = np.zeros((channels, channels))

    def add(self, y: np.ndarray) -> None:
        f = self.forget
        y = np.asarray(y, dtype=float)
        self.w = f * self.w + 1.0
        self.w2 = f * f * self.w2 + 1.0
        self.s = f * self.s + y
        self.ss = f * self.ss + np.outer(y, y)

    @property
    def n(self) -> int:
        """Effective number of samples."""
        return round(self.w * self.w / self.w2) if self.w2 > 0 else 0

    def covariance(self) -> np.ndarray:
        m = self.s / self.w
        return self.ss / self.w - np.outer(m, m)

    def estimate(self, factor: float = 1.0) -> NoiseEstimate:
        """Auto-minus-cross for two channels, the cornered hat for more."""
        cov = self.covariance()
        return two_channel(cov, self.n, factor) if cov.shape[0] == 2 else cornered_hat(cov, self.n, factor)
