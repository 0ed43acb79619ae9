"""The empirical overlapping Allan deviation of a sensor's samples, and its ratio to the noise model's.

:func:`empirical_adev` computes the overlapping Allan deviation (IEEE Std 952, 1293) with
``allantools.oadev`` (``data_type="freq"``: the samples read as evenly spaced values of the quantity, at
period dt) at the octaves tau = dt 2^k, and its confidence interval from the equivalent degrees of
freedom of Greenhall (``allantools.edf_greenhall``: overlapping, d = 2) and the chi-square quantiles
(``allantools.confidence_interval``). The edf depends on the noise type alpha of the power law
S_y ~ f^alpha at that tau, identified from the data (``allantools.autocorr_noise_id``; white 0, random
walk -2). :func:`ratio_table` holds it against the model's deviation
(:class:`adaptnav.evaluation.allan_model.NoiseModel`, exact for the way the samples are taken).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.stats import norm

from adaptnav.evaluation.allan_model import NoiseModel

ONE_SIGMA = math.erf(1.0 / math.sqrt(2.0))
"""The confidence level of a 1-sigma interval, 0.6827."""


@dataclass(frozen=True)
class AllanCurve:
    """An empirical overlapping Allan deviation at octaves of tau with its confidence interval."""

    dt: float
    """Sample period used (s): the median interval between samples."""
    n: int
    """Samples in the series."""
    m: np.ndarray
    """Averaging factors (tau = m dt)."""
    tau: np.ndarray
    adev: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    """Confidence interval of ``adev`` at level ``ci``."""
    edf: np.ndarray
    alpha: np.ndarray
    """Noise type behind each edf."""
    ci: float = ONE_SIGMA


def octaves(n: int, min_intervals: int = 4) -> np.ndarray:
    """Averaging factors 1, 2, 4, ... up to n / ``min_intervals`` (at least 1 when n >= 3)."""
    top = max(n // min_intervals, 1 if n >= 3 else 0)
    return np.array([2 ** k for k in range(top.bit_length()) if 2 ** k <= top], dtype=int)


def median_interval(t: np.ndarray) -> float:
    """The median interval between consecutive sample times (s)."""
    d = np.diff(np.asarray(t, dtype=float))
    d = d[d > 0]
    if d.size == 0:
        raise ValueError("fewer than two distinct sample times")
    return float(np.median(d))


@lru_cache(maxsize=4096)
def greenhall_edf(alpha: int, m: int, n_phase: int) -> float:
    """Greenhall's equivalent degrees of freedom of the overlapping Allan variance (d = 2) for noise type
    ``alpha`` at averaging factor ``m`` from ``n_phase`` phase points (n + 1 for n frequency samples)."""
    import allantools

    return float(allantools.edf_greenhall(alpha=alpha, d=2, m=m, N=n_phase, overlapping=True))


def _identified_alpha(y: np.ndarray, m: int, previous: int) -> int:
    """The noise type at averaging factor ``m`` by the lag-1 autocorrelation of the m-sample means
    (Riley's method, ``allantools.autocorr_noise_id``); ``previous`` where fewer than 32 means remain."""
    import allantools

    if y.size // m < 32:
        return previous
    with np.errstate(all="ignore"):
        alpha_int = allantools.autocorr_noise_id(y, m, data_type="freq", dmin=0, dmax=2)[0]
    return int(np.clip(alpha_int, -2, 2)) if math.isfinite(alpha_int) else previous


def empirical_adev(y: np.ndarray | Sequence[float], dt: float, alpha: Sequence[int] | np.ndarray | None = None,
                   ci: float = ONE_SIGMA, m: Sequence[int] | np.ndarray | None = None) -> AllanCurve:
    """Overlapping Allan deviation of the series ``y`` sampled at period ``dt`` (read as evenly spaced
    fractional-frequency data, ``allantools.oadev(data_type="freq")``) at the averaging factors ``m`` (default
    :func:`octaves`), with its confidence interval at level ``ci`` from Greenhall's edf for noise types
    ``alpha`` per tau (default: identified from the data)."""
    import allantools

    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    ms = octaves(y.size) if m is None else np.asarray(m, dtype=int)
    ms = ms[2 * ms < y.size]
    if ms.size == 0:
        raise ValueError(f"{y.size} samples are too few for an Allan deviation")
    taus, adev, _, _ = allantools.oadev(y, rate=1.0 / dt, data_type="freq", taus=ms * dt)
    got = np.rint(np.asarray(taus) / dt).astype(int)
    keep = np.isin(ms, got)
    ms = ms[keep]
    alphas = np.empty(ms.size, dtype=int)
    previous = 0
    for i, k in enumerate(ms):
        if alpha is None:
            previous = _identified_alpha(y, int(k), previous)
            alphas[i] = previous
        else:
            alphas[i] = int(np.asarray(alpha)[np.flatnonzero(keep)[i]])
    edf = np.array([greenhall_edf(int(a), int(k), y.size + 1) for a, k in zip(alphas, ms, strict=True)])
    bounds = np.array([allantools.confidence_interval(dev=float(d), edf=float(e), ci=ci)
                       for d, e in zip(adev, edf, strict=True)], dtype=float).reshape(-1, 2)
    return AllanCurve(dt, int(y.size), ms, ms * dt, np.asarray(adev, dtype=float), bounds[:, 0], bounds[:, 1],
                      edf, alphas, ci)


@dataclass(frozen=True)
class RatioRow:
    """One octave of tau: the empirical ADEV against the model's, and their ratio with its interval."""

    tau: float
    m: int
    edf: float
    empirical: float
    lo: float
    hi: float
    model: float
    model_se: float
    ratio: float
    ratio_lo: float
    ratio_hi: float
    """Interval of ``ratio`` at the curve's level: the empirical interval divided by the model, widened in
    log space by the model's own standard error (the parameters' SEs) at the same level."""


def ratio_table(curve: AllanCurve, model: NoiseModel) -> list[RatioRow]:
    """Per octave of ``curve``: empirical ADEV / model ADEV (:meth:`NoiseModel.adev` at the curve's dt) with
    the interval of the ratio."""
    adev = model.adev(curve.m, curve.dt)
    se = model.adev_se(curve.m, curve.dt)
    z = float(norm.ppf(0.5 + curve.ci / 2.0))
    rows = []
    for i, k in enumerate(curve.m):
        e, mod = float(curve.adev[i]), float(adev[i])
        if not (mod > 0.0 and e > 0.0):
            rows.append(RatioRow(float(curve.tau[i]), int(k), float(curve.edf[i]), e, float(curve.lo[i]),
                                 float(curve.hi[i]), mod, float(se[i]), math.nan, math.nan, math.nan))
            continue
        log_model = z * float(se[i]) / mod
        down = math.hypot(math.log(e / curve.lo[i]), log_model)
        up = math.hypot(math.log(curve.hi[i] / e), log_model)
        r = e / mod
        rows.append(RatioRow(float(curve.tau[i]), int(k), float(curve.edf[i]), e, float(curve.lo[i]),
                             float(curve.hi[i]), mod, float(se[i]), r, r * math.exp(-down), r * math.exp(up)))
    return rows


@dataclass(frozen=True)
class AllanEntry:
    """One sensor axis: its curves (None: too few samples, or no residual for its kind) and its model."""

    vehicle: str
    sensor: str
    kind: str
    axis: str
    dt: float
    n: int
    raw: AllanCurve | None
    residual: AllanCurve | None
    model: NoiseModel | None
    raw_rows: list[RatioRow]
    residual_rows: list[RatioRow]
    note: str = ""
