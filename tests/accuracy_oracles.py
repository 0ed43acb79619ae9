"""Oracles of the accuracy tests, written independently of :mod:`adaptnav.accuracy`.

:func:`actual_error` is the error covariance a Kalman filter really has when it runs with the gains of
one model while the data come from another: the joint covariance of the true state x and of the
filter's estimate x^ propagated side by side (no linearisation, no derivative), the textbook
"mistuned filter" analysis. With the filter's own model as the truth it is the filter's P.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from adaptnav.filters.discretize import van_loan as _van_loan
from adaptnav.models.statespace import StateSpaceModel


def van_loan(F: np.ndarray, Qc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Phi and Qd of a step, cached by value (periodic schedules revisit a few steps)."""
    return _cached(F.tobytes(), Qc.tobytes(), F.shape[0], round(dt * 1e9))


@lru_cache(maxsize=4096)
def _cached(F: bytes, Qc: bytes, n: int, dt_ns: int) -> tuple[np.ndarray, np.ndarray]:
    return _van_loan(np.frombuffer(F).reshape(n, n), np.frombuffer(Qc).reshape(n, n), dt_ns * 1e-9)

Schedule = Sequence[tuple[float, str]]
"""(time, sensor) of every sample, in time order."""


def periodic(periods: dict[str, float], duration: float) -> list[tuple[float, str]]:
    """Samples of every point sensor at multiples of its period, in time order (ties by name)."""
    out = []
    for name, p in periods.items():
        k = 1
        while k * p <= duration + 1e-9:
            out.append((round(k * p, 9), name))
            k += 1
    return sorted(out)


def filter_gains(model: StateSpaceModel, periods: dict[str, float], schedule: Schedule) -> list[np.ndarray]:
    """The gains of the Kalman filter of ``model`` (finite priors) at every sample of ``schedule``."""
    P = model.P0.copy()
    t = 0.0
    gains = []
    for ts, sensor in schedule:
        Phi, Qd = van_loan(model.F, model.Qc, ts - t)
        P = Phi @ P @ Phi.T + Qd
        t = ts
        m = model.measurements[sensor]
        r = m.sigma2 / periods[sensor]
        S = float(m.h @ P @ m.h) + r
        K = P @ m.h / S
        A = np.eye(model.n) - np.outer(K, m.h)
        P = A @ P @ A.T + r * np.outer(K, K)
        gains.append(K)
    return gains


def actual_error(truth: StateSpaceModel, model: StateSpaceModel, periods: dict[str, float],
                 schedule: Schedule) -> np.ndarray:
    """The error covariance, after the last sample of ``schedule``, of the filter of ``model`` run on data
    from ``truth`` (both with the same states; the truth's priors start the true state, the estimate
    starts at zero)."""
    n = truth.n
    gains = filter_gains(model, periods, schedule)
    C = np.zeros((2 * n, 2 * n))
    C[:n, :n] = truth.P0
    t = 0.0
    for (ts, sensor), K in zip(schedule, gains, strict=True):
        dt = ts - t
        Phi_t, Qd_t = van_loan(truth.F, truth.Qc, dt)
        Phi_f, _ = van_loan(model.F, model.Qc, dt)
        T = np.zeros((2 * n, 2 * n))
        T[:n, :n], T[n:, n:] = Phi_t, Phi_f
        C = T @ C @ T.T
        C[:n, :n] += Qd_t
        t = ts
        h = truth.measurements[sensor].h
        r_true = truth.measurements[sensor].sigma2 / periods[sensor]
        U = np.eye(2 * n)
        U[n:, :n] = np.outer(K, h)
        U[n:, n:] = np.eye(n) - np.outer(K, h)
        C = U @ C @ U.T
        C[n:, n:] += r_true * np.outer(K, K)
    E = np.hstack([np.eye(n), -np.eye(n)])
    return E @ C @ E.T
