"""Steady-state optimal filters: the continuous algebraic Riccati equation and its sampled twin.

Continuous (the book's infinite-interval Wiener filter, §3.4 and §4.3, in Kalman form): with
correlated process/measurement noise (an inertial accelerometer, theory ch05-08 section 4.2 note),

    0 = F P + P F^T + Q - (P H^T + S) R^-1 (H P + S^T),    K = (P H^T + S) R^-1,

i.e. the ordinary CARE of Abar = F - S R^-1 H, Qbar = Q - S R^-1 S^T. The filter is
dx^/dt = F x^ + K (y - H x^); its poles are the eigenvalues of F - K H, the stable roots of the
book's characteristic equations ((6.14), (8.39), (9.28 corrected), (10.5 corrected), ...), and its
speed of response is T = 1 / min |Re pole| (3.139).

Random constants are handled first (:mod:`.reduction`). What remains may still have unobservable
modes that do not decay (position under dead reckoning, (8.21)-(8.23)): the CARE is then solved on
the quotient by them (detectable: any other unobservable mode decays), the cross-covariance of the
unobservable part follows from a Sylvester equation (so its gains, e.g. the position path of (8.21),
are defined), and its variance is reported as unbounded, with the linear growth rate when it is a
pure integration (8.22). Both Riccati solutions are polished by Newton steps and checked to be
stabilising.

Sampled: periodic samples of step T from the exact (Van Loan) discretisation and the DARE, the
steady state of a discrete Kalman filter, e.g. the exact-sample predictor (11.13)-(11.15).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import (
    LinAlgError,
    solve_continuous_are,
    solve_continuous_lyapunov,
    solve_discrete_are,
    solve_discrete_lyapunov,
    solve_sylvester,
)

from adaptnav.filters.discretize import van_loan
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.statespace import StateSpaceModel
from adaptnav.synthesis.reduction import Reduction, reduce_constants
from adaptnav.synthesis.subspace import (
    complement,
    decaying,
    non_decaying_part,
    touches,
    unobservable_subspace,
)
from adaptnav.synthesis.system import ContinuousSystem, continuous_system

_POLISH = 2
"""Newton steps after the Schur-method Riccati solvers (their residual is ~1e-9 relative here)."""


@dataclass(frozen=True, eq=False)
class SteadyState:
    """The steady-state optimal filter of one axis and its error variances.

    ``system`` is the constant-free core the filter runs on; ``K`` (states x sensors) and ``P`` are
    over ``system.states``. ``unbounded`` spans the directions whose error variance grows without
    limit (empty when the filter has a true steady state); P is zero along them."""

    system: ContinuousSystem
    K: np.ndarray
    P: np.ndarray
    poles: np.ndarray
    unbounded: np.ndarray
    growth: np.ndarray | None
    """d/dt of the covariance along ``unbounded`` when it grows linearly (pure integration), else None."""
    constants: Reduction

    @property
    def sensors(self) -> tuple[str, ...]:
        return self.system.sensors

    @property
    def states(self) -> tuple[str, ...]:
        return self.system.states

    @property
    def A(self) -> np.ndarray:
        """Closed-loop matrix F - K H of the estimator."""
        return self.system.F - self.K @ self.system.H

    @property
    def gains(self) -> dict[str, np.ndarray]:
        """Steady-state gain vector of each sensor, over ``states``."""
        return {name: self.K[:, i] for i, name in enumerate(self.sensors)}

    def variance(self, row: np.ndarray) -> float:
        """Steady error variance of the core functional ``row`` (inf when it grows without bound)."""
        if touches(row, self.unbounded):
            return math.inf
        return max(float(row @ self.P @ row), 0.0)

    def growth_rate(self, row: np.ndarray) -> float | None:
        """d/dt of the error variance of an unbounded output that grows linearly, e.g. (8.22)."""
        if self.growth is None or not math.isinf(self.variance(row)):
            return None
        hN = row @ self.unbounded
        return float(hN @ self.growth @ hN)

    @property
    def D_s(self) -> float:
        """Steady position error variance, including the constants not learned (6.49)-(6.50)."""
        return self.variance(self.system.position) + self.constants.constant_s

    @property
    def D_v(self) -> float:
        """Steady velocity error variance."""
        return self.variance(self.system.velocity) + self.constants.constant_v

    @property
    def growth_s(self) -> float | None:
        """Linear growth rate of the position variance under dead reckoning (8.22), if it grows so."""
        if not math.isinf(self.variance(self.system.position)) or math.isinf(self.constants.constant_s):
            return None
        return self.growth_rate(self.system.position)

    @property
    def time_constant(self) -> float:
        """T = 1 / min |Re xi_i| over the filter poles (3.139)."""
        re = np.abs(self.poles.real)
        return math.inf if re.size == 0 or re.min() == 0.0 else 1.0 / float(re.min())


def steady_state(model: StateSpaceModel, sensors: Sequence[str] | None = None) -> SteadyState:
    """The steady-state optimal filter for ``sensors`` (default: all) of an assembled model."""
    red = reduce_constants(continuous_system(model, sensors))
    sys0 = red.core
    F, Q, H, R, S = sys0.F, sys0.Q, sys0.H, sys0.R, sys0.S
    Rinv = np.linalg.inv(R)
    split = _marginal_unobservable(F, H)
    if split is None:
        P = _care(F, Q, H, R, S)
        K = (P @ H.T + S) @ Rinv
        return SteadyState(sys0, K, P, np.linalg.eigvals(F - K @ H), np.zeros((sys0.n, 0)), None, red)
    W, N = split
    Fo, Ho = W.T @ F @ W, H @ W
    Po = _care(Fo, W.T @ Q @ W, Ho, R, W.T @ S)
    Ko = (Po @ Ho.T + W.T @ S) @ Rinv
    Ao = Fo - Ko @ Ho
    FNo, FNN, SN = N.T @ F @ W, N.T @ F @ N, N.T @ S
    X = solve_sylvester(FNN, Ao.T, -(FNo @ Po + N.T @ Q @ W - SN @ Ko.T))  # P_No
    KN = (X @ Ho.T + SN) @ Rinv
    K = W @ Ko + N @ KN
    P = W @ Po @ W.T
    growth = None
    if np.abs(FNN).max() < 1e-8 * max(1.0, np.abs(F).max()):
        growth = FNo @ X.T + X @ FNo.T + N.T @ Q @ N - KN @ R @ KN.T
    return SteadyState(sys0, K, P, np.linalg.eigvals(Ao), N, growth, red)


def design(
    motion: MotionParams, sensors: Mapping[str, SensorParams], use: Sequence[str] | None = None
) -> SteadyState:
    """Assemble the book's model for ``sensors`` and design the steady-state filter for ``use``."""
    return steady_state(assemble(motion, sensors), use)


