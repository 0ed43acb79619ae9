"""The book's closed forms (corrected) against the book's worked examples and exact computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from adaptnav.filters.discretize import van_loan
from adaptnav.models import SCHULER_OMEGA, GyroDriftParams, MotionParams, SensorParams
from adaptnav.synthesis import closed_forms as cf
from adaptnav.synthesis import design

C2, BETA, S2 = 100.0, 1e-3, 1e6  # the book's aircraft and nominal position meter


def test_butterworth_coefficients() -> None:
    assert cf.butterworth_coefficients(2) == pytest.approx((math.sqrt(2.0), 1.0))
    assert cf.butterworth_coefficients(3) == pytest.approx((2.0, 2.0, 1.0))
    assert cf.butterworth_coefficients(4) == pytest.approx((2.613126, 3.414214, 2.613126, 1.0), rel=1e-6)
    assert cf.butterworth_coefficients(5)[:2] == pytest.approx((3.236068, 5.236068), rel=1e-6)  # (7.20)


@pytest.mark.parametrize(("n", "factor"), [(1, 1.0), (2, math.sqrt(2.0)), (3, 2.0), (4, 2.613126)])
def test_butterworth_lemma(n: int, factor: float) -> None:
    """Theory ch05-08 oracle 5 / ch09-12 oracle 9: D = sigma^2 omega_0/sin(pi/2n)."""
    assert cf.integrator_chain(n, 1.0, 1.0).D_s == pytest.approx(factor, rel=1e-6)
    form = cf.integrator_chain(n, 16.0, 0.25)
    assert form.values["omega0"] == pytest.approx(8.0 ** (1.0 / n))
    assert form.D_s == pytest.approx(0.25 * form.values["k1"])


def test_position_meter_numbers() -> None:
    """Theory ch05-08 oracle 3: rho = 0.0149535, T = 66.87 s, T0 = 47.29 s, t2 = 133.7 s,
    D = 29 907 m^2, D_v = 13.375 (corrected (6.62)); the rms over the sigma range."""
    f = cf.position_meter(C2, BETA, S2)
    assert f.values["rho"] == pytest.approx(0.0149535, abs=1e-7)
    assert pytest.approx(66.87, abs=0.01) == f.T
    assert f.values["T0"] == pytest.approx(47.29, abs=0.01)
    assert f.values["t2"] == pytest.approx(133.7, abs=0.05)
    assert f.D_s == pytest.approx(29907.0, abs=1.0) and f.D_v == pytest.approx(13.375, abs=1e-3)
    assert f.valid and not f.invariant
    for sigma, rms, rms_v in ((1e2, 30.8, 2.06), (1e4, 972.5, 6.50), (1e5, 5469.0, 11.56)):
        g = cf.position_meter(C2, BETA, sigma * sigma)
        assert math.sqrt(g.D_s) == pytest.approx(rms, abs=0.05 + 1e-4 * rms)  # printed to 4 digits
        assert math.sqrt(g.D_v) == pytest.approx(rms_v, abs=0.005)
    assert not cf.position_meter(C2, BETA, 9e11).valid  # sigma^2 > 8 C^2/beta^3 (6.20)


def test_position_meter_bias_terms() -> None:
    """(6.62)-(6.64 corrected): constant bias min(C0^2, B^2); OU bias B^2 and gamma rho B^2."""
    base = cf.position_meter(C2, BETA, S2)
    rho = base.values["rho"]
    assert cf.position_meter(C2, BETA, S2, B2=2500.0).D_s == pytest.approx(base.D_s + 2500.0)
    assert cf.position_meter(C2, BETA, S2, B2=2500.0, var_c0=900.0).D_s == pytest.approx(base.D_s + 900.0)
    ou = cf.position_meter(C2, BETA, S2, B2=2500.0, gamma=1e-4, var_c0=900.0)
    assert ou.D_s == pytest.approx(base.D_s + 2500.0)
    assert ou.D_v == pytest.approx(base.D_v + 1e-4 * rho * 2500.0)


def test_position_meter_exact_spectrum() -> None:
    """(6.51)-(6.57): 28 924 m^2 and 12.517 (m/s)^2; b1, b2 equal k1, k2 to O(beta^3/rho^2); the
    rms gaps 1.7% (flattened value) and 0.9% (the filter (6.59) run on the exact spectrum)."""
    f = cf.position_meter_exact(C2, BETA, S2)
    assert f.D_s == pytest.approx(28924.0, abs=1.0) and f.D_v == pytest.approx(12.517, abs=1e-3)
    rho = f.values["rho"]
    assert f.values["b1"] == pytest.approx(f.values["k1"], abs=4 * BETA**3 / rho**2)
    assert f.values["b2"] == pytest.approx(f.values["k2"], rel=1e-4)
    assert f.values["D_v_book"] == pytest.approx(f.D_v, rel=1e-3)
    assert f.values["D_s_book"] == pytest.approx(f.D_s, rel=0.02)  # (6.57) corrected, ~ sigma^2 b1
    # the (6.59) filter under the exact spectrum: D = (1/2pi) int |1-K|^2 S_rr + |K|^2 sigma^2
    q = 2.0 * BETA * C2

    def integrand(w: float) -> float:
        K = (2 * rho * 1j * w + 2 * rho**2) / ((1j * w) ** 2 + 2 * rho * 1j * w + 2 * rho**2)
        return (abs(1 - K) ** 2 * q / (w * w * (w * w + BETA**2)) + abs(K) ** 2 * S2) / math.pi

    D59 = quad(integrand, 0.0, 50 * rho, limit=400)[0] + quad(integrand, 50 * rho, np.inf, limit=400)[0]
    assert pytest.approx(29423.0, abs=5.0) == D59
    assert math.sqrt(D59 / f.D_s) - 1.0 == pytest.approx(0.0086, abs=3e-4)


def test_stationary_acceleration_and_velocity_meter() -> None:
    sa = cf.position_meter_acceleration(1.0, 1e-3, S2)
    rho = sa.values["rho"]
    assert rho == pytest.approx((2e-3 / S2) ** (1 / 6))
    assert sa.D_s == pytest.approx(2 * rho * S2) and sa.D_v == pytest.approx(3 * rho**3 * S2)
    vm = cf.velocity_meter(C2, BETA, 1.0, B2=0.01)
    r = math.sqrt(BETA**2 + 2 * BETA * C2)
    assert vm.D_v == pytest.approx(1.0 * (r - BETA) + 0.01)
    assert vm.values["slope"] == pytest.approx((r * r - BETA**2) / (r * r))
    assert math.isinf(vm.D_s) and vm.invariant


def test_dead_reckoning_with_an_ou_bias_tends_to_the_constant_bias() -> None:
    """(8.25) with the corrected sign: the integral of an OU bias has variance
    (2B^2/gamma)[t - (1 - e^{-gamma t})/gamma], which tends to B^2 t^2 as gamma -> 0."""
    t, B2 = 1000.0, 0.01
    const = cf.dead_reckoning(1.0, t, B2=B2, var_c0=50.0)
    assert const.D_s == pytest.approx(t + 50.0 + B2 * t * t)
    assert cf.dead_reckoning(1.0, t, B2=B2, gamma=1e-9, var_c0=50.0).D_s == pytest.approx(const.D_s, rel=1e-6)
    gamma = 2e-3
    double = quad(lambda u: 2 * (t - u) * B2 * math.exp(-gamma * u), 0.0, t)[0]
    assert cf.dead_reckoning(1.0, t, B2=B2, gamma=gamma).D_s == pytest.approx(t + double, rel=1e-9)


@pytest.mark.parametrize(("beta", "sigma2", "case", "tol"), [
    (1e-5, 2e-5, 1, 0.005), (1e-2, 1e-3, 2, 0.01), (1e-2, 10.0, 3, 0.005), (1e-5, 1.0, 4, 0.05),
    (1e-2, 0.5, 5, 0.01), (1e-6, 1e3, 4, 0.03),
])
def test_astro_inertial_regimes_match_the_riccati_equation(beta: float, sigma2: float, case: int,
                                                           tol: float) -> None:
    """The corrected table of (8.55)-(8.73): every regime's D_r against the correlated-noise CARE."""
    form = cf.astro_inertial(C2, beta, sigma2)
    assert form.values["case"] == case
    ss = design(MotionParams(C2=C2, beta=beta), {"a": SensorParams(kind="acceleration", sigma2=sigma2)})
    assert form.D_s == pytest.approx(ss.D_s, rel=tol)
    assert pytest.approx(ss.time_constant, rel=0.08) == form.T


