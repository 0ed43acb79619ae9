"""From channel-set statistics to learned parameters of one axis: the spectral fit (:mod:`.whittle`)
set up with its priors, and its log-parameters turned into the wire-v1 parameters with their
standard errors (C2 = q / (2 beta), B2 = q_b / (2 gamma), by the delta method with the full posterior
covariance, so an unlearned beta makes C2 unlearned too)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np

from adaptnav.tuning.channels import ChannelSet
from adaptnav.tuning.estimates import Estimates, Key, Learned
from adaptnav.tuning.welch import inflation, level_omega
from adaptnav.tuning.whittle import MOTION, FitResult, Layout, LevelData, SetData, WhittleProblem

Prior = tuple[float, float]
"""(mean, sd) of a log-parameter."""

SLOW_SHARE = 0.25
"""A slow component counts as learned when its posterior variance is below this share of the prior's
(stricter than for the levels: its likelihood is one-sided where the component is absent)."""
SLOW_MAX_SE = 0.7
"""... and its driving intensity's standard error (of the log) below this."""
LEVEL_SHARE = 0.5


def axis_data(sets: Sequence[ChannelSet], axis: int) -> list[SetData]:
    """The Whittle data of one axis from every channel set with spectra."""
    out = []
    for cs in sets:
        levels = []
        for lv in cs.pyramid.used_levels():
            n = lv.effective_segments
            K = n / inflation(lv.index, n)
            levels.append(LevelData(lv.T, level_omega(lv.index), lv.mean_periodogram()[:, axis],
                                    np.full(lv.bins.size, K)))
        if levels:
            out.append(SetData(cs.channels, tuple(levels)))
    return out


def pooled_data(sets: Sequence[ChannelSet]) -> list[SetData]:
    """The Whittle data of all axes pooled: the mean periodogram over the axes, with the axes' counts
    added (axes are independent problems with, here, the same parameters, §2.1)."""
    out = []
    for cs in sets:
        levels = []
        for lv in cs.pyramid.used_levels():
            n = lv.effective_segments
            K = cs.axes * n / inflation(lv.index, n)
            levels.append(LevelData(lv.T, level_omega(lv.index), lv.mean_periodogram().mean(axis=1),
                                    np.full(lv.bins.size, K)))
        if levels:
            out.append(SetData(cs.channels, tuple(levels)))
    return out


def slow_capable(data: Sequence[SetData]) -> set[str]:
    """Channels whose slow component the data can tell from the motion: those that share a channel set
    with another channel (one channel alone cannot, §12.2)."""
    out: set[str] = set()
    for d in data:
        if len(d.channels) >= 2:
            out.update(c.name for c in d.channels)
    return out


def layout_for(data: Sequence[SetData], slow: Iterable[str] = ()) -> Layout:
    """The motion, every channel's sigma2, and the slow components of the channels in ``slow``."""
    sensors: list[str] = []
    for d in data:
        for c in d.channels:
            if c.name not in sensors:
                sensors.append(c.name)
    return Layout.build(sorted(sensors), sorted(set(slow)))


def observed_band(data: Sequence[SetData]) -> tuple[float, float]:
    """Lowest and highest frequency (rad/s) the data cover."""
    lo, hi = math.inf, 0.0
    for d in data:
        for lv in d.levels:
            lo = min(lo, float(lv.omega.min()) / lv.T)
            hi = max(hi, float(lv.omega.max()) / lv.T)
    return lo, hi


SLOWEST_CELL_SHARE = 0.25
"""A slow component's rate gamma stays below this many times 1/T of the finest cells: faster, it would
look like white noise at every observed frequency and trade off with sigma2."""
FASTEST_MOTION = 1.0
"""The motion's rate beta stays below this many times 1/T of the finest cells."""


def upper_bounds(data: Sequence[SetData], layout: Layout) -> np.ndarray:
    """Soft upper bounds of the log-parameters: the rates of slow components and of the motion."""
    T = min(lv.T for d in data for lv in d.levels)
    up = np.full(layout.size, np.inf)
    for i, (owner, name) in enumerate(layout.names):
        if name == "gamma":
            up[i] = math.log(SLOWEST_CELL_SHARE / T)
        elif owner == MOTION and name == "beta":
            up[i] = math.log(FASTEST_MOTION / T)
    return up


