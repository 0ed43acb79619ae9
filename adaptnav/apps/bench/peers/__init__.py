"""The estimators users pick today, as benchmark peers of adaptnav (one module per method).

Each peer is a plain class with no I/O and the interface of
:class:`~adaptnav.apps.bench.reference.ReferenceFilter`: constructed from a configuration of the model
it assumes (nominal priors, not the truth), the vehicle, its sensors (name -> kind) and its number of
axes; then ``feed(vehicle, sensor, sample) -> [Estimate]`` per sample in time order, over the same
assembled state-space model and exact Van Loan steps as adaptnav. The offline one (``em_offline``)
returns nothing from ``feed`` and all its estimates from ``finish()``.

* ``nominal``: fixed nominal parameters (:mod:`.nominal`);
* ``sage_husa``: Sage-Husa adaptive measurement noise (:mod:`.sage_husa`);
* ``covariance_matching``: Myers-Tapley windowed covariance matching (:mod:`.covariance_matching`);
* ``vbakf``: Särkkä-Nummenmaa variational-Bayes adaptive filter (:mod:`.vbakf`);
* ``em_offline``: pykalman's EM over the whole record (:mod:`.em_offline`);
* ``mahalanobis_gate``: a nominal filter with robot_localization's Mahalanobis gate (:mod:`.mahalanobis_gate`);
* the ideal filter that knows the schedule and leaves out faulty samples (:mod:`.ideal`).

Each adapts only what its method adapts (white measurement-noise levels): none models a slow error
component, a fault or a change of structure.

``adaptnav bench peers`` measures how they fare (:mod:`.claims`).
"""

from __future__ import annotations

from adaptnav.apps.bench.peers.covariance_matching import CovarianceMatchingKF
from adaptnav.apps.bench.peers.em_offline import EMOffline
from adaptnav.apps.bench.peers.kalman import PeerFilter
from adaptnav.apps.bench.peers.mahalanobis_gate import MahalanobisGateKF
from adaptnav.apps.bench.peers.nominal import NominalKF
from adaptnav.apps.bench.peers.sage_husa import SageHusaKF
from adaptnav.apps.bench.peers.vbakf import VBAdaptiveKF

PEERS: dict[str, type] = {
    "nominal": NominalKF,
    "sage_husa": SageHusaKF,
    "covariance_matching": CovarianceMatchingKF,
    "vbakf": VBAdaptiveKF,
    "em_offline": EMOffline,
    "mahalanobis_gate": MahalanobisGateKF,
}
"""Peer name -> class (constructed as ``cls(config, vehicle, sensors, n_axes, **constants)``)."""

ADAPTIVE = ("sage_husa", "covariance_matching", "vbakf")
"""The online white-noise-level learners."""

__all__ = [
    "ADAPTIVE",
    "PEERS",
    "CovarianceMatchingKF",
    "EMOffline",
    "MahalanobisGateKF",
    "NominalKF",
    "PeerFilter",
    "SageHusaKF",
    "VBAdaptiveKF",
]