def test_undamped_schuler_loop_is_exact_and_has_the_corrected_limits() -> None:
    """(8.75): the loop e'' + Omega^2 e = n + b propagated exactly; small t: sigma^2 t^3/3 (corrected
    (8.76)); large t: sigma^2 t/(2 Omega^2) (8.77)."""
    W = SCHULER_OMEGA
    F = np.array([[0.0, 1.0, 0.0], [-W * W, 0.0, 1.0], [0.0, 0.0, 0.0]])
    Q = np.diag([0.0, 1e-6, 0.0])
    P0 = np.diag([400.0, 0.25, 1e-10])
    for t in (50.0, 1000.0, 4000.0):
        Phi, Qd = van_loan(F, Q, t)
        exact = (Phi @ P0 @ Phi.T + Qd)[0, 0]
        form = cf.undamped_schuler(1e-6, t, var_c0=400.0, var_v0=0.25, B2=1e-10)
        assert form.D_s == pytest.approx(exact, rel=1e-8)
    assert cf.undamped_schuler(1e-6, 10.0).D_s == pytest.approx(1e-6 * 1000 / 3, rel=1e-4)
    t = 1e7
    assert cf.undamped_schuler(1e-6, t).D_s == pytest.approx(1e-6 * t / (2 * W * W), rel=1e-3)


