"""A sensor's white noise level that jumps far above what its filter expects (a jammer, a sigma 30x at
once): seen within two or three samples from the innovations, and its new level from them at once (§12.4:
retune when sigma changes; the spectra need a hundred cells for the same).

At the optimum a sample's normalised innovation z = nu^2 / S (S = h P h' + sigma2 / dt, its predicted
variance) is chi^2(1). If the noise variance has become R times what the filter assumes, the
log-likelihood ratio of one sample is

    l = (z (1 - 1/R) - ln R) / 2,

and the sum over the samples since the onset within the last :data:`WINDOW` (each term capped at
:data:`CAP_SHARE` of the threshold, so that no single outlier decides) raising above :data:`THRESHOLD`,
with a mean z of at least R itself, makes a jump (a mild mistuning gives a sum above the threshold
now and then, e.g. two 4.5 SD innovations of a sigma 2x too small, not a mean that high). Innovations
of one sign only are not a jump of the white level (an unmodelled slow error, a bias step: a fault for
the structure policy), so the samples that count must not all share their sign. Both the samples the
filter used and those the structure policy left out count (the detector only watches, it learns nothing
from them): the policy leaves out the first samples after a jump, which is what it should do, and the
jump is then seen before the policy gives up and takes the sensor's samples whatever their innovation.

False alarms: under the optimum, two innovations whose squares average 100 predicted variances (chi^2(2)
beyond 200) come once in 1e40 samples; with a sigma 2x too small, once in 1e11. A 30x sigma (R = 900)
gives l = 200 per sample, capped at 9.6: the jump is seen at its second sample (with probability 0.9,
when it is of the other sign), or soon after.

The new level is the covariance-matching estimate of the samples since the onset (:func:`onset`):
sigma2 = dt (mean nu^2 - mean S) + sigma2_used, never below the value in use.
"""

from __future__ import annotations

import math
from collections import deque

from adaptnav.filters.kalman import UpdateResult

RATIO = 100.0
"""The variance ratio R the likelihood ratio is tuned to, and the least the samples since the onset must
show (sigma 10x): smaller mistunings are left to the spectral fits and the CUSUM on the cells
(:mod:`.channels`)."""
THRESHOLD = 16.0
"""The window sum of log-likelihood ratios that makes a jump."""
CAP_SHARE = 0.6
"""No sample adds more than this share of the threshold (two samples are needed at least)."""
WINDOW = 8
"""Samples whose likelihood ratios are summed (a jump is seen within them or not at all)."""
_A = 0.5 * (1.0 - 1.0 / RATIO)
_B = 0.5 * math.log(RATIO)
_CAP = CAP_SHARE * THRESHOLD
_HUGE = 1e150


class JumpWatch:
    """Watches one sensor's innovations, per axis (O(W) per sample, W = :data:`WINDOW`)."""

    def __init__(self) -> None:
        self.recent: list[deque[tuple[float, float, float]]] = []
        """Per axis, the latest (capped log-likelihood ratio l, nu, S) of the window."""
        self.count = 0
        """Samples behind the latest :meth:`estimate`."""

    def add(self, results: tuple[UpdateResult, ...], groups: tuple[tuple[int, ...], ...], axes: int) -> bool:
        """One sample's update results (used or left out; one per group of axes); True when every axis's
        window shows a jump."""
        recent = self.recent
        if len(recent) != axes:
            recent = self.recent = [deque(maxlen=WINDOW) for _ in range(axes)]
        favoured = False
        for res, group in zip(results, groups, strict=False):
            S = res.variance
            if res.diffuse or not 0.0 < S < math.inf:
                continue
            innovation = res.innovation
            for k, a in enumerate(group):
                if a >= axes or k >= len(innovation):
                    continue
                nu = float(innovation[k])
                if not -_HUGE < nu < _HUGE:  # NaN, inf, or a square that would overflow
                    continue
                llr = _A * (nu * nu / S) - _B
                recent[a].append((min(llr, _CAP), nu, S))
                favoured = favoured or llr > 0.0
        # a jump is declared at a sample that favours it, never at a quiet one (most samples)
        return favoured and all(onset(w) is not None for w in recent)

    def estimate(self, interval: float, sigma2_used: tuple[float, ...]) -> list[float]:
        """The new sigma2 per axis from the samples since the onset (then forgets the window)."""
        out = []
        count = 0
        for a, window in enumerate(self.recent):
            items = list(window)
            first = onset(window)
            since = items[first:] if first is not None else items
            count = max(count, len(since))
            mean_nu2 = sum(nu * nu for _, nu, _ in since) / len(since)
            mean_S = sum(S for _, _, S in since) / len(since)
            out.append(max(interval * (mean_nu2 - mean_S) + sigma2_used[a], sigma2_used[a]))
        self.count = max(count, 1)
        for window in self.recent:
            window.clear()
        return out

    def snapshot(self) -> dict:
        return {"recent": [[list(x) for x in w] for w in self.recent], "count": self.count}

    def restore(self, snap: dict) -> None:
        self.recent = [deque((tuple(float(v) for v in x) for x in w), maxlen=WINDOW) for w in snap["recent"]]
        self.count = int(snap["count"])


def onset(window: deque[tuple[float, float, float]]) -> int | None:
    """The index in ``window`` where a jump starts, or None: the suffix of the window whose summed
    log-likelihood ratio is largest (the change time unknown, as in Page's CUSUM) must exceed
    :data:`THRESHOLD`, its mean z must reach :data:`RATIO`, and its samples that favour a jump
    (l > 0) must not all share one sign."""
    total = 0.0
    best, at = -math.inf, None
    items = list(window)
    for i in range(len(items) - 1, -1, -1):
        total += items[i][0]
        if total > best:
            best, at = total, i
    if at is None or best <= THRESHOLD:
        return None
    since = items[at:]
    if sum(nu * nu / S for _, nu, S in since) < RATIO * len(since):
        return None
    signs = {nu > 0.0 for llr, nu, _ in since if llr > 0.0}
    return at if len(signs) == 2 else None
