"""The Kalman filter every peer runs, written the way practitioners write one.

One vehicle, ``n_axes`` independent axes of the same assembled model (:func:`adaptnav.models.assemble`,
book section 2.1), each axis with its own mean and covariance, so that a peer may adapt a different
measurement variance on every axis (x has shape (axes, n), P (axes, n, n)). Between two samples
the exact Van Loan step of the continuous model (:class:`~adaptnav.filters.discretize.DiscretizationCache`);
at a sample, one scalar update per axis with the optimal gain as the symmetric downdate
P - (P h)(P h)' / S. Unknown constants (the diffuse priors of the book's unbiasedness conditions,
C_i -> infinity (3.2)) start from a large finite variance, as filterpy or robot_localization users do,
not from the exact diffuse start of :mod:`adaptnav.filters.kalman`.

Measurements, as :class:`~adaptnav.apps.bench.reference.ReferenceFilter` takes them:

* a point sensor (position, velocity meter) z = h x + v, Var v = sigma2 / period (the white intensity
  averaged over the sample period, docs/design.md, principle 5); a sensor without a ``period`` uses the
  interval since its previous sample, and its first sample is not used;
* an accelerometer is the mean of its output over the interval since its previous sample: the integrator
  state ``<sensor>.zeta`` holds the integral (its white noise is process noise there), so z = value * dt
  observes zeta with no measurement noise, and zeta restarts from zero after every sample, whether the
  sample was used or not.

A peer changes only :meth:`PeerFilter._update_point` (how a point sensor's sample is weighed) and
:meth:`PeerFilter._accept` (whether it is used): that is where the published methods differ.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from adaptnav.config import EngineConfig
from adaptnav.filters.discretize import DiscretizationCache
from adaptnav.models.assembly import assemble
from adaptnav.models.params import SensorParams
from adaptnav.models.statespace import Measurement, StateSpaceModel
from adaptnav.types import Estimate, SensorSample

LARGE_PRIOR = 1e10
"""Variance given to the diffuse (unknown) constants at the start: the position prior is (1e5 m)^2."""

_SYMMETRIZE_EVERY = 16


class PeerFilter:
    """One vehicle's estimator with fixed nominal parameters; subclasses adapt what their method adapts.

    Constructed like :class:`~adaptnav.apps.bench.reference.ReferenceFilter`: from a configuration of the
    model the peer assumes (its nominal priors), the vehicle, its sensors (name -> kind) and its number of
    axes. :meth:`feed` takes the samples in time order and returns one Estimate per sample, with the
    peer's own predicted variances.
    """

    label = "nominal"
    """The Estimate ``mode`` this peer publishes (its name)."""

    def __init__(self, config: EngineConfig, vehicle: str, sensors: Mapping[str, str], n_axes: int) -> None:
        self.vehicle = vehicle
        self.params: dict[str, SensorParams] = {
            name: config.sensor_for(vehicle, name, kind) for name, kind in sensors.items()}
        self.model: StateSpaceModel = assemble(config.motion_for(vehicle), self.params)
        n = self.model.n
        P0 = self.model.P0 + np.diag(np.where(self.model.diffuse, LARGE_PRIOR, 0.0))
        self.x = np.zeros((n_axes, n))
        self.P = np.repeat(P0[None], n_axes, axis=0)
        self.t: float | None = None
        self.seq = 0
        self.used: dict[str, int] = dict.fromkeys(sensors, 0)
        """Samples used, per sensor."""
        self.rejected: dict[str, int] = dict.fromkeys(sensors, 0)
        """Samples left out, per sensor (the gate's rejections)."""
        self._steps = DiscretizationCache(self.model.F, self.model.Qc)
        self._last: dict[str, float] = {}
        self._predictions = 0
        self._hp = self.model.position
        self._hv = self.model.velocity
        self._names = tuple(sorted(sensors))

    @property
    def n_axes(self) -> int:
        return self.x.shape[0]

    def nominal_variance(self, sensor: str, dt: float | None) -> float | None:
        """The configured per-sample variance sigma2 / period of a point sensor (None: not known yet)."""
        p = self.params[sensor]
        period = p.period if p.period is not None else dt
        if period is None or not period > 0.0:
            return None
        return p.sigma2 / period

    # -- time update -------------------------------------------------------------------------------
    def _predict(self, t: float) -> None:
        if self.t is not None and t > self.t:
            Phi, PhiT, Qd = self._steps.step(t - self.t)
            self.x = self.x @ PhiT
            P = np.matmul(np.matmul(Phi, self.P), PhiT) + Qd
            self._predictions += 1
            if self._predictions % _SYMMETRIZE_EVERY == 0:
                P = 0.5 * (P + P.transpose(0, 2, 1))
            self.P = P
        if self.t is None or t > self.t:
            self.t = t

    # -- measurement update ------------------------------------------------------------------------
    def feed(self, vehicle: str, sensor: str, sample: SensorSample) -> list[Estimate]:
        """Take one sample (samples in time order); one Estimate comes back, whether it was used or not."""
        t = float(sample.t)
        if np.isfinite(t):
            self._predict(t)
        m = self.model.measurements.get(sensor)
        z = np.asarray(sample.value, dtype=float)
        if m is not None and z.shape == (self.n_axes,) and np.isfinite(z).all() and np.isfinite(t):
            prev = self._last.get(sensor)
            dt = t - prev if prev is not None else None
            self._last[sensor] = t
            if m.integrator is not None:
                if dt is not None and dt > 0.0:
                    self._update_integrated(sensor, m, z * dt)
                self._reset(m.integrator)
            else:
                r = self.nominal_variance(sensor, dt)
                if r is not None:
                    self._update_point(sensor, m.h, z, r)
        return [self._estimate(t)]

    def _innovation(self, h: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(nu, P h, h P h) per axis."""
        PH = self.P @ h
        return z - self.x @ h, PH, PH @ h

    def _apply(self, nu: np.ndarray, PH: np.ndarray, S: np.ndarray) -> None:
        """The optimal-gain update of every axis, K = P h / S."""
        K = PH / S[:, None]
        self.x = self.x + K * nu[:, None]
        self.P = self.P - K[:, :, None] * PH[:, None, :]

    def _update_integrated(self, sensor: str, m: Measurement, z: np.ndarray) -> None:
        nu, PH, HPH = self._innovation(m.h, z)
        if not (HPH > 0.0).all() or not self._accept(sensor, nu, HPH):
            self.rejected[sensor] += 1
            return
        self._apply(nu, PH, HPH)
        self.used[sensor] += 1

    def _update_point(self, sensor: str, h: np.ndarray, z: np.ndarray, r: float) -> None:
        """Weigh one point-sensor sample; ``r`` is its nominal per-sample variance. The nominal filter
        uses it as it is."""
        nu, PH, HPH = self._innovation(h, z)
        S = HPH + r
        if not self._accept(sensor, nu, S):
            self.rejected[sensor] += 1
            return
        self._apply(nu, PH, S)
        self.used[sensor] += 1

    def _accept(self, sensor: str, nu: np.ndarray, S: np.ndarray) -> bool:
        """Whether to use a sample whose innovations ``nu`` have predicted variances ``S`` (always)."""
        return True

    def _reset(self, index: int) -> None:
        x = self.x.copy()
        x[:, index] = 0.0
        P = self.P.copy()
        P[:, index, :] = 0.0
        P[:, :, index] = 0.0
        self.x, self.P = x, P

    # -- output ------------------------------------------------------------------------------------
    def _estimate(self, t: float) -> Estimate:
        self.seq += 1
        hp, hv, P = self._hp, self._hv, self.P
        var_p = np.maximum(np.einsum("i,aij,j->a", hp, P, hp), 0.0)
        var_v = np.maximum(np.einsum("i,aij,j->a", hv, P, hv), 0.0)
        return Estimate(self.vehicle, t, self.seq, tuple((self.x @ hp).tolist()), tuple((self.x @ hv).tolist()),
                        tuple(var_p.tolist()), tuple(var_v.tolist()), self._names, self.label)