CLEAR_SIGMA2_SE = 0.3
"""A white level with a smaller SE (of its log) needs no boundedness check."""
ADD_GAIN = 5.0
"""A slow component joins the model when it lowers the NLL by this much: half the chi^2(2) 99.9 % point
(it adds two parameters; a fit tests several candidates and a run fits many times)."""
DROP_LOSS = 3.0
"""A slow component in the model leaves it when dropping it raises the NLL by less than this (about the
chi^2(2) 95 % point / 2: a hysteresis against flapping)."""


def fit_structure(data: Sequence[SetData], slow: Iterable[str], priors: Callable[[Key], Prior],
                  start: Mapping[Key, float], check: bool = True) -> FitResult:
    """The posterior mode with the slow components of ``slow`` (priors by key; ``start`` completed with
    the prior means), with the boundedness check of :meth:`WhittleProblem.bounded` when ``check``."""
    layout = layout_for(data, slow)
    mean = np.array([priors(k)[0] for k in layout.names])
    sd = np.array([priors(k)[1] for k in layout.names])
    problem = WhittleProblem(data, layout, mean, sd, upper_bounds(data, layout))
    start = dict(start)
    lo, hi = observed_band(data)
    for c in slow:
        if (c, "q_b") not in start:
            sigma2 = math.exp(start[(c, "sigma2")]) if (c, "sigma2") in start else math.exp(priors((c, "sigma2"))[0])
            start.update(_slow_start_level(sigma2, c, lo, hi))
    theta0 = np.array([start.get(k, mean[i]) for i, k in enumerate(layout.names)])
    fit = problem.fit(theta0)
    if check:
        # sigma2 with a small SE is bounded by the high frequencies anyway; check the rest
        candidates = [i for i in range(layout.size) if fit.cov[i, i] < min(LEVEL_SHARE * sd[i] ** 2, 1.0)
                      and not (layout.names[i][1] == "sigma2" and fit.cov[i, i] < CLEAR_SIGMA2_SE**2)]
        fit.bounded = problem.bounded(fit, candidates)
    return fit


def _theta_map(fit: FitResult) -> dict[Key, float]:
    return {k: float(fit.theta[i]) for i, k in enumerate(fit.layout.names)}


def select_structure(data: Sequence[SetData], slow: Iterable[str], fixed: Iterable[str],
                     priors: Callable[[Key], Prior], start: Mapping[Key, float]) -> tuple[FitResult, set[str]]:
    """Stepwise choice of the slow components (book §12.2 case 3: components known up to parameters and
    told apart by their spectral shapes): from the model with ``slow``, add the candidate that lowers the
    NLL most while it lowers it by :data:`ADD_GAIN`, then drop any that no longer earns
    :data:`DROP_LOSS`; ``fixed`` (configured components) always stay. Returns the final fit and set."""
    capable = slow_capable(data)
    fixed = set(fixed) & capable
    current = (set(slow) & capable) | fixed
    best = fit_structure(data, current, priors, start, check=False)
    lo, hi = observed_band(data)
    while True:
        gains = []
        for c in sorted(capable - current):
            seed = {**_theta_map(best), **_slow_start(best, c, lo, hi)}
            trial = fit_structure(data, current | {c}, priors, seed, check=False)
            gains.append((best.nll - trial.nll, c, trial))
        if not gains:
            break
        gain, c, trial = max(gains, key=lambda g: g[0])
        if not gain >= ADD_GAIN:
            break
        current.add(c)
        best = trial
    for c in sorted(current - fixed):
        trial = fit_structure(data, current - {c}, priors, _theta_map(best), check=False)
        if trial.nll - best.nll < DROP_LOSS:
            current.discard(c)
            best = trial
    final = fit_structure(data, current, priors, _theta_map(best))
    return final, current


