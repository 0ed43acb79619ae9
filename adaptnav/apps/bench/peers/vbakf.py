"""``vbakf``: the variational-Bayes adaptive Kalman filter of Särkkä and Nummenmaa (2009).

S. Särkkä and A. Nummenmaa, "Recursive noise adaptive Kalman filtering by variational Bayesian
approximations", IEEE TAC 54(3):596-600, 2009. Each point sensor's per-sample measurement variance (per
axis) has an inverse-Gamma posterior IG(alpha, beta). At each sample of the sensor:

* heuristic dynamics (the forgetting of the paper's prediction step): alpha- = rho alpha, beta- = rho beta;
* the update, a fixed point iterated ``iterations`` times from alpha = alpha- + 1/2, beta = beta-:

      R = beta / alpha;   (x, P) = the Kalman update of (x-, P-) with R;
      beta = beta- + (z - h x)^2 / 2 + h P h' / 2.

The state and covariance of the last iteration are kept. The paper's time step is here each sample of the
sensor (its forgetting acts per sample, so sensors at different rates keep equal memories in samples).

Free constants, sensibly set: ``rho = 1 - 1e-2`` (a memory of about 100 samples, like Sage-Husa with
b = 0.99: alpha settles at 1/(2 (1 - rho)) = 50), ``iterations = 3`` (the paper's 2-3; the fixed point
has converged to well below a per cent by then), and the prior alpha0 = 1, beta0 = the nominal
sigma2 / period (a weak prior centred on the nominal value). No start-up guard is needed: the VB update
uses the posterior h P h', which never exceeds R.

Only white measurement noise of point sensors is adapted (see :mod:`.sage_husa`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from adaptnav.apps.bench.peers.kalman import PeerFilter
from adaptnav.config import EngineConfig

DEFAULT_RHO = 1.0 - 1e-2
DEFAULT_ITERATIONS = 3
PRIOR_ALPHA = 1.0


class VBAdaptiveKF(PeerFilter):
    """Nominal Kalman filter with a variational-Bayes inverse-Gamma posterior on each point sensor's noise."""

    label = "vbakf"

    def __init__(self, config: EngineConfig, vehicle: str, sensors: Mapping[str, str], n_axes: int,
                 rho: float = DEFAULT_RHO, iterations: int = DEFAULT_ITERATIONS) -> None:
        super().__init__(config, vehicle, sensors, n_axes)
        if not 0.0 < rho <= 1.0:
            raise ValueError(f"forgetting factor rho must be in (0, 1], got {rho}")
        if iterations < 1:
            raise ValueError(f"need at least one VB iteration, got {iterations}")
        self.rho = rho
        self.iterations = iterations
        self.alpha: dict[str, np.ndarray] = {}
        self.beta: dict[str, np.ndarray] = {}

    @property
    def r(self) -> dict[str, np.ndarray]:
        """The point estimate beta / alpha of each point sensor's per-sample variance, per axis."""
        return {s: self.beta[s] / self.alpha[s] for s in self.alpha}

    def _update_point(self, sensor: str, h: np.ndarray, z: np.ndarray, r_nominal: float) -> None:
        if sensor not in self.alpha:
            self.alpha[sensor] = np.full(self.n_axes, PRIOR_ALPHA)
            self.beta[sensor] = np.full(self.n_axes, PRIOR_ALPHA * r_nominal)
        alpha = self.rho * self.alpha[sensor] + 0.5
        beta_prior = self.rho * self.beta[sensor]
        beta = beta_prior
        x0, P0 = self.x, self.P
        nu, PH, HPH = self._innovation(h, z)
        for _ in range(self.iterations):
            self.x, self.P = x0, P0
            self._apply(nu, PH, HPH + beta / alpha)
            residual = z - self.x @ h
            beta = beta_prior + 0.5 * residual * residual + 0.5 * ((self.P @ h) @ h)
        self.alpha[sensor] = alpha
        self.beta[sensor] = np.maximum(beta, 1e-12 * r_nominal)
        self.used[sensor] += 1