def test_memory_mode_known_history() -> None:
    """(5.38) at dt = 1000 s: D_s = 3.362e7 m^2, D_v = 86.47; (5.37 corrected) tends to (5.14) as
    T -> 0 and to (5.38) as T -> inf; (5.39) for small gaps."""
    h = cf.memory_known_history(C2, BETA, 1000.0)
    assert h.D_s == pytest.approx(3.362e7, rel=1e-3) and h.D_v == pytest.approx(86.47, abs=0.01)
    for dt in (10.0, 500.0, 3000.0):
        k = cf.memory_known_initial(C2, BETA, dt, 25.0)
        start = cf.memory_known_history(C2, BETA, dt, T=0.0, var_c1=25.0)
        assert start.D_s == pytest.approx(k.D_s, rel=1e-10) and start.D_v == pytest.approx(k.D_v, rel=1e-10)
        late = cf.memory_known_history(C2, BETA, dt, T=1e12, var_c1=25.0)
        inf = cf.memory_known_history(C2, BETA, dt)
        assert late.D_s == pytest.approx(inf.D_s, rel=1e-6)
        assert cf.memory_known_initial(C2, BETA, dt, 0.0).D_s == pytest.approx(inf.D_s, rel=1e-10)
    small = cf.memory_known_history(C2, BETA, 1.0)
    assert small.D_s == pytest.approx(small.values["D_s_small_dt"], rel=1e-3)