@dataclass(frozen=True, eq=False)
class DiscreteSteadyState:
    """Steady state of the discrete Kalman filter for samples every ``step`` seconds (DARE).

    ``P_prior`` is the variance just before a sample (the largest, the one-step prediction) and
    ``P_post`` just after it; both over ``system.states``, zero along ``unbounded``."""

    system: ContinuousSystem
    step: float
    Phi: np.ndarray
    Qd: np.ndarray
    Rd: np.ndarray
    K: np.ndarray
    P_prior: np.ndarray
    P_post: np.ndarray
    unbounded: np.ndarray
    constants: Reduction

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of the predictor's closed loop Phi (I - K H) (inside the unit circle)."""
        return np.linalg.eigvals(self.Phi @ (np.eye(self.system.n) - self.K @ self.system.H))

    def prediction(self, steps: int) -> np.ndarray:
        """Covariance ``steps`` sample periods after a sample with no further data (steps >= 0)."""
        if steps < 0:
            raise ValueError("steps must be >= 0")
        P = self.P_post
        for _ in range(steps):
            P = self.Phi @ P @ self.Phi.T + self.Qd
        return P

    def variance(self, row: np.ndarray, P: np.ndarray) -> float:
        if touches(row, self.unbounded):
            return math.inf
        return max(float(row @ P @ row), 0.0)

    def D_s(self, steps: int = 1) -> float:
        """Position error variance ``steps`` periods after a sample (1: just before the next one)."""
        return self.variance(self.system.position, self.prediction(steps)) + self.constants.constant_s

    def D_v(self, steps: int = 1) -> float:
        return self.variance(self.system.velocity, self.prediction(steps)) + self.constants.constant_v


