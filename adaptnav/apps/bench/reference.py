"""The ideal filter of the efficiency benchmark: a plain textbook Kalman filter that knows the true
model and the true parameters (docs/design.md, "How we measure").

It is written independently of :mod:`adaptnav.filters` (a matrix exponential at every step, a
Joseph-form update with a large finite prior instead of the exact diffuse start) and shares only the
book's model, so agreement of the two is evidence for both.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from adaptnav.config import EngineConfig
from adaptnav.models.assembly import assemble
from adaptnav.types import Estimate, Output, SensorSample

LARGE_PRIOR = 1e10


class ReferenceFilter:
    """One vehicle's ideal estimator; call :meth:`feed` with its samples in time order."""

    def __init__(self, config: EngineConfig, vehicle: str, sensors: dict[str, str], n_axes: int) -> None:
        params = {name: config.sensor_for(vehicle, name, kind) for name, kind in sensors.items()}
        self.vehicle = vehicle
        self.model = assemble(config.motion_for(vehicle), params)
        self.params = params
        n = self.model.n
        P0 = self.model.P0 + np.diag(np.where(self.model.diffuse, LARGE_PRIOR, 0.0))
        self.x = np.zeros((n_axes, n))
        self.P = np.array([P0.copy() for _ in range(n_axes)])
        self.t: float | None = None
        self.last: dict[str, float] = {}
        self.seq = 0

    def _predict(self, t: float) -> None:
        if self.t is not None and t > self.t:
            n = self.model.n
            M = np.zeros((2 * n, 2 * n))
            M[:n, :n] = -self.model.F
            M[:n, n:] = self.model.Qc
            M[n:, n:] = self.model.F.T
            E = expm(M * (t - self.t))
            Phi = E[n:, n:].T
            Q = Phi @ E[:n, n:]
            self.x = self.x @ Phi.T
            self.P = Phi @ self.P @ Phi.T + Q
        self.t = t if self.t is None else max(self.t, t)

    def feed(self, vehicle: str, sensor: str, sample: SensorSample) -> list[Output]:
        self._predict(sample.t)
        m = self.model.measurements[sensor]
        p = self.params[sensor]
        prev = self.last.get(sensor)
        self.last[sensor] = sample.t
        if m.integrator is not None:
            if prev is not None:
                self._update(m.h, np.asarray(sample.value) * (sample.t - prev), 0.0)
            for a in range(len(self.x)):
                self.x[a, m.integrator] = 0.0
                self.P[a, m.integrator, :] = 0.0
                self.P[a, :, m.integrator] = 0.0
        elif p.period is not None:
            self._update(m.h, np.asarray(sample.value), p.sigma2 / p.period)
        self.seq += 1
        hv = self.model.velocity
        return [Estimate(
            vehicle, sample.t, self.seq,
            tuple(self.x[:, 0]), tuple(self.x @ hv),
            tuple(self.P[:, 0, 0]), tuple(np.einsum("i,aij,j->a", hv, self.P, hv)),
            tuple(self.params), "reference",
        )]

    def _update(self, h: np.ndarray, z: np.ndarray, r: float) -> None:
        for a in range(len(self.x)):
            P = self.P[a]
            S = h @ P @ h + r
            K = P @ h / S
            self.x[a] = self.x[a] + K * (z[a] - h @ self.x[a])
            A = np.eye(len(h)) - np.outer(K, h)
            self.P[a] = A @ P @ A.T + r * np.outer(K, K)