def test_memory_mode_weights_5_12() -> None:
    """(5.12)-(5.13): a_v = d a_s/dt; a_s ~ t and a_v ~ 1 at first, a_v -> C1^2/C1bar^2 later."""
    f = cf.memory_known_initial(C2, BETA, 1.0, 25.0)
    assert f.values["a_s"] == pytest.approx(1.0, rel=1e-3) and f.values["a_v"] == pytest.approx(1.0, rel=1e-3)
    late = cf.memory_known_initial(C2, BETA, 1e5, 25.0)
    assert late.values["a_v"] == pytest.approx(25.0 / 125.0, rel=1e-6)
    e = 1e-3
    slope = (cf.memory_known_initial(C2, BETA, 500.0 + e, 25.0).values["a_s"]
             - cf.memory_known_initial(C2, BETA, 500.0 - e, 25.0).values["a_s"]) / (2 * e)
    assert slope == pytest.approx(cf.memory_known_initial(C2, BETA, 500.0, 25.0).values["a_v"], rel=1e-6)


@pytest.mark.parametrize(("C0", "V"), [(400.0, 25.0), (1e4, 1e3), (10.0, 0.1)])
def test_position_initial_segment_is_the_bayesian_line_fit(C0: float, V: float) -> None:
    """(6.29)-(6.35) against the information form: x = c0 + v tau + white noise on (0, t)."""
    s2, t = 1e4, 60.0
    f = cf.position_initial_segment(s2, t, var_c0=C0, var_v0=V, B2=30.0)
    J = np.array([[t, t * t / 2], [t * t / 2, t**3 / 3]]) / s2 + np.diag([1 / C0, 1 / V])
    cov = np.linalg.inv(J)
    row = np.array([1.0, t])
    assert f.D_s == pytest.approx(row @ cov @ row + 30.0, rel=1e-10)
    assert f.D_v == pytest.approx(cov[1, 1], rel=1e-10)
    ws = cov @ row / s2  # W_s(tau) = [1, tau] cov [1, t]^T / sigma^2
    assert (f.values["Ws0"], f.values["Ws1"]) == pytest.approx(tuple(ws), rel=1e-10)
    wv = cov[:, 1] / s2
    assert (f.values["Wv0"], f.values["Wv1"]) == pytest.approx(tuple(wv), rel=1e-10)


def test_unbiased_line_fit_kernel_integrals() -> None:
    """(6.66): int W = 1, int tau W = t, int W^2 = 4/t; D = sigma^2 int W^2."""
    t = 50.0
    f = cf.position_initial_segment(3.0, t)
    W = lambda tau: f.values["Ws0"] + f.values["Ws1"] * tau  # noqa: E731
    assert quad(W, 0, t)[0] == pytest.approx(1.0)
    assert quad(lambda tau: tau * W(tau), 0, t)[0] == pytest.approx(t)
    assert 3.0 * quad(lambda tau: W(tau) ** 2, 0, t)[0] == pytest.approx(f.D_s)
    with pytest.raises(ValueError, match="both priors"):
        cf.position_initial_segment(3.0, t, var_c0=1.0)


def test_position_velocity_initial_segment() -> None:
    """(9.15) = 12 550 m^2 (sigma1 = 1e3, sigma2 = 1, B2 = 0.1, B1 = 50, t = 100); (9.16)-(9.17):
    4x better than the position meter alone at very short t; corrected (9.20)-(9.23) limits."""
    f = cf.position_velocity_initial_segment(S2, 1.0, 100.0, B2_1=2500.0, B2_2=0.01)
    assert f.D_s == pytest.approx(12550.0, abs=1.0)
    mu = f.values
    assert mu["mu1"] * 100.0 + mu["mu2"] * 100.0**2 / 2 == pytest.approx(1.0)  # int W1 = 1: unbiased in c0
    short = cf.position_velocity_initial_segment(S2, 1.0, 1.0).D_s
    assert short == pytest.approx(S2 / 1.0, rel=0.01)
    assert cf.position_velocity_initial_segment(S2, 1.0, 1e5).D_s == pytest.approx(4 * S2 / 1e5, rel=0.01)
    tiny = cf.position_velocity_initial_segment(S2, 1.0, 1.0, B2_1=math.inf, start_known=True)
    assert tiny.D_s == pytest.approx(1.0, rel=1e-3)  # sigma2^2 t (9.22)
    big = cf.position_velocity_initial_segment(S2, 1.0, 1e6, B2_1=math.inf, start_known=True)
    assert big.D_s == pytest.approx(12 * S2 / 1e6, rel=1e-3)  # 12 sigma1^2/t (9.23 corrected)
    finite = cf.position_velocity_initial_segment(S2, 1.0, 300.0, B2_1=1e12, start_known=True)
    limit = cf.position_velocity_initial_segment(S2, 1.0, 300.0, B2_1=math.inf, start_known=True)
    assert finite.D_s == pytest.approx(limit.D_s, rel=1e-6)


