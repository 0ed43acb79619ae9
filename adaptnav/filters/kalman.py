"""Continuous-discrete Kalman filter over an assembled :class:`StateSpaceModel`.

* Prediction between any two sample times with the exact Van Loan step (irregular, asynchronous
  samples from any number of sensors).
* Scalar (sequential) updates: the optimal-gain update as an exactly symmetric rank-one downdate,
  the diffuse updates in Joseph form, and predictions symmetrised every few steps, so the covariance
  stays symmetric (to a few ulps) and positive semi-definite (docs/design.md, principle 5).
* Exact diffuse initialisation (Koopman's two-part covariance P + kappa P_inf, kappa -> infinity) for
  the book's unbiasedness conditions C_i -> infinity (3.2): the time-varying filter then reproduces the
  book's unbiased kernels, e.g. the growing-window line fit (6.66) with D = 4 sigma^2/t (6.32).
* The model can be replaced between two samples (:meth:`set_model`): states that persist keep their
  mean and covariance, new states start from their prior, removed states are marginalised out. That
  is the bumpless structure change and retuning of ch. 12.
* No array is ever changed in place, so a saved state (:meth:`mark`) costs nothing and the filter can
  go back to it (:meth:`rewind`) to take a late sample in its time order.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from adaptnav.filters.discretize import DiscretizationCache
from adaptnav.filters.recursion import carried_states, joseph, predicted, update_map, without_state
from adaptnav.models.statespace import StateSpaceModel

DIFFUSE_VARIANCE = 1e12
"""What a still-diffuse direction adds to a published variance, per unit of P_inf (m^2 for position).

