"""Exact discretisation of dx = F x dt + dW, E dW dW^T = Qc dt (Van Loan, 1978).

For a step dt: Phi = exp(F dt) and Qd = int_0^dt exp(F s) Qc exp(F^T s) ds, both from one matrix
exponential of the block matrix [[-F, Qc], [0, F^T]] dt. No Euler steps anywhere (docs/design.md, principle 5).
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np
from scipy.linalg import expm


def van_loan(F: np.ndarray, Qc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition matrix and process-noise covariance of one step of length ``dt`` >= 0.

    Long steps are done by scaling and squaring: the block exponential is taken for dt / 2^k with
    ||F|| dt / 2^k <= 1/2, then Phi(2h) = Phi(h)^2 and Qd(2h) = Phi(h) Qd(h) Phi(h)^T + Qd(h). One
    exponential over a long step would lose digits, because its blocks grow like exp(||F|| dt)
    before they cancel.
    """
    n = F.shape[0]
    norm = float(np.abs(F).sum(axis=1).max()) * dt if n else 0.0
    k = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    h = dt / 2**k
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -F
    M[:n, n:] = Qc
    M[n:, n:] = F.T
    E = expm(M * h)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    for _ in range(k):
        Qd = Phi @ Qd @ Phi.T + Qd
        Phi = Phi @ Phi
    Qd = 0.5 * (Qd + Qd.T)
    return Phi, Qd


class DiscretizationCache:
    """Van Loan results per step length for one model (steps are keyed to the nanosecond).

    Streams at fixed rates revisit a handful of step lengths, so the matrix exponential is computed
    once per distinct step; the step used is the rounded one (an error below 0.5 ns).
    """

    def __init__(self, F: np.ndarray, Qc: np.ndarray, size: int = 512) -> None:
        self._F = F
        self._Qc = Qc
        self._size = size
        self._cache: OrderedDict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = OrderedDict()

    def step(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Phi, Phi^T as a contiguous array, Qd) for a step of ``dt`` seconds."""
        key = round(dt * 1e9)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        Phi, Qd = van_loan(self._F, self._Qc, key * 1e-9)
        hit = (Phi, np.ascontiguousarray(Phi.T), Qd)
        self._cache[key] = hit
        if len(self._cache) > self._size:
            self._cache.popitem(last=False)
        return hit