@pytest.mark.parametrize(("T", "N", "D"), [(10.0, 1, 123.165), (10.0, 2, 751.129), (10.0, 5, 9397.3),
                                           (1.0, 1, 0.1243), (1000.0, 5, 7.4528e8)])
def test_sampled_predictor(T: float, N: int, D: float) -> None:
    """(11.15 corrected) values; K(1) = 1 with the corrected A0; mu < 0."""
    f = cf.sampled_predictor(C2, BETA, T, N)
    assert f.D_s == pytest.approx(D, rel=5e-4)
    v = f.values
    assert (v["A0"] + v["A1"]) / (1.0 - v["mu"]) == pytest.approx(1.0, rel=1e-12)
    assert v["kappa"] <= -1.0 and -1.0 < v["mu"] < 0.0


def test_sampled_predictor_small_step_limit() -> None:
    """(11.16 corrected): (C^2/beta^2)(beta T)^3 (2N^3/3 + N^2/sqrt 3); kappa -> -2, mu -> -(2 - sqrt 3)."""
    for N in (1, 3):
        f = cf.sampled_predictor(C2, BETA, 0.1, N)
        assert f.D_s == pytest.approx(f.values["D_small"], rel=0.01)
    g = cf.sampled_predictor(C2, BETA, 1e-3, 1)
    assert g.values["kappa"] == pytest.approx(-2.0, rel=1e-5)
    assert g.values["mu"] == pytest.approx(-(2.0 - math.sqrt(3.0)), rel=1e-4)


def test_mistuning_closed_forms() -> None:
    """§6.5, §12.4: the 40% and 20% bands, damping band, two-setting coverage."""
    assert cf.mistuning_band(0.4) == pytest.approx((0.29606, 6.73009), abs=1e-5)
    assert cf.mistuning_band(0.2) == pytest.approx((0.40744, 3.49293), abs=1e-5)
    lo, hi = cf.mistuning_band(0.4)
    assert hi / lo == pytest.approx(22.73, abs=0.01)
    assert cf.damping_band(0.4) == pytest.approx((0.1940, 2.5779), abs=1e-4)
    assert cf.damping_ratio(1 / math.sqrt(2)) == pytest.approx(1.0)
    coverage, worst, switch = cf.two_setting_coverage(5.0)
    assert coverage == pytest.approx(568.0, abs=1.0) and coverage == pytest.approx(600.0, rel=0.15)
    assert worst == pytest.approx(0.4226, abs=1e-4) and switch == pytest.approx(0.2875, abs=1e-4)
    best, loss, _ = cf.two_setting_coverage(math.sqrt(hi / lo))
    assert best == pytest.approx(516.7, abs=0.1) and loss == pytest.approx(0.4, abs=1e-9)
    assert cf.kappa_squared(f_sigma2=4.0, f_C2=4.0) == pytest.approx(1.0)
    assert cf.mistuning_ratio(1.0) == 1.0


def test_fixed_tuned_filter_12_21() -> None:
    """(12.21 corrected) equals the mistuning ratio times the optimum (12.20) for any sigma."""
    for x in (0.3, 1.0, 6.0):
        fixed = cf.fixed_tuned_variance(C2, BETA, (x * 1e3) ** 2, S2)
        optimum = cf.position_meter(C2, BETA, (x * 1e3) ** 2)
        assert fixed.D_s / optimum.D_s == pytest.approx(cf.mistuning_ratio(x), rel=1e-12)


