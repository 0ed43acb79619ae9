"""A retune carries the state the old filter made: its stated covariance must be what that state is
really worth under the new values. Oracle: a Monte Carlo run of the old filter's error process with
the true noises (the steady gain from scipy's DARE, the discretisation from scipy's expm: no code of
the package), against the covariance the bank keeps after the retune."""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from adaptnav.filters.bank import FilterBank
from adaptnav.filters.consistency import steady_covariance
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import ParamState

TRUE_SIGMA2 = 1e6
"""The position meter's true white intensity (m^2 s), sampled at 1 Hz."""
FACTOR = 30.0
"""The old filter's sigma2 was this much too small."""


def _params(sigma2: float) -> ParamState:
    motion = MotionParams(var_c1=0.0)
    return ParamState.uniform(motion, 1).with_sensor("gnss", SensorParams(kind="position", sigma2=sigma2), "config")


def _discrete(F: np.ndarray, Qc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n = F.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -F, Qc, F.T
    E = expm(M * dt)
    Phi = E[n:, n:].T
    return Phi, Phi @ E[:n, n:]


def _monte_carlo_error_variance(runs: int = 4000, steps: int = 600) -> float:
    """Position error variance of the filter tuned for sigma2 / FACTOR when the data have sigma2."""
    bank = FilterBank(_params(TRUE_SIGMA2 / FACTOR))
    model = bank.filters[0].model
    Phi, Qd = _discrete(model.F, model.Qc, 1.0)
    h = model.measurements["gnss"].h
    keep = np.diag(Qd) > 0.0  # the states that move (c1 is known: var_c1 = 0)
    idx = np.flatnonzero(keep | (h != 0.0))
    Phi, Qd, h = Phi[np.ix_(idx, idx)], Qd[np.ix_(idx, idx)], h[idx]
    P = solve_discrete_are(Phi.T, h[:, None], Qd + 1e-12 * np.eye(idx.size), np.array([[TRUE_SIGMA2 / FACTOR]]))
    K = P @ h / (h @ P @ h + TRUE_SIGMA2 / FACTOR)
    rng = np.random.default_rng(7)
    L = np.linalg.cholesky(Qd + 1e-12 * np.eye(idx.size))
    e = np.zeros((runs, idx.size))
    A = np.eye(idx.size) - np.outer(K, h)
    for _ in range(steps):
        e = e @ Phi.T + rng.standard_normal((runs, idx.size)) @ L.T
        v = rng.standard_normal(runs) * np.sqrt(TRUE_SIGMA2)
        e = e @ A.T - np.outer(v, K)
    return float(np.var(e[:, 0]))


def test_a_retune_states_what_the_carried_state_is_worth():
    bank = FilterBank(_params(TRUE_SIGMA2 / FACTOR))
    f = bank.filters[0]
    f.P = steady_covariance(f.model, {"gnss": 1.0}, np.diag([1e8, 0.0, 100.0]))
    bank.rebuild(_params(TRUE_SIGMA2))
    bank.make_consistent({"gnss": 1.0})
    stated = float(bank.filters[0].P[0, 0])
    actual = _monte_carlo_error_variance()
    optimal = float(steady_covariance(bank.filters[0].model, {"gnss": 1.0}, np.diag([1e8, 0.0, 100.0]))[0, 0])
    # 4000 independent runs: the variance is known to 2.2 %; a band of 10 % fails a 20 % error either way
    assert abs(stated / actual - 1.0) < 0.10, (stated, actual)
    assert actual > 1.3 * optimal  # the case is one where the new model's steady state alone is too small
