"""The filter's error-covariance recursion, written once: the running filter
(:mod:`adaptnav.filters.kalman`), the tangent recursion of the accuracy indicator
(:mod:`adaptnav.accuracy.shadow`, :mod:`adaptnav.accuracy.tracker`) and the consistency of a kept
covariance (:mod:`adaptnav.filters.consistency`) all call these.

Between two samples, with the exact step Phi = exp(F dt) and Qd = int_0^dt Phi Qc Phi' (Van Loan,
:mod:`adaptnav.filters.discretize`),

    prediction   P <- Phi P Phi' + Qd

and at a sample z = h'x + v, Var v = r, with a gain K,

    update       P <- (I - K h') P (I - K h')' + r K K'            (Joseph form, any gain)

An interval integrator (an accelerometer's zeta, (2.72)) starts again from zero after every sample: its
row and column become zero. A model change carries the states both models have (:func:`carried_states`).
No function changes its arguments: the filter keeps references to old arrays to go back to.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def predicted(P: np.ndarray, Phi: np.ndarray, PhiT: np.ndarray, Qd: np.ndarray,
              symmetrize: bool = False) -> np.ndarray:
    """Phi P Phi' + Qd; with ``symmetrize``, Phi P Phi' is made exactly symmetric before Qd is added
    (the products round a few ulps differently on either side of the diagonal)."""
    P = Phi.dot(P).dot(PhiT)
    if symmetrize:
        P = (P + P.T) * 0.5
    return P + Qd


def update_map(K: np.ndarray, h: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """I - K h', the map of the error of an update with gain ``K`` on the row ``h``."""
    return eye - K[:, None] * h


def joseph(P: np.ndarray, A: np.ndarray, r: float, KK: np.ndarray) -> np.ndarray:
    """A P A' + r K K' with A = :func:`update_map` and KK = K K': the error covariance after an update
    with any gain (not symmetrised)."""
    P = A @ P @ A.T
    if r:
        P = P + r * KK
    return P


def without_state(M: np.ndarray, index: int) -> np.ndarray:
    """A copy of a covariance (or of a stack of them, the last two axes) whose row and column
    ``index`` are zero: the state was set to zero exactly (a restarted integrator)."""
    M = M.copy()
    M[..., index, :] = 0.0
    M[..., :, index] = 0.0
    return M


def carried_states(old: Sequence[str], new: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """The indices in ``new`` and in ``old`` of the states both models have (in the order of ``new``):
    what a model change carries; the other new states start from their prior, the other old ones are
    marginalised out."""
    index = {name: i for i, name in enumerate(old)}
    pairs = [(i, index[name]) for i, name in enumerate(new) if name in index]
    return np.array([p[0] for p in pairs], dtype=int), np.array([p[1] for p in pairs], dtype=int)
