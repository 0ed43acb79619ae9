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


def _steps(models: Sequence[StateSpaceModel], schedule: Schedule) -> list[tuple[np.ndarray, np.ndarray]]:
    """Phi and Qd of every step of ``schedule``, stacked over ``models`` (one pair per distinct step)."""
    pairs: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    out = []
    t = 0.0
    for ts, _ in schedule:
        key = round((ts - t) * 1e9)
        if key not in pairs:
            steps = [van_loan(m.F, m.Qc, ts - t) for m in models]
            pairs[key] = (np.stack([s[0] for s in steps]), np.stack([s[1] for s in steps]))
        out.append(pairs[key])
        t = ts
    return out


def _rows(models: Sequence[StateSpaceModel], periods: dict[str, float], schedule: Schedule
          ) -> list[tuple[np.ndarray, np.ndarray]]:
    """h (draws, n) and the per-sample variance r (draws,) of every sample of ``schedule``."""
    rows = {name: (np.stack([m.measurements[name].h for m in models]),
                   np.array([m.measurements[name].sigma2 / periods[name] for m in models]))
            for name in {sensor for _, sensor in schedule}}
    return [rows[sensor] for _, sensor in schedule]


def _outer(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[:, :, None] * b[:, None, :]


def _sandwich(A: np.ndarray, P: np.ndarray) -> np.ndarray:
    return A @ P @ np.swapaxes(A, 1, 2)


def filter_gains_batch(models: Sequence[StateSpaceModel], periods: dict[str, float], schedule: Schedule
                       ) -> list[np.ndarray]:
    """The gains (draws, n) of the Kalman filters of ``models`` (finite priors, the same states) at
    every sample of ``schedule``: the recursion of :func:`filter_gains`, over all models at once."""
    P = np.stack([m.P0 for m in models])
    eye = np.eye(P.shape[1])
    gains = []
    for (Phi, Qd), (h, r) in zip(_steps(models, schedule), _rows(models, periods, schedule), strict=True):
        P = _sandwich(Phi, P) + Qd
        S = np.einsum("di,dij,dj->d", h, P, h) + r
        K = np.einsum("dij,dj->di", P, h) / S[:, None]
        A = eye - _outer(K, h)
        P = _sandwich(A, P) + r[:, None, None] * _outer(K, K)
        gains.append(K)
    return gains


def filter_gains(model: StateSpaceModel, periods: dict[str, float], schedule: Schedule) -> list[np.ndarray]:
    """The gains of the Kalman filter of ``model`` (finite priors) at every sample of ``schedule``."""
    return [K[0] for K in filter_gains_batch([model], periods, schedule)]


def actual_errors(truths: Sequence[StateSpaceModel], models: Sequence[StateSpaceModel],
                  periods: dict[str, float], schedule: Schedule) -> np.ndarray:
    """:func:`actual_error` of every pair (truths[d], models[d]) at once: (draws, n, n).

    The same recursion, each step a stacked matrix product over the draws instead of a Python loop
    over them (the Monte Carlo tests over parameter draws)."""
    if len(truths) != len(models):
        raise ValueError("one model per truth")
    draws, n = len(truths), truths[0].n
    gains = filter_gains_batch(models, periods, schedule)
    C = np.zeros((draws, 2 * n, 2 * n))
    C[:, :n, :n] = np.stack([m.P0 for m in truths])
    T = np.zeros((draws, 2 * n, 2 * n))
    U = np.tile(np.eye(2 * n), (draws, 1, 1))
    eye = np.eye(n)
    for (Phi_t, Qd_t), (Phi_f, _), (h, r_true), K in zip(
            _steps(truths, schedule), _steps(models, schedule), _rows(truths, periods, schedule), gains,
            strict=True):
        T[:, :n, :n], T[:, n:, n:] = Phi_t, Phi_f
        C = _sandwich(T, C)
        C[:, :n, :n] += Qd_t
        Kh = _outer(K, h)
        U[:, n:, :n] = Kh
        U[:, n:, n:] = eye - Kh
        C = _sandwich(U, C)
        C[:, n:, n:] += r_true[:, None, None] * _outer(K, K)
    E = np.hstack([eye, -eye])
    return E @ C @ E.T


def actual_error(truth: StateSpaceModel, model: StateSpaceModel, periods: dict[str, float],
                 schedule: Schedule) -> np.ndarray:
    """The error covariance, after the last sample of ``schedule``, of the filter of ``model`` run on data
    from ``truth`` (both with the same states; the truth's priors start the true state, the estimate
    starts at zero)."""
    return actual_errors([truth], [model], periods, schedule)[0]
