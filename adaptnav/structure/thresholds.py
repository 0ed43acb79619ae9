"""Test thresholds derived from a stated false-alarm rate, never hand-set sigmas.

The configuration states how many false alarms per hour a sensor may raise
(:attr:`~adaptnav.settings.structure.StructureSettings.false_alarms_per_hour`, default 0.1: fewer
than one per 10 hours). That rate is shared among the tests (:data:`BUDGET`), and each test's
threshold follows from its share and from the sample rate of the stream it watches:

* **CUSUM** (Page's two-sided test for a mean shift of ``delta`` innovation sigmas, reference value
  ``k = delta/2``): the threshold ``h`` whose in-control average run length (ARL, in samples) gives
  the rate, by Siegmund's approximation for Gaussian increments (:func:`siegmund_arl`);
* **single-sample test** (a spike): the two-sided normal quantile of a per-sample probability;
* **sliding-window NIS** (the sum of the last ``W`` squared normalised innovations, evaluated at every
  sample): consecutive windows overlap in ``W - 1`` samples, so the alarms are *upcrossings* of the
  threshold, and their probability per sample is computed exactly from the chi-square laws of the
  shared and the two differing terms (:func:`window_upcrossing_probability`).

Every test divides the innovations by their recent level (:mod:`.detectors.scale`), an estimate worth
``dof`` chi-square degrees of freedom; each threshold is derived for the innovations so divided (the
scale mixture of the Gaussian laws over the estimate's chi-square law, :func:`scale_quantiles`), so the
estimate's own scatter does not raise the alarm rate.

In the book's terms these replace the fixed tolerance ``Delta_0`` of the redundancy logic (12.19) by
thresholds scaled to the predicted variance of what is compared (theory ch. 12, section 4.5 note).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy import optimize, stats

SIEGMUND_OFFSET = 1.166
"""Siegmund's correction of the CUSUM threshold for the overshoot of a Gaussian random walk
(2 x 0.583, the expected overshoot constant)."""

BUDGET = {"pairs": 0.5, "spike": 0.2, "nis": 0.2, "lone": 0.1}
"""Shares of a sensor's false-alarm rate: the pairwise CUSUMs that vote (split again among the
sensor's pairs), the spike test, the windowed NIS test and the innovation CUSUM of a sensor that has
nothing to be compared with. The stuck-value and time-jump tests are exact (no false alarm on data
that follow the model), so they take no share."""

SECONDS_PER_HOUR = 3600.0


SCALE_POINTS = 32
"""Quantiles of the level estimate's law over which the scale mixture is averaged."""


@lru_cache(maxsize=64)
def scale_quantiles(dof: float | None) -> tuple[float, ...]:
    """Midpoint quantiles of u = lambda_hat / lambda ~ chi2(dof) / dof (all 1.0 for a known level)."""
    if dof is None:
        return (1.0,)
    law = stats.chi2(dof)
    return tuple(float(law.ppf((i + 0.5) / SCALE_POINTS)) / dof for i in range(SCALE_POINTS))


def ewma_dof(memory: int) -> float:
    """Degrees of freedom of an exponentially weighted mean of chi2(1) terms with weight 1/memory:
    its relative variance is 2 w / (2 - w), that of chi2(dof)/dof is 2/dof, so dof = (2 - w)/w."""
    w = 1.0 / memory
    return (2.0 - w) / w


def siegmund_arl(k: float, h: float, mu: float = 0.0) -> float:
    """Average run length (samples) of the one-sided CUSUM S = max(0, S + z - k) with threshold ``h``
    for N(mu, 1) increments, by Siegmund's approximation (Siegmund 1985, (2.57); Basseville and
    Nikiforov 1993, (5.2.44)): with d = mu - k and b = h + 1.166,
    ARL = (exp(-2 d b) + 2 d b - 1) / (2 d^2), and b^2 when d = 0."""
    d = mu - k
    b = h + SIEGMUND_OFFSET
    if abs(d) < 1e-12:
        return b * b
    return (math.exp(-2.0 * d * b) + 2.0 * d * b - 1.0) / (2.0 * d * d)


