"""The one-sensor-ahead NIS: each sample's innovation against the filter's prediction, squared and normalised.

For a sample z of sensor A the filter predicts, from every sample before it (A's and the others'),
z ~ N(h x^-, h P^- h' + r); the innovation nu = z - h x^- in units of its predicted standard deviation
is what an estimate carries as its optional ``innovation`` field (``innovations = true``, docs/wire.md).
Under the true model the innovations are white with exactly that variance (the book's §12.2 in its
modern form, innovation covariance matching: at the optimum E nu nu' = H P^- H' + R), so each

    NIS = nu^2 / (h P^- h' + r)

is chi-square with one degree of freedom and its mean is 1; a predicted variance that is a factor c
too large or too small moves the mean to 1 / c.

How well a mean is known: a misspecified filter's innovations are correlated, so the samples do not
count one each. :func:`batch_means` cuts the series into b batches of about sqrt(n) consecutive
samples (b about sqrt(n)), takes each batch's mean and SE = sd(batch means) / sqrt(b); the number of
effectively independent samples is n_eff = var(x) / SE^2 (n for a white series).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

NIS_BAND = (0.8, 1.25)
"""The target of the one-sensor-ahead NIS on a real recording (issue 14)."""
MIN_BATCHES = 5
SETTLED_FRACTION = 0.5
"""The part of a recording after learning has settled: its second half in time."""


@dataclass(frozen=True)
class MeanSE:
    """A mean with its standard error from batch means."""

    n: int
    mean: float
    se: float
    n_eff: float
    """Effectively independent samples: var(x) / SE^2."""
    batches: int


def batch_means(x: np.ndarray | Iterable[float], batches: int | None = None) -> MeanSE:
    """The mean of a series and its SE from ``batches`` batch means (default: about sqrt(n), at least
    :data:`MIN_BATCHES`); the samples past the last whole batch count in the mean, not in the SE.
    SE and n_eff are NaN for fewer than 2 x MIN_BATCHES samples."""
    x = np.asarray(list(x) if not isinstance(x, np.ndarray) else x, dtype=float).ravel()
    n = x.size
    if n == 0:
        return MeanSE(0, math.nan, math.nan, math.nan, 0)
    mean = float(x.mean())
    b = batches if batches is not None else max(MIN_BATCHES, math.isqrt(n))
    size = n // b if b > 0 else 0
    if b < 2 or size < 2:
        return MeanSE(n, mean, math.nan, math.nan, 0)
    means = x[: b * size].reshape(b, size).mean(axis=1)
    se = float(means.std(ddof=1)) / math.sqrt(b)
    var = float(x.var(ddof=1))
    n_eff = var / (se * se) if se > 0.0 else float(n)
    return MeanSE(n, mean, se, min(n_eff, float(n)), b)


@dataclass(frozen=True)
class NisScore:
    """The one-sensor-ahead NIS of one sensor on one axis."""

    sensor: str
    axis: int
    settled: MeanSE
    """Over the samples after learning has settled (:data:`SETTLED_FRACTION`)."""
    whole: MeanSE
    used: int
    """Samples of the series the filter used (the others were left out, e.g. by the gate)."""


def innovation_series(estimates: Iterable[Mapping[str, Any]]) -> dict[tuple[str, int], tuple[np.ndarray, np.ndarray,
                                                                                             np.ndarray]]:
    """(sensor, axis) -> (t, normalised innovation, used) from Estimate payloads (wire-v1 dicts, in
    time order) that carry the optional innovation fields; the others are passed over (a sample
    that observed a direction for the first time has no innovation to score)."""
    rows: dict[tuple[str, int], list[tuple[float, float, bool]]] = {}
    for e in estimates:
        values = e.get("innovation")
        if values is None:
            continue
        sensor, used = str(e["innovation_sensor"]), bool(e.get("innovation_used", True))
        for axis, value in enumerate(values):
            rows.setdefault((sensor, axis), []).append((float(e["t"]), float(value), used))
    out = {}
    for key, r in rows.items():
        a = np.array(r, dtype=float)
        out[key] = (a[:, 0], a[:, 1], a[:, 2].astype(bool))
    return out


def nis_score(sensor: str, axis: int, t: np.ndarray, normalised: np.ndarray, used: np.ndarray,
              span: tuple[float, float] | None = None) -> NisScore:
    """The NIS of one series (times, innovations in predicted standard deviations, used flags): its
    mean after learning has settled (the samples in the later :data:`SETTLED_FRACTION` of ``span``,
    the recording's first and last time, default the series' own) and over the whole series."""
    t = np.asarray(t, dtype=float)
    nis = np.asarray(normalised, dtype=float) ** 2
    start, end = span if span is not None else (float(t[0]), float(t[-1]))
    settled = t >= start + (1.0 - SETTLED_FRACTION) * (end - start)
    return NisScore(sensor, axis, batch_means(nis[settled]), batch_means(nis), int(np.count_nonzero(used)))
