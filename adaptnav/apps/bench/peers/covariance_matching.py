"""``covariance_matching``: Myers-Tapley windowed covariance matching of each sensor's measurement noise.

Myers and Tapley (1976), IEEE TAC 21(8):520-523, measurement-noise part: over the last N innovations
nu_j of a point sensor (per axis) with the predicted variances H P-_j H' of the measured quantity,

    R = 1/(N-1) sum_j [ (nu_j - mean nu)^2 - (N-1)/N H P-_j H' ]
      = sample variance of nu - mean of H P- H',

the innovation covariance matched to its prediction H P- H' + R (the discrete form of the book's
"estimate R from the residual's spectrum", 12.2 note). The current sample is in the window, then it is
weighed with the new R. Guards, as practitioners add them: a value that is not positive is not taken
(the last positive one is kept); the window starts once the filter is out of its initial transient
from the large prior, at the sensor's first sample whose H P- H' is below a tenth of R or after
``window`` samples, whichever comes first (as in :mod:`.sage_husa`); R stays nominal until
``min_samples`` are in it.

Free constants: ``window = 100`` samples (the memory of Sage-Husa with b = 0.99, a few filter time
constants: R to about 15 %, yet following a change within a couple of minutes) and ``min_samples = 20``.
Subtracting the window's mean makes it blind to a slow error that is nearly constant over the window:
that error goes into the estimate instead of into R.

Only white measurement noise of point sensors is adapted (see :mod:`.sage_husa`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from adaptnav.apps.bench.peers.kalman import PeerFilter
from adaptnav.apps.bench.peers.sage_husa import START_SHARE
from adaptnav.config import EngineConfig

DEFAULT_WINDOW = 100
DEFAULT_MIN_SAMPLES = 20


class _Window:
    """The last N innovations and predicted variances of one sensor (a ring buffer, axes in columns)."""

    def __init__(self, size: int, n_axes: int) -> None:
        self.nu = np.zeros((size, n_axes))
        self.hph = np.zeros((size, n_axes))
        self.count = 0

    def push(self, nu: np.ndarray, hph: np.ndarray) -> None:
        i = self.count % self.nu.shape[0]
        self.nu[i] = nu
        self.hph[i] = hph
        self.count += 1

    def matched(self) -> np.ndarray:
        """sample variance of nu - mean of H P- H' over the window (per axis)."""
        n = min(self.count, self.nu.shape[0])
        return self.nu[:n].var(axis=0, ddof=1) - self.hph[:n].mean(axis=0)


class CovarianceMatchingKF(PeerFilter):
    """Nominal Kalman filter whose point sensors' measurement variances are matched over a window."""

    label = "covariance_matching"

    def __init__(self, config: EngineConfig, vehicle: str, sensors: Mapping[str, str], n_axes: int,
                 window: int = DEFAULT_WINDOW, min_samples: int = DEFAULT_MIN_SAMPLES) -> None:
        super().__init__(config, vehicle, sensors, n_axes)
        if not 2 <= min_samples <= window:
            raise ValueError(f"need 2 <= min_samples <= window, got {min_samples}, {window}")
        self.window = window
        self.min_samples = min_samples
        self.r: dict[str, np.ndarray] = {}
        """The per-sample variance in use for each point sensor, per axis (once its window started)."""
        self._windows: dict[str, _Window] = {}
        self._seen: dict[str, int] = {}

    def _update_point(self, sensor: str, h: np.ndarray, z: np.ndarray, r_nominal: float) -> None:
        nu, PH, HPH = self._innovation(h, z)
        r = self.r.get(sensor)
        if r is None:
            r = np.full(self.n_axes, r_nominal)
            self._seen[sensor] = seen = self._seen.get(sensor, 0) + 1
            if (HPH / r < START_SHARE).all() or seen >= self.window:
                self.r[sensor] = r
                self._windows[sensor] = _Window(self.window, self.n_axes)
        w = self._windows.get(sensor)
        if w is not None:
            w.push(nu, HPH)
            if w.count >= self.min_samples:
                matched = w.matched()
                r = np.where(matched > 0.0, matched, r)
                self.r[sensor] = r
        self._apply(nu, PH, HPH + r)
        self.used[sensor] += 1
