"""The spectral fit: every parameter of one axis from the auto- and cross-spectra of its channels.

The book's operation 1 of self-tuning (§12.1) in likelihood form. For each channel set and level
(:mod:`.welch`) the mean periodogram matrices I_j of the detrended cell channels are, to a good
approximation, independent complex Wishart matrices with mean S_j(theta) (:mod:`.spectra`) and K_j
effective degrees of freedom, so the Whittle negative log-likelihood is

    NLL(theta) = sum_j K_j [ log det S_j + tr(S_j^{-1} I_j) ]

(the book's auto-minus-cross of §12.2 and Grubbs' estimator are its special cases: with independent
errors the cross-spectra of two channels are the signal's, and the excess of each auto-spectrum is
that channel's error). The parameters are the logarithms of

* ``motion``: ``q`` = 2 beta C2 (the OU velocity's driving intensity, what the filter mostly needs)
  and ``beta``;
* each sensor: ``sigma2`` and, where other channels make it identifiable, ``q_b`` = 2 gamma B2 and
  ``gamma`` of its slow component (2.61);

with a weak Gaussian prior on each log-parameter (its centre from the scale-free start). The fit is
the posterior mode, found by Fisher scoring with Levenberg-Marquardt damping; its covariance is the
inverse of the Fisher information sum_j K_j tr(S^-1 dS_a S^-1 dS_b) plus the prior's. A parameter
whose posterior variance is not much below its prior variance was not learned from the data
(:attr:`FitResult.learned`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from adaptnav.tuning.spectra import (
    Channel,
    detrend_factors,
    motion_unit_spectrum,
    ou_unit_spectrum,
    white_unit_spectrum,
)

MOTION = "motion"
_STEP = 1e-4
"""Log step of the numerical derivatives of the motion's and slow components' rates."""
MAX_STEP = 2.0
"""Largest change of a log-parameter in one scoring step."""
LEVELS = ("q", "q_b")
"""Log-parameters that are the level of a component that may be absent."""
ABSENT = 12.0
"""A component at e^-12 of its level counts as absent."""
WALL_SD = 0.1
"""SD of the steep prior beyond a soft upper bound."""
LR_DETECT = 10.83
"""chi^2(1) 99.9 % point: twice the NLL rise that rejects a component's absence (a fit tests several
components, and a run fits many times: a component adopted by chance would stay)."""


class LevelData(NamedTuple):
    """One level of one channel set, one axis: frequencies, mean periodograms, effective counts."""

    T: float
    omega: np.ndarray
    I: np.ndarray
    K: np.ndarray


class SetData(NamedTuple):
    """The channels of one channel set and its levels."""

    channels: tuple[Channel, ...]
    levels: tuple[LevelData, ...]


@dataclass(frozen=True)
class Layout:
    """Which log-parameters the fit has, in order: (owner, name) with owner ``motion`` or a sensor."""

    names: tuple[tuple[str, str], ...]

    @classmethod
    def build(cls, sensors: Sequence[str], slow: Sequence[str]) -> Layout:
        names: list[tuple[str, str]] = [(MOTION, "q"), (MOTION, "beta")]
        for s in sensors:
            names.append((s, "sigma2"))
            if s in slow:
                names += [(s, "q_b"), (s, "gamma")]
        return cls(tuple(names))

    def index(self, owner: str, name: str) -> int:
        return self.names.index((owner, name))

    def has(self, owner: str, name: str) -> bool:
        return (owner, name) in self.names

    @property
    def size(self) -> int:
        return len(self.names)


@dataclass
class FitResult:
    """Posterior mode and covariance of the log-parameters of one axis."""

    layout: Layout
    theta: np.ndarray
    cov: np.ndarray
    prior_sd: np.ndarray
    nll: float
    iterations: int
    converged: bool
    ordinates: float
    """Effective number of independent periodogram ordinates behind the fit."""
    bounded: np.ndarray | None = None
    """Per log-parameter: whether the likelihood bounds it on both sides (see
    :meth:`WhittleProblem.bounded`); None when not checked."""
    extras: dict = field(default_factory=dict)

    def se(self, owner: str, name: str) -> float:
        i = self.layout.index(owner, name)
        return float(math.sqrt(max(self.cov[i, i], 0.0)))

    def value(self, owner: str, name: str) -> float:
        return float(math.exp(self.theta[self.layout.index(owner, name)]))

    def learned(self, owner: str, name: str, share: float = 0.5, max_se: float = 1.0) -> bool:
        """Whether the data, not the prior, determine a log-parameter: its posterior variance is below
        ``share`` of the prior's, and its standard error below ``max_se`` (a factor e)."""
        i = self.layout.index(owner, name)
        if self.bounded is not None and not self.bounded[i]:
            return False
        return bool(self.cov[i, i] < min(share * self.prior_sd[i] ** 2, max_se * max_se))

    def combined(self, weights: dict[tuple[str, str], float]) -> tuple[float, float]:
        """exp(sum w_i theta_i) and the standard error of its logarithm (e.g. C2 = q / (2 beta))."""
        g = np.zeros(self.layout.size)
        for key, w in weights.items():
            g[self.layout.index(*key)] = w
        return float(math.exp(g @ self.theta)), float(math.sqrt(max(g @ self.cov @ g, 0.0)))


