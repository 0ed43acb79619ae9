"""``mahalanobis_gate``: a nominal Kalman filter with a fixed-threshold Mahalanobis gate per sensor.

What robot_localization does (``<sensor>_rejection_threshold``, ``checkMahalanobisThreshold``): the
squared Mahalanobis distance of a measurement's innovation vector, d^2 = nu' S^-1 nu over the axes it
measures (S diagonal here: the axes are independent, section 2.1), is compared with the threshold
squared; d^2 >= threshold^2 rejects the whole measurement. Nothing else: no recovery logic, no
re-admission, no adaptation; a filter that has drifted away from the truth may reject a good sensor for
good (the known failure of fixed gates, robot_localization issues #871, #166).

Free constant: ``threshold = 5`` (the pose rejection threshold of robot_localization's
``ekf_template.yaml``): a false rejection has probability P(chi2_1 >= 25) = 5.7e-7 per one-axis sample
of a correctly modelled sensor, so every rejection is a real outlier of at least five predicted sigmas.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from adaptnav.apps.bench.peers.kalman import PeerFilter
from adaptnav.config import EngineConfig

DEFAULT_THRESHOLD = 5.0


class MahalanobisGateKF(PeerFilter):
    """Nominal Kalman filter that leaves out every measurement beyond ``threshold`` Mahalanobis units."""

    label = "mahalanobis_gate"

    def __init__(self, config: EngineConfig, vehicle: str, sensors: Mapping[str, str], n_axes: int,
                 threshold: float = DEFAULT_THRESHOLD) -> None:
        super().__init__(config, vehicle, sensors, n_axes)
        if not threshold > 0.0:
            raise ValueError(f"threshold must be positive, got {threshold}")
        self.threshold = threshold

    def _accept(self, sensor: str, nu: np.ndarray, S: np.ndarray) -> bool:
        d2 = float(np.sum(nu * nu / S))
        return d2 < self.threshold * self.threshold
