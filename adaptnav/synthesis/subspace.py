"""Invariant subspaces of linear systems, computed with orthogonal bases (no matrix powers).

The steady-state synthesis has to know which directions of the state the sensors can never see:
the unobservable subspace of (F, H), the largest F-invariant subspace inside ker H. It is found by
the orthogonal recursion V_{k+1} = {x in V_k : F x in V_k}, which multiplies by F once per step, so
the book's widely spread rates (beta = 1e-5, Omega^2 = 1.5e-6 next to 1) do not get raised to
powers as in the observability matrix [H; HF; HF^2; ...].
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import schur

RANK_TOL = 1e-13
"""Relative tolerance of the rank decisions (singular values below it times the scale are zero): a
slow bias (gamma = 1e-5) is told from the coordinate only through gamma^2 ~ 1e-10 terms."""


def null_space(M: np.ndarray, scale: float | None = None, tol: float = RANK_TOL) -> np.ndarray:
    """Orthonormal basis (columns) of the null space of ``M``; singular values below
    ``tol * scale`` (default: the largest one, at least 1) count as zero."""
    n = M.shape[1]
    if M.shape[0] == 0 or not M.any():
        return np.eye(n)
    _, sv, vt = np.linalg.svd(M)
    ref = scale if scale is not None else max(float(sv[0]), 1.0)
    rank = int((sv > tol * ref).sum())
    return vt[rank:].T.copy()


def complement(V: np.ndarray, n: int) -> np.ndarray:
    """Orthonormal basis of the orthogonal complement of span(V) in R^n."""
    if V.shape[1] == 0:
        return np.eye(n)
    return null_space(V.T, scale=1.0)


def unobservable_subspace(F: np.ndarray, H: np.ndarray, tol: float = RANK_TOL) -> np.ndarray:
    """Orthonormal basis of the unobservable subspace of (F, H) (n x k, k = 0 when observable)."""
    n = F.shape[0]
    norms = np.linalg.norm(H, axis=1) if H.size else np.zeros(0)
    Hn = H[norms > 0.0] / norms[norms > 0.0, None] if H.size else np.zeros((0, n))
    V = null_space(Hn, scale=1.0, tol=tol)
    scale = max(float(np.linalg.norm(F, 2)), 1.0)
    while V.shape[1]:
        FV = F @ V
        outside = FV - V @ (V.T @ FV)
        a = null_space(outside, scale=scale, tol=tol)
        if a.shape[1] == V.shape[1]:
            break
        V = np.linalg.qr(V @ a)[0] if a.shape[1] else np.zeros((n, 0))
    return V


def controllable_subspace(F: np.ndarray, B: np.ndarray, tol: float = RANK_TOL) -> np.ndarray:
    """Orthonormal basis of the subspace reachable from the inputs B of dx = F x + B u."""
    return complement(unobservable_subspace(F.T, B.T, tol), F.shape[0])


ZERO_EIG_TOL = 1e-7
"""Eigenvalues below this times the system's scale count as zero: loose enough for a defective zero
eigenvalue (its computed value scatters as sqrt(eps)) and for bases that are exact to ~1e-10 only."""


def decaying(A: np.ndarray, scale: float) -> bool:
    """Whether every eigenvalue of the small matrix A has Re < -ZERO_EIG_TOL * scale."""
    return bool((np.linalg.eigvals(A).real < -ZERO_EIG_TOL * scale).all())


def non_decaying_part(F: np.ndarray, V: np.ndarray, scale: float) -> np.ndarray:
    """Orthonormal basis of the part of an F-invariant subspace span(V) (orthonormal columns) where
    F does not decay: the invariant subspace of V^T F V for eigenvalues with Re >= -ZERO_EIG_TOL * scale."""
    if V.shape[1] == 0:
        return V
    threshold = -ZERO_EIG_TOL * scale
    _, Z, k = schur(V.T @ F @ V, output="real", sort=lambda re, im: re >= threshold)
    return V @ Z[:, :k]


def zero_eigenspace_projector(A: np.ndarray, scale: float = 1.0, tol: float = ZERO_EIG_TOL) -> np.ndarray:
    """Spectral projector onto the generalised eigenspace of the (near-)zero eigenvalues of a small
    square matrix, along the other generalised eigenspaces; |lambda| <= tol * scale counts as zero
    (``scale``: the size of the system A was restricted from; loose enough for a defective zero
    eigenvalue, whose computed value scatters as sqrt(eps))."""
    k = A.shape[0]
    if k == 0:
        return np.zeros((0, 0))
    threshold = tol * scale
    _, Zs, nz = schur(A, output="complex", sort=lambda x: abs(x) <= threshold)
    if nz == 0:
        return np.zeros((k, k))
    if nz == k:
        return np.eye(k)
    _, Ys, _ = schur(A, output="complex", sort=lambda x: abs(x) > threshold)
    basis = np.hstack([Zs[:, :nz], Ys[:, : k - nz]])
    select = np.zeros((k, k))
    select[:nz, :nz] = np.eye(nz)
    return np.real(basis @ select @ np.linalg.inv(basis))


def touches(row: np.ndarray, basis: np.ndarray, tol: float = 1e-8) -> bool:
    """Whether the functional ``row`` has a component along span(basis) (orthonormal columns)."""
    if basis.shape[1] == 0:
        return False
    return bool(np.abs(row @ basis).max() > tol * max(1.0, float(np.abs(row).max())))
