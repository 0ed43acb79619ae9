"""The jump watch (adaptnav.tuning.jump): a jump of a sensor's noise level seen within a few samples
from its normalised innovations, with the false-alarm rate and the estimate its docstring claims."""

from __future__ import annotations

import math

import numpy as np

from adaptnav.filters.kalman import UpdateResult
from adaptnav.tuning.jump import WINDOW, JumpWatch

GROUPS = ((0,),)


def _result(nu: float, S: float) -> tuple[UpdateResult, ...]:
    return (UpdateResult(np.array([nu]), S, np.zeros(1), True),)


def _feed(watch: JumpWatch, innovations: np.ndarray, S: float) -> int | None:
    """Index of the sample at which the watch fires, or None."""
    for k, nu in enumerate(innovations):
        if watch.add(_result(float(nu), S), GROUPS, 1):
            return k
    return None


def test_no_false_alarm_under_the_optimum():
    """Innovations as the filter predicts them (z ~ chi^2(1)): no jump in 300 000 samples (the docstring
    claims below 1e-10 per sample; a watch firing at 1e-5 per sample would fire here with probability
    0.95)."""
    rng = np.random.default_rng(11)
    watch = JumpWatch()
    assert _feed(watch, rng.normal(0.0, 2.0, 300_000), 4.0) is None


def test_a_30x_sigma_is_seen_within_a_few_samples_and_its_level_follows():
    """sigma 30x (variance 900x) from sample 50 on: seen within 5 samples in nearly every run (two
    samples, of both signs: 1 - 2^-4 = 94 % by the fifth); the new level is the
    covariance-matching estimate of the few samples since the onset: its log is median-unbiased to
    within the spread of a chi^2 with 2-4 degrees of freedom (a median 0.6-1.0 of the truth), and
    never below the value in use."""
    rng = np.random.default_rng(12)
    S, dt, sigma2 = 1.0, 1.0, 1.0  # the innovation variance is the white level here (P negligible)
    delays, ratios = [], []
    for _ in range(400):
        watch = JumpWatch()
        nu = np.r_[rng.normal(0.0, 1.0, 50), rng.normal(0.0, 30.0, 20)]
        k = _feed(watch, nu, S)
        assert k is not None and k >= 50
        delays.append(k - 50)
        est = watch.estimate(dt, (sigma2,))[0]
        assert est >= sigma2
        ratios.append(est / 900.0)
    delays = np.array(delays)
    assert np.mean(delays <= 4) >= 0.9
    assert np.mean(delays < WINDOW) >= 0.98
    assert 0.5 <= float(np.median(ratios)) <= 1.1


def test_innovations_of_one_sign_are_not_a_jump():
    """A bias step (innovations 30 SD, all of one sign) is a fault for the structure policy, not a jump of
    the noise level."""
    rng = np.random.default_rng(13)
    watch = JumpWatch()
    nu = np.r_[rng.normal(0.0, 1.0, 50), 30.0 + rng.normal(0.0, 1.0, 30)]
    assert _feed(watch, nu, 1.0) is None


def test_a_mild_mistuning_is_left_to_the_spectra():
    """A variance 4x what the filter assumes (sigma 2x) is not a jump: the watch is tuned to 100x, and
    the spectral fit and the cell CUSUM deal with small mistunings (fires in under 1 % of 2000-sample
    runs)."""
    rng = np.random.default_rng(14)
    fired = sum(_feed(JumpWatch(), rng.normal(0.0, 2.0, 2000), 1.0) is not None for _ in range(50))
    assert fired == 0


def test_bad_values_are_ignored():
    watch = JumpWatch()
    for nu, S in ((math.nan, 1.0), (1.0, math.nan), (math.inf, 1.0), (1.0, -1.0), (1.0, 0.0)):
        assert not watch.add(_result(nu, S), GROUPS, 1)
    snap = watch.snapshot()
    other = JumpWatch()
    other.restore(snap)
    assert other.snapshot() == snap
