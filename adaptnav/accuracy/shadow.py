"""The sensitivity of a running filter's error covariance to its parameters: the tangent recursion.

For a parameter theta the derivative D = dP/dtheta of the covariance of the *optimal* filter obeys
the filter's own error equations with the gains held (the gain's own derivative drops out at the
optimum, where P+ = (I - K h') P (I - K h')' + K r K' is stationary in K):

    prediction   D <- Phi D Phi' + (dPhi P Phi' + Phi P dPhi') + dQd
    update       D <- (I - K h') D (I - K h')' + K dr K'
    integrator   D <- D with the row and column of a restarted integrator set to zero
    new states   D <- dP0 on the states a structure change adds

(the exact diffuse updates are Joseph updates with a gain that does not depend on theta, so the same
formula holds). This is the first-order propagation of the parameters' standard errors through the
filter's error equations: Var P ~ sum_j (dP/dtheta_j SE_j)^2, and for the intensities
theta_j dP/dtheta_j is the part of P due to that noise source (the error budget,
:mod:`.parameters`).

:class:`GroupShadow` runs it for one filter (one group of axes), driven by the gains of the samples
that became final, with the nominal covariance taken from the running filter itself at each sample.

For the intensities whose values are uncertain it carries the second derivatives too, H = d2P/dtheta2
(the optimal P is concave in each intensity, a minimum over gains of functions linear in it, so H <= 0).
Differentiating the update once more brings in the gain's derivative dK = (D h - K (h' D h + dr)) / S:

    prediction   H <- Phi H Phi'
    update       H <- (I - K h') H (I - K h')' - 2 S dK dK'      (dK = 0 for an exact diffuse update)

(Q, R and P0 are linear in an intensity, so they add nothing.) They give the second-order part of the
parameters' uncertainty (:mod:`.factors`).

It also carries the *excess* X: the part of the actual error covariance due to samples whose white
noise was larger than modelled, by a factor lambda that the self-check measured (:mod:`.selfcheck`).
At the filter's gains the actual covariance is linear in each sample's noise variance, so

    prediction   X <- Phi X Phi'
    update       X <- (I - K h') X (I - K h')' + (lambda - 1) r K K'

exactly: X grows while a sensor is jammed and decays as the filter forgets its samples afterwards.
A persistent offset d of a sensor (a bias step, a stuck or drifting output) is not white: its effect on
the estimate is the mean error M (one column per axis), which the same gains carry,

    prediction   M <- Phi M
    update       M <- (I - K h') M - K d      (d: the offset of the sample's sensor, 0 for the others)

and which adds M M' to the actual second moment of the error.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from adaptnav.accuracy.parameters import Parameter, StepDerivatives
from adaptnav.filters.kalman import UpdateResult
from adaptnav.filters.recursion import carried_states, joseph, predicted, update_map, without_state
from adaptnav.models.statespace import StateSpaceModel

_NEGLIGIBLE = 1e-3
"""An excess (or a mean error's square) this small against P on every state is dropped (zero) once no
sample has fed it for :data:`_UNFED` predictions (it is fading, not building up): it would widen no
variance by more than this share, far below what a calibration can resolve, and while it is carried
the recursion cannot rest (:mod:`.tracker`)."""
_UNFED = 100


def _negligible(second_moment_diagonal: np.ndarray, P: np.ndarray) -> bool:
    """Whether a second moment with this diagonal is negligible against P on every state."""
    return bool(np.all(second_moment_diagonal <= _NEGLIGIBLE * np.abs(np.diag(P))))
_SYMMETRIZE_EVERY = 8
"""Predictions between two symmetrisations of the derivatives (the products round a few ulps
differently on either side of the diagonal; the updates assume symmetric D)."""


def _ratio(old: float, new: float) -> float:
    """old / new of a parameter's value (1 when either is zero or not finite)."""
    r = old / new if new != 0.0 else 1.0
    return r if r > 0.0 and np.isfinite(r) else 1.0


class Sensitivities(NamedTuple):
    """Of one filter: the position and velocity variances, their derivatives in each parameter, and
    their excess."""

    position: float
    velocity: float
    d_position: np.ndarray
    d_velocity: np.ndarray
    excess_position: float
    excess_velocity: float
    d2_position: np.ndarray
    """Second derivatives (0 where not carried)."""
    d2_velocity: np.ndarray
    mean_position: np.ndarray | None = None
    """The mean position error per axis due to sensor offsets (None: zero)."""
    mean_velocity: np.ndarray | None = None


class GroupShadow:
    """dP/dtheta_j of one filter for every parameter j of its model (stacked: ``D[j]``)."""

    def __init__(self, model: StateSpaceModel, params: Sequence[Parameter], t: float | None = None,
                 P: np.ndarray | None = None, D: np.ndarray | None = None, X: np.ndarray | None = None,
                 second: Sequence[int] = (), H: np.ndarray | None = None, predictions: int = 0,
                 M: np.ndarray | None = None) -> None:
        self.model = model
        self.params = tuple(params)
        self.steps = StepDerivatives(model, self.params)
        self.t = t
        self._P = model.P0.copy() if P is None else P
        self._pending: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        """A prediction of the nominal P not carried out yet (it is anchored to the filter's own after
        most samples, so it is computed only when something asks for it)."""
        self.D = np.array([p.dP0 for p in self.params]).reshape(len(self.params), model.n, model.n) \
            if D is None else D
        self.X = X
        """The excess covariance (None: zero)."""
        self.M = M
        """The mean error due to sensor offsets, one column per axis (None: zero)."""
        self.second = np.array([j for j in second if self.params[j].intensity], dtype=int)
        """Indices of the parameters whose second derivative H is carried (intensities only)."""
        self.H = np.zeros((self.second.size, model.n, model.n)) if H is None else H
        self._rate_slots = self.steps.rates
        self._predictions = predictions
        self._eye = np.eye(model.n)
        self._unfed = 0
        """Predictions since a sample last fed the excess or the mean error."""
        self._sigma2 = {name: m.sigma2 for name, m in model.measurements.items()}
        self._dsigma2 = {name: np.array([p.dsigma2.get(name, 0.0) for p in self.params])
                         for name in model.measurements}

    @property
    def P(self) -> np.ndarray:
        """The nominal covariance (the running filter's, at ``t``)."""
        if self._pending is not None:
            self._P = predicted(self._P, *self._pending)
            self._pending = None
        return self._P

    @P.setter
    def P(self, value: np.ndarray) -> None:
        self._P, self._pending = value, None

    @property
    def keys(self) -> tuple[tuple[str, str], ...]:
        return tuple(p.key for p in self.params)

    # -- the recursion ------------------------------------------------------------------------------
    def predict(self, t: float) -> None:
        """Propagate P and every D to ``t`` (no change at or before the current time)."""
        if self.t is None:
            self.t = t
            return
        dt = t - self.t
        if dt <= 0.0:
            return
        Phi, PhiT, Qd, dPhi, dQd = self.steps.step(dt)
        P = self.P
        self._pending = (Phi, PhiT, Qd)
        # Phi D Phi' for every D at once (a stack of matrix products)
        D = Phi @ self.D @ PhiT + dQd
        if self._rate_slots.size:
            T = dPhi @ P @ PhiT
            D[self._rate_slots] += T + T.transpose(0, 2, 1)
        self._predictions += 1
        if self._predictions % _SYMMETRIZE_EVERY == 0:
            D = 0.5 * (D + D.transpose(0, 2, 1))
        self.D = D
        if self.second.size:
            self.H = Phi @ self.H @ PhiT
        self._unfed += 1
        fading = self._unfed >= _UNFED
        if self.X is not None:
            X = Phi @ self.X @ PhiT
            self.X = None if fading and _negligible(np.abs(np.diag(X)), P) else X
        if self.M is not None:
            M = Phi @ self.M
            self.M = None if fading and _negligible((M * M).max(axis=1), P) else M
        self.t = t

    def update(self, sensor: str, result: UpdateResult, nominal: bool = True, excess: float = 0.0,
               offset: np.ndarray | None = None) -> None:
        """Take one applied update of ``sensor`` (its gain and innovation variance from the filter);
        ``nominal=False`` leaves P alone (the filter's own covariance after it is anchored next);
        ``excess`` = lambda - 1 of this sensor's white noise and ``offset`` its persistent offset per
        axis (the self-check's)."""
        m = self.model.measurements[sensor]
        K, h = result.gain, m.h
        if m.integrated:
            r = 0.0
        elif result.diffuse:
            r = max(result.variance - float(h @ self.P @ h), 0.0)
        else:
            r = max(result.variance * (1.0 - float(h @ K)), 0.0)
        sigma2 = self._sigma2[sensor]
        dr = self._dsigma2[sensor] * (r / sigma2) if sigma2 > 0.0 else self._dsigma2[sensor] * 0.0
        A = update_map(K, h, self._eye)
        AT = A.T
        KK = K[:, None] * K
        if self.second.size:
            H = A @ self.H @ AT
            if not result.diffuse and result.variance > 0.0:
                S = result.variance
                Dj = self.D[self.second]
                Dh = Dj @ h
                dK = (Dh - ((Dh @ h) + dr[self.second])[:, None] * K) / S
                H -= (2.0 * S) * dK[:, :, None] * dK[:, None, :]
            self.H = H
        D = A @ self.D @ AT
        D += dr[:, None, None] * KK
        self.D = D
        if nominal:
            self.P = joseph(self.P, A, r, KK)
        if excess > 0.0 or offset is not None:
            self._unfed = 0
        if self.X is not None or excess > 0.0:
            X = (A @ self.X @ AT) if self.X is not None else np.zeros_like(KK)
            if excess > 0.0:
                X = X + (excess * r) * KK
            self.X = X
        if self.M is not None or offset is not None:
            M = A @ self.M if self.M is not None else np.zeros((K.size, result.innovation.size))
            if offset is not None:
                M = M - K[:, None] * offset[None, :]
            self.M = M

    def reset_state(self, index: int, nominal: bool = True) -> None:
        """An integrator restarted: its row and column are zero in P and in every D."""
        self.D = without_state(self.D, index)
        if self.second.size:
            self.H = without_state(self.H, index)
        if self.X is not None:
            self.X = without_state(self.X, index)
        if self.M is not None:
            M = self.M.copy()
            M[index, :] = 0.0
            self.M = M
        if not nominal:
            return
        self.P = without_state(self.P, index)

    def anchor(self, P: np.ndarray) -> None:
        """Take the running filter's covariance at the current time as the nominal one."""
        self._P, self._pending = P, None

    # -- structure -----------------------------------------------------------------------------------
    def remodel(self, model: StateSpaceModel, params: Sequence[Parameter], second: Sequence[int] = ()) -> GroupShadow:
        """The shadow of the same filter after it switched to ``model`` (``set_model``): states both
        models have keep their P and their derivatives in the logarithm of each parameter both have
        (theta D and theta^2 H: the part of P due to each source, so that Euler's sum stays P when a
        retune changes the values, :mod:`.parameters`), new states start from the priors, removed
        states are marginalised out."""
        new_ix, old_ix = carried_states(self.model.states, model.states)
        keep_new, keep_old = np.ix_(new_ix, new_ix), np.ix_(old_ix, old_ix)
        P = model.P0.copy()
        P[keep_new] = self.P[keep_old]
        previous = {p.key: j for j, p in enumerate(self.params)}
        ratio = {p.key: _ratio(self.params[previous[p.key]].value, p.value) for p in params if p.key in previous}
        D = np.zeros((len(params), model.n, model.n))
        for j, p in enumerate(params):
            D[j] = p.dP0
            k = previous.get(p.key)
            D[j][keep_new] = self.D[k][keep_old] * ratio[p.key] if k is not None else 0.0
        X = None
        if self.X is not None:
            X = np.zeros((model.n, model.n))
            X[keep_new] = self.X[keep_old]
        M = None
        if self.M is not None:
            M = np.zeros((model.n, self.M.shape[1]))
            M[new_ix] = self.M[old_ix]
        shadow = GroupShadow(model, params, self.t, P, D, X, second, M=M)
        carried = {self.params[j].key: k for k, j in enumerate(self.second.tolist())}
        for k, j in enumerate(shadow.second.tolist()):
            old_k = carried.get(params[j].key)
            if old_k is not None:
                shadow.H[k][keep_new] = self.H[old_k][keep_old] * ratio[params[j].key] ** 2
        return shadow

    # -- what it says ----------------------------------------------------------------------------------
    def sensitivities(self) -> Sensitivities:
        """The nominal position and velocity variances, their derivatives in every parameter and the
        excess of both."""
        hv = self.model.velocity
        Pv = self.P @ hv
        Dv = self.D @ hv
        X = self.X
        p = len(self.params)
        h2p, h2v = np.zeros(p), np.zeros(p)
        if self.second.size:
            h2p[self.second] = self.H[:, 0, 0]
            h2v[self.second] = (self.H @ hv) @ hv
        M = self.M
        return Sensitivities(float(self.P[0, 0]), float(Pv @ hv), self.D[:, 0, 0].copy(), Dv @ hv,
                             0.0 if X is None else float(X[0, 0]), 0.0 if X is None else float(hv @ X @ hv),
                             h2p, h2v, None if M is None else M[0].copy(), None if M is None else hv @ M)

    # -- persistence ---------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        return {"t": self.t, "states": list(self.model.states), "keys": [list(k) for k in self.keys],
                "P": self.P.tolist(), "D": self.D.tolist(), "X": None if self.X is None else self.X.tolist(),
                "second": self.second.tolist(), "H": self.H.tolist(), "predictions": self._predictions,
                "M": None if self.M is None else self.M.tolist()}
