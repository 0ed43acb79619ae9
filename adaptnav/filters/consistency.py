"""An error covariance consistent with new parameters, for a retune that keeps the state.

A bumpless retune keeps the filter's mean and covariance (:meth:`ContinuousDiscreteKF.set_model`).
After a large change of a parameter (a sensor's sigma stepping 30x) the kept covariance was
computed under the old parameters and is too small: the filter would trust a state that the samples
before the retune corrupted. :func:`consistent_covariance` raises it, direction by direction, to at
least the steady-state covariance the new model reaches under the sensors' sampling: the mean stays
(no jump of the estimate), only its stated uncertainty becomes honest. Where the old and the new
model share their states and dynamics, :func:`carried_covariance` gives more: the actual error
covariance of the old filter's gains under the new intensities (always at least the new steady state,
since the new filter is optimal for them), and the kept covariance is raised to that.
"""

from __future__ import annotations

import heapq
from collections.abc import Mapping

import numpy as np

from adaptnav.filters.discretize import DiscretizationCache
from adaptnav.filters.recursion import joseph, predicted, update_map
from adaptnav.models.statespace import StateSpaceModel

HORIZON_UPDATES = 4000
"""Samples of the sensors' schedule the steady-state recursion runs through at most."""
TOLERANCE = 1e-6
"""Relative change of the covariance over a round of the schedule below which it has converged."""


def steady_covariance(model: StateSpaceModel, intervals: Mapping[str, float], P: np.ndarray) -> np.ndarray:
    """The covariance the filter of ``model`` converges to, from ``P``, when each sensor of
    ``intervals`` samples at its interval (s): the covariance recursion alone, right after the last
    update of a round of the schedule."""
    return _schedule_recursion(model, None, intervals, P)[0]


def carried_covariance(design: StateSpaceModel, truth: StateSpaceModel, intervals: Mapping[str, float],
                       P: np.ndarray) -> np.ndarray | None:
    """The actual error covariance of the filter of ``design`` run to its steady state when the data
    follow ``truth`` (its gains, the true intensities: P_a = (I - K h) (Phi P_a Phi' + Q_true) (I - K h)'
    + K r_true K', Joseph form): what the state a retune carries over is really worth under the new
    values. None when the two models differ in their states or their dynamics F (the error would then
    depend on the state itself, not only on the noises)."""
    if design.states != truth.states or not np.array_equal(design.F, truth.F):
        return None
    if set(design.measurements) != set(truth.measurements):
        return None
    return _schedule_recursion(design, truth, intervals, P)[1]


def _schedule_recursion(design: StateSpaceModel, truth: StateSpaceModel | None, intervals: Mapping[str, float],
                        P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The design filter's covariance recursion over the sensors' schedule until it converges, and
    (with ``truth``) the actual error covariance of its gains under ``truth``'s noises."""
    steps = DiscretizationCache(design.F, design.Qc)
    same_q = truth is not None and np.array_equal(truth.Qc, design.Qc)
    true_steps = DiscretizationCache(truth.F, truth.Qc) if truth is not None and not same_q else None
    queue = [(interval, name) for name, interval in sorted(intervals.items()) if interval > 0.0]
    heapq.heapify(queue)
    if not queue:
        return P, P
    longest = max(interval for interval, _ in queue)
    t, round_end, previous = 0.0, longest, (P, P)
    actual = P.copy()
    for _ in range(HORIZON_UPDATES):
        t_next, name = heapq.heappop(queue)
        Phi, PhiT, Qd = steps.step(t_next - t)
        P = predicted(P, Phi, PhiT, Qd)
        m = design.measurements[name]
        h = m.h
        r = 0.0 if m.integrator is not None else m.sigma2 / intervals[name]
        PH = P @ h
        S = float(h @ PH) + r
        gain = PH / S if S > 0.0 else np.zeros_like(PH)
        if S > 0.0:
            P = P - np.outer(PH, PH) / S
        if truth is not None:
            # (white levels alone changed: the same process noise, no second discretisation)
            Qt = Qd if true_steps is None else true_steps.step(t_next - t)[2]
            mt = truth.measurements[name]
            rt = 0.0 if mt.integrator is not None else mt.sigma2 / intervals[name]
            actual = joseph(predicted(actual, Phi, PhiT, Qt), update_map(gain, h, np.eye(P.shape[0])), rt,
                            np.outer(gain, gain))
        if m.integrator is not None:
            for M in (P, actual):
                M[m.integrator, :] = 0.0
                M[:, m.integrator] = 0.0
        P = 0.5 * (P + P.T)
        actual = 0.5 * (actual + actual.T)
        t = t_next
        heapq.heappush(queue, (t + intervals[name], name))
        if t >= round_end:
            if all(float(np.abs(M - M0).max()) <= TOLERANCE * max(float(np.abs(M).max()), 1e-300)
                   for M, M0 in zip((P, actual), previous, strict=True)):
                break
            previous, round_end = (P, actual), t + longest
    return P, actual


def consistent_covariance(P: np.ndarray, steady: np.ndarray) -> np.ndarray:
    """``P`` raised to at least ``steady`` in every direction: P + U max(0, L) U' with
    steady - P = U L U' (so the result is >= both, and equals P where P already is larger)."""
    L, U = np.linalg.eigh(0.5 * ((steady - P) + (steady - P).T))
    raised = P + (U * np.maximum(L, 0.0)) @ U.T
    return 0.5 * (raised + raised.T)
