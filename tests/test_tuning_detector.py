"""The §12.4 sensing chain and the two-level switch against the book's oracles (theory ch. 12, oracles 13
and 14) and Monte Carlo truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import freqz, lfilter

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.sim import parse_scenario, simulate
from adaptnav.tuning.detector import (
    CHAIN_CONSTANT,
    KAPPA_GAUSS,
    DetectorChain,
    output_variance,
    sigma2_from_variance,
    time_constant,
    wideband_coefficients,
)
from adaptnav.tuning.two_level import switch_point
from adaptnav.types import Event


def test_kappa_of_the_root_detector():
    """Oracle 13: for a Gaussian output E|y|^(1/2) = 0.8222 D_y^(1/4)."""
    kappa = KAPPA_GAUSS
    assert kappa == pytest.approx(0.8222, abs=1e-4)
    y = np.random.default_rng(1).normal(0.0, 3.0, 400_000)
    assert np.mean(np.sqrt(np.abs(y))) == pytest.approx(KAPPA_GAUSS * 9.0**0.25, rel=5e-3)


def test_output_variance_12_9_exact_for_the_books_spectrum():
    """(12.9): int |Z|^2 S dw / 2 pi for S = 2 beta C^2 / w^4 + sigma^2 equals
    3 sigma^2 / (16 alpha0) (1 + 2 beta C^2 / (alpha0^4 sigma^2))."""
    alpha0, sigma2, q = 0.25, 1e6, 0.2
    z2 = lambda w: w**4 / (w * w + alpha0 * alpha0) ** 3  # noqa: E731
    white = quad(lambda w: z2(w) * sigma2, 0, np.inf, limit=200)[0] / math.pi
    signal = quad(lambda w: z2(w) * q / w**4, 0, np.inf, limit=200)[0] / math.pi
    assert white + signal == pytest.approx(output_variance(sigma2, alpha0, q / 2, 1.0), rel=1e-6)
    assert sigma2_from_variance(white + signal, alpha0, q / 2, 1.0) == pytest.approx(sigma2, rel=1e-6)


def test_bilinear_filter_matches_12_7_below_nyquist():
    alpha0, period = 0.25, 1.0
    b, a = wideband_coefficients(alpha0, period)
    w = np.array([0.05, 0.2, 0.5])
    _, h = freqz(b, a, worN=w * period)
    s = 1j * w
    z_cont = s**2 / (s + alpha0) ** 3
    np.testing.assert_allclose(np.abs(h), np.abs(z_cont), rtol=0.03)


def test_chain_estimates_sigma2_with_honest_se():
    """White noise of intensity sigma2 sampled at 1 Hz through the chain: the square-law estimate of
    sigma2 (with the sampled filter's exact gain) is unbiased and value +- 2 SE covers it (120 runs:
    coverage SE 2 %; an SE 25 % too small would give 89 %)."""
    rng = np.random.default_rng(2)
    sigma2, period, alpha0 = 4e4, 1.0, 0.1
    est, se = [], []
    for _ in range(120):
        chain = DetectorChain(alpha0, period, smoothing=1e9)
        for x in rng.normal(0.0, math.sqrt(sigma2 / period), 2500):
            chain.step((x,))
        est.append(chain.sigma2())
        se.append(chain.sigma2_se())
    est, se = np.array(est), np.array(se)
    assert est.mean() == pytest.approx(sigma2, rel=0.03)
    assert est.std() == pytest.approx(np.mean(se), rel=0.2)
    assert 0.90 <= np.mean(np.abs(est - sigma2) <= 2 * se) <= 0.99


def test_time_constant_12_12_corrected():
    """The |y|^(1/2) detector's mean is the filter's time constant T = 1/rho through (12.12) with the
    corrected alpha0^(-1/4): for white noise (the signal term negligible, 12.10) of sigma = 1e3 at 1 Hz,
    rho = (beta/2)^(1/4) C^(1/2) sigma^(-1/2) = 0.015 (6.59). Sampled finely (alpha0 T = 0.02) the
    continuous constant 0.55 holds to the bilinear map's 1 %; with the sampled filter's exact gain at
    alpha0 T = 0.25 too."""
    rng = np.random.default_rng(3)
    sigma, beta, C2 = 1e3, 1e-3, 100.0
    T_true = 1.0 / ((beta / 2) ** 0.25 * C2**0.25 / math.sqrt(sigma))
    assert 1.0 / T_true == pytest.approx(0.015, abs=5e-4)
    constant = CHAIN_CONSTANT
    assert constant == pytest.approx(0.55, abs=5e-3)
    for alpha0, period, exact in ((0.02, 1.0, False), (0.25, 1.0, True)):
        x = rng.normal(0.0, sigma / math.sqrt(period), 400_000)
        chain = DetectorChain(alpha0, period, smoothing=1e12)
        b, a = chain.b, chain.a
        y = lfilter(b, a, x)[chain.settle:]
        gain = chain.gain if exact else None
        t_est = time_constant(float(np.mean(np.sqrt(np.abs(y)))), alpha0, beta, C2, gain=gain)
        assert t_est == pytest.approx(T_true, rel=0.015)


def test_two_level_switch_point():
    """Oracle 14: the two-filter switch at sigma* = 0.2875 sigma_(1) for rho2 = 5 rho1."""
    assert switch_point(5.0) == pytest.approx(0.2875, abs=2e-4)


DRIFT = """
name = "drift"
duration = 4000.0
[[vehicles]]
name = "aircraft"
[vehicles.truth]
c0 = 0.0
c1 = 3.0
[[vehicles.sensors]]
name = "radio"
kind = "position"
rate = 1.0
sigma2 = 900.0
[[vehicles.sensors.changes]]
param = "sigma2"
t0 = 1500.0
t1 = 2500.0
to = 4e6
shape = "geometric"
"""


def test_two_level_tuner_switches_on_a_drifting_sigma():
    """A position meter whose sigma drifts from 30 to 2000 m s^1/2 (inside the range the two settings
    around the default sigma_(1) = 1000 cover, §6.5): the two-level tuner starts on the narrow filter,
    goes back to the wide one when sigma has grown past the threshold, and beats fixed tuning."""
    sim = simulate(parse_scenario(DRIFT), seed=1)
    truth = {m.t: m.payload.position[0] for m in sim.messages() if m.topic_kind == "truth"}
    sse: dict[str, list[float]] = {}
    for tuning in ("fixed", "two_level"):
        eng = Engine(EngineConfig(tuning=tuning))
        levels = []
        err = [0.0, 0.0]
        for m in sim.messages():
            if m.topic_kind != "sensor":
                continue
            for o in eng.feed(m.vehicle, m.sensor, m.payload):
                if isinstance(o, Event) and o.type == "retune":
                    levels.append(o.evidence["level"])
                elif type(o).__name__ == "Estimate" and (300.0 <= o.t < 1500.0 or o.t >= 2800.0):
                    err[o.t >= 2800.0] += (o.position[0] - truth[o.t]) ** 2
        sse[tuning] = err
        if tuning == "two_level":
            assert levels[:2] == [2, 1]
    # sigma = 30: the narrow filter is far better than the default; sigma = 2000: the wide one is as good
    assert sse["two_level"][0] < 0.3 * sse["fixed"][0]
    assert sse["two_level"][1] < 1.05 * sse["fixed"][1]


def test_two_level_snapshot_resumes_exactly():
    import json

    sim = simulate(parse_scenario(DRIFT.replace("duration = 4000.0", "duration = 1200.0")), seed=2)
    msgs = [m for m in sim.messages() if m.topic_kind == "sensor"]
    cfg = EngineConfig(tuning="two_level")
    a = Engine(cfg)
    for m in msgs[:600]:
        a.feed(m.vehicle, m.sensor, m.payload)
    b = Engine(cfg)
    b.restore(json.loads(json.dumps(a.snapshot())))
    for m in msgs[600:]:
        assert repr(a.feed(m.vehicle, m.sensor, m.payload)) == repr(b.feed(m.vehicle, m.sensor, m.payload))
