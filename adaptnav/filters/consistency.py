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
import math
from collections.abc import Callable, Mapping
from typing import TypeVar

import numpy as np

from adaptnav.filters.discretize import DiscretizationCache
from adaptnav.filters.recursion import joseph, predicted, update_map, without_state
from adaptnav.models.statespace import StateSpaceModel

HORIZON_UPDATES = 4000
"""Samples of the sensors' schedule the steady-state recursion runs through at most."""
TOLERANCE = 1e-6
"""Relative change of the covariance over a round of the schedule below which it has converged."""
PERIOD_EVENTS = 512
"""Samples in one period of the schedule up to which the recursion is done by doubling
(:func:`_periodic_recursion`)."""
RATE_TOLERANCE = 1e-3
"""Relative change of a sensor's interval by which a schedule of incommensurate clocks may be taken as
periodic (the steady covariance moves by about as much: it is a floor for a kept covariance)."""
INTEGRATOR_NOISE = 1e-9
"""An interval integrator's sample is exact (the accelerometer's zeta, r = 0); in the doubling it is
taken with a noise of this share of what the integrator gathers over an interval, which changes the
covariance by about as much."""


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


def _period(intervals: Mapping[str, float]) -> list[tuple[int, list[str]]] | None:
    """One period of the schedule: (step in ns from the previous sample time, the sensors sampling
    then, in name order), the first sample a period after the start. The period is the least common
    multiple of the intervals (to the nanosecond) where it holds at most :data:`PERIOD_EVENTS` samples;
    else the shortest span that holds a whole number of every sensor's intervals to within
    :data:`RATE_TOLERANCE` (two clocks at 50 and 47.9 Hz: 24 and 23 samples in 480 ms, the second's
    interval 0.035 % short), the samples spread evenly over it. None when there is neither."""
    ns = {name: round(interval * 1e9) for name, interval in intervals.items() if interval > 0.0}
    if not ns or min(ns.values()) <= 0:
        return None
    exact = math.lcm(*ns.values())
    counts: dict[str, int] | None = None
    if sum(exact // v for v in ns.values()) <= PERIOD_EVENTS:
        counts, period = {name: exact // v for name, v in ns.items()}, exact
    else:
        fastest = min(ns.values())
        for k in range(1, PERIOD_EVENTS + 1):
            period = k * fastest
            trial = {name: max(round(period / v), 1) for name, v in ns.items()}
            if sum(trial.values()) > PERIOD_EVENTS:
                break
            if all(abs(period / trial[name] - v) <= RATE_TOLERANCE * v for name, v in ns.items()):
                counts = trial
                break
    if counts is None:
        return None
    times: dict[int, list[str]] = {}
    for name in sorted(ns):
        for k in range(1, counts[name] + 1):
            times.setdefault(k * period // counts[name], []).append(name)
    out, previous = [], 0
    for t in sorted(times):
        out.append((t - previous, times[t]))
        previous = t
    return out


MapT = TypeVar("MapT")

Riccati = tuple[np.ndarray, np.ndarray, np.ndarray]
"""(A, G, H) of the map X -> H + A' X (I + G X)^-1 A of a predicted covariance X: an update of
information G followed by a step with Phi = A' and process noise H."""


def _then(first: Riccati, second: Riccati) -> Riccati:
    """The map ``first`` followed by ``second`` (the composition that structure-preserving doubling
    squares: Chu, Fan and Lin 2005)."""
    A1, G1, H1 = first
    A2, G2, H2 = second
    W = np.linalg.solve(np.eye(A1.shape[0]) + G2 @ H1, np.hstack([A2, G2 @ A1.T]))
    n = A1.shape[0]
    A = A1 @ W[:, :n]
    G = G1 + A1 @ W[:, n:]
    H = H2 + A2.T @ H1 @ W[:, :n]
    return A, 0.5 * (G + G.T), 0.5 * (H + H.T)


def _apply(T: Riccati, X: np.ndarray) -> np.ndarray:
    A, G, H = T
    out = H + A.T @ X @ np.linalg.solve(np.eye(X.shape[0]) + G @ X, A)
    return 0.5 * (out + out.T)


def _lyapunov_then(first: tuple[np.ndarray, np.ndarray], second: tuple[np.ndarray, np.ndarray]
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(M, W) of X -> M X M' + W: ``first`` followed by ``second``."""
    M1, W1 = first
    M2, W2 = second
    W = M2 @ W1 @ M2.T + W2
    return M2 @ M1, 0.5 * (W + W.T)


def _power_fixed_point(period: MapT, X: np.ndarray, most: int, then: Callable[[MapT, MapT], MapT],
                       apply: Callable[[MapT, np.ndarray], np.ndarray]) -> np.ndarray:
    """The map ``period`` applied to X 2^k times, k the first at which the result changes by less than
    :data:`TOLERANCE` from 2^(k-1) times; when none up to ``most`` does, exactly ``most`` times (the
    horizon of the sample-by-sample recursion: a constant the data learn only as 1/t never settles).
    ``then`` composes two maps, ``apply`` applies one."""
    powers: list[MapT] = []
    power, done, previous = period, 1, X
    while done <= most:
        powers.append(power)
        current = apply(power, X)
        if _converged(current, previous):
            return current
        previous = current
        power, done = then(power, power), done * 2
    total: MapT | None = None
    for bit, power in enumerate(powers):
        if most >> bit & 1:
            total = power if total is None else then(total, power)
    return apply(total, X) if total is not None else X


def _lyapunov_apply(T: tuple[np.ndarray, np.ndarray], X: np.ndarray) -> np.ndarray:
    M, W = T
    out = M @ X @ M.T + W
    return 0.5 * (out + out.T)


def _covariance_like(M: np.ndarray) -> bool:
    """Finite and, scaled to a unit diagonal, with no direction negative beyond rounding. A doubling
    can lose its digits where the model is nearly singular (an accelerometer pair whose noise is far
    below the motion's: its velocity is then known almost exactly); the sample-by-sample recursion
    then serves."""
    if not np.all(np.isfinite(M)):
        return False
    d = np.diag(M).copy()
    floor = 1e-12 * max(float(np.abs(d).max()), 1e-300)
    if (d < -floor).any():
        return False
    keep = d > floor
    s = 1.0 / np.sqrt(d[keep])
    scaled = M[np.ix_(keep, keep)] * np.outer(s, s)
    return not scaled.size or float(np.linalg.eigvalsh(0.5 * (scaled + scaled.T)).min()) >= -1e-6


def _converged(new: np.ndarray, old: np.ndarray) -> bool:
    return float(np.abs(new - old).max()) <= TOLERANCE * max(float(np.abs(new).max()), 1e-300)


def _periodic_recursion(design: StateSpaceModel, truth: StateSpaceModel | None, intervals: Mapping[str, float],
                        P: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`_schedule_recursion` by doubling over a periodic schedule: the design filter's recursion
    over one period is one map of the predicted covariance (:data:`Riccati`), squared until the
    covariance after 2^k periods has converged (or 2^k periods hold :data:`HORIZON_UPDATES` samples);
    the actual covariance of its converged gains under ``truth`` is a linear map over a period,
    squared likewise. None where the schedule has no period (:func:`_period`)."""
    events = _period(intervals)
    if events is None:
        return None
    steps = DiscretizationCache(design.F, design.Qc)
    n = P.shape[0]
    noise: dict[str, float] = {}
    for name, interval in intervals.items():
        m = design.measurements[name]
        noise[name] = m.sigma2 / interval if m.integrator is None else \
            INTEGRATOR_NOISE * float(steps.step(interval)[2][m.integrator, m.integrator])
        if not noise[name] > 0.0:
            return None

    def information(names: list[str]) -> np.ndarray:
        out = np.zeros((n, n))
        for name in names:
            h = design.measurements[name].h
            out += np.outer(h, h) / noise[name]
        return out

    # maps of the predicted covariance from one sample time to the next: the samples of the first,
    # then the step; the period ends at its last sample time, before its samples
    rest: Riccati | None = None
    for (step_ns, _), (_, before) in zip(events[1:], events[:-1], strict=True):
        Phi, _, Qd = steps.step(step_ns * 1e-9)
        T = (np.ascontiguousarray(Phi.T), information(before), Qd)
        rest = T if rest is None else _then(rest, T)
    Phi, _, Qd = steps.step(events[0][0] * 1e-9)

    def with_first(info: np.ndarray) -> Riccati:
        first = (np.ascontiguousarray(Phi.T), info, Qd)
        return first if rest is None else _then(first, rest)

    # P is taken as right after samples: the first period starts without any
    X = _apply(with_first(np.zeros((n, n))), P)
    period = with_first(information(events[-1][1]))
    periods = HORIZON_UPDATES // sum(len(names) for _, names in events)
    X = _power_fixed_point(period, X, max(periods - 1, 0), _then, _apply)
    # X is predicted at the last sample time of a period: its updates, then one more period for the
    # gains of every sample (the design filter has converged) and the actual covariance of those gains
    design_P = X
    for name in events[-1][1]:
        design_P = _updated(design_P, design.measurements[name], intervals[name])[0]
    if truth is None:
        return design_P, design_P
    true_steps = DiscretizationCache(truth.F, truth.Qc)
    eye = np.eye(n)
    # one more period with the converged gains: the map of the error covariance over it, and what the
    # true noises add beyond the design's (the same gains, the same map)
    excess: tuple[np.ndarray, np.ndarray] | None = None
    Pd = design_P
    for step_ns, names in events:
        Phi, PhiT, Qd = steps.step(step_ns * 1e-9)
        Pd = predicted(Pd, Phi, PhiT, Qd)
        M, W = Phi, true_steps.step(step_ns * 1e-9)[2] - Qd
        for name in names:
            m, mt = design.measurements[name], truth.measurements[name]
            Pd, gain = _updated(Pd, m, intervals[name])
            A = update_map(gain, m.h, eye)
            dr = 0.0 if m.integrator is not None else (mt.sigma2 - m.sigma2) / intervals[name]
            M, W = A @ M, joseph(W, A, dr, np.outer(gain, gain))
            if m.integrator is not None:
                M[m.integrator, :] = 0.0
                W = without_state(W, m.integrator)
        excess = (M, W) if excess is None else _lyapunov_then(excess, (M, W))
    assert excess is not None
    # the actual covariance is the design's plus what the excess noise builds up over the horizon
    # (converged where the gains make the error stationary; a direction no sample observes grows no
    # further than the sample-by-sample recursion lets it)
    actual = Pd + _power_fixed_point(excess, np.zeros((n, n)), periods, _lyapunov_then, _lyapunov_apply)
    return Pd, 0.5 * (actual + actual.T)


def _updated(P: np.ndarray, m, interval: float) -> tuple[np.ndarray, np.ndarray]:
    """The covariance after one sample of the measurement ``m`` (noise sigma2 / interval; an interval
    integrator's exact, and it restarts) and its gain."""
    PH = P @ m.h
    S = float(m.h @ PH) + (0.0 if m.integrator is not None else m.sigma2 / interval)
    if not S > 0.0:
        return P, np.zeros_like(PH)
    gain = PH / S
    out = P - np.outer(PH, PH) / S
    if m.integrator is not None:
        out = without_state(out, m.integrator)
    return 0.5 * (out + out.T), gain


def _schedule_recursion(design: StateSpaceModel, truth: StateSpaceModel | None, intervals: Mapping[str, float],
                        P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The design filter's covariance recursion over the sensors' schedule until it converges, and
    (with ``truth``) the actual error covariance of its gains under ``truth``'s noises: by doubling
    where the schedule has a short period and no sensor integrates (:func:`_periodic_recursion`),
    else sample by sample for at most :data:`HORIZON_UPDATES` samples."""
    periodic = _periodic_recursion(design, truth, intervals, P)
    if periodic is not None and all(_covariance_like(M) for M in periodic):
        return periodic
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