@pytest.mark.parametrize(("sigma2_2", "region", "D"), [(1.0, 1, 1000.0), (100.0, 1, 10000.0),
                                                        (1e4, 2, 29907.0), (2e5, 3, 29907.0)])
def test_position_velocity_regions(sigma2_2: float, region: int, D: float) -> None:
    """(9.32)/(9.41): region 1 below sigma_2 ~ 21 at sigma_1 = 1e3; (9.43) alpha coefficients."""
    f = cf.position_velocity(C2, BETA, S2, sigma2_2)
    assert f.name.endswith(f"region {region}")
    assert f.D_s == pytest.approx(D, rel=1e-4)
    assert f.invariant == (region == 1)
    D_pos = cf.position_meter(C2, BETA, S2).D_s
    assert f.values["alpha1"] == pytest.approx(math.sqrt(math.sqrt(S2 * sigma2_2) / D_pos), rel=1e-12)
    if sigma2_2 == 1.0:
        assert f.values["alpha2"] == pytest.approx(5.47, abs=0.01)  # the book's "5.5"


def test_position_velocity_biases_9_39() -> None:
    f = cf.position_velocity(C2, BETA, S2, 1.0, B2_1=2500.0, B2_2=0.01, gamma_2=1e-6)
    rho = 1e-3
    assert f.D_s == pytest.approx(1000.0 + 2500.0 + 0.01 / rho**2)
    assert cf.position_velocity(C2, BETA, S2, 1.0, B2_1=2500.0, B2_2=0.01).D_s == pytest.approx(3500.0)


@pytest.mark.parametrize(("sigma2_1", "sigma2_3", "region", "D"), [
    (S2, 1e-6, 2, 806.0), (S2, 4e-4, 1, 6325.0), (1e14, 1e-6, 3, None), (1e14, 1.0, 4, None),
    (S2, 1.0, 5, 29907.0),
])
def test_position_astro_regions(sigma2_1: float, sigma2_3: float, region: int, D: float | None) -> None:
    f = cf.position_astro(C2, BETA, sigma2_1, sigma2_3)
    assert f.name.endswith(f"region {region}")
    if D is not None:
        assert f.D_s == pytest.approx(D, rel=2e-4)
    if region in (3, 4):
        assert f.uses == ("astro",) and f.D_s == cf.astro_inertial(C2, BETA, sigma2_3).D_s


@pytest.mark.parametrize(("sigma2_2", "region", "D", "T"), [(0.01, 1, 65.0, 6497.0), (1.0, 2, 650.0, 2000.0)])
def test_astro_velocity_regions(sigma2_2: float, region: int, D: float, T: float) -> None:
    f = cf.astro_velocity(C2, BETA, sigma2_2, 1e-6)
    assert f.name.endswith(f"region {region}") and f.invariant
    assert f.D_s == pytest.approx(D, rel=2e-3) and pytest.approx(T, rel=1e-3) == f.T
    assert cf.astro_velocity(C2, BETA, 1e6, 1e-6).uses == ("astro",)  # Omega sigma_2 > (2 beta)^1/2 C


@pytest.mark.parametrize(("a", "b", "case", "D"), [
    ((1e6, 9e4, 1e-3), (9e4, 900.0, 1e-3), 1, 5814.0),
    ((1e6, 1e4, 1e-2), (1e4, 1e4, 1e-4), 2, 2946.0),
    ((1e6, 2500.0, 1e-3), (1e4, 4e4, 1e-3), 3, 12390.0),
    ((9e4, 900.0, 1e-4), (900.0, 900.0, 1e-3), 4, 641.0),
])
def test_two_position_meters_cases(a: tuple[float, float, float], b: tuple[float, float, float], case: int,
                                   D: float) -> None:
    """Theory ch09-12 §2.4 examples (case 3 with the corrected extra term; the print gives 3446)."""
    f = cf.two_position_meters(C2, BETA, a, b)
    assert f.values["case"] == case and f.D_s == pytest.approx(D, abs=1.0)
    assert f.uses == (("b",) if case == 1 else ("a", "b"))
    assert cf.two_position_meters(C2, BETA, b, a).D_s == pytest.approx(f.D_s)  # argument order