A coordinate nothing has observed yet has no finite error variance; it is published as this large,
finite number (with mode "initializing"), never as infinity or NaN."""

_DIFFUSE_TOL = 1e-10
_SYMMETRIZE_EVERY = 8
"""A prediction leaves an asymmetry of a few ulps (the matrix products round differently on either
side of the diagonal); every this many predictions the covariance is symmetrised again. Updates are
exactly symmetric."""


def in_sigmas(innovation: np.ndarray | list[float], variance: float) -> list[float]:
    """Innovations in units of their predicted standard deviation sqrt(``variance``) (which is positive):
    white N(0, 1) under the model. Every normalised innovation of the package is this one."""
    s = variance**0.5
    values = innovation.tolist() if isinstance(innovation, np.ndarray) else innovation
    return [v / s for v in values]


def normalized(compared: Sequence[Innovation | UpdateResult]) -> list[list[float]] | None:
    """:func:`in_sigmas` of each group's innovations (one entry per group of axes that share a filter);
    None while some group has nothing to compare with (diffuse, or no predicted variance)."""
    if any(c.diffuse or not c.variance > 0.0 for c in compared):
        return None
    return [in_sigmas(c.innovation, c.variance) for c in compared]


class Innovation(NamedTuple):
    """A measurement compared with its prediction, before the update is applied.

    ``innovation`` holds one value per signal (z - h x), ``variance`` its predicted variance
    h P h' + r (the same for every signal), ``PH`` = P h. A ``diffuse`` innovation observes a
    direction nothing has observed yet (its true variance is infinite; ``variance`` is then the
    finite part and ``PH`` is P_inf h): it is always applied."""

    innovation: np.ndarray
    variance: float
    PH: np.ndarray
    h: np.ndarray
    r: float
    diffuse: bool
    worst: float
    """The innovation of largest magnitude over the signals (0 for a diffuse one)."""

    @property
    def normalized(self) -> float:
        """The largest innovation in units of its predicted standard deviation (0 when it has none)."""
        if self.diffuse or self.variance <= 0.0:
            return 0.0
        return in_sigmas([self.worst], self.variance)[0]


class UpdateResult(NamedTuple):
    """What one scalar update did: the innovations (one per signal), their variance, the gain, and
    whether the update was applied."""

    innovation: np.ndarray
    variance: float
    gain: np.ndarray
    applied: bool
    diffuse: bool = False
    worst: float = 0.0

    @property
    def normalized(self) -> float:
        """The largest innovation in units of its predicted standard deviation (0 for a diffuse update)."""
        if self.diffuse or self.variance <= 0.0:
            return 0.0
        return in_sigmas([self.worst], self.variance)[0]


class FilterMark(NamedTuple):
    """A saved filter state (see :meth:`ContinuousDiscreteKF.mark`)."""

    t: float | None
    x: np.ndarray
    P: np.ndarray
    Pinf: np.ndarray | None
    diffuse_rank: int
    unsymmetric: int
    model: StateSpaceModel


class ContinuousDiscreteKF:
    """The running estimator of ``signals`` independent signals that share one model.

    The book's axes are decoupled problems with the same meters (section 2.1): with the same model
    their error covariances are equal, so one covariance serves them all and only the means are kept
    per signal (``x`` has one column per signal). A sample is used for all of them or for none.
    """

    def __init__(self, model: StateSpaceModel, t: float | None = None, signals: int = 1) -> None:
        self.model = model
        self.t = t
        self.x = np.zeros((model.n, signals))
        self.P = model.P0.copy()
        self.Pinf: np.ndarray | None = None
        self._diffuse_rank = int(model.diffuse.sum())
        if self._diffuse_rank:
            self.Pinf = np.diag(model.diffuse.astype(float))
        self._steps = DiscretizationCache(model.F, model.Qc)
        self._eye = np.eye(model.n)
        self._unsymmetric = 0

    @property
    def signals(self) -> int:
        return self.x.shape[1]

    # -- time update -------------------------------------------------------------------------------
    def predict(self, t: float) -> None:
        """Propagate to time ``t``; a time at or before the current one leaves the state as it is."""
        if self.t is None:
            self.t = t
            return
        dt = t - self.t
        if dt <= 0.0:
            return
        Phi, PhiT, Qd = self._steps.step(dt)
        self.x = Phi.dot(self.x)
        self._unsymmetric += 1
        symmetrize = self._unsymmetric >= _SYMMETRIZE_EVERY
        if symmetrize:
            self._unsymmetric = 0
        self.P = predicted(self.P, Phi, PhiT, Qd, symmetrize)
        if self.Pinf is not None:
            self.Pinf = Phi @ self.Pinf @ PhiT
        self.t = t

    # -- measurement update ------------------------------------------------------------------------
    def innovate(self, h: np.ndarray, z: float | np.ndarray, r: float) -> Innovation:
        """Compare z = h x + v (one z per signal), Var v = r, with the prediction; changes nothing."""
        PH = self.P.dot(h)
        S = float(PH.dot(h)) + r
        innovation = z - h.dot(self.x)
        if self.Pinf is not None:
            Minf = self.Pinf @ h
            Finf = float(h @ Minf)
            if Finf > _DIFFUSE_TOL * max(1.0, float(np.trace(self.Pinf))) * float(h @ h):
                return Innovation(innovation, S, Minf, h, r, True, 0.0)
        return Innovation(innovation, S, PH, h, r, False, max(innovation.tolist(), key=abs))

    def apply(self, inn: Innovation) -> UpdateResult:
        """Condition the state on a measurement :meth:`innovate` compared (no other change in between)."""
        innovation, S = inn.innovation, inn.variance
        if inn.diffuse:
            Minf = inn.PH
            Finf = float(inn.h @ Minf)
            K = Minf / Finf
            self.x = self.x + K[:, None] * innovation
            self._joseph(K, inn.h, inn.r)
            self.Pinf = self.Pinf - np.outer(Minf, Minf) / Finf
            self.Pinf = 0.5 * (self.Pinf + self.Pinf.T)
            self._diffuse_rank -= 1
            if self._diffuse_rank <= 0:
                self.Pinf = None
            return UpdateResult(innovation, S, K, True, diffuse=True)
        PH = inn.PH
        if not S > 0.0:
            return UpdateResult(innovation, S, PH * 0.0, False, worst=inn.worst)
        # Optimal gain K = PH/S: P - K S K^T = P - b b^T with b = PH/sqrt(S), a rank-one downdate that
        # is exactly symmetric in floating point and equals the Joseph form at this gain.
        K = PH * (1.0 / S)
        self.x = self.x + K[:, None] * innovation
        b = PH * (1.0 / S**0.5)
        self.P = self.P - b[:, None] * b
        return UpdateResult(innovation, S, K, True, worst=inn.worst)

    def skip(self, inn: Innovation) -> UpdateResult:
        """The result of a measurement that is left out (nothing changes)."""
        return UpdateResult(inn.innovation, inn.variance, inn.PH * 0.0, False, inn.diffuse, inn.worst)

    def update(self, h: np.ndarray, z: float | np.ndarray, r: float, gate: float | None = None) -> UpdateResult:
        """:meth:`innovate` and :meth:`apply` in one; with ``gate``, a sample whose innovation on any
        signal exceeds ``gate`` predicted standard deviations is left out (an outlier)."""
        inn = self.innovate(h, z, r)
        if gate is not None and not inn.diffuse and inn.worst * inn.worst > gate * gate * inn.variance:
            return self.skip(inn)
        return self.apply(inn)

    def _joseph(self, K: np.ndarray, h: np.ndarray, r: float) -> None:
        """Joseph-form update (I - K h^T) P (I - K h^T)^T + r K K^T, valid for any gain K."""
        P = joseph(self.P, update_map(K, h, self._eye), r, np.outer(K, K))
        self.P = 0.5 * (P + P.T)

    def reset_state(self, index: int) -> None:
        """Set one state to zero with zero variance (restarting an accelerometer's interval integrator)."""
        self.x = self.x.copy()
        self.x[index] = 0.0
        self.P = without_state(self.P, index)
        if self.Pinf is not None:
            self.Pinf = without_state(self.Pinf, index)

    # -- rewinding ---------------------------------------------------------------------------------
    def mark(self) -> FilterMark:
        """The filter's state now, to :meth:`rewind` to later. Cheap: the arrays are never changed in
        place (every operation makes new ones), so the mark holds references, not copies."""
        return FilterMark(self.t, self.x, self.P, self.Pinf, self._diffuse_rank, self._unsymmetric, self.model)

    def rewind(self, mark: FilterMark) -> None:
        """Go back to a :meth:`mark` taken with the current model."""
        if mark.model is not self.model:
            raise ValueError("the mark was taken with another model")
        self.t, self.x, self.P, self.Pinf = mark.t, mark.x, mark.P, mark.Pinf
        self._diffuse_rank, self._unsymmetric = mark.diffuse_rank, mark.unsymmetric

    # -- outputs -----------------------------------------------------------------------------------
    def position_velocity(self, hv: np.ndarray, ahead: float = 0.0) -> tuple[list[float], list[float], float, float]:
        """Coordinates (state 0) and velocities (row ``hv``) of every signal, and their error variances
        (the same for all signals, never negative), ``ahead`` seconds after the filter's time: predicted
        exactly by the model when ahead > 0 (nothing changes in the filter), extrapolated back along the
        velocity when ahead < 0 (the published time of a sample whose stamps are early)."""
        x, P, Pinf = self.x, self.P, self.Pinf
        if ahead > 0.0:
            Phi, PhiT, Qd = self._steps.step(ahead)
            x, P = Phi.dot(x), predicted(P, Phi, PhiT, Qd, True)
            Pinf = None if Pinf is None else Phi @ Pinf @ PhiT
        if ahead < 0.0:
            hs = ahead * hv  # the coordinate's row moved back along the velocity
            hs[0] += 1.0
            var_s = float(hs.dot(P.dot(hs)))
            var_s += 0.0 if Pinf is None else DIFFUSE_VARIANCE * float(hs.dot(Pinf.dot(hs)))
            position = hs.dot(x).tolist()
        else:
            var_s = float(P[0, 0]) + (0.0 if Pinf is None else DIFFUSE_VARIANCE * float(Pinf[0, 0]))
            position = x[0].tolist()
        var_v = float(hv.dot(P.dot(hv)))
        if Pinf is not None:
            var_v += DIFFUSE_VARIANCE * float(hv.dot(Pinf.dot(hv)))
        return position, hv.dot(x).tolist(), max(var_s, 0.0), max(var_v, 0.0)

    def output(self, h: np.ndarray, signal: int = 0) -> tuple[float, float]:
        """Mean of h x for one signal and its error variance (never negative)."""
        var = float(h @ self.P @ h)
        if self.Pinf is not None:
            var += DIFFUSE_VARIANCE * float(h @ self.Pinf @ h)
        return float(h @ self.x[:, signal]), max(var, 0.0)

    def is_diffuse(self, h: np.ndarray) -> bool:
        """Whether h x still has a diffuse (never observed) component."""
        return self.Pinf is not None and float(h @ self.Pinf @ h) > _DIFFUSE_TOL

    # -- structure change --------------------------------------------------------------------------
    def set_model(self, model: StateSpaceModel) -> None:
        """Switch to another model between two samples, carrying every state the two share."""
        new_ix, old_ix = carried_states(self.model.states, model.states)
        x = np.zeros((model.n, self.signals))
        P = model.P0.copy()
        x[new_ix] = self.x[old_ix]
        P[np.ix_(new_ix, new_ix)] = self.P[np.ix_(old_ix, old_ix)]
        fresh = np.ones(model.n, dtype=bool)
        fresh[new_ix] = False
        Pinf = np.diag((model.diffuse & fresh).astype(float))
        if self.Pinf is not None:
            Pinf[np.ix_(new_ix, new_ix)] += self.Pinf[np.ix_(old_ix, old_ix)]
        rank = _numerical_rank(Pinf)
        self.model = model
        self.x, self.P = x, P
        self.Pinf = Pinf if rank > 0 else None
        self._diffuse_rank = rank
        self._steps = DiscretizationCache(model.F, model.Qc)
        self._eye = np.eye(model.n)

    # -- persistence -------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        """Plain data: the state names, mean, covariance and diffuse part."""
        return {
            "t": self.t,
            "states": list(self.model.states),
            "x": self.x.tolist(),
            "P": self.P.tolist(),
            "Pinf": None if self.Pinf is None else self.Pinf.tolist(),
            "diffuse_rank": self._diffuse_rank,
            "unsymmetric": self._unsymmetric,
        }

    def restore(self, snap: dict) -> None:
        """Load a :meth:`snapshot` taken with a model of the same states."""
        if list(snap["states"]) != list(self.model.states):
            raise ValueError("snapshot states do not match the model")
        self.t = snap["t"]
        self.x = np.array(snap["x"], dtype=float)
        self.P = np.array(snap["P"], dtype=float)
        self.Pinf = None if snap["Pinf"] is None else np.array(snap["Pinf"], dtype=float)
        self._diffuse_rank = int(snap["diffuse_rank"])
        self._unsymmetric = int(snap.get("unsymmetric", 0))

    def select(self, signals: list[int]) -> ContinuousDiscreteKF:
        """A filter of some of the signals only, in the same state (a group of axes that goes its own
        way, e.g. when its parameters become different from the others')."""
        other = ContinuousDiscreteKF(self.model, self.t, signals=len(signals))
        other.x = self.x[:, signals]
        other.P, other.Pinf = self.P, self.Pinf
        other._diffuse_rank, other._unsymmetric = self._diffuse_rank, self._unsymmetric
        return other


def _numerical_rank(M: np.ndarray) -> int:
    """Rank of a positive semi-definite matrix, relative to its largest eigenvalue."""
    if not M.any():
        return 0
    w = np.linalg.eigvalsh(M)
    return int((w > _DIFFUSE_TOL * w.max()).sum())

