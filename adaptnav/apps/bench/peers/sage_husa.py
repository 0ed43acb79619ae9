"""``sage_husa``: the Sage-Husa adaptive filter for each sensor's measurement-noise variance.

Sage and Husa (1969), in the form practitioners use (e.g. the "improved Sage-Husa" filters of the
integrated-navigation literature): for every point sensor and axis, after the innovation nu_k of its
k-th sample (k = 1, 2, ...) with the predicted variance H P- H' of the measured quantity,

    R_k = (1 - d_k) R_{k-1} + d_k (nu_k^2 - H P- H'),     d_k = (1 - b) / (1 - b^(k+1)),

and the sample is then weighed with R_k. R_0 is the nominal sigma2/period, and it counts like one sample
(d_1 = 1/(1+b)); for large k, d_k -> 1 - b, a fading memory of about 1/(1-b) samples.

Guards, as practitioners add them (the method guarantees neither convergence nor positivity):

* positivity: when the unbiased value is not positive, the biased one (1 - d_k) R_{k-1} + d_k nu_k^2 is
  used;
* start: a sensor's recursion starts once the filter is out of its initial transient from the large
  prior, at its first sample whose predicted variance H P- H' is below a tenth of R, or after 1/(1-b)
  samples of the sensor, whichever comes first. Started earlier, the first terms nu^2 - H P- H' are
  dominated by H P- H' and drive R to a small fraction of its value; the filter then believes the first
  samples, and the variances of the constant states (c0, c1, a random-constant bias) collapse for good:
  the estimate stays overconfident long after R has recovered.

The free constant: ``b = 0.99`` (the top of the usual 0.95-0.99 range), a memory of about 100 samples,
a few filter time constants (T0 = 47 s for the book's position meter at 1 Hz, section 12.4), so that
R is known to about 10 % (an effective 1/(1-b^2) ~ 50 independent squares) while still following a
change of the noise level within a couple of minutes.

Only white measurement noise of point sensors is adapted; an accelerometer's white noise is process
noise of its integrator (see :mod:`.kalman`) and stays nominal, as do the model's slow components.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from adaptnav.apps.bench.peers.kalman import PeerFilter
from adaptnav.config import EngineConfig

DEFAULT_FADING = 0.99
START_SHARE = 0.1
"""The recursion of a sensor starts once H P- H' < START_SHARE * R (or after 1/(1-b) of its samples)."""


class SageHusaKF(PeerFilter):
    """Nominal Kalman filter whose point sensors' measurement variances follow the Sage-Husa recursion."""

    label = "sage_husa"

    def __init__(self, config: EngineConfig, vehicle: str, sensors: Mapping[str, str], n_axes: int,
                 b: float = DEFAULT_FADING) -> None:
        super().__init__(config, vehicle, sensors, n_axes)
        if not 0.0 < b < 1.0:
            raise ValueError(f"fading factor b must be in (0, 1), got {b}")
        self.b = b
        self.r: dict[str, np.ndarray] = {}
        """The adapted per-sample variance of each point sensor, per axis (once its recursion started)."""
        self.k: dict[str, int] = {}
        self._seen: dict[str, int] = {}

    def _update_point(self, sensor: str, h: np.ndarray, z: np.ndarray, r_nominal: float) -> None:
        nu, PH, HPH = self._innovation(h, z)
        r = self.r.get(sensor)
        if r is None:
            r = np.full(self.n_axes, r_nominal)
            self._seen[sensor] = seen = self._seen.get(sensor, 0) + 1
            if (HPH / r < START_SHARE).all() or seen >= 1.0 / (1.0 - self.b):
                self.r[sensor] = r
                self.k[sensor] = 0
        if sensor in self.k:
            k = self.k[sensor] = self.k[sensor] + 1
            d = (1.0 - self.b) / (1.0 - self.b ** (k + 1))
            unbiased = (1.0 - d) * r + d * (nu * nu - HPH)
            biased = (1.0 - d) * r + d * (nu * nu)
            r = np.where(unbiased > 0.0, unbiased, np.maximum(biased, 1e-12 * r_nominal))
            self.r[sensor] = r
        self._apply(nu, PH, HPH + r)
        self.used[sensor] += 1
