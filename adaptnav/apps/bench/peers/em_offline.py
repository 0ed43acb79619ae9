"""``em_offline``: pykalman's EM over the whole record, an offline upper reference for learning noise levels.

What a user with the whole recording and pykalman does: learn the transition covariance Q and the
observation covariance R of the nominal model by expectation-maximisation over all the data (Shumway and
Stoffer's EM, ``pykalman.KalmanFilter.em``), then run the filter (``output="filter"``) or the RTS
smoother (``output="smoother"``) with what was learned. It sees the whole record before it estimates
anything, so it is not a causal filter: it is the best a white-noise-level learner could do with
hindsight, and with the smoother it uses the future samples too.

pykalman needs a regular grid and one observation vector per step, so (the approximations, honestly):

* the grid is that of the fastest sensor (its nominal period, from the first sample on); every sample is
  put on the nearest grid point (exact when the rates divide each other and the sensors start on the
  grid, as in the built-in scenarios); two samples of one sensor on one grid point keep the later;
* the model is the nominal one (:func:`adaptnav.models.assemble`), discretised once for the grid step
  with the exact Van Loan formula (:func:`adaptnav.filters.discretize.van_loan`); an accelerometer is taken
  as an instantaneous measurement h_c x with variance R_c / period
  (:meth:`~adaptnav.models.statespace.StateSpaceModel.without_integrators`): its integration over the
  sample interval and the correlation of its noise with the motion's are ignored;
* a sensor without a sample at a grid point is there with a zero row of the observation matrix and a
  zero value, because pykalman drops a whole observation vector as soon as one component is masked.
  A zero row carries no information about the state, and R is kept diagonal (the sensors' errors are
  independent), so the filter is exactly that of the masked data; after each EM iteration the diagonal
  of R is rescaled by (grid points / samples of that sensor), which turns pykalman's M-step, averaged
  over all grid points, into the exact M-step of the masked data;
* each axis is learned and filtered on its own (the axes are independent, section 2.1); unknown
  constants start from the large prior of :mod:`.kalman`.

EM learns only what pykalman's EM can learn here: a full Q of the nominal state (noise the model did not
have may appear on any state) and a diagonal R; the transition and observation matrices stay nominal, so
a slow error the nominal model lacks remains unmodelled. Free constant: ``n_iter = 5`` EM iterations
(from a start 100 times off, R is within 0.5 % of its converged value after three on the book's
position meter; Q converges more slowly, and matters less). After every iteration Q is made symmetric
positive semi-definite again.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from pykalman import KalmanFilter

from adaptnav.apps.bench.peers.kalman import LARGE_PRIOR
from adaptnav.config import EngineConfig
from adaptnav.filters.discretize import van_loan
from adaptnav.models.assembly import assemble
from adaptnav.types import Estimate, SensorSample

DEFAULT_ITERATIONS = 5


def _nearest_psd(Q: np.ndarray) -> np.ndarray:
    """The symmetric part of Q with negative eigenvalues set to zero (pykalman's M-step can leave round-off
    of either sign on the states without process noise)."""
    w, V = np.linalg.eigh(0.5 * (Q + Q.T))
    return (V * np.clip(w, 0.0, None)) @ V.T


class EMOffline:
    """Buffers a vehicle's samples (:meth:`feed` returns nothing), then :meth:`finish` learns and estimates.

    After :meth:`finish`, ``r`` holds the learned per-sample variance of each sensor per axis and ``Q``
    the learned transition covariance per axis."""

    label = "em_offline"

    def __init__(self, config: EngineConfig, vehicle: str, sensors: Mapping[str, str], n_axes: int,
                 n_iter: int = DEFAULT_ITERATIONS, output: str = "filter") -> None:
        if output not in ("filter", "smoother"):
            raise ValueError(f"output must be 'filter' or 'smoother', got {output!r}")
        if n_iter < 0:
            raise ValueError(f"n_iter must be >= 0, got {n_iter}")
        self.vehicle = vehicle
        self.n_axes = n_axes
        self.n_iter = n_iter
        self.output = output
        self.params = {name: config.sensor_for(vehicle, name, kind) for name, kind in sensors.items()}
        model = assemble(config.motion_for(vehicle), self.params)
        self.model = model.without_integrators() if any(m.integrated for m in model.measurements.values()) \
            else model
        self.names = tuple(sorted(sensors))
        self.samples: list[tuple[str, float, tuple[float, ...]]] = []
        self.r: dict[str, np.ndarray] = {}
        self.Q: list[np.ndarray] = []

    def feed(self, vehicle: str, sensor: str, sample: SensorSample) -> list[Estimate]:
        """Keep the sample for :meth:`finish` (a malformed or unknown one is dropped)."""
        value = tuple(float(v) for v in sample.value)
        if sensor in self.params and len(value) == self.n_axes and np.isfinite([sample.t, *value]).all():
            self.samples.append((sensor, float(sample.t), value))
        return []

    def _period(self, sensor: str, times: np.ndarray) -> float:
        p = self.params[sensor]
        if p.period is not None:
            return p.period
        steps = np.diff(times)
        return float(np.median(steps)) if steps.size else 1.0

    def finish(self) -> list[Estimate]:
        """Learn Q and R by EM and return one Estimate per buffered sample, in the order fed."""
        if not self.samples:
            return []
        sensors = [s for s, _, _ in self.samples]
        times = np.array([t for _, t, _ in self.samples])
        values = np.array([v for _, _, v in self.samples])
        used = [s for s in self.names if s in set(sensors)]
        periods = {s: self._period(s, times[[x == s for x in sensors]]) for s in used}
        step = min(periods.values())
        t0 = float(times.min())
        grid_index = np.rint((times - t0) / step).astype(int)
        T = int(grid_index.max()) + 1
        m, n = len(used), self.model.n
        column = {s: j for j, s in enumerate(used)}
        H_rows = np.array([self.model.measurements[s].h for s in used])
        observed = np.zeros((T, m), dtype=bool)
        z = np.zeros((T, m, self.n_axes))
        for k, s in enumerate(sensors):
            j = column[s]
            observed[grid_index[k], j] = True
            z[grid_index[k], j] = values[k]
        H = observed[:, :, None] * H_rows[None]
        counts = np.maximum(observed.sum(axis=0), 1)
        r0 = np.array([self.params[s].sigma2 / periods[s] if self.model.measurements[s].kind != "acceleration"
                       else self.model.measurements[s].R_c / periods[s] for s in used])
        Phi, Qd = van_loan(self.model.F, self.model.Qc, step)
        P0 = self.model.P0 + np.diag(np.where(self.model.diffuse, LARGE_PRIOR, 0.0))
        means, covariances = [], []
        self.Q = []
        r_axes = []
        for a in range(self.n_axes):
            kf = KalmanFilter(transition_matrices=Phi, observation_matrices=H, transition_covariance=Qd,
                              observation_covariance=np.diag(r0), initial_state_mean=np.zeros(n),
                              initial_state_covariance=P0)
            for _ in range(self.n_iter):
                kf = kf.em(z[:, :, a], n_iter=1, em_vars=["transition_covariance", "observation_covariance"])
                r = np.diag(kf.observation_covariance) * (T / counts)
                kf.observation_covariance = np.diag(np.maximum(r, 1e-12 * r0))
                kf.transition_covariance = _nearest_psd(kf.transition_covariance)
            mean, cov = (kf.filter if self.output == "filter" else kf.smooth)(z[:, :, a])
            means.append(mean)
            covariances.append(cov)
            self.Q.append(np.asarray(kf.transition_covariance))
            r_axes.append(np.diag(kf.observation_covariance))
        self.r = {s: np.array([r[j] for r in r_axes]) for s, j in column.items()}
        return self._estimates(grid_index, times, np.array(means), np.array(covariances))

    def _estimates(self, grid_index: np.ndarray, times: np.ndarray, means: np.ndarray,
                   covariances: np.ndarray) -> list[Estimate]:
        hp, hv = self.model.position, self.model.velocity
        at_means = means[:, grid_index]  # (axes, samples, n)
        at_cov = covariances[:, grid_index]
        position = at_means @ hp
        velocity = at_means @ hv
        var_p = np.maximum(np.einsum("i,akij,j->ak", hp, at_cov, hp), 0.0)
        var_v = np.maximum(np.einsum("i,akij,j->ak", hv, at_cov, hv), 0.0)
        label = self.label if self.output == "filter" else "em_smoother"
        return [
            Estimate(self.vehicle, float(t), k + 1, tuple(position[:, k].tolist()), tuple(velocity[:, k].tolist()),
                     tuple(var_p[:, k].tolist()), tuple(var_v[:, k].tolist()), self.names, label)
            for k, t in enumerate(times.tolist())
        ]