UNSEEN_KNEE = 0.25
"""A slow component whose knee the data do not show gets its rate this far below the lowest observed
frequency: over the observed band it is then a random walk q_b / w^2, as the data say; below, the
filter keeps estimating it (an error the filter integrates, underestimated, would make it drift)."""
POSITION_KNEE = 1.0
"""... a position meter's, at the lowest observed frequency (whatever the fit's prior-dominated value):
its slow error is not integrated, so an underestimate below the band costs a bounded amount, while a
knee put far too low makes the filter distrust the meter at every frequency below the band
(B^2 = q_b / (2 gamma) grows as 1/gamma). Measured on tuning_two_position (3 runs): steady efficiency
0.900 with the knee at a quarter of the band's edge, 0.947 at the edge."""
UPPER_RISE = 1.35
"""NLL rise of a one-sided 95 % upper limit (chi^2(1) 90 % point / 2)."""


def slow_profiles(data: Sequence[SetData], fit: FitResult, slow: Iterable[str],
                  priors: Callable[[Key], Prior], among: Iterable[str] | None = None
                  ) -> dict[str, tuple[float, float, Callable[[float], float]]]:
    """For every channel that could have a slow component but has none in the model: the one-sided 95 %
    upper limit of its level q_b, with its knee at the bottom of the observed band (the other
    parameters at the fit's mode), and its profile: the data NLL at a log-level against no component.
    Returns sensor -> (upper limit, gamma, profile); what to do with them is
    :func:`adaptnav.tuning.choice.choose_level`'s decision."""
    lo = observed_band(data)[0]
    out: dict[str, tuple[float, float]] = {}
    base = set(slow)
    candidates = slow_capable(data) - base
    if among is not None:
        candidates &= set(among)
    for c in sorted(candidates):
        layout = layout_for(data, base | {c})
        mean = np.array([priors(k)[0] for k in layout.names])
        sd = np.array([priors(k)[1] for k in layout.names])
        problem = WhittleProblem(data, layout, mean, sd, np.full(layout.size, np.inf))
        theta = np.array([fit.theta[fit.layout.index(*k)] if fit.layout.has(*k) else 0.0 for k in layout.names])
        iq, ig = layout.index(c, "q_b"), layout.index(c, "gamma")
        theta[ig] = math.log(lo * UNSEEN_KNEE)
        sigma2 = fit.value(c, "sigma2")
        # the data likelihood only: take the prior of the component itself out of the comparison
        problem.prior_sd[iq] = problem.prior_sd[ig] = 1e6

        def rise(level: float, theta: np.ndarray = theta, iq: int = iq,
                 problem: WhittleProblem = problem) -> float:
            t = theta.copy()
            t[iq] = level
            return problem.nll(t)

        floor = math.log(sigma2) + 2.0 * math.log(lo) - 8.0
        base_nll = rise(floor)
        a, b = floor, None
        level = floor
        for _ in range(12):
            level += 2.0
            if rise(level) - base_nll > UPPER_RISE:
                b = level
                break
            a = level
        if b is None:
            continue
        for _ in range(3):
            m = 0.5 * (a + b)
            if rise(m) - base_nll > UPPER_RISE:
                b = m
            else:
                a = m

        def profile(level: float, rise: Callable[[float], float] = rise, base: float = base_nll) -> float:
            return rise(level) - base

        out[c] = (math.exp(0.5 * (a + b)), lo * UNSEEN_KNEE, profile)
    return out


SUPPORT_GAIN = 5.4
"""A change of the motion's level must lower the NLL by this much (half the chi^2(1) 99.9 % point)
even when every channel may have a slow error of its own."""


def motion_supported(data: Sequence[SetData], priors: Callable[[Key], Prior], start: Mapping[Key, float],
                     q_used: float) -> bool:
    """Whether the data need the motion's driving intensity to move from ``q_used``: the book's point
    that one channel cannot tell its slow error from the signal (§12.2). The test compares, with the
    slow components of every channel that could have one free in both, the fit with q held at
    ``q_used`` against the fit with q free; only the cross-spectra of independent channels can then
    move q. (No coherence gate before it: the mean squared coherence of a Welch estimate of n segments
    is about 1/n by chance alone, so a fixed threshold passes on noise at the coarse levels, and a
    threshold with its correct null blocks what this likelihood ratio shows, tuning_g_50hz's motion
    within 240 s; the likelihood ratio is the test.)"""
    slow = slow_capable(data)
    key = (MOTION, "q")
    held = math.log(q_used)

    def pinned(k: Key) -> Prior:
        return (held, 1e-3) if k == key else priors(k)

    free = fit_structure(data, slow, priors, start, check=False)
    fixed = fit_structure(data, slow, pinned, {**_theta_map(free), key: held}, check=False)
    return fixed.nll - free.nll >= SUPPORT_GAIN


