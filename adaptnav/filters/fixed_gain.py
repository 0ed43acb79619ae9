"""The book's fixed-gain steady-state filters as light running filters.

A stationary filter of the book is a linear time-invariant system driven by the sensor outputs,
d xh/dt = A xh + B y, estimate = C xh. Samples arrive at any times; between two samples each input is
held (zero-order hold), and the step is discretised exactly (step-invariant method, (3.147)-(3.148)).
Factories build the classic ones:

* :func:`position_filter` (6.59)/(6.60): second-order Butterworth, ds = (v + 2 rho e) dt, dv = 2 rho^2 e dt;
* :func:`complementary_filter` (9.34): position + velocity meters, invariant to the motion;
* :func:`complementary_with_bias` (9.40): the same with a slow integrator removing a velocity bias;
* :func:`from_observer`: any steady-state Kalman gain, d xh = (F xh + K (y - H xh)) dt.

They cost a few microseconds per sample and carry no covariance: the synthesis gives their error.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.linalg import expm


class FixedGainFilter:
    """A continuous LTI filter with held inputs y: (position, velocity) = C xh + D y.

    ``C`` is 2 x n and ``D`` (default 0) 2 x m, rows for position and velocity; inputs are named.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, inputs: Sequence[str],
                 D: np.ndarray | None = None) -> None:
        self.A = np.atleast_2d(np.asarray(A, dtype=float))
        self.B = np.atleast_2d(np.asarray(B, dtype=float))
        n, m = self.A.shape[0], len(inputs)
        if self.B.shape != (n, m):
            raise ValueError(f"B must be {n}x{m}")
        self.C = np.asarray(C, dtype=float).reshape(2, n)
        self.D = np.zeros((2, m)) if D is None else np.asarray(D, dtype=float).reshape(2, m)
        self.inputs = tuple(inputs)
        self.x = np.zeros(self.A.shape[0])
        self.held = np.zeros(len(inputs))
        self.t: float | None = None
        self._steps: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def _step(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        key = round(dt * 1e9)
        hit = self._steps.get(key)
        if hit is None:
            n, m = self.B.shape
            M = np.zeros((n + m, n + m))
            M[:n, :n] = self.A
            M[:n, n:] = self.B
            E = expm(M * (key * 1e-9))
            hit = self._steps[key] = (E[:n, :n], E[:n, n:])
        return hit

    def advance(self, t: float) -> None:
        """Integrate the held inputs up to time ``t``."""
        if self.t is not None and t > self.t:
            Ad, Bd = self._step(t - self.t)
            self.x = Ad @ self.x + Bd @ self.held
        self.t = t if self.t is None else max(self.t, t)

    def feed(self, sensor: str, t: float, value: float) -> tuple[float, float]:
        """Take a sample of input ``sensor`` at ``t``; returns (position, velocity) right after it."""
        self.advance(t)
        self.held[self.inputs.index(sensor)] = value
        return self.output()

    def output(self) -> tuple[float, float]:
        pos, vel = self.C @ self.x + self.D @ self.held
        return float(pos), float(vel)

    def initialize(self, position: float, velocity: float = 0.0) -> None:
        """Start from a given output (the book's block З handing over the memorised coordinate)."""
        target = np.array([position, velocity]) - self.D @ self.held
        self.x = np.linalg.lstsq(self.C, target, rcond=None)[0]


def position_filter(rho: float, sensor: str = "position") -> FixedGainFilter:
    """The stationary position-meter filter (6.59)/(6.60), rho = (beta/2)^(1/4) C^(1/2) sigma^(-1/2) (6.21).

    States (s, v): ds = (v + 2 rho (x - s)) dt, dv = 2 rho^2 (x - s) dt.
    """
    A = np.array([[-2 * rho, 1.0], [-2 * rho**2, 0.0]])
    B = np.array([[2 * rho], [2 * rho**2]])
    return FixedGainFilter(A, B, np.eye(2), [sensor])


def complementary_filter(rho: float, position: str = "position", velocity: str = "velocity") -> FixedGainFilter:
    """The invariant position + velocity filter (9.34), rho = sigma2/sigma1 (9.33); D = sigma1 sigma2 (9.39).

    ds = (x2 + rho (x1 - s)) dt; the velocity output is the velocity meter itself.
    """
    return FixedGainFilter([[-rho]], [[rho, 1.0]], [[1.0], [0.0]], [position, velocity], D=[[0.0, 0.0], [0.0, 1.0]])


def complementary_with_bias(rho: float, nu: float, position: str = "position",
                            velocity: str = "velocity") -> FixedGainFilter:
    """(9.40): a slow pole nu << rho removes a constant velocity-meter bias.

    Observer form: ds = (x2 - b + (rho + nu)(x1 - s)) dt, db = -rho nu (x1 - s) dt.
    """
    A = np.array([[-(rho + nu), -1.0], [rho * nu, 0.0]])
    B = np.array([[rho + nu, 1.0], [-rho * nu, 0.0]])
    # The velocity output is the meter corrected by the bias estimate: x2 - b.
    return FixedGainFilter(A, B, [[1.0, 0.0], [0.0, -1.0]], [position, velocity], D=[[0.0, 0.0], [0.0, 1.0]])


def from_observer(F: np.ndarray, H: np.ndarray, K: np.ndarray, C: np.ndarray,
                  inputs: Sequence[str]) -> FixedGainFilter:
    """A steady-state Kalman filter as a fixed-gain observer: d xh = (F xh + K (y - H xh)) dt.

    ``H`` has one row per input, ``K`` one column per input, ``C`` the position and velocity rows.
    """
    F, H, K = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (F, H, K))
    return FixedGainFilter(F - K @ H, K, C, inputs)
