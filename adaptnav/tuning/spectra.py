"""Model spectra of the detrended cell channels: what the Whittle fit (:mod:`.whittle`) compares the
measured cross-spectral matrices with.

Every channel of one axis is brought to a common base grid of cells of length ``T`` (the cell mean
of its samples, :mod:`.grid`) and detrended as the book does before estimating correlations (12.5):
first differences of position channels and of inertial accelerometers with Omega > 0 (whose output
holds Omega^2 s), velocity channels and Omega = 0 accelerometers as they are. The detrended channels
are stationary, and their cross-spectral matrix is a sum of independent components (the book's
assumption that all channel errors are independent of each other and of the signal, §2.8):

* the motion: the OU velocity u of (2.26)-(2.27), du = -beta u dt + dw, E dw^2 = q_u dt with
  q_u = 2 beta C2, seen by every channel (position as s = int u, velocity as u, an accelerometer as
  s'' + Omega^2 s = -beta u + w + Omega^2 s (2.72)); one driving noise, so it couples the channels;
* each channel's white noise of intensity sigma2 (2.62): a cell mean has variance sigma2 / T;
* each channel's slow error, an OU process B2 exp(-gamma |tau|) (2.61), driven by q_b = 2 gamma B2.

The motion's part is computed exactly for cell means (continuous averages over the cell) from the
exact discretisation of the motion with one integrator per channel (:func:`motion_unit_spectrum`),
aliasing included: in closed form, the power series of its impulse responses, where beta dt <= 1
(:func:`motion_step`), the Van Loan exponential beyond; white and OU parts have closed forms
(:func:`white_unit_spectrum`, :func:`ou_unit_spectrum`). Spectra are in the convention
S(w) = sum_k Gamma(k) e^{-i w k} with Gamma(k) = E[y_{t+k} y_t^T] and w in radians per cell, so
that the expected periodogram of a Hann-tapered segment is S convolved with the taper's spectral
window (:mod:`.welch`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from adaptnav.filters.discretize import read_only, van_loan


class Channel(NamedTuple):
    """One sensor as a channel of the cell grid: its kind, for an accelerometer its Omega (2.72), and
    for a point sensor its sample rate (1/s; 0: a continuous mean over the cell, an accelerometer's)."""

    name: str
    kind: str
    Omega: float = 0.0
    rate: float = 0.0
    offset: float = 0.0
    """Seconds by which the channel's samples in a cell are centred after the cell's centre: an
    accelerometer's cell mean covers its intervals, which end at its sample times, so it sits half a
    period early (its shifted window enters the motion's model exactly, :func:`motion_unit_spectrum`);
    a velocity meter's samples may sit off-centre too."""

    @property
    def differenced(self) -> bool:
        """Whether the channel is first-differenced before its spectrum is taken (12.5)."""
        return self.kind == "position" or (self.kind == "acceleration" and self.Omega > 0.0)


def detrend_factors(channels: Sequence[Channel], omega: np.ndarray) -> np.ndarray:
    """(F, C) transfer of the detrending, 1 - e^{-iw} for differenced channels and 1 otherwise."""
    diff = np.array([ch.differenced for ch in channels])
    d = 1.0 - np.exp(-1j * omega)
    return np.where(diff[None, :], d[:, None], 1.0 + 0.0j)


def point_samples(ch: Channel, T: float) -> int:
    """How many point samples of ``ch`` a cell of length T averages (0: treated as a continuous mean:
    an accelerometer's interval means, or more than :data:`POINT_SAMPLES_MAX` samples)."""
    if ch.rate <= 0.0 or ch.kind == "acceleration":
        return 0
    m = round(ch.rate * T)
    return m if 1 <= m <= POINT_SAMPLES_MAX else 0


def _lag_rows(ch: Channel, T: float, point: int | None) -> list[dict[int, float]]:
    """The detrended cell value of a channel as sum_lag row_lag . X_{k-lag}, each row a map from the
    index in X_k = (U_k, A_k, D_k, P_1, ...) to a coefficient. U_k is u at the end of cell k,
    A_k = int_cell u dt, D_k = int_cell (int_start^t u) dt / T and P the point-sample accumulators:

    * velocity: the cell mean A_k / T, or the mean of its point samples P_k;
    * position, differenced: the cell means are s_k = s(start) + A_k - B_k with B_k = A_k - D_k the
      first moment of u over the cell, so s_k - s_{k-1} = D_k + A_{k-1} - D_{k-1}; the mean of point
      samples s(start) + P_k (P accumulates int_start^tj u / m) gives P_k + A_{k-1} - P_{k-1};
    * accelerometer (2.72): the cell mean of s'' = du/dt is (U_k - U_{k-1}) / T; with Omega > 0 it adds
      Omega^2 times the cell mean of s and is differenced.
    """
    if ch.kind == "velocity":
        return [{point: 1.0}] if point is not None else [{1: 1.0 / T}]
    if ch.kind == "position":
        if point is not None:
            return [{point: 1.0}, {1: 1.0, point: -1.0}]
        return [{2: 1.0}, {1: 1.0, 2: -1.0}]
    if ch.Omega > 0.0:
        w2 = ch.Omega**2
        return [{0: 1.0 / T, 2: w2}, {0: -2.0 / T, 1: w2, 2: -w2}, {0: 1.0 / T}]
    if point is not None:
        # u sampled at the shifted cell end (offset < 0): (P_k - P_{k-1}) / T, P_k = u(end_k + offset)
        return [{point: 1.0 / T}, {point: -1.0 / T}]
    return [{0: 1.0 / T}, {0: -1.0 / T}]


SERIES_TERMS = 26
"""Terms of the power series in x = beta dt of the motion's step (below x = 1 the 26th is below 1e-26
of the first)."""


def _series_coefficients() -> tuple[np.ndarray, np.ndarray]:
    """The impulse responses of (U, A, D) to the velocity's driving noise after s seconds are
    s^p sum_j (-beta s)^j / (j + p)! with p = 0, 1, 2 (D over T): e^{-beta s}, its integral and its
    double integral. Rows of ``phi``: those coefficients; ``q[i, j]``: the coefficients of
    int_0^t r_i r_j ds = t^(p_i + p_j + 1) sum_n (-beta t)^n q[i, j, n]."""
    n = np.arange(SERIES_TERMS)
    phi = np.array([[1.0 / math.factorial(j + p) for j in n] for p in range(3)])
    q = np.zeros((3, 3, SERIES_TERMS))
    for i in range(3):
        for k in range(3):
            conv = np.convolve(phi[i], phi[k])[:SERIES_TERMS]
            q[i, k] = conv / (n + i + k + 1)
    return phi, q


_PHI_SERIES, _Q_SERIES = _series_coefficients()


def motion_step(beta: float, T: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Qd) of (U, A, D) over ``dt`` (du = -beta u dt + dw of unit intensity, dA = u dt,
    dD = A / T dt): for beta dt <= 1 in closed form, the power series of the impulse responses
    (:func:`_series_coefficients`), which has no cancellation there, where the sums of exponentials
    lose digits as (beta dt)^-4; beyond, the Van Loan exponential."""
    x = beta * dt
    if not 0.0 <= x <= 1.0:
        F = np.array([[-beta, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0 / T, 0.0]])
        Qc = np.zeros((3, 3))
        Qc[0, 0] = 1.0
        return van_loan(F, Qc, dt)
    powers = (-x) ** np.arange(SERIES_TERMS)
    r = _PHI_SERIES @ powers                                   # phi_0, phi_1, phi_2 at -x
    scale = np.array([1.0, dt, dt * dt / T])                   # the responses' s^p (and 1/T of D)
    Phi = np.array([[r[0], 0.0, 0.0], [scale[1] * r[1], 1.0, 0.0], [scale[2] * r[2], dt / T, 1.0]])
    Qd = (_Q_SERIES @ powers) * dt * np.outer(scale, scale)
    return Phi, 0.5 * (Qd + Qd.T)


@lru_cache(maxsize=512)
def motion_cell_model(beta: float, T: float, points: tuple[tuple[tuple[float, ...], float, int], ...] = ()
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Over one cell, X_k = m U_{k-1} + eps_k with Cov eps_k = Q (unit driving intensity), for
    X = (U, A, D, P_1, ...): du = -beta u dt + dw, dA = u dt, dD = A / T dt, A, D and the P reset at each
    cell start; ``points`` lists, per sampled accumulator, (instants in [0, T), weight, source) with
    source 0 for u and 1 for int u: at each instant P += weight x source. Exact: steps of
    :func:`motion_step` between the instants. Returns (m, Q), read-only: they are kept for every
    (beta, T, points) met, across the fits' problems and iterations (a fit revisits the same rates:
    the motion held, the structure's candidates, a warm start from the last fit)."""
    if not points:
        Phi, Qd = motion_step(beta, T, T)
        return read_only(Phi[:, 0].copy(), Qd)
    n = 3 + len(points)
    instants: dict[float, list[tuple[int, int, float]]] = {}
    for k, (times, weight, source) in enumerate(points):
        for tj in times:
            instants.setdefault(round(min(max(tj, 0.0), T), 12), []).append((3 + k, source, weight))
    mean = np.zeros(n)
    mean[0] = 1.0
    cov = np.zeros((n, n))
    steps: dict[float, tuple[np.ndarray, np.ndarray]] = {}
    t = 0.0
    for t_next in [*sorted(instants), T]:
        dt = t_next - t
        if dt > 0.0:
            key = round(dt, 12)
            if key not in steps:
                steps[key] = motion_step(beta, T, dt)
            Phi3, Q3 = steps[key]
            A = np.eye(n)
            A[:3, :3] = Phi3
            mean = A @ mean
            cov = A @ cov @ A.T
            cov[:3, :3] += Q3
        for target, source, w in instants.get(t_next, ()):
            # P_target += w x_source: Sigma <- J Sigma J' for J = I + w e_t e_s', as rank-one updates
            mean[target] += w * mean[source]
            cov[target] += w * cov[source]
            cov[:, target] += w * cov[:, source]
        t = t_next
    return read_only(mean, 0.5 * (cov + cov.T))


def motion_unit_spectrum(channels: Sequence[Channel], beta: float, T: float, omega: np.ndarray) -> np.ndarray:
    """(F, C, C) cross-spectral matrix of the detrended cell means that the OU velocity produces per
    unit of its driving intensity q_u (multiply by q_u = 2 beta C2).

    With U_{k-1} = sum_j phi^(j-1) eps_U,k-j (phi = e^{-beta T}), X(z) = [I + m e_1' z^-1 / (1 - phi z^-1)]
    eps(z), and each channel is a polynomial in z^-1 of X (:func:`_lag_rows`), so
    S(w) = G Q G^H with G = P(z) H_X(z) at z = e^{iw}: exact for cell means and for means of point
    samples (:func:`point_samples`), aliasing included. A velocity meter's 5 point samples per cell keep
    a few per cent more of the OU velocity's rough high frequencies than a continuous mean would.
    """
    points: list[tuple[tuple[float, ...], float, int]] = []
    index: list[int | None] = []
    for ch in channels:
        m = point_samples(ch, T)
        if m and ch.kind in ("velocity", "position") and m <= MOTION_POINT_SAMPLES_MAX:
            index.append(3 + len(points))
            points.append((tuple((j + 0.5) * T / m + ch.offset for j in range(m)), 1.0 / m,
                           0 if ch.kind == "velocity" else 1))
        elif ch.kind == "acceleration" and -T < ch.offset < 0.0 and ch.Omega == 0.0:
            # its cell mean is (u(end + offset) - u(start + offset)) / T: u sampled at T + offset
            index.append(3 + len(points))
            points.append(((T + ch.offset,), 1.0, 0))
        else:
            index.append(None)
    m_vec, Q = motion_cell_model(float(beta), float(T), tuple(points))
    n = m_vec.size
    rows = [_lag_rows(ch, T, point) for ch, point in zip(channels, index, strict=True)]
    lags = max(len(r) for r in rows)
    L = np.zeros((lags, len(channels), n))
    for c, r in enumerate(rows):
        for lag, coeffs in enumerate(r):
            for i, v in coeffs.items():
                L[lag, c, i] = v
    zinv = np.exp(-1j * omega)
    P = np.einsum("lcx,fl->fcx", L, zinv[:, None] ** np.arange(lags)[None, :])
    phi = m_vec[0]
    g = zinv / (1.0 - phi * zinv)                                       # (F,)
    # G = P (I + m e1' g): the first column gains (P m) g
    G = P.copy()
    G[:, :, 0] += (P @ m_vec) * g[:, None]
    return G @ Q @ np.conj(np.swapaxes(G, 1, 2))


def white_unit_spectrum(channels: Sequence[Channel], T: float, omega: np.ndarray) -> np.ndarray:
    """(F, C) spectrum of each channel's white noise per unit sigma2: a cell mean of a white intensity
    sigma2 has variance sigma2 / T, times |detrending|^2."""
    dt = detrend_factors(channels, omega)
    return (np.abs(dt) ** 2) / T


POINT_SAMPLES_MAX = 16
"""Beyond this many point samples per cell, their mean is taken as the continuous mean (the two differ
by less than 0.5 % there)."""
MOTION_POINT_SAMPLES_MAX = 8
"""The motion seen by a point sensor is modelled as point samples up to this many per cell (a
velocity meter's rough OU velocity makes 5 point samples differ from a continuous mean by up to 8 %,
16 by 1 %; a position meter's one sample a cell, differenced, sees the velocity over a box where a
cell mean sees a triangle, which matters where the motion dominates the cell rate, e.g. an hourly tide
gauge); longer cells are modelled as continuous means."""


def ou_unit_spectrum(gamma: float, T: float, omega: np.ndarray, samples: float = 0.0) -> np.ndarray:
    """(F,) spectrum of the cell means of an OU process of unit variance and rate ``gamma``.

    Continuous cell means (``samples`` 0, or more than :data:`POINT_SAMPLES_MAX`): with x = gamma T and
    phi = e^{-x}, Gamma(0) = 2 (x - 1 + e^{-x}) / x^2 and Gamma(k) = Gamma(1) phi^{k-1} with
    Gamma(1) = (1 - phi)^2 / x^2 (the double integral of e^{-gamma |t - s|} over two cells). Means of m
    equally spaced point samples (psi = e^{-x/m}, an AR(1) of the samples): Gamma(0) =
    [m + 2 sum_{l<m} (m - l) psi^l] / m^2 and Gamma(1) = psi (sum_{j<m} psi^j)^2 / m^2; a point sample
    keeps the component's increments that a continuous mean would smooth away (for a strong slow
    component next to a weak white noise, several per cent of a cell-rate spectrum). Either way
    S(w) = Gamma(0) + 2 Gamma(1) (cos w - phi) / (1 - 2 phi cos w + phi^2)."""
    x = max(gamma * T, 1e-12)
    m = round(samples)
    one_minus_phi = -np.expm1(-x)
    phi = 1.0 - one_minus_phi
    if 1 <= m <= POINT_SAMPLES_MAX:
        psi = math.exp(-x / m)
        lags = np.arange(1, m)
        g0 = (m + 2.0 * float(((m - lags) * psi**lags).sum())) / (m * m)
        geo = float((psi ** np.arange(m)).sum())
        g1 = psi * geo * geo / (m * m)
    elif x < 1e-3:
        g0 = 1.0 - x / 3.0 + x * x / 12.0 - x**3 / 60.0
        g1 = (one_minus_phi / x) ** 2
    else:
        g0 = 2.0 * (x + np.expm1(-x)) / (x * x)
        g1 = (one_minus_phi / x) ** 2
    cw = np.cos(omega)
    den = one_minus_phi**2 + 2.0 * phi * (1.0 - cw)
    return g0 + 2.0 * g1 * (cw - phi) / den
