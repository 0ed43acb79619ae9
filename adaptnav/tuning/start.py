"""The fast first guess of every channel's white level, from a handful of cells and no configuration
(the scale-free start).

At the highest frequencies of the cell grid the white noise dominates a channel: the residual e_k of
:mod:`.channels` (second difference of a position channel's cell means, first difference of the
others) has variance w sigma2 / T (w = 6 or 2) plus a little signal. So

* channels of one kind sharing a grid see the same signal in e_k: their noise variances follow from
  the cross-correlations of e_k (auto-minus-cross for two, the cornered hat for three or more,
  :mod:`.grubbs`), free of the signal;
* a lone position or velocity meter's e_k variance bounds its sigma2 from above (tight in practice:
  the signal's share at the grid's Nyquist frequency is small);
* a lone accelerometer sees the motion's own white acceleration noise at those frequencies, so it
  waits for the spectral fit.

Standard errors use Bartlett's factor for the differencing kernel (the e_k of white noise are
correlated: sum rho^2 = 1.944 for second differences, 1.5 for first).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from scipy.stats import chi2

from adaptnav.tuning.channels import RESIDUAL_WEIGHT
from adaptnav.tuning.grubbs import DIFFERENCE_RHO, bartlett_factor, cornered_hat, two_channel
from adaptnav.tuning.spectra import Channel


def median_unbiased(n: int, factor: float) -> float:
    """The factor that makes a variance estimate from ``n`` correlated residuals (Bartlett ``factor``)
    median-unbiased: 1 / median of chi^2_nu / nu with nu = 2 n / (2 factor) effective degrees of freedom.
    A variance from a handful of samples is skewed low (chi^2 with few degrees of freedom has much mass
    near 0), and a filter that trusts a channel too much loses more than one that trusts it too little."""
    nu = max(n / factor, 0.5)
    return 1.0 / float(chi2.median(nu) / nu)


MIN_RESIDUALS = 6
"""Residuals before a first guess (fewer would too often be far too low)."""


class Guess(NamedTuple):
    """A white intensity and the standard error of its logarithm."""

    sigma2: float
    se_log: float
    method: str


def first_guess(channels: Sequence[Channel], T: float, cov: np.ndarray, n: int) -> dict[str, Guess]:
    """sigma2 of each channel it can tell, from the residual covariance ``cov`` (C x C) over ``n`` cells.

    A position or velocity meter's own residual variance is the estimate (the most precise one) unless
    the cross-correlation estimate of its group is significantly (2 SE) lower, i.e. the signal is not
    negligible at the grid's highest frequencies; then the latter. An accelerometer needs the
    cross-correlation estimate."""
    out: dict[str, Guess] = {}
    if n < MIN_RESIDUALS:
        return out
    groups: dict[tuple[str, bool], list[int]] = {}
    for i, ch in enumerate(channels):
        groups.setdefault((ch.kind, ch.differenced), []).append(i)
    for (kind, differenced), idx in groups.items():
        weight = RESIDUAL_WEIGHT[differenced]
        factor = bartlett_factor(DIFFERENCE_RHO[2 if differenced else 1])
        cross: dict[int, tuple[float, float, str]] = {}
        if len(idx) >= 2:
            sub = cov[np.ix_(idx, idx)]
            est = two_channel(sub, n, factor) if len(idx) == 2 else cornered_hat(sub, n, factor)
            method = "auto-minus-cross" if len(idx) == 2 else "cornered hat"
            for j, i in enumerate(idx):
                v, se = float(est.variance[j]), float(est.se[j])
                if v > 0.0 and math.isfinite(v) and math.isfinite(se) and se < v:
                    cross[i] = (v, se, method)
        unbias = median_unbiased(n, factor)
        for i in idx:
            own = float(cov[i, i])
            own_se = own * math.sqrt(2.0 * factor / n)
            c = cross.get(i)
            if kind in ("position", "velocity") and own > 0.0 and math.isfinite(own) and (
                    c is None or own - c[0] <= 2.0 * math.hypot(own_se, c[1])):
                out[channels[i].name] = Guess(own * unbias * T / weight, own_se / own, "residual variance")
            elif c is not None:
                out[channels[i].name] = Guess(c[0] * unbias * T / weight, c[1] / c[0], c[2])
    return out


class OwnRateResiduals:
    """Per axis, the running sum of squared residuals of one sensor's raw samples at its own rate:
    second differences for a position meter, first differences for a velocity meter (O(1) per sample).
    At the sensor's own rate the white noise dominates its residual more than on a coarser common grid
    (its share grows as 1/T, the motion's as T or T^3), so this bounds sigma2 most tightly."""

    def __init__(self, kind: str, axes: int) -> None:
        self.order = 2 if kind == "position" else 1
        self.prev: list[list[float]] = []
        self.sum = [0.0] * axes
        self.n = 0
        self.dt_sum = 0.0
        self._t: float | None = None

    def add(self, t: float, value: Sequence[float]) -> None:
        if self._t is not None:
            self.dt_sum += t - self._t
        self._t = t
        prev = self.prev
        prev.append(list(value))
        if len(prev) > self.order + 1:
            del prev[0]
        if len(prev) == self.order + 1:
            for a in range(len(self.sum)):
                e = prev[-1][a] - prev[-2][a] if self.order == 1 else prev[-1][a] - 2.0 * prev[-2][a] + prev[-3][a]
                self.sum[a] += e * e
            self.n += 1

    def reset(self) -> None:
        self.prev = []
        self.sum = [0.0] * len(self.sum)
        self.n = 0
        self.dt_sum = 0.0
        self._t = None

    def guess(self, axis: int) -> Guess | None:
        """The sigma2 bound of one axis (median-unbiased), or None before :data:`MIN_RESIDUALS`."""
        if self.n < MIN_RESIDUALS or self.dt_sum <= 0.0:
            return None
        differenced = self.order == 2
        factor = bartlett_factor(DIFFERENCE_RHO[self.order])
        dt = self.dt_sum / (self.n + self.order - 1)
        v = self.sum[axis] / self.n
        if not v > 0.0:
            return None
        weight = RESIDUAL_WEIGHT[differenced]
        return Guess(v * median_unbiased(self.n, factor) * dt / weight, math.sqrt(2.0 * factor / self.n),
                     "own-rate residual variance")

    def snapshot(self) -> dict:
        return {"prev": self.prev, "sum": self.sum, "n": self.n, "dt_sum": self.dt_sum, "t": self._t}

    def restore(self, snap: dict) -> None:
        self.prev = [list(p) for p in snap["prev"]]
        self.sum = list(snap["sum"])
        self.n, self.dt_sum, self._t = int(snap["n"]), float(snap["dt_sum"]), snap["t"]
