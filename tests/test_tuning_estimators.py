"""The classical estimators of self-tuning against Monte Carlo truth: auto-minus-cross (Grubbs), the
N-cornered hat, innovation covariance matching, the first guess from differences.

Each is checked for bias and for the honesty of its standard error: value +- 2 SE must cover the truth
in about 95 % of the runs. With 400 runs the coverage has an SE of 1.1 %, so the accepted band
[0.92, 0.985] rejects an SE 20 % too small (coverage 89 %) or 20 % too large (99 %), and so an 80 %
coverage.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from adaptnav.filters.kalman import UpdateResult
from adaptnav.tuning.grubbs import (
    DIFFERENCE_RHO,
    CrossCovariance,
    bartlett_factor,
    cornered_hat,
    two_channel,
)
from adaptnav.tuning.matching import InnovationMatching
from adaptnav.tuning.start import OwnRateResiduals, median_unbiased

RUNS = 400
COVER = (0.92, 0.985)


def _coverage(est: np.ndarray, se: np.ndarray, truth: float) -> float:
    return float(np.mean(np.abs(est - truth) <= 2.0 * se))


def test_two_channel_white_samples_unbiased_with_honest_se():
    """Auto-minus-cross sigma_1^2 = c11 - c12 with Var = [2 s1^4 + s1^2 s2^2 + ss^2 (s1^2 + s2^2)] / (n-1)."""
    rng = np.random.default_rng(1)
    n, s_s, s1, s2 = 200, 25.0, 0.5, 0.2
    est, se = [], []
    for _ in range(RUNS):
        s = rng.normal(0, math.sqrt(s_s), n)
        y = np.stack([s + rng.normal(0, math.sqrt(s1), n), s + rng.normal(0, math.sqrt(s2), n)])
        e = two_channel(np.cov(y), n)
        est.append(e.variance[0])
        se.append(e.se[0])
    est, se = np.array(est), np.array(se)
    theory = math.sqrt((2 * s1**2 + s1 * s2 + s_s * (s1 + s2)) / (n - 1))
    assert abs(est.mean() - s1) < 3 * est.std() / math.sqrt(RUNS)
    assert est.std() == pytest.approx(theory, rel=0.1)          # the formula of the variance itself
    assert COVER[0] <= _coverage(est, se, s1) <= COVER[1]


def test_three_cornered_hat_matches_closed_form_and_covers():
    """sigma_1^2 = (V12 + V13 - V23) / 2 with Var = [2 s1^4 + s1^2 s2^2 + s1^2 s3^2 + s2^2 s3^2] / (n-1)."""
    rng = np.random.default_rng(2)
    n, var = 300, np.array([0.5, 0.2, 0.3])
    est, se = [], []
    for _ in range(RUNS):
        s = rng.normal(0, 5.0, n)
        y = s + rng.normal(0, np.sqrt(var)[:, None], (3, n))
        e = cornered_hat(np.cov(y), n)
        est.append(e.variance)
        se.append(e.se)
    est, se = np.array(est), np.array(se)
    s1, s2, s3 = var
    closed = math.sqrt((2 * s1**2 + s1 * s2 + s1 * s3 + s2 * s3) / (n - 1))
    assert np.mean(se[:, 0]) == pytest.approx(closed, rel=0.1)
    assert est[:, 0].std() == pytest.approx(closed, rel=0.1)
    for i in range(3):
        assert abs(est[:, i].mean() - var[i]) < 3 * est[:, i].std() / math.sqrt(RUNS)
        assert COVER[0] <= _coverage(est[:, i], se[:, i], var[i]) <= COVER[1]


def test_n_cornered_hat_least_squares_beyond_three():
    rng = np.random.default_rng(3)
    n, var = 300, np.array([0.5, 0.2, 0.3, 1.0])
    est, se = [], []
    for _ in range(RUNS):
        y = rng.normal(0, 3.0, n) + rng.normal(0, np.sqrt(var)[:, None], (4, n))
        e = cornered_hat(np.cov(y), n)
        est.append(e.variance)
        se.append(e.se)
    est, se = np.array(est), np.array(se)
    for i in range(4):
        assert abs(est[:, i].mean() - var[i]) < 3 * est[:, i].std() / math.sqrt(RUNS)
        assert COVER[0] <= _coverage(est[:, i], se[:, i], var[i]) <= COVER[1]


def test_coloured_samples_need_bartletts_factor():
    """Cornered hat on second differences of white noise: with Bartlett's factor 1.944 the SE is honest;
    without it the coverage falls to about 80 % (the test would see it)."""
    rng = np.random.default_rng(4)
    n, var = 400, np.array([1.0, 2.0, 4.0])
    factor = bartlett_factor(DIFFERENCE_RHO[2])
    assert factor == pytest.approx(1 + 2 * (4 / 9 + 1 / 36))
    est, se, se_white = [], [], []
    for _ in range(RUNS):
        w = rng.normal(0, np.sqrt(var)[:, None], (3, n + 2))
        d = w[:, 2:] - 2 * w[:, 1:-1] + w[:, :-2]             # signal-free, coloured, variance 6 var
        cov = np.cov(d)
        est.append(cornered_hat(cov, n, factor).variance[0] / 6)
        se.append(cornered_hat(cov, n, factor).se[0] / 6)
        se_white.append(cornered_hat(cov, n).se[0] / 6)
    est, se, se_white = map(np.array, (est, se, se_white))
    assert COVER[0] <= _coverage(est, se, var[0]) <= COVER[1]
    assert _coverage(est, se_white, var[0]) < COVER[0]


def test_cross_covariance_accumulator_equals_batch():
    rng = np.random.default_rng(5)
    y = rng.normal(size=(500, 3))
    acc = CrossCovariance(3)
    for row in y:
        acc.add(row)
    assert acc.n == 500
    np.testing.assert_allclose(acc.covariance(), np.cov(y.T, bias=True), rtol=1e-10)


def test_innovation_matching_recovers_sigma2_with_honest_se():
    """Innovations nu ~ N(0, h P h' + r), r = sigma2 / dt: the matching estimate is unbiased and its SE
    honest (the estimator of a sparse sensor)."""
    rng = np.random.default_rng(6)
    sigma2, dt, hph = 2.0e4, 10.0, 3.0e3
    S = hph + sigma2 / dt
    used = sigma2
    est, se = [], []
    for _ in range(RUNS):
        m = InnovationMatching(axes=1, memory=1e9)
        for _ in range(200):
            nu = rng.normal(0.0, math.sqrt(S))
            S_used = hph + used / dt
            r = UpdateResult(np.array([nu]), S_used, np.zeros(2), True)
            m.add((r,), ((0,),), dt, (used,))
        v, se_log, _ = m.estimate(0)
        est.append(v)
        se.append(v * se_log)
    est, se = np.array(est), np.array(se)
    # sigma2_hat = dt (nu^2 - S) + sigma2_used: unbiased for sigma2
    assert abs(est.mean() - sigma2) < 3 * est.std() / math.sqrt(RUNS)
    assert COVER[0] <= _coverage(est, se, sigma2) <= COVER[1]


def test_own_rate_first_guess_is_median_unbiased():
    """sigma2 from second differences of a position meter's samples at its own rate: the median of the
    guesses is the truth (a variance from few samples is skewed low, hence the correction)."""
    rng = np.random.default_rng(7)
    sigma2, dt = 900.0, 1.0
    guesses = []
    for _ in range(RUNS):
        r = OwnRateResiduals("position", 1)
        x = 3.0 * np.arange(10) + rng.normal(0.0, math.sqrt(sigma2 / dt), 10)
        for k, v in enumerate(x):
            r.add(k * dt, (v,))
        guesses.append(r.guess(0).sigma2)
    assert np.median(guesses) == pytest.approx(sigma2, rel=0.12)
    assert median_unbiased(8, bartlett_factor(DIFFERENCE_RHO[2])) > 1.0