def discrete_steady_state(
    model: StateSpaceModel, step: float, sensors: Sequence[str] | None = None,
    sample_variance: Mapping[str, float] | None = None,
) -> DiscreteSteadyState:
    """DARE steady state for synchronous samples of point sensors every ``step`` seconds.

    Each sample has variance sigma2/step (a white intensity averaged over the period), unless
    ``sample_variance`` gives it (0 for the book's exact samples, §11.2)."""
    if not step > 0.0:
        raise ValueError("step must be > 0")
    red = reduce_constants(continuous_system(model, sensors))
    sys0 = red.core
    if any(k == "acceleration" for k in sys0.kinds):
        raise ValueError("periodic samples are modelled for position and velocity meters only")
    given = dict(sample_variance or {})
    unknown = set(given) - set(sys0.sensors)
    if unknown:
        raise ValueError(f"sample_variance for sensors not designed for: {sorted(unknown)}")
    rd = [given.get(name, float(sys0.R[i, i]) / step) for i, name in enumerate(sys0.sensors)]
    if any(not (r >= 0.0 and math.isfinite(r)) for r in rd):
        raise ValueError("sample variances must be finite and >= 0")
    Rd = np.diag(rd)
    Phi, Qd = van_loan(sys0.F, sys0.Q, step)
    H = sys0.H
    split = _marginal_unobservable(sys0.F, H)
    W = np.eye(sys0.n) if split is None else split[0]
    N = np.zeros((sys0.n, 0)) if split is None else split[1]
    Phio, Ho = W.T @ Phi @ W, H @ W
    Po = _dare(Phio, W.T @ Qd @ W, Ho, Rd)
    Ko = Po @ Ho.T @ np.linalg.pinv(Ho @ Po @ Ho.T + Rd)
    Post = Po - Ko @ Ho @ Po
    return DiscreteSteadyState(
        sys0, step, Phi, Qd, Rd, W @ Ko, W @ Po @ W.T, W @ (0.5 * (Post + Post.T)) @ W.T, N, red,
    )


def _marginal_unobservable(F: np.ndarray, H: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(W, N): N spans the unobservable directions that do not decay (an F-invariant subspace), W its
    orthogonal complement, on which the quotient system is detectable; None when (F, H) is."""
    N = non_decaying_part(F, unobservable_subspace(F, H), max(1.0, float(np.linalg.norm(F, 2))))
    if N.shape[1] == 0:
        return None
    return complement(N, F.shape[0]), N


def _care(F: np.ndarray, Q: np.ndarray, H: np.ndarray, R: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Stabilising solution of the filter CARE with cross-intensity S, polished by Newton
    (Kleinman) steps: P is the error covariance of the filter with the gain K(P), the Lyapunov
    solution of (F - K H) P + P (F - K H)^T + Q - S K^T - K S^T + K R K^T = 0."""
    try:
        P = solve_continuous_are(F.T, H.T, Q, R, s=S)
    except (LinAlgError, ValueError) as exc:
        raise ValueError(f"the filter Riccati equation has no stabilising solution: {exc}") from exc
    Rinv = np.linalg.inv(R)
    for _ in range(_POLISH):
        K = (P @ H.T + S) @ Rinv
        P = solve_continuous_lyapunov(F - K @ H, -(Q - S @ K.T - K @ S.T + K @ R @ K.T))
        P = 0.5 * (P + P.T)
    K = (P @ H.T + S) @ Rinv
    if not decaying(F - K @ H, 0.0) or np.linalg.eigvalsh(P).min() < -1e-9 * max(1.0, np.abs(P).max()):
        raise ValueError("the filter Riccati equation has no stabilising solution (a mode neither observed "
                         "nor decaying)")
    return P


def _dare(Phi: np.ndarray, Qd: np.ndarray, H: np.ndarray, Rd: np.ndarray) -> np.ndarray:
    """One-step prediction covariance of the discrete filter (DARE), polished by Hewer steps:
    P = A P A^T + Qd + Phi K Rd K^T Phi^T with A = Phi (I - K H), K = P H^T (H P H^T + Rd)^+."""
    try:
        P = solve_discrete_are(Phi.T, H.T, Qd, Rd)
    except (LinAlgError, ValueError) as exc:
        raise ValueError(f"the discrete Riccati equation has no stabilising solution: {exc}") from exc
    eye = np.eye(Phi.shape[0])
    for _ in range(_POLISH):
        K = P @ H.T @ np.linalg.pinv(H @ P @ H.T + Rd)
        L = Phi @ K
        P = solve_discrete_lyapunov(Phi @ (eye - K @ H), Qd + L @ Rd @ L.T)
        P = 0.5 * (P + P.T)
    return P
