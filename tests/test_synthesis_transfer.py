"""Transfer functions of the steady-state filters against the book's (6.55), (6.59), (8.21), (9.29)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adaptnav.models import MotionParams, SensorParams
from adaptnav.synthesis import closed_forms as cf
from adaptnav.synthesis import design, summarize, transfer_functions
from adaptnav.synthesis.transfer import (
    TransferFunction,
    frequency_grid,
    invariance_error,
    invariance_residual,
    signal_path,
)

POS = SensorParams(kind="position", sigma2=1e6)


def test_position_meter_transfer_functions_are_6_55() -> None:
    """K_s = (k1 s + 2 rho^2)/(s^2 + sqrt(4 rho^2 + beta^2) s + 2 rho^2), K_v = k2 s/(same)."""
    ss = design(MotionParams(), {"p": POS})
    e = cf.position_meter_exact(100.0, 1e-3, 1e6)
    rho, k1, k2 = e.values["rho"], e.values["k1"], e.values["k2"]
    den = [1.0, math.sqrt(4 * rho**2 + 1e-6), 2 * rho**2]
    Ks = transfer_functions(ss)["p"]
    assert Ks.num == pytest.approx([k1, 2 * rho**2], rel=1e-9) and Ks.den == pytest.approx(den, rel=1e-9)
    Kv = transfer_functions(ss, "velocity")["p"]
    assert Kv.num == pytest.approx([k2, 0.0], abs=1e-12 * k2) and Kv.den == pytest.approx(den, rel=1e-9)
    assert Ks.dc_gain == pytest.approx(1.0, rel=1e-12)  # asymptotically unbiased in c0
    assert 1e6 * Ks.num[0] == pytest.approx(ss.D_s, rel=1e-12)  # D = sigma^2 lim s K(s) (oracle 16)


def test_flattened_position_filter_is_6_59_with_its_cutoff() -> None:
    """beta -> 0: (6.59) with damping 1/sqrt 2 (6.69); omega_0 = sqrt(2) rho; -3 dB at 2.911 rho."""
    beta = 1e-7
    ss = design(MotionParams(C2=0.2 / (2 * beta), beta=beta), {"p": POS})
    rho = cf.position_meter(0.2 / (2 * beta), beta, 1e6).values["rho"]
    Ks = transfer_functions(ss)["p"]
    assert Ks.num == pytest.approx([2 * rho, 2 * rho**2], rel=1e-5)
    assert Ks.den == pytest.approx([1.0, 2 * rho, 2 * rho**2], rel=1e-5)
    summ = summarize(ss)
    assert summ.natural_frequency == pytest.approx(math.sqrt(2.0) * rho, rel=1e-5)
    assert summ.cutoff == pytest.approx(math.sqrt(4 + math.sqrt(20.0)) * rho, rel=1e-5)
    assert summ.invariance_residual == pytest.approx(1.0, abs=1e-3)


def test_velocity_meter_transfer_functions_are_8_21() -> None:
    """K_v = (rho - beta)/(s + rho), K_s = (rho - beta)/(rho s) (1 + beta/(s + rho)): an integrator."""
    ss = design(MotionParams(), {"v": SensorParams(kind="velocity", sigma2=1.0)})
    rho = cf.velocity_meter(100.0, 1e-3, 1.0).values["rho"]
    Kv = transfer_functions(ss, "velocity")["v"]
    assert Kv.num == pytest.approx([rho - 1e-3], rel=1e-9) and Kv.den == pytest.approx([1.0, rho], rel=1e-9)
    Ks = transfer_functions(ss)["v"]
    assert Ks.num == pytest.approx([(rho - 1e-3) / rho, (rho - 1e-3) * (rho + 1e-3) / rho], rel=1e-9)
    assert Ks.den == pytest.approx([1.0, rho, 0.0], abs=1e-12)
    assert math.isinf(Ks.dc_gain)
    path = signal_path(ss, "v")  # s K_s: the pole at 0 cancels
    assert path.dc_gain == pytest.approx((rho**2 - 1e-6) / rho**2, rel=1e-9)
    summ = summarize(ss)
    assert summ.cutoff is None  # dead reckoning passes everything
    assert summ.invariance_residual == pytest.approx(1e-3 / rho, rel=1e-3)  # nearly invariant (8.23)


@pytest.mark.parametrize(("sigma2_2", "rel"), [(1.0, 1e-3), (100.0, 2e-3)])
def test_position_velocity_riccati_matches_9_29(sigma2_2: float, rel: float) -> None:
    """Theory ch09-12 oracle 3: for beta = 1e-5 the roots of (9.28) and K_1, K_2 of (9.29)-(9.30)
    equal the Kalman transfer functions to better than 1e-3 relative."""
    motion = MotionParams(C2=100.0, beta=1e-5)
    ss = design(motion, {"p": POS, "v": SensorParams(kind="velocity", sigma2=sigma2_2)})
    opt = cf.position_velocity_optimum(100.0, 1e-5, 1e6, sigma2_2)
    K = transfer_functions(ss)
    poles = np.sort_complex(ss.poles)
    assert poles == pytest.approx(np.sort_complex(np.array(opt.xi)), rel=1e-3)
    for w in np.logspace(-5, 1, 25):
        assert K["p"].response(w) == pytest.approx(opt.K1.response(w), rel=rel, abs=1e-9)
        assert K["v"].response(w) == pytest.approx(opt.K2.response(w), rel=rel, abs=1e-9)


@pytest.mark.parametrize(("sigma2_2", "region"), [(1.0, 1), (25.0, 1), (100.0, 2), (1e4, 2)])
def test_invariance_residual_is_1_minus_a_for_position_velocity(sigma2_2: float, region: int) -> None:
    """(9.31): 1 - K_1 - s K_2 = (1 - a) s^2/D, so sup |E| = 1 - a, below 1/2 exactly in region 1
    (9.32). In the flattened regime (beta = 1e-5; with beta = 1e-3 the exact optimum adds about
    beta/xi_2 to the residual)."""
    ss = design(MotionParams(beta=1e-5), {"p": POS, "v": SensorParams(kind="velocity", sigma2=sigma2_2)})
    form = cf.position_velocity(100.0, 1e-5, 1e6, sigma2_2)
    assert form.name.endswith(f"region {region}")
    assert invariance_residual(ss) == pytest.approx(1.0 - form.values["a"], rel=0.02)
    assert (invariance_residual(ss) < 0.5) == (region == 1)


def test_complementary_cutoff_is_sigma2_over_sigma1() -> None:
    """(9.34), (9.38): the position path is rho/(s + rho), rho = sigma2/sigma1, T = 1/rho."""
    ss = design(MotionParams(), {"p": POS, "v": SensorParams(kind="velocity", sigma2=1.0)})
    summ = summarize(ss)
    assert summ.dominant == "p"
    assert summ.cutoff == pytest.approx(1e-3, rel=1e-3)
    assert summ.time_constant == pytest.approx(1000.0, rel=1e-3)


def test_astro_damped_by_position_is_invariant() -> None:
    """(10.11) region 2: 1 - K_1 - (s^2 + Omega^2) K_2 = 0 exactly (the position meter only damps)."""
    ss = design(MotionParams(), {"p": POS, "a": SensorParams(kind="acceleration", sigma2=1e-6)})
    grid = frequency_grid(ss)
    assert np.abs(invariance_error(ss, grid)).max() < 2e-3
    assert summarize(ss).dominant == "a"


def test_transfer_function_values() -> None:
    tf = TransferFunction(np.array([2.0, 1.0]), np.array([1.0, 3.0, 0.0]))
    assert math.isinf(tf.dc_gain)
    assert tf.response(2.0) == pytest.approx((4j + 1) / (-4 + 6j))
    sp = tf.times((1.0, 0.0))
    assert sp.num == pytest.approx([2.0, 1.0]) and sp.den == pytest.approx([1.0, 3.0])
    assert sp.dc_gain == pytest.approx(1.0 / 3.0)
    assert sp.natural_frequency == pytest.approx(3.0)