def _mixed_arl(k: float, h: float, dof: float | None) -> float:
    """ARL of the CUSUM on y / sqrt(u) (u the level estimate's error factor): with u fixed the
    increments are N(0, 1/u), i.e. a unit-variance CUSUM with k sqrt(u) and h sqrt(u); the alarm
    rates average over u."""
    rates = [1.0 / siegmund_arl(k * u**0.5, h * u**0.5) for u in scale_quantiles(dof)]
    return len(rates) / sum(rates)


@lru_cache(maxsize=4096)
def cusum_threshold(k: float, arl: float, dof: float | None = None) -> float:
    """The threshold h of a *two-sided* CUSUM (two one-sided ones, each with reference ``k``) whose
    in-control ARL is ``arl`` samples: each side then has ARL 2 arl (the alarm rates add). With
    ``dof``, for innovations divided by a level estimate of that many degrees of freedom."""
    target = 2.0 * arl
    if _mixed_arl(k, 0.0, dof) >= target:
        return 0.0
    hi = 1.0
    while _mixed_arl(k, hi, dof) < target:
        hi *= 2.0
    return float(optimize.brentq(lambda h: _mixed_arl(k, h, dof) - target, 0.0, hi, xtol=1e-9))


def arl_samples(rate_per_hour: float, sample_rate: float) -> float:
    """The in-control ARL (samples) of a test that sees ``sample_rate`` samples per second and may
    raise ``rate_per_hour`` false alarms per hour."""
    return sample_rate * SECONDS_PER_HOUR / rate_per_hour


@lru_cache(maxsize=4096)
def spike_threshold(p: float, dof: float | None = None) -> float:
    """|z| beyond which a single N(0, 1) sample has two-sided probability ``p``; with ``dof``, a
    sample divided by a level estimate of that many degrees of freedom (Student's t)."""
    if dof is None:
        return float(stats.norm.isf(0.5 * p))
    return float(stats.t(dof).isf(0.5 * p))


_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(128)


def window_upcrossing_probability(c: float, window: int, df: int = 1) -> float:
    """P(S_k > c >= S_{k-1}) for the sliding sum S_k of the last ``window`` terms, each a chi-square
    of ``df`` degrees of freedom (the squared normalised innovations of ``df`` axes), independent:
    S_k = S' + y_k and S_{k-1} = S' + y_{k-W} share S' ~ chi2((W - 1) df), so
    P = int f_{S'}(s) P(y > c - s) P(y <= c - s) ds over 0 <= s <= c, with y ~ chi2(df); computed with
    s = c - v^2 (smooth in v) by 128-point Gauss-Legendre quadrature."""
    chi2 = stats.chi2  # (the distribution's functions, not a frozen one: freezing costs milliseconds)
    if window == 1:
        return float(chi2.sf(c, df) * chi2.cdf(c, df))
    root = c**0.5
    v = 0.5 * root * (_NODES + 1.0)
    u = v * v
    integrand = chi2.pdf(c - u, (window - 1) * df) * chi2.sf(u, df) * chi2.cdf(u, df) * 2.0 * v
    return float(0.5 * root * np.dot(_WEIGHTS, integrand))


def _mixed_upcrossing(c: float, window: int, df: int, dof: float | None) -> float:
    us = scale_quantiles(dof)
    return sum(window_upcrossing_probability(c * u, window, df) for u in us) / len(us)


@lru_cache(maxsize=4096)
def window_threshold(p: float, window: int, df: int = 1, dof: float | None = None) -> float:
    """The threshold c of the sliding-window NIS test whose upcrossings (alarms) have probability
    ``p`` per sample under the model (see :func:`window_upcrossing_probability`); with ``dof``, for
    innovations divided by a level estimate of that many degrees of freedom (the level is the same
    over a window, its memory being much longer)."""
    hi = float(stats.chi2.isf(p, window * df)) * 1.5 + 1.0
    while _mixed_upcrossing(hi, window, df, dof) > p:
        hi *= 1.5
    lo = float(stats.chi2.ppf(0.5, window * df))
    while _mixed_upcrossing(lo, window, df, dof) < p:
        lo *= 0.5
    return float(optimize.brentq(lambda c: _mixed_upcrossing(c, window, df, dof) - p, lo, hi, xtol=1e-6))


def quantized_rate(rate: float) -> float:
    """A sample rate rounded up to a grid of 1/16 octave (at most 4.4 % more), so that thresholds are
    computed once per distinct rate and never for fewer samples than the stream has."""
    return 2.0 ** (math.ceil(16.0 * math.log2(rate)) / 16.0)
