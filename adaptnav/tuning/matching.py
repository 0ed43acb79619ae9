"""Innovation covariance matching (Myers-Tapley 1976, Mehra 1970) for one sensor: the single-channel
estimator with an a-priori signal model (book §12.2 case 1: R_ss known, tune to the noise).

At the optimum the innovation nu of a sample is white with variance S = h P h' + r, where r = sigma2 / dt
is the sample's noise variance (wire-v1). So r_hat = nu^2 - h P h' estimates r, and
sigma2_hat = dt (nu^2 - S) + sigma2_used estimates the white intensity from each sample, with variance
2 (dt S)^2 for a Gaussian innovation. The estimates are averaged with inverse-variance weights and
exponential forgetting (``memory`` samples), per axis; the standard error is that of the weighted mean.

It is the estimator of choice for a sensor too sparse to share the cell grid (a fix every few
minutes): its innovations against the filter fed by the other sensors carry its noise level. It
relies on the rest of the model being right (unlike the cross-spectral fit).
"""

from __future__ import annotations

import math

from adaptnav.filters.kalman import UpdateResult


class InnovationMatching:
    """Running covariance-matching estimate of one sensor's sigma2 per axis."""

    def __init__(self, axes: int, memory: float = 64.0) -> None:
        self.forget = math.exp(-1.0 / memory)
        self.sw = [0.0] * axes
        self.swx = [0.0] * axes
        self.sw2v = [0.0] * axes
        self.n = [0] * axes

    def add(self, results: tuple[UpdateResult, ...], groups: tuple[tuple[int, ...], ...], interval: float,
            sigma2_used: tuple[float, ...]) -> None:
        """One sample's update results (one per group of axes), its interval, the sigma2 in use per axis."""
        if not interval > 0.0:
            return
        f = self.forget
        for res, group in zip(results, groups, strict=False):
            S = res.variance
            if res.diffuse or not S > 0.0:
                continue
            var = 2.0 * (interval * S) ** 2
            w = 1.0 / var
            for k, a in enumerate(group):
                nu = float(res.innovation[k])
                x = interval * (nu * nu - S) + sigma2_used[a]
                self.sw[a] = f * self.sw[a] + w
                self.swx[a] = f * self.swx[a] + w * x
                self.sw2v[a] = f * f * self.sw2v[a] + w * w * var
                self.n[a] += 1

    def estimate(self, axis: int) -> tuple[float, float, int] | None:
        """(sigma2, standard error of its log, samples) of one axis, or None before any sample or when
        the estimate is not positive."""
        sw = self.sw[axis]
        if sw <= 0.0:
            return None
        value = self.swx[axis] / sw
        if not value > 0.0:
            return None
        se = math.sqrt(self.sw2v[axis]) / sw
        return value, se / value, self.n[axis]

    def snapshot(self) -> dict:
        return {"sw": self.sw, "swx": self.swx, "sw2v": self.sw2v, "n": self.n}

    def restore(self, snap: dict) -> None:
        self.sw, self.swx, self.sw2v = list(snap["sw"]), list(snap["swx"]), list(snap["sw2v"])
        self.n = [int(x) for x in snap["n"]]