def _slow_start(fit: FitResult, sensor: str, lo: float, hi: float) -> dict[Key, float]:
    """A start for a new slow component of ``sensor`` (see :func:`_slow_start_level`)."""
    sigma2 = fit.value(sensor, "sigma2") if fit.layout.has(sensor, "sigma2") else 1.0
    return _slow_start_level(sigma2, sensor, lo, hi)


def _slow_start_level(sigma2: float, sensor: str, lo: float, hi: float) -> dict[Key, float]:
    """Where a slow component's fit starts: crossing the channel's white level a quarter of the way up
    the observed band (log scale), its knee at the bottom of the band. A component started where it is
    negligible has a vanishing score and would never appear."""
    cross = lo * (hi / lo) ** 0.25
    return {(sensor, "q_b"): math.log(sigma2) + 2.0 * math.log(cross), (sensor, "gamma"): math.log(lo)}


def estimates_from_fit(fit: FitResult, axis: int, axes: int, out: Estimates, lowest: float = 0.0,
                       integrating: frozenset[str] | set[str] | None = None) -> None:
    """Add one axis's wire-v1 parameters from its fit to ``out`` (value, SE of the log, learned).

    A slow component whose level q_b is learned but whose rate is not (its knee below the observed
    band, or blurred) is given the rate min(gamma, ``lowest``), the lowest observed frequency: over the
    band the data see, it is then what they say, q_b / w^2, and below it the filter stays cautious
    (the rate at :data:`UNSEEN_KNEE` times the lowest observed frequency for the ``integrating``
    sensors, velocity meters and accelerometers; :data:`POSITION_KNEE` times it for the others; all of
    them when ``integrating`` is None)."""
    lay = fit.layout
    n = fit.ordinates

    def put(key: Key, value: float, se_log: float, learned: bool) -> None:
        if not (math.isfinite(value) and value > 0.0 and math.isfinite(se_log)):
            return
        out.setdefault(key, [None] * axes)[axis] = Learned(value, se_log, learned, n, "whittle")

    q_learned = fit.learned(MOTION, "q", LEVEL_SHARE)
    beta_learned = fit.learned(MOTION, "beta", LEVEL_SHARE)
    put((MOTION, "q"), fit.value(MOTION, "q"), fit.se(MOTION, "q"), q_learned)
    beta = fit.value(MOTION, "beta")
    if not beta_learned and lowest > 0.0:
        # an unseen knee sits below the observed band: over it the velocity is then a random walk
        beta = min(beta, lowest * UNSEEN_KNEE)
    put((MOTION, "beta"), beta, fit.se(MOTION, "beta"), beta_learned)
    c2, c2_se = fit.combined({(MOTION, "q"): 1.0, (MOTION, "beta"): -1.0})
    put((MOTION, "C2"), 0.5 * c2, c2_se, q_learned and beta_learned)
    for owner, name in lay.names:
        if name == "sigma2":
            put((owner, "sigma2"), fit.value(owner, name), fit.se(owner, name), fit.learned(owner, name, LEVEL_SHARE))
        elif name == "q_b":
            qb_learned = fit.learned(owner, "q_b", SLOW_SHARE, SLOW_MAX_SE)
            g_learned = fit.learned(owner, "gamma", SLOW_SHARE)
            qb = fit.value(owner, "q_b")
            put((owner, "q_b"), qb, fit.se(owner, "q_b"), qb_learned)
            b2, b2_se = fit.combined({(owner, "q_b"): 1.0, (owner, "gamma"): -1.0})
            gamma, g_se = fit.value(owner, "gamma"), fit.se(owner, "gamma")
            if qb_learned and not g_learned and lowest > 0.0:
                if integrating is None or owner in integrating:
                    gamma = min(gamma, lowest * UNSEEN_KNEE)
                else:
                    gamma = lowest * POSITION_KNEE
                b2 = qb / gamma
            put((owner, "gamma"), gamma, g_se, qb_learned and g_learned)
            put((owner, "B2"), 0.5 * b2, b2_se, qb_learned and g_learned)
