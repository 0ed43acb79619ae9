"""An error covariance consistent with new parameters, for a retune that keeps the state.

A bumpless retune keeps the filter's mean and covariance (:meth:`ContinuousDiscreteKF.set_model`).
After a large change of a parameter (a sensor's sigma stepping 30x) the kept covariance was
computed under the old parameters and is too small: the filter would trust a state that the samples
before the retune corrupted. :func:`consistent_covariance` raises it, direction by direction, to at
least the steady-state covariance the new model reaches under the sensors' sampling: the mean stays
(no jump of the estimate), only its stated uncertainty becomes honest.
"""

from __future__ import annotations

import heapq
from collections.abc import Mapping

import numpy as np

from adaptnav.filters.discretize import DiscretizationCache
from adaptnav.filters.recursion import predicted
from adaptnav.models.statespace import StateSpaceModel

HORIZON_UPDATES = 4000
"""Samples of the sensors' schedule the steady-state recursion runs through at most."""
TOLERANCE = 1e-6
"""Relative change of the covariance over a round of the schedule below which it has converged."""


def steady_covariance(model: StateSpaceModel, intervals: Mapping[str, float], P: np.ndarray) -> np.ndarray:
    """The covariance the filter of ``model`` converges to, from ``P``, when each sensor of
    ``intervals`` samples at its interval (s): the covariance recursion alone, right after the last
    update of a round of the schedule."""
    steps = DiscretizationCache(model.F, model.Qc)
    queue = [(interval, name) for name, interval in sorted(intervals.items()) if interval > 0.0]
    heapq.heapify(queue)
    if not queue:
        return P
    longest = max(interval for interval, _ in queue)
    t, round_end, previous = 0.0, longest, P
    for _ in range(HORIZON_UPDATES):
        t_next, name = heapq.heappop(queue)
        Phi, PhiT, Qd = steps.step(t_next - t)
        P = predicted(P, Phi, PhiT, Qd)
        m = model.measurements[name]
        h = m.h
        r = 0.0 if m.integrator is not None else m.sigma2 / intervals[name]
        PH = P @ h
        S = float(h @ PH) + r
        if S > 0.0:
            P = P - np.outer(PH, PH) / S
        if m.integrator is not None:
            P[m.integrator, :] = 0.0
            P[:, m.integrator] = 0.0
        P = 0.5 * (P + P.T)
        t = t_next
        heapq.heappush(queue, (t + intervals[name], name))
        if t >= round_end:
            scale = max(float(np.abs(P).max()), 1e-300)
            if float(np.abs(P - previous).max()) <= TOLERANCE * scale:
                break
            previous, round_end = P, t + longest
    return P


def consistent_covariance(P: np.ndarray, steady: np.ndarray) -> np.ndarray:
    """``P`` raised to at least ``steady`` in every direction: P + U max(0, L) U' with
    steady - P = U L U' (so the result is >= both, and equals P where P already is larger)."""
    L, U = np.linalg.eigh(0.5 * ((steady - P) + (steady - P).T))
    raised = P + (U * np.maximum(L, 0.0)) @ U.T
    return 0.5 * (raised + raised.T)
