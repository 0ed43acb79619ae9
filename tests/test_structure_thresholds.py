"""Thresholds from a false-alarm rate: Siegmund's CUSUM ARL, the sliding-window NIS upcrossing rate and
the spike quantile, against Monte Carlo runs of the detectors themselves."""

import math

import numpy as np
import pytest
from scipy import stats

from adaptnav.settings.structure import StructureSettings
from adaptnav.structure import thresholds as th
from adaptnav.structure.detectors import cusum, scale, window
from adaptnav.structure.watch import derive


def _run_lengths(k: float, h: float, mu: float, runs: int, rng: np.random.Generator, block: int = 4096) -> np.ndarray:
    """Run lengths of the one-sided CUSUM max(0, S + z - k) > h, z ~ N(mu, 1), vectorised over runs."""
    S = np.zeros(runs)
    length = np.zeros(runs, dtype=int)
    done = np.zeros(runs, dtype=bool)
    n = 0
    while not done.all():
        z = rng.standard_normal((block, runs)) + mu
        for i in range(block):
            S = np.maximum(0.0, S + z[i] - k)
            hit = (h < S) & ~done
            length[hit] = n + i + 1
            done |= hit
        n += block
    return length


@pytest.mark.parametrize(("k", "h", "mu"), [(0.25, 6.0, 0.0), (0.5, 4.0, 0.0), (0.25, 6.0, 1.0)])
def test_siegmund_arl_matches_monte_carlo_run_lengths(k, h, mu):
    # Run lengths are nearly geometric: SE of the mean = ARL / sqrt(runs); 3000 runs give 1.8 %.
    lengths = _run_lengths(k, h, mu, 3000, np.random.default_rng(7))
    arl = lengths.mean()
    se = lengths.std(ddof=1) / math.sqrt(lengths.size)
    assert abs(arl - th.siegmund_arl(k, h, mu)) < 3.0 * se + 0.02 * arl
    # a threshold 10 % off changes the in-control ARL by far more than the band
    if mu == 0.0:
        assert abs(arl - th.siegmund_arl(k, 1.1 * h)) > 6.0 * se


def test_cusum_threshold_inverts_the_two_sided_arl():
    h = th.cusum_threshold(0.25, 500.0)
    assert th.siegmund_arl(0.25, h) == pytest.approx(1000.0, rel=1e-6)  # each side: twice the ARL
    assert th.cusum_threshold(0.25, 5000.0) > h


def test_the_two_sided_cusum_detector_alarms_at_the_derived_rate():
    """The detector itself (clipped increments, both sides, alarms that restart it) on N(0, 1) data
    alarms once per ``arl`` samples, within the Poisson band of the count."""
    k, arl = 0.25, 200.0
    h = th.cusum_threshold(k, arl)
    rng = np.random.default_rng(3)
    z = rng.standard_normal(200_000)
    state, alarms = cusum.initial(1), 0
    for i, v in enumerate(z.tolist()):
        state, alarm = cusum.step(state, (v,), float(i), k, h)
        alarms += alarm is not None
    expected = z.size / arl
    assert abs(alarms - expected) < 3.0 * math.sqrt(expected) + 0.03 * expected


def test_the_scale_mixture_raises_the_threshold_for_an_estimated_level():
    k, arl, dof = 0.25, 1e5, th.ewma_dof(200)
    assert dof == pytest.approx(399.0)
    known, estimated = th.cusum_threshold(k, arl), th.cusum_threshold(k, arl, dof)
    assert known < estimated < 1.2 * known
    assert th.spike_threshold(1e-6, dof) > th.spike_threshold(1e-6)
    assert th.window_threshold(1e-6, 10, 1, dof) > th.window_threshold(1e-6, 10)


def test_window_upcrossing_probability_matches_monte_carlo():
    """Sliding sums of W squared N(0, 1): the rate of upcrossings of c, counted over 2e6 samples."""
    W, p = 10, 2e-3
    c = th.window_threshold(p, W)
    assert th.window_upcrossing_probability(c, W) == pytest.approx(p, rel=1e-6)
    y2 = np.random.default_rng(11).standard_normal(2_000_000) ** 2
    sums = np.convolve(y2, np.ones(W), mode="valid")
    above = sums > c
    ups = int((above[1:] & ~above[:-1]).sum())
    expected = p * (sums.size - 1)
    assert abs(ups - expected) < 3.0 * math.sqrt(expected)
    # far fewer than the exceedances: the overlap of the windows matters
    assert above.sum() > 2.0 * ups


def test_the_window_detector_alarms_once_per_upcrossing():
    W, c = 10, 25.0
    z = np.random.default_rng(5).standard_normal(20_000)
    state, alarms = window.EMPTY, 0
    for i, v in enumerate(z.tolist()):
        state, alarm = window.step(state, (v,), float(i), W, c)
        alarms += alarm is not None
    sums = np.convolve(z**2, np.ones(W), mode="valid") > c
    assert alarms == int(sums[0]) + int((sums[1:] & ~sums[:-1]).sum())


def test_spike_threshold_is_the_normal_quantile():
    assert th.spike_threshold(2 * stats.norm.sf(4.0)) == pytest.approx(4.0)


def test_derived_thresholds_share_the_stated_rate():
    s = StructureSettings()
    one = derive(s, 1.0, 2, 1)
    # a lower stated rate, a higher threshold for every test
    strict = derive(s.model_copy(update={"false_alarms_per_hour": 0.01}), 1.0, 2, 1)
    assert strict.pair_h > one.pair_h and strict.spike > one.spike and strict.window > one.window
    # the per-sample probability of the spike test is its share of the rate
    dof = th.ewma_dof(s.scale_memory)
    p = 2.0 * stats.t(dof).sf(one.spike)
    assert p * 3600.0 == pytest.approx(s.false_alarms_per_hour * th.BUDGET["spike"], rel=1e-6)
    # more partners split the pairs' share: each pair's CUSUM must be stricter
    assert derive(s, 1.0, 4, 1).pair_h > one.pair_h
    assert sum(th.BUDGET.values()) == pytest.approx(1.0)


def test_the_level_follows_a_constant_factor_and_one_outlier_moves_it_little():
    lam = scale.initial(1)
    rng = np.random.default_rng(2)
    for v in (rng.standard_normal(3000) * 3.0).tolist():
        lam = scale.step(lam, (v,), 200)
    assert lam[0] == pytest.approx(9.0, rel=0.25)
    before = lam[0]
    lam = scale.step(lam, (1e6,), 200)
    assert lam[0] <= before * (1 + scale.CAP / 200)
