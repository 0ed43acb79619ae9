"""``nominal``: a Kalman filter with fixed nominal parameters, what a user who configures the book's model
once and never retunes it runs (filterpy's ``KalmanFilter`` with hand-set Q and R).

Given the true parameters it is the optimal filter (up to its large-prior start, see
:mod:`.kalman`); given wrong ones it loses what the mistuning formula (12.21) predicts, and it never
notices a fault.
"""

from __future__ import annotations

from adaptnav.apps.bench.peers.kalman import PeerFilter


class NominalKF(PeerFilter):
    """The Kalman filter of the configured model, nothing adapted, nothing left out."""

    label = "nominal"
