"""The spectral route of self-tuning: model spectra of the detrended cell channels against simulated
data, and the Whittle fit's estimates and standard errors against Monte Carlo truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from adaptnav.sim import parse_scenario, simulate
from adaptnav.tuning.fitting import estimates_from_fit, fit_structure
from adaptnav.tuning.spectra import (
    Channel,
    detrend_factors,
    motion_step,
    motion_unit_spectrum,
    ou_unit_spectrum,
    white_unit_spectrum,
)
from adaptnav.tuning.welch import Pyramid, inflation, level_omega
from adaptnav.tuning.whittle import MOTION, LevelData, SetData

MIXED = """
name = "mixed"
duration = {duration}
[[vehicles]]
name = "v"
[vehicles.motion]
C2 = 100.0
beta = 0.01
[vehicles.truth]
c0 = 0.0
c1 = 3.0
[[vehicles.sensors]]
name = "pos"
kind = "position"
rate = 1.0
sigma2 = 400.0
B2 = 400.0
gamma = 0.05
[[vehicles.sensors]]
name = "vel"
kind = "velocity"
rate = 5.0
sigma2 = 0.05
B2 = 0.04
gamma = 0.02
[[vehicles.sensors]]
name = "acc"
kind = "acceleration"
rate = 5.0
sigma2 = 0.02
Omega = 0.0
"""


def test_ou_closed_form_equals_the_autocovariance_sum():
    g, T = 0.3, 2.0
    x = g * T
    k = np.arange(1, 20000)
    g0 = 2 * (x - 1 + np.exp(-x)) / x**2
    gk = (1 - np.exp(-x)) ** 2 / x**2 * np.exp(-x * (k - 1))
    w = np.array([0.1, 0.5, 1.0, 3.0])
    direct = g0 + 2 * (gk[None, :] * np.cos(np.outer(w, k))).sum(1)
    np.testing.assert_allclose(ou_unit_spectrum(g, T, w), direct, rtol=1e-10)
    # a slow component far below the band is a random walk q_b / w^2 there
    tiny = 1e-7
    rw = 0.5 * T * (1.0 / (1.0 - np.cos(w)) - 1.0 / 3.0)
    np.testing.assert_allclose(ou_unit_spectrum(tiny, T, w) / (2 * tiny), rw, rtol=1e-4)


def _tapered(S: np.ndarray) -> np.ndarray:
    """The expected Hann-tapered periodogram to second order (the window's second moment, 1/3 bin^2),
    from S at the bins; the two end bins keep S (this test's tolerance covers them)."""
    out = S.copy()
    out[1:-1] = S[1:-1] + (S[2:] - 2 * S[1:-1] + S[:-2]) / 6.0
    return out


def test_taper_correction_equals_the_window_convolution():
    """E I(w_j) = int S(v) |W(w_j - v)|^2 / sum w^2: for S = 1/f^2 at the lowest bins the second-order
    form S_j + (S_j+1 - 2 S_j + S_j-1) / 6 is within 0.5 % (S alone is 7 % low at bin 4)."""
    L = 64
    t = np.arange(L)
    w = 0.5 - 0.5 * np.cos(2 * np.pi * t / L)
    th = np.linspace(-np.pi, np.pi, 1 << 15, endpoint=False)
    W = np.abs(np.exp(-1j * np.outer(th, t)) @ w) ** 2 / (w * w).sum()
    f = th / (2 * np.pi / L)
    for j in (4, 5, 8):
        exact = float((W / np.maximum(np.abs(f + j), 1e-9) ** 2).mean() / W.mean())
        approx = 1 / j**2 + (1 / (j + 1) ** 2 - 2 / j**2 + 1 / (j - 1) ** 2) / 6
        assert approx == pytest.approx(exact, rel=5e-3)
    at_4 = float((W / np.maximum(np.abs(f + 4), 1e-9) ** 2).mean() / W.mean())
    assert at_4 > (1 / 16) / 0.94


def _cells(sim, n_cells: int) -> np.ndarray:
    """Cell means (1 s cells centred on the 1 Hz samples) of the three sensors: (cells, 1, 3)."""
    run = sim.vehicles["v"]
    pos = run.sensors["pos"].value[:n_cells, 0]
    out = [pos]
    for name in ("vel", "acc"):
        o = run.sensors[name]
        t = o.t_ns / 1e9
        k = np.floor(t + 0.5).astype(int)
        keep = (k >= 0) & (k < n_cells)
        sums = np.bincount(k[keep], o.value[keep, 0], n_cells)
        counts = np.bincount(k[keep], minlength=n_cells)
        out.append(sums / np.maximum(counts, 1))
    return np.stack(out, axis=1)[1:-1, None, :]


def test_model_spectra_match_simulated_cell_periodograms():
    """Auto- and cross-spectra of position (differenced), velocity and accelerometer cell means, with
    white noises and slow components, over 3 runs of 20000 s: the averaged periodograms of levels 0 and
    1 match the model (band means within 3 SE; cross-spectra as coherent real and imaginary parts)."""
    chans = (Channel("pos", "position", rate=1.0), Channel("vel", "velocity", rate=5.0),
             Channel("acc", "acceleration", 0.0, 5.0, offset=-0.1))
    pyr = Pyramid(1.0, np.array([c.differenced for c in chans]), 1, memory=1e12)
    for seed in (1, 2, 3):
        cells = _cells(simulate(parse_scenario(MIXED.format(duration=20000.0)), seed=seed), 20000)
        pyr.break_series()
        for i in range(0, cells.shape[0], 32):
            pyr.push(cells[i:i + 32])
    white = np.array([400.0, 0.05, 0.02])
    for lv in pyr.levels[:2]:
        om = level_omega(lv.index)
        S = 2.0 * 0.01 * 100.0 * motion_unit_spectrum(chans, 0.01, lv.T, om)      # q = 2 beta C2
        idx = np.arange(3)
        S[:, idx, idx] += white_unit_spectrum(chans, lv.T, om) * white
        d2 = np.abs(detrend_factors(chans, om)) ** 2
        S[:, 0, 0] += 400.0 * ou_unit_spectrum(0.05, lv.T, om, 1.0 * lv.T) * d2[:, 0]
        S[:, 1, 1] += 0.04 * ou_unit_spectrum(0.02, lv.T, om, 5.0 * lv.T) * d2[:, 1]
        S = _tapered(S)
        I = lv.mean_periodogram()[:, 0]
        n = lv.effective_segments / inflation(lv.index, lv.effective_segments)
        se = 1.0 / math.sqrt(n * om.size)                         # of a band mean of ratios
        for c in range(3):
            ratio = np.real(I[:, c, c]) / np.real(S[:, c, c])
            assert abs(ratio.mean() - 1.0) < 3 * se, (lv.index, c, ratio.mean())
        for c, d in ((0, 1), (0, 2), (1, 2)):
            norm = np.sqrt(np.real(S[:, c, c]) * np.real(S[:, d, d]))
            for part in (np.real, np.imag):
                diff = (part(I[:, c, d]) - part(S[:, c, d])) / norm
                assert abs(diff.mean()) < 3 * se / math.sqrt(2), (lv.index, c, d, part.__name__)


TWO = """
name = "two"
duration = 3000.0
[[vehicles]]
name = "v"
[vehicles.motion]
C2 = 100.0
beta = 1e-3
[vehicles.truth]
c0 = 0.0
c1 = 3.0
[[vehicles.sensors]]
name = "a"
kind = "position"
rate = 1.0
sigma2 = 1e4
[[vehicles.sensors]]
name = "b"
kind = "position"
rate = 1.0
sigma2 = 100.0
B2 = 400.0
gamma = 0.05
"""

TRUTH = {("motion", "q"): 0.2, ("a", "sigma2"): 1e4, ("b", "sigma2"): 100.0, ("b", "q_b"): 40.0}


def test_whittle_fit_is_unbiased_with_honest_standard_errors():
    """Two position meters, one with a slow component, 3000 s, 60 runs: the log-estimates of the white
    levels, the motion's level q = 2 beta C2 and the slow component's q_b = 2 gamma B2 are unbiased
    (mean z within 3 / sqrt(60)) and log value +- 2 SE covers the truth in 88-100 % of the runs (an SE
    25 % too small would cover 89 %: the band is one-sided because the coverage SE is 2.8 %)."""
    sc = parse_scenario(TWO)
    chans = (Channel("a", "position", rate=1.0), Channel("b", "position", rate=1.0))
    z: dict[tuple[str, str], list[float]] = {k: [] for k in TRUTH}

    def prior(key):
        return (0.0, 20.0)

    for seed in range(1, 61):
        run = simulate(sc, seed=seed).vehicles["v"]
        y = np.stack([run.sensors["a"].value[:, 0], run.sensors["b"].value[:, 0]], axis=1)[:, None, :]
        pyr = Pyramid(1.0, np.array([True, True]), 1, memory=1e12)
        for i in range(0, y.shape[0], 32):
            pyr.push(y[i:i + 32])
        levels = tuple(
            LevelData(lv.T, level_omega(lv.index), lv.mean_periodogram()[:, 0],
                      np.full(lv.bins.size, lv.effective_segments / inflation(lv.index, lv.effective_segments)))
            for lv in pyr.used_levels())
        data = [SetData(chans, levels)]
        start = {(MOTION, "q"): math.log(0.2), (MOTION, "beta"): math.log(1e-3), ("a", "sigma2"): math.log(1e4),
                 ("b", "sigma2"): math.log(100.0)}
        fit = fit_structure(data, ["b"], prior, start)
        for key, true in TRUTH.items():
            i = fit.layout.index(*key)
            z[key].append((fit.theta[i] - math.log(true)) / math.sqrt(fit.cov[i, i]))
        est = {}
        estimates_from_fit(fit, 0, 1, est)
        assert est[("a", "sigma2")][0].learned and est[("b", "sigma2")][0].learned
    for key, zs in z.items():
        zs = np.array(zs)
        assert abs(zs.mean()) < 3.0 / math.sqrt(zs.size) + 0.15, (key, zs.mean())
        assert np.mean(np.abs(zs) <= 2.0) >= 0.88, (key, np.mean(np.abs(zs) <= 2.0))
        assert np.mean(np.abs(zs) <= 2.0) == pytest.approx(0.95, abs=0.08)


@pytest.mark.parametrize("beta, T, dt", [(3.0, 0.02, 0.02 / 7), (0.5, 0.02, 0.02 / 7), (1e-3, 1.0, 0.5),
                                         (0.9, 1.0, 1.0), (1e-6, 100.0, 100.0)])
def test_the_motions_step_in_closed_form_matches_quadrature_of_its_impulse_responses(beta, T, dt):
    # oracle: int_0^dt r_i(s) r_j(s) ds by adaptive quadrature, with r = (e^{-beta s}, int e^{-beta s},
    # its integral over T) written out directly
    def responses(s: float) -> np.ndarray:
        x = beta * s
        twice = sum((-x) ** j / math.factorial(j + 2) for j in range(30)) if x < 1 else (x - 1 + math.exp(-x)) / x**2
        return np.array([math.exp(-x), -math.expm1(-x) / beta, s * s * twice / T])

    expected = np.array([[quad(lambda s, i=i, j=j: responses(s)[i] * responses(s)[j], 0.0, dt,
                               epsabs=0.0, epsrel=1e-13, limit=200)[0] for j in range(3)] for i in range(3)])
    Phi, Qd = motion_step(beta, T, dt)
    scale = np.sqrt(np.outer(np.diag(expected), np.diag(expected)))
    assert np.abs((Qd - expected) / scale).max() < 1e-12
    assert Phi[0, 0] == pytest.approx(math.exp(-beta * dt), rel=1e-14)
    assert Phi[1, 0] == pytest.approx(-math.expm1(-beta * dt) / beta, rel=1e-14)