def test_two_position_meters_constant_biases() -> None:
    f = cf.two_position_meters(C2, BETA, (S2, 100.0, 0.0), (1e4, 400.0, 0.0))
    assert f.D_s == pytest.approx(f.values["D_p"] + 100.0) and f.uses == ("a", "b")
    assert cf.two_position_meters(C2, BETA, (S2, 400.0, 0.0), (1e4, 100.0, 0.0)).uses == ("b",)
    with pytest.raises(ValueError, match="does not treat"):
        cf.two_position_meters(C2, BETA, (S2, 400.0, 0.0), (1e4, 100.0, 1e-3))


@pytest.mark.parametrize(("beta", "gamma", "sigma2_1", "B2_4", "region", "D", "T"), [
    (1e-4, 1e-2, 0.01, 1e-6, 1, 0.00507, None),
    (1e-4, 1.0, 1e4, 1e-10, 2, 104.2, 384.0),
    (1e-5, 0.1, 1e8, 1e-16, 3, 582.0, 6.9e5),
])
def test_position_gyro_regions(beta: float, gamma: float, sigma2_1: float, B2_4: float, region: int, D: float,
                               T: float | None) -> None:
    """Theory ch09-12 §2.2: corrected region formulas, within ~4% of the Riccati value."""
    f = cf.position_gyro(C2, beta, sigma2_1, B2_4, gamma)
    assert f.name.endswith(f"region {region}")
    assert f.D_s == pytest.approx(D, rel=2e-3)
    if T is not None:
        assert pytest.approx(T, rel=0.01) == f.T
    gyro = GyroDriftParams(B2=B2_4, gamma=gamma)
    sensors = {"p": SensorParams(kind="position", sigma2=sigma2_1),
               "a": SensorParams(kind="acceleration", sigma2=1e-14, gyro=gyro)}
    ss = design(MotionParams(C2=C2, beta=beta), sensors)
    assert f.D_s == pytest.approx(ss.D_s, rel=0.04)


def test_position_velocity_exponents_and_optimum() -> None:
    """(9.10 corrected): roots come in +- pairs; (9.31): 1 - K1 - s K2 = (1 - a) s^2 / D."""
    roots = cf.position_velocity_exponents(C2, BETA, S2, 1.0)
    assert np.sort_complex(roots) == pytest.approx(np.sort_complex(-roots))
    opt = cf.position_velocity_optimum(C2, BETA, S2, 1.0)
    for w in (1e-4, 1e-2, 1.0):
        s = 1j * w
        err = 1 - opt.K1(s) - s * opt.K2(s)
        assert err == pytest.approx((1 - opt.a) * s * s / np.polyval(opt.K1.den, s), rel=1e-9)
    assert opt.xi[0].real == pytest.approx(-1e-3, rel=1e-3)  # (9.33): -sigma2/sigma1


def test_bad_inputs_are_rejected() -> None:
    with pytest.raises(ValueError, match="sigma2"):
        cf.position_meter(C2, BETA, -1.0)
    with pytest.raises(ValueError, match="beta"):
        cf.velocity_meter(C2, math.nan, 1.0)
    with pytest.raises(ValueError, match="N must be"):
        cf.sampled_predictor(C2, BETA, 10.0, 0)
    with pytest.raises(ValueError, match="rho_ratio"):
        cf.two_setting_coverage(0.5)
    with pytest.raises(ValueError, match="t must"):
        cf.dead_reckoning(1.0, -1.0)
