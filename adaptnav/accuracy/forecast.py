"""The tolerance forecast: when will the error variance reach sigma0^2 in the current mode?

The book's indicator integrates (12.23) in dead reckoning and extrapolates (6.89) in memory mode;
both are special cases of propagating the filter's covariance forward under the structure in use.
Here that is done exactly for the continuous form of the model (docs/design.md, principle 5: the sampled
meters have white intensity sigma^2, i.e. per-sample variance sigma^2/dt):

    dP/dt = F P + P F' + Q - (P H' + S) R^-1 (H P + S'),

from the running filter's covariance now. With Abar = F - S R^-1 H, Qbar = Q - S R^-1 S' and
W = H' R^-1 H, the flow over a time tau is P -> Q_tau + A_tau P (I + G_tau P)^-1 A_tau', read off the
exponential of the Hamiltonian [[-Abar', W], [Qbar, Abar]] tau, and two flows compose into one of the
same form (the doubling algorithm). So the variance is available at tau0 2^k for every k with one
matrix exponential and k compositions, and the crossing time D(t*) = sigma0^2 is found by bisection
on the binary expansion of t* - t: exact up to tau0, in about 2 log2(horizon / tau0) small steps.
In memory mode (no sensors) W = 0 and the flow is the prediction Phi P Phi' + Qd itself (6.89).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

from adaptnav.models.statespace import StateSpaceModel
from adaptnav.synthesis.system import continuous_system

_MAX_DOUBLINGS = 60


class FlowMap(NamedTuple):
    """P -> Q + A P (I + G P)^-1 A' over ``span`` seconds."""

    span: float
    A: np.ndarray
    G: np.ndarray
    Q: np.ndarray

    def __call__(self, P: np.ndarray) -> np.ndarray:
        n = P.shape[0]
        X = np.linalg.solve(np.eye(n) + self.G @ P, self.A.T)
        out = self.Q + self.A @ P @ X
        return 0.5 * (out + out.T)

    def then(self, later: FlowMap) -> FlowMap:
        """This flow followed by ``later`` (the doubling algorithm's composition)."""
        n = self.A.shape[0]
        M = np.linalg.inv(np.eye(n) + self.Q @ later.G)
        A = later.A @ M @ self.A
        G = self.G + self.A.T @ later.G @ M @ self.A
        Q = later.Q + later.A @ M @ self.Q @ later.A.T
        return FlowMap(self.span + later.span, A, 0.5 * (G + G.T), 0.5 * (Q + Q.T))


class ContinuousForm(NamedTuple):
    """dx = F x dt + dw, y = H x + v with intensities Q, R and cross-intensity S, over ``states``."""

    states: tuple[str, ...]
    F: np.ndarray
    Q: np.ndarray
    H: np.ndarray
    R: np.ndarray
    S: np.ndarray


def continuous_form(model: StateSpaceModel, sensors: Sequence[str]) -> ContinuousForm:
    """The continuous form of ``model`` seen by ``sensors`` (none: memory mode), accelerometer
    integrators removed (theory ch05-08 section 4.2 note)."""
    if sensors:
        cs = continuous_system(model, sorted(sensors))
        return ContinuousForm(cs.states, cs.F, cs.Q, cs.H, cs.R, cs.S)
    m = model.without_integrators()
    n = m.n
    return ContinuousForm(m.states, m.F, m.Qc, np.zeros((0, n)), np.zeros((0, 0)), np.zeros((n, 0)))


def hamiltonian(form: ContinuousForm) -> np.ndarray:
    """[[-Abar', W], [Qbar, Abar]]: its eigenvalues are the closed-loop poles of the filter and their
    mirror images."""
    F, Q, H, R, S = form.F, form.Q, form.H, form.R, form.S
    n = F.shape[0]
    if H.shape[0]:
        Rinv = np.linalg.inv(R)
        Abar = F - S @ Rinv @ H
        Qbar = Q - S @ Rinv @ S.T
        W = H.T @ Rinv @ H
    else:
        Abar, Qbar, W = F, Q, np.zeros((n, n))
    return np.block([[-Abar.T, W], [Qbar, Abar]])


def fastest_rate(form: ContinuousForm) -> float:
    """The largest |eigenvalue| of the Hamiltonian (1/s): the fastest pole of the flow."""
    w = np.linalg.eigvals(hamiltonian(form))
    return float(np.abs(w).max()) if w.size else 0.0


def base_map(form: ContinuousForm, tau: float) -> FlowMap:
    """The exact flow over ``tau`` from the exponential of the Hamiltonian."""
    n = form.F.shape[0]
    M = expm(hamiltonian(form) * tau)
    M11, M12, M21 = M[:n, :n], M[:n, n:], M[n:, :n]
    M11inv = np.linalg.inv(M11)
    G = M11inv @ M12
    Qt = M21 @ M11inv
    return FlowMap(tau, M11inv.T, 0.5 * (G + G.T), 0.5 * (Qt + Qt.T))


class Forecast:
    """The covariance flow of one structure, by doubling: ``maps[k]`` spans tau0 2^k."""

    def __init__(self, form: ContinuousForm, horizon: float, resolution: float = 1.0) -> None:
        self.form = form
        rate = fastest_rate(form)
        tau0 = min(horizon, resolution, 0.5 / rate if rate > 0.0 else math.inf)
        maps = [base_map(form, tau0)]
        while maps[-1].span < horizon and len(maps) < _MAX_DOUBLINGS:
            maps.append(maps[-1].then(maps[-1]))
        self.maps = maps
        self.horizon = horizon
        self.position = form.states.index("s")

    def at(self, P: np.ndarray, dt: float) -> np.ndarray:
        """The covariance ``dt`` seconds after ``P`` (to the resolution tau0 of the first map)."""
        steps = max(0, round(dt / self.maps[0].span))
        for k, m in enumerate(self.maps):
            if steps >> k & 1:
                P = m(P)
        return P

    def time_to(self, P: np.ndarray, target: float) -> float | None:
        """Seconds from now until the position variance first reaches ``target`` (0 if it already
        has), None when it does not within the horizon. Found on the doubling grid, then bisected on
        the binary expansion (the variance is taken to rise monotonically inside the bracket)."""
        i = self.position
        if P[i, i] >= target:
            return 0.0
        prev_P, prev_t = P, 0.0
        for k, m in enumerate(self.maps):
            # the grid point tau0 2^k is tau0 2^(k-1) after the previous one
            cur_P = self.maps[k - 1](prev_P) if k else m(P)
            cur_t = m.span
            if cur_P[i, i] >= target:
                return self._bisect(prev_P, prev_t, k, target)
            if cur_t >= self.horizon:
                return None
            prev_P, prev_t = cur_P, cur_t
        return None

    def _bisect(self, P: np.ndarray, t: float, k: int, target: float) -> float:
        """From (P at t) below the target, with the crossing within the next tau0 2^(k-1) (or tau0
        for k = 0): the first multiple of tau0 where the variance reaches the target."""
        i = self.position
        for j in range(k - 1, -1, -1):
            trial = self.maps[j](P)
            if trial[i, i] < target:
                P, t = trial, t + self.maps[j].span
        return t + self.maps[0].span


def restrict(P: np.ndarray, states: Sequence[str], to: Sequence[str]) -> np.ndarray:
    """The covariance of the states ``to`` (a subset of ``states``): marginalised, exactly."""
    ix = [list(states).index(name) for name in to]
    return P[np.ix_(ix, ix)]
