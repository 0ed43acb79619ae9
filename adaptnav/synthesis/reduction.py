"""Random constants in the steady state: which are learned, and what the others add (6.49)-(6.50).

A random constant (c1, c2, a constant bias (2.60), a constant gyro drift) has no dynamics and no
noise, so a Riccati equation has no stabilising solution while it is in the model. After an infinite
time of data the book's steady state treats such constants in one of two ways (§3.3 point 3, §6.3):

* **learned**: every constant whose coordinate vanishes on the unobservable subspace N of (F, H) is
  eventually known exactly (its information grows without bound). It is deleted, exactly as the book
  designs its stationary filters from the non-deterministic parts only (the constant is then removed
  by the filter's astatism or a weak loop, (3.70));
* **not learned**: a constant entangled with another state, like a position meter's bias b with the
  initial coordinate c0 (only c0 + b is observable), or a velocity meter's bias with the mean velocity
  c1. The core filter is designed without it, and the output error gains the conditional variance of
  the entangled combination: with N spanned by V, the observable combinations known exactly and the
  prior precision Lambda (1/C0^2 on the coordinate, 1/B^2 on each constant, 0 elsewhere because
  the priors of non-constant states are forgotten), the unobservable coordinates alpha have
  covariance (V^T Lambda V)^-1 and an output row h adds lim h e^{Ft} V Cov(alpha) V^T e^{F^T t} h^T.
  For the position meter this is C0^2 B^2 / (C0^2 + B^2), which the book rounds to min(C0^2, B^2)
  in D_s0 = D_r + min(C0^2, B^2) (6.49)-(6.50) (B^2 when the start is diffuse, (6.63)); an error that
  grows without bound (a constant entering through an integrator that nothing observes) is infinite.

Like the book's sum, this treats the observable combination (c0 + b) as known exactly and the
constant's error as independent of the core filter's error (the smoothing error of c0 + b is
neglected against C0^2 and B^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adaptnav.synthesis.subspace import complement, null_space, unobservable_subspace, zero_eigenspace_projector
from adaptnav.synthesis.system import ContinuousSystem

_ZERO = 1e-8
"""Entries of an orthonormal basis below this count as zero."""


@dataclass(frozen=True, eq=False)
class Reduction:
    """The constant-free core system and the variance the constants left in it add to the outputs."""

    core: ContinuousSystem
    learned: tuple[str, ...]
    unlearned: tuple[str, ...]
    constant_s: float
    """Position variance added by the constants that are not learned (inf: grows without bound)."""
    constant_v: float
    """Velocity variance added by the constants that are not learned."""


def reduce_constants(system: ContinuousSystem) -> Reduction:
    """Delete the learned constants, then set the others aside with their variance contribution."""
    learned: list[str] = []
    sys1 = system
    while True:
        consts = sys1.constant_states()
        N = unobservable_subspace(sys1.F, sys1.H)
        done = [c for c in consts if np.abs(N[sys1.states.index(c)]).max(initial=0.0) < _ZERO]
        if not done:
            break
        learned += done
        sys1 = sys1.without(done)
    unlearned = sys1.constant_states()
    core = sys1.without(unlearned)
    if not unlearned:
        return Reduction(core, tuple(learned), (), 0.0, 0.0)
    N = unobservable_subspace(sys1.F, sys1.H)
    cov = _unobservable_covariance(sys1, N, unlearned)
    limit = _limit_rows(sys1.F, N)
    return Reduction(
        core, tuple(learned), unlearned,
        constant_s=_added_variance(sys1.position @ N, limit, cov),
        constant_v=_added_variance(sys1.velocity @ N, limit, cov),
    )


def _unobservable_covariance(
    sys1: ContinuousSystem, N: np.ndarray, constants: tuple[str, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Covariance of the coordinates alpha along N given everything observable, as (B, C, U):
    alpha = B beta + U gamma with Cov(beta) = C and gamma unbounded (no prior reaches it)."""
    known, informed, precision = [], [], []
    for i, name in enumerate(sys1.states):
        if (name not in constants and name != "s") or sys1.diffuse[i]:
            continue
        if sys1.P0[i] == 0.0:
            known.append(i)
        else:
            informed.append(i)
            precision.append(1.0 / sys1.P0[i])
    Z = null_space(N[known], scale=1.0) if known else np.eye(N.shape[1])  # alpha in span(Z)
    M = N[informed] @ Z
    U = Z @ null_space(M, scale=1.0)
    B = Z @ complement(null_space(M, scale=1.0), Z.shape[1])
    lam = B.T @ (N[informed].T * np.array(precision)) @ N[informed] @ B
    return B, np.linalg.inv(0.5 * (lam + lam.T)), U


def _limit_rows(F: np.ndarray, N: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """F restricted to N and the projector onto its zero eigenspace (the part that does not decay)."""
    FN = N.T @ F @ N
    return FN, zero_eigenspace_projector(FN, scale=max(1.0, float(np.linalg.norm(F, 2))))


def _added_variance(
    hN: np.ndarray, limit: tuple[np.ndarray, np.ndarray], cov: tuple[np.ndarray, np.ndarray, np.ndarray]
) -> float:
    """lim_t h e^{F t} V Cov V^T e^{F^T t} h^T for an output row already expressed on N (hN = h V)."""
    if np.abs(hN).max(initial=0.0) < _ZERO:
        return 0.0
    FN, P0 = limit
    g = hN @ P0
    if np.abs(g @ FN).max(initial=0.0) > _ZERO * max(1.0, float(np.abs(FN).max(initial=0.0))):
        return math.inf
    B, C, U = cov
    if np.abs(g @ U).max(initial=0.0) > _ZERO:
        return math.inf
    gb = g @ B
    return max(float(gb @ C @ gb), 0.0)