def _extended(omega: np.ndarray) -> np.ndarray:
    """A level's bins with one more bin at each end (bins are equally spaced)."""
    step = omega[1] - omega[0] if omega.size > 1 else omega[0] / LOW_BIN_INDEX
    return np.concatenate([[omega[0] - step], omega, [omega[-1] + step]])


LOW_BIN_INDEX = 4


class _SetModel:
    """The spectra of one channel set at all its levels, as functions of the log-parameters."""

    def __init__(self, data: SetData, layout: Layout) -> None:
        self.data = data
        self.layout = layout
        ch = data.channels
        self.C = len(ch)
        self.omega = np.concatenate([lv.omega for lv in data.levels])
        self.K = np.concatenate([np.broadcast_to(lv.K, lv.omega.shape) for lv in data.levels])
        I = np.concatenate([lv.I for lv in data.levels])
        # scale each channel to unit typical power, for conditioning (log det shifts by a constant)
        auto = np.real(np.einsum("fcc->fc", I))
        scale = np.sqrt(np.maximum(np.median(auto, axis=0), 1e-300))
        self.inv_scale = 1.0 / scale
        self.I = I * (self.inv_scale[None, :, None] * self.inv_scale[None, None, :])
        self.sizes = [lv.omega.size for lv in data.levels]
        # the model is evaluated one bin beyond each end of every level's band, for the taper's bias
        self.grids = [_extended(lv.omega) for lv in data.levels]
        lo, mid, hi, start = [], [], [], 0
        for g in self.grids:
            j = np.arange(g.size - 2) + start
            lo.append(j)
            mid.append(j + 1)
            hi.append(j + 2)
            start += g.size
        self._lo, self._mid, self._hi = (np.concatenate(x) for x in (lo, mid, hi))
        white = np.concatenate([white_unit_spectrum(ch, lv.T, g)
                                for lv, g in zip(data.levels, self.grids, strict=True)])
        self.white = white * self.inv_scale[None, :] ** 2
        self.detrend2 = np.concatenate(
            [np.abs(detrend_factors(ch, g)) ** 2 for g in self.grids]) * self.inv_scale[None, :] ** 2
        self.index = {c.name: i for i, c in enumerate(ch)}
        self._motion_cache: dict[float, np.ndarray] = {}

    def expected(self, S: np.ndarray) -> np.ndarray:
        """The expected Hann-tapered periodogram at the data's bins from the spectrum on the extended
        grid (frequency on the last-but-two axis or the first): S convolved with the taper's spectral
        window, to second order: S_j + (S_j+1 - 2 S_j + S_j-1) / 6 (the window's second moment is 1/3
        bin^2). The lowest bins of a steep spectrum (the motion's 1/w^2) would otherwise read 10 % high."""
        axis = S.ndim - 3
        lo, mid, hi = (np.take(S, ix, axis=axis) for ix in (self._lo, self._mid, self._hi))
        return mid + (hi - 2.0 * mid + lo) * (1.0 / 6.0)

    def motion(self, beta: float) -> np.ndarray:
        hit = self._motion_cache.get(beta)
        if hit is None:
            parts = [motion_unit_spectrum(self.data.channels, beta, lv.T, g)
                     for lv, g in zip(self.data.levels, self.grids, strict=True)]
            s = self.inv_scale
            hit = np.concatenate(parts) * (s[None, :, None] * s[None, None, :])
            if len(self._motion_cache) > 8:
                self._motion_cache.clear()
            self._motion_cache[beta] = hit
        return hit

    def slow(self, gamma: float, channel: int) -> np.ndarray:
        """(F,) unit-variance OU spectrum of one channel's cell means at every level (before detrending),
        as means of its point samples (rate x cell length of them per cell)."""
        ch = self.data.channels[channel]
        rate = ch.rate if ch.kind != "acceleration" else 0.0
        return np.concatenate([ou_unit_spectrum(gamma, lv.T, g, rate * lv.T)
                               for lv, g in zip(self.data.levels, self.grids, strict=True)])

    def spectra(self, theta: np.ndarray, derivatives: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """S (F, C, C) and, when asked, dS/dtheta (P, F, C, C) for the parameters this set sees."""
        lay = self.layout
        q, beta = math.exp(theta[0]), math.exp(theta[1])
        M = self.motion(beta)
        S = q * M
        D = np.zeros((lay.size, *S.shape), dtype=complex) if derivatives else None
        if D is not None:
            D[0] = S
            M2 = self.motion(beta * math.exp(_STEP))
            D[1] = q * (M2 - M) / _STEP
        diag = np.zeros(S.shape[:2])
        for name, c in self.index.items():
            i = lay.index(name, "sigma2")
            w = math.exp(theta[i]) * self.white[:, c]
            diag[:, c] += w
            if D is not None:
                D[i, :, c, c] = w
            if lay.has(name, "q_b"):
                iq, ig = lay.index(name, "q_b"), lay.index(name, "gamma")
                qb, gamma = math.exp(theta[iq]), math.exp(theta[ig])
                b = self.slow(gamma, c)
                s_b = 0.5 * qb / gamma * b * self.detrend2[:, c]
                diag[:, c] += s_b
                if D is not None:
                    D[iq, :, c, c] = s_b
                    b2 = self.slow(gamma * math.exp(_STEP), c)
                    D[ig, :, c, c] = 0.5 * qb / gamma * self.detrend2[:, c] * (
                        (b2 * math.exp(-_STEP) - b) / _STEP)
        idx = np.arange(self.C)
        S[:, idx, idx] += diag
        return self.expected(S), (None if D is None else self.expected(D))


class WhittleProblem:
    """The posterior of the log-parameters of one axis given its channel sets' periodograms."""

    def __init__(self, sets: Sequence[SetData], layout: Layout, prior_mean: np.ndarray, prior_sd: np.ndarray,
                 upper: np.ndarray | None = None) -> None:
        self.layout = layout
        self.models = [_SetModel(s, layout) for s in sets if s.levels]
        self.prior_mean = np.asarray(prior_mean, dtype=float)
        self.prior_sd = np.asarray(prior_sd, dtype=float)
        self.upper = np.full(layout.size, np.inf) if upper is None else np.asarray(upper, dtype=float)
        """Soft upper bounds of the log-parameters (a rate above which a slow component would be
        indistinguishable from white noise): beyond one the prior rises steeply (SD 0.1)."""
        self.ordinates = float(sum(m.K.sum() for m in self.models))

    def _prior_terms(self, theta: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        z = (theta - self.prior_mean) / self.prior_sd
        nll = 0.5 * float((z * z).sum())
        grad = z / self.prior_sd
        curv = 1.0 / self.prior_sd**2
        over = np.maximum(theta - self.upper, 0.0)
        if over.any():
            nll += 0.5 * float(((over / WALL_SD) ** 2).sum())
            grad = grad + over / WALL_SD**2
            curv = curv + np.where(over > 0.0, 1.0 / WALL_SD**2, 0.0)
        return nll, grad, np.diag(curv)

    def _terms(self, theta: np.ndarray, derivatives: bool):
        nll, grad, fisher = self._prior_terms(theta)
        P = self.layout.size
        for m in self.models:
            S, D = m.spectra(theta, derivatives)
            sign, logdet = np.linalg.slogdet(S)
            if np.any(sign.real <= 0.0) or not np.all(np.isfinite(logdet)):
                return math.inf, None, None
            Sinv = np.linalg.inv(S)
            SinvI = Sinv @ m.I
            tr = np.real(np.einsum("fii->f", SinvI))
            nll += float((m.K * (logdet.real + tr)).sum())
            if D is not None:
                A = Sinv[None] @ D                                    # (P, F, C, C)
                B = A @ SinvI[None]                                   # S^-1 D S^-1 I
                grad = grad + np.real(np.einsum("pfii->pf", A - B)) @ m.K
                fisher = fisher + np.real(np.einsum("pfij,qfji,f->pq", A, A, m.K))
        del P
        return nll, grad, fisher

    def nll(self, theta: np.ndarray) -> float:
        return self._terms(theta, False)[0]

    def bounded(self, fit: FitResult, which: Sequence[int]) -> np.ndarray:
        """Whether the data bound each log-parameter in ``which`` on both sides, so that its Laplace
        standard error means something (a likelihood that bounds a parameter from one side only puts
        the mode near that bound with a deceptively small SE):

        * a level of a component (``q``, ``q_b``): the component must be detected, the likelihood ratio
          against its absence (the level e^-12 times smaller) beyond the chi^2(1) 99.9 % point, and the
          NLL must rise by 1/2 at 2 SE above the mode;
        * any other: the NLL must rise by at least 2 at 3 SE on either side (4.5 if it were quadratic),
          and a rate must be clear of its soft upper bound.
        """
        ok = np.ones(self.layout.size, dtype=bool)
        base = fit.nll
        for i in which:
            if fit.theta[i] > self.upper[i] - 0.5:
                ok[i] = False
                continue
            se = math.sqrt(max(fit.cov[i, i], 0.0))
            if self.layout.names[i][1] in LEVELS:
                probes = ((-ABSENT, LR_DETECT / 2.0), (2.0 * se, 0.5))
            else:
                probes = ((-3.0 * se, 2.0), (3.0 * se, 2.0))
            for shift, rise in probes:
                theta = fit.theta.copy()
                theta[i] += shift
                if not self.nll(theta) - base >= rise:
                    ok[i] = False
                    break
        return ok

    def fit(self, start: np.ndarray, max_iter: int = 20, tol: float = 0.05) -> FitResult:
        """The posterior mode by damped Fisher scoring from ``start``; it stops when the Newton
        decrement g' F^-1 g (twice the expected further decrease of the NLL) is below ``tol``: the mode is
        then known far more precisely than its standard errors."""
        theta = np.asarray(start, dtype=float).copy()
        nll, grad, fisher = self._terms(theta, True)
        if not math.isfinite(nll):
            theta = self.prior_mean.copy()
            nll, grad, fisher = self._terms(theta, True)
        damping = 1e-3
        converged = False
        it = 0
        while it < max_iter:
            it += 1
            if grad is None or fisher is None:
                break
            newton = _damped_step(fisher, grad, 0.0)
            if float(grad @ newton) < tol:
                converged = True
                break
            step = newton if damping < 1e-5 else _damped_step(fisher, grad, damping)
            big = float(np.abs(step).max())
            if big > MAX_STEP:
                step *= MAX_STEP / big
            trial = theta - step
            t_nll, t_grad, t_fisher = self._terms(trial, True)
            if math.isfinite(t_nll) and t_nll <= nll + 1e-9 * abs(nll):
                theta, nll, grad, fisher = trial, t_nll, t_grad, t_fisher
                damping = damping / 10.0
            else:
                damping *= 10.0
                if damping > 1e8:
                    break
        if fisher is None:
            fisher = np.diag(1.0 / self.prior_sd**2)
        try:
            cov = np.linalg.inv(fisher)
        except np.linalg.LinAlgError:
            cov = np.diag(self.prior_sd**2)
        cov = 0.5 * (cov + cov.T)
        return FitResult(self.layout, theta, cov, self.prior_sd, nll, it, converged, self.ordinates)


def _damped_step(fisher: np.ndarray, grad: np.ndarray, damping: float) -> np.ndarray:
    d = np.diag(fisher).copy()
    A = fisher + damping * np.diag(np.maximum(d, 1e-12))
    try:
        return np.linalg.solve(A, grad)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A, grad, rcond=None)[0]
