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


class JumpWatch:
    """A sensor's noise level that jumps far beyond what the filter expects (a jammer, a 30x sigma):
    when its last :data:`JUMP_SAMPLES` innovations all lie beyond :data:`JUMP_SIGMAS` predicted SDs, and
    not all of one sign (that would be an unmodelled slow error or a bias), the innovations themselves
    give its new level at once, sigma2 = dt (mean nu^2 - S) + sigma2_used (the covariance-matching
    estimate of those samples), long before the spectra could. O(1) per sample."""

    def __init__(self) -> None:
        self.recent: list[list[tuple[float, float]]] = []
        """Per axis, the latest (nu^2, S) pairs."""
        self._signs: list[list[int]] = []

    def add(self, results: tuple[UpdateResult, ...], groups: tuple[tuple[int, ...], ...],
            axes: int) -> bool:
        """One used sample's results; True when every axis's last samples lie beyond the threshold."""
        if len(self.recent) != axes:
            self.recent = [[] for _ in range(axes)]
            self._signs = [[] for _ in range(axes)]
        for res, group in zip(results, groups, strict=False):
            S = res.variance
            if res.diffuse or not S > 0.0:
                return False
            for k, a in enumerate(group):
                nu = float(res.innovation[k])
                r = self.recent[a]
                r.append((nu * nu, S))
                sg = self._signs[a]
                sg.append(1 if nu > 0 else -1)
                if len(r) > JUMP_SAMPLES:
                    del r[0]
                    del sg[0]
        limit = JUMP_SIGMAS * JUMP_SIGMAS
        if not all(len(r) == JUMP_SAMPLES and all(n2 > limit * S for n2, S in r) for r in self.recent):
            return False
        # a noise level's jump gives large innovations of either sign; an unmodelled slow error, or a
        # bias step (a fault), gives large innovations of one sign: not a jump of the white level
        signs = self._signs
        return all(abs(sum(x)) < JUMP_SAMPLES for x in signs)

    def estimate(self, interval: float, sigma2_used: tuple[float, ...]) -> list[float]:
        """The new sigma2 per axis from the recent innovations (then forgets them)."""
        out = []
        for a, r in enumerate(self.recent):
            mean_nu2 = sum(n2 for n2, _ in r) / len(r)
            S = r[-1][1]
            out.append(max(interval * (mean_nu2 - S) + sigma2_used[a], sigma2_used[a]))
        self.recent = [[] for _ in self.recent]
        self._signs = [[] for _ in self.recent]
        return out


JUMP_SAMPLES = 4
"""Consecutive innovations beyond the threshold that make a jump."""
JUMP_SIGMAS = 5.0
"""The threshold, in predicted standard deviations (a Gaussian exceeds 5 SD once in 1.7 million)."""
