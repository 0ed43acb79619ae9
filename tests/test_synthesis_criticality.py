"""Criticality: the true error of filters designed with mistuned parameters (§3.9, §6.5, §12.4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from adaptnav.models import MotionParams, SensorParams, assemble
from adaptnav.synthesis import closed_forms as cf
from adaptnav.synthesis import criticality, criticality_table, mistuned_variances
from adaptnav.synthesis.criticality import mistune, tunable_parameters

POS = SensorParams(kind="position", sigma2=1e6)
BETA = 1e-7
FLAT = MotionParams(C2=0.2 / (2 * BETA), beta=BETA)  # 2 beta C^2 = 0.2, the aircraft's q, flattened


@pytest.mark.parametrize("parameter", ["p.sigma2", "C2", "beta"])
@pytest.mark.parametrize("factor", [0.1, 0.3, 3.0, 10.0])
def test_flattened_position_filter_follows_the_closed_form(parameter: str, factor: float) -> None:
    """(§6.5) D/D_opt = (kappa^-3 + 3 kappa)/4, kappa^2 = (sigma/sigma_des)(C_des/C)(beta_des/beta)^1/2."""
    m = criticality(FLAT, {"p": POS}, parameter, factor)
    assert m.closed_form is not None
    assert m.ratio == pytest.approx(m.closed_form, rel=1e-4)
    assert m.rms_growth > 0.0


def test_band_edges_of_the_flattened_filter() -> None:
    """+40% rms at kappa^2 = 0.29606 and 6.73009, i.e. sigma2 designed at kappa^-4 times the truth."""
    for k2 in cf.mistuning_band(0.4):
        m = criticality(FLAT, {"p": POS}, "p.sigma2", k2**-2)
        assert m.rms_growth == pytest.approx(0.4, abs=1e-4)


def _exact_spectrum_variance(num: tuple[float, float], den: tuple[float, float, float], sigma2: float) -> float:
    """(1/2 pi) int |1 - K|^2 S_rr + |K|^2 sigma^2 d omega on the exact OU spectrum (§3.9 note)."""
    beta, q = 1e-3, 0.2

    def integrand(w: float) -> float:
        s = 1j * w
        K = np.polyval(num, s) / np.polyval(den, s)
        return (abs(1 - K) ** 2 * q / (w * w * (w * w + beta**2)) + abs(K) ** 2 * sigma2) / math.pi

    return quad(integrand, 0.0, 1.0, limit=500)[0] + quad(integrand, 1.0, np.inf, limit=500)[0]


def test_exact_ou_model_against_the_frequency_domain() -> None:
    """The Lyapunov evaluation equals the quadrature of the error spectrum for the exact-model design
    (6.55) tuned at sigma_0 = sigma/6 (rms ratio 1.3875); the flattened (6.59) run the same way gives
    the 1.42 of theory ch05-08 §2.5 (the upper 40% edge moves to about 6)."""
    sigma2 = 36e6  # the filter is tuned for the nominal sigma_0 = 1e3, the noise is 6 sigma_0
    m = criticality(MotionParams(), {"p": POS.replace(sigma2=sigma2)}, "p.sigma2", 1.0 / 36.0)
    design = cf.position_meter_exact(100.0, 1e-3, sigma2 / 36.0).values
    rho, k1 = design["rho"], design["k1"]
    den = (1.0, math.sqrt(4 * rho**2 + 1e-6), 2 * rho**2)
    D_opt = cf.position_meter_exact(100.0, 1e-3, sigma2).D_s
    assert m.D_s_opt == pytest.approx(D_opt, rel=1e-10)
    assert m.D_s == pytest.approx(_exact_spectrum_variance((k1, 2 * rho**2), den, sigma2), rel=1e-6)
    assert m.rms_growth == pytest.approx(0.3875, abs=1e-4)
    flat = _exact_spectrum_variance((2 * rho, 2 * rho**2), (1.0, 2 * rho, 2 * rho**2), sigma2)
    assert math.sqrt(flat / D_opt) == pytest.approx(1.42, abs=2e-3)
    assert criticality(MotionParams(), {"p": POS}, "p.sigma2", 1.0).ratio == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("factor", [0.1, 10.0])
def test_complementary_filter_mistuned(factor: float) -> None:
    """(9.34) with rho designed from sigma1^2 * f: D = (sigma1^2 rho + sigma2^2/rho)/2, so
    D/D_opt = (f^-1/2 + f^1/2)/2 (deep in region 1, flattened)."""
    sensors = {"p": POS, "v": SensorParams(kind="velocity", sigma2=1.0)}
    m = criticality(FLAT, sensors, "p.sigma2", factor)
    assert m.ratio == pytest.approx((factor**-0.5 + factor**0.5) / 2.0, rel=2e-3)
    assert m.closed_form is None


@pytest.mark.parametrize("factor", [0.1, 3.0])
def test_dead_reckoning_velocity_filter_mistuned(factor: float) -> None:
    """Velocity meter: the position is unbounded, so the velocity error is compared. The filter
    k/(s + beta + k) on the OU velocity has D_v = (2 beta C^2 + k^2 sigma^2) / (2 (beta + k))
    ((3.110)-(3.115) in the variance of a first-order loop), with k designed from sigma^2 * f."""
    motion, s2 = MotionParams(), 2.0
    m = criticality(motion, {"v": SensorParams(kind="velocity", sigma2=s2)}, "v.sigma2", factor)
    beta, C2 = motion.beta, motion.C2
    k = math.sqrt(beta**2 + 2 * beta * C2 / (s2 * factor)) - beta

    def Dv(gain: float) -> float:
        return (2 * beta * C2 + gain**2 * s2) / (2 * (beta + gain))

    assert math.isinf(m.D_s) and math.isinf(m.D_s_opt)
    assert m.D_v == pytest.approx(Dv(k), rel=1e-9)
    assert m.ratio == pytest.approx(Dv(k) / Dv(math.sqrt(beta**2 + 2 * beta * C2 / s2) - beta), rel=1e-9)


def test_mistuned_variances_with_correlated_accelerometer_noise() -> None:
    """The joint Lyapunov solution is never below the optimum and equals it without mistuning."""
    sensors = {"p": POS, "a": SensorParams(kind="acceleration", sigma2=1e-6)}
    true = assemble(MotionParams(), sensors)
    same = mistuned_variances(true, true)
    assert same[0] == pytest.approx(769.809, rel=1e-5)
    for f in (0.1, 10.0):
        for p in ("a.sigma2", "beta"):
            dm, ds = mistune(MotionParams(), sensors, p, f)
            D_s, D_v = mistuned_variances(true, assemble(dm, ds))
            assert D_s > same[0] and D_v > same[1]


def test_table_rows_and_parameters() -> None:
    sensors = {"p": POS.replace(B2=100.0, gamma=1e-3), "v": SensorParams(kind="velocity", sigma2=1.0, B2=0.01)}
    assert tunable_parameters(MotionParams(), sensors) == ("p.sigma2", "p.B2", "p.gamma", "v.sigma2", "C2", "beta")
    table = criticality_table(MotionParams(), sensors, factors=(0.5, 2.0))
    assert len(table) == 12
    assert all(row.ratio >= 1.0 - 1e-9 for row in table)
    assert all(row.closed_form is None for row in table)


def test_bad_mistuning_requests() -> None:
    with pytest.raises(ValueError, match="factor"):
        mistune(MotionParams(), {"p": POS}, "C2", 0.0)
    with pytest.raises(ValueError, match="unknown sensor"):
        mistune(MotionParams(), {"p": POS}, "q.sigma2", 2.0)
