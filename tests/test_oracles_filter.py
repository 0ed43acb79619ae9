"""The time-varying ContinuousDiscreteKF against the book's closed forms (theory/ test oracles).

A white intensity sigma2 sampled every dt is fed as per-sample variance sigma2/dt. Steady states are
compared exactly (to the convergence of the run) with the DARE of the same discretisation, and with
the continuous closed form within the discretisation error, which for a position meter is
P+ = P_c (1 - k1 dt/2) to first order (the a-posteriori variance sits half a step's worth of
information below the continuous value).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from adaptnav.filters.discretize import van_loan
from adaptnav.filters.kalman import ContinuousDiscreteKF
from adaptnav.models import MotionParams, SensorParams, StateSpaceModel, assemble
from adaptnav.synthesis import closed_forms as cf
from adaptnav.synthesis import design, discrete_steady_state

AIRCRAFT = {"C2": 100.0, "beta": 1e-3}
SIGMA2 = 1e6  # the book's nominal position meter, sigma = 1e3 m s^1/2


def run(model: StateSpaceModel, dt: float, duration: float, sensors: list[str],
        sample_variance: dict[str, float] | None = None) -> ContinuousDiscreteKF:
    """Synchronous samples of ``sensors`` every dt from t = dt (values 0: only P matters)."""
    kf = ContinuousDiscreteKF(model, t=0.0)
    for k in range(1, int(round(duration / dt)) + 1):
        kf.predict(k * dt)
        for name in sensors:
            m = model.measurements[name]
            if m.integrator is not None:
                kf.update(m.h, 0.0, 0.0)
                kf.reset_state(m.integrator)
            else:
                r = (sample_variance or {}).get(name, m.sigma2 / dt)
                kf.update(m.h, 0.0, r)
    return kf


def test_position_meter_steady_state_matches_exact_riccati_and_book_accuracy() -> None:
    """(6.55)-(6.63): exact OU optimum 28 924 m^2 / 12.517 (m/s)^2; the flattened (6.63) is 1.7% high
    in rms (the book's claim); the printed (6.62) velocity variance is sqrt(2) too large."""
    dt = 0.1
    m = assemble(MotionParams(**AIRCRAFT, var_c1=0.0), {"p": SensorParams(kind="position", sigma2=SIGMA2)})
    kf = run(m, dt, 2500.0, ["p"])
    Ds, Dv = kf.output(m.position)[1], kf.output(m.velocity)[1]
    dare = discrete_steady_state(m, dt)
    assert Ds == pytest.approx(dare.D_s(0), rel=1e-9)
    assert Dv == pytest.approx(dare.D_v(0), rel=1e-8)
    exact = cf.position_meter_exact(sigma2=SIGMA2, **AIRCRAFT)
    assert exact.D_s == pytest.approx(28924.0, abs=1.0)
    assert exact.D_v == pytest.approx(12.517, abs=1e-3)
    k1 = exact.values["k1"]
    assert Ds == pytest.approx(exact.D_s * (1.0 - k1 * dt / 2.0), rel=2e-5)
    assert Dv == pytest.approx(exact.D_v, rel=2 * k1 * dt)
    book = cf.position_meter(sigma2=SIGMA2, **AIRCRAFT)
    assert book.D_s == pytest.approx(29907.0, abs=1.0)
    rms_excess = math.sqrt(book.D_s / exact.D_s) - 1.0
    assert rms_excess == pytest.approx(0.0169, abs=5e-4)  # the book's "1.7%"
    assert 0.0 < math.sqrt(book.D_s / Ds) - 1.0 < 0.017 + k1 * dt


def test_printed_velocity_variance_is_sqrt2_too_large_in_the_flattened_model() -> None:
    """beta -> 0 with 2 beta C^2 fixed is the flattened model of (6.58)-(6.62): the filter's velocity
    variance is 4 rho^3 sigma^2, and the printed (6.62) gives sqrt(2) times that."""
    dt, beta = 0.1, 1e-6
    motion = MotionParams(C2=0.2 / (2.0 * beta), beta=beta, var_c1=0.0)
    m = assemble(motion, {"p": SensorParams(kind="position", sigma2=SIGMA2)})
    kf = run(m, dt, 2500.0, ["p"])
    book = cf.position_meter(motion.C2, beta, SIGMA2)
    Dv = kf.output(m.velocity)[1]
    assert Dv == pytest.approx(book.D_v, rel=3e-3)
    assert book.values["D_v_printed"] / Dv == pytest.approx(math.sqrt(2.0), rel=3e-3)
    assert kf.output(m.position)[1] == pytest.approx(book.D_s * (1.0 - book.values["rho"] * dt), rel=1e-3)


def test_complementary_filter_variance_is_sigma1_sigma2() -> None:
    """(9.34)-(9.39) region 1: D = sigma1 sigma2 = 1000 m^2 at sigma2 = 1, T = sigma1/sigma2 = 1000 s."""
    dt = 1.0
    sensors = {"p": SensorParams(kind="position", sigma2=SIGMA2), "v": SensorParams(kind="velocity", sigma2=1.0)}
    m = assemble(MotionParams(**AIRCRAFT, var_c1=0.0), sensors)
    kf = run(m, dt, 12000.0, ["p", "v"])
    Ds = kf.output(m.position)[1]
    assert Ds == pytest.approx(discrete_steady_state(m, dt).D_s(0), rel=1e-8)
    book = cf.position_velocity(sigma2_1=SIGMA2, sigma2_2=1.0, **AIRCRAFT)
    assert book.D_s == 1000.0 and book.invariant and book.T == 1000.0
    # a posteriori: half a step of the fast velocity pole (0.447/s) below the continuous value
    assert Ds == pytest.approx(book.D_s, rel=2e-3)
    assert Ds < book.D_s


@pytest.mark.parametrize("t", [10.0, 300.0, 2000.0])
def test_dead_reckoning_variance_is_sigma2_t_plus_B2_t2_plus_C02(t: float) -> None:
    """(8.23): unknown mean velocity, constant velocity bias B2, known start variance C0^2, no motion
    noise: the filter integrates the meter and D_s(t) = sigma^2 t + B^2 t^2 + C0^2 exactly."""
    dt, C02, B2, s2 = 1.0, 400.0, 0.01, 2.0
    m = assemble(MotionParams(C2=0.0, var_c0=C02, var_c1=None),
                 {"v": SensorParams(kind="velocity", sigma2=s2, B2=B2)})
    kf = run(m, dt, t, ["v"])
    expected = cf.dead_reckoning(s2, t, B2=B2, var_c0=C02).D_s
    assert expected == s2 * t + B2 * t * t + C02
    assert kf.output(m.position)[1] == pytest.approx(expected, rel=1e-9)
    assert kf.output(m.velocity)[1] == pytest.approx(s2 / t + B2, rel=1e-9)  # (8.19), unbiased


@pytest.mark.parametrize(("C1", "t", "rms"), [
    (5.0, 100.0, 249.7), (5.0, 1000.0, 6027.0), (5.0, 10000.0, 57619.7),
    (50.0, 100.0, 253.3), (50.0, 1000.0, 6828.7), (50.0, 10000.0, 97409.2),
])
def test_memory_mode_from_exact_initial_position_and_velocity(C1: float, t: float, rms: float) -> None:
    """(5.14): pure prediction from exactly known s(0) and v(0) = c1 + u(0), C = 10, beta = 1e-3."""
    motion = MotionParams(**AIRCRAFT, var_c0=0.0, var_c1=C1 * C1)
    m = assemble(motion, {})
    kf = ContinuousDiscreteKF(m, t=0.0)
    kf.update(m.velocity, 0.0, 0.0)  # v(0) known exactly
    kf.predict(t)
    form = cf.memory_known_initial(100.0, 1e-3, t, C1 * C1)
    assert kf.output(m.position)[1] == pytest.approx(form.D_s, rel=1e-9)
    assert kf.output(m.velocity)[1] == pytest.approx(form.D_v, rel=1e-9)
    assert math.sqrt(form.D_s) == pytest.approx(rms, abs=0.06)


def test_memory_mode_a_priori_only() -> None:
    """(5.3): no data at all, C1 = 5: rms 1103.4 m at t = 100 s, 65574.5 m at 10^4 s."""
    m = assemble(MotionParams(**AIRCRAFT, var_c0=0.0, var_c1=25.0), {})
    for t, rms in ((100.0, 1103.4), (10000.0, 65574.5)):
        kf = ContinuousDiscreteKF(m, t=0.0)
        kf.predict(t)
        form = cf.memory_a_priori(100.0, 1e-3, t, var_c1=25.0)
        assert kf.output(m.position)[1] == pytest.approx(form.D_s, rel=1e-9)
        assert math.sqrt(form.D_s) == pytest.approx(rms, abs=0.06)
        assert kf.output(m.velocity)[1] == pytest.approx(125.0, rel=1e-12)


@pytest.mark.parametrize("N", [100, 1000])
def test_unbiased_line_fit_with_exact_diffuse_priors(N: int) -> None:
    """(6.66), (6.32), (6.35): diffuse c0, c1 and no process noise give the least-squares line fit;
    for N samples the exact discrete variances are (sigma2/dt)(4N - 2)/(N(N + 1)) and
    12 sigma2/(dt^3 N (N^2 - 1)), tending to 4 sigma^2/t and 12 sigma^2/t^3."""
    dt = 0.1
    t = N * dt
    m = assemble(MotionParams(C2=0.0, var_c0=None, var_c1=None), {"p": SensorParams(kind="position", sigma2=SIGMA2)})
    kf = run(m, dt, t, ["p"])
    r = SIGMA2 / dt
    Ds, Dv = kf.output(m.position)[1], kf.output(m.velocity)[1]
    assert Ds == pytest.approx(r * (4 * N - 2) / (N * (N + 1)), rel=1e-9)
    assert Dv == pytest.approx(12.0 * r / (dt**2 * N * (N * N - 1)), rel=1e-9)
    form = cf.position_initial_segment(SIGMA2, t)
    assert form.D_s == 4.0 * SIGMA2 / t and form.D_v == 12.0 * SIGMA2 / t**3
    assert Ds == pytest.approx(form.D_s, rel=1.6 / N)
    assert Dv == pytest.approx(form.D_v, rel=1.1 / N**2)


def test_position_velocity_initial_segment_9_15() -> None:
    """(9.15): diffuse start and mean velocity, constant biases B1 = 50 m and B2 = 0.1 m/s,
    sigma1 = 1e3, sigma2 = 1, t = 100 s: D = 12 550 m^2."""
    dt, t = 0.05, 100.0
    sensors = {"p": SensorParams(kind="position", sigma2=SIGMA2, B2=2500.0),
               "v": SensorParams(kind="velocity", sigma2=1.0, B2=0.01)}
    m = assemble(MotionParams(C2=0.0, var_c0=None, var_c1=None), sensors)
    kf = run(m, dt, t, ["p", "v"])
    form = cf.position_velocity_initial_segment(SIGMA2, 1.0, t, B2_1=2500.0, B2_2=0.01)
    assert form.D_s == pytest.approx(12550.0, abs=1.0)
    assert kf.output(m.position)[1] == pytest.approx(form.D_s, rel=2.0 * dt / t)


@pytest.mark.parametrize(("T", "N", "expected"), [(10.0, 1, 123.165), (10.0, 2, 751.129), (1000.0, 5, 7.4528e8)])
def test_sampled_predictor_11_15(T: float, N: int, expected: float) -> None:
    """(11.10)-(11.15 corrected): exact samples every T, prediction N steps ahead; the running KF,
    the DARE and the corrected closed form agree."""
    m = assemble(MotionParams(**AIRCRAFT, var_c1=0.0), {"p": SensorParams(kind="position", sigma2=SIGMA2)})
    kf = run(m, T, 60 * T, ["p"], sample_variance={"p": 0.0})
    kf.predict(kf.t + N * T)
    form = cf.sampled_predictor(100.0, 1e-3, T, N)
    dare = discrete_steady_state(m, T, sample_variance={"p": 0.0})
    assert form.D_s == pytest.approx(expected, rel=1e-5)
    assert kf.output(m.position)[1] == pytest.approx(form.D_s, rel=1e-8)
    assert dare.D_s(N) == pytest.approx(form.D_s, rel=1e-8)
    assert -1.0 < form.values["mu"] < 0.0  # the negative root (11.12 corrected)


@pytest.mark.parametrize("n", [2, 3])
def test_butterworth_lemma_values(n: int) -> None:
    """D = sigma^2 omega_0 / sin(pi/2n) = sqrt(2), 2 for A = sigma = 1 (the n = 2 and 3 chains the
    motion models give in the flattened limit: SV with beta -> 0, SA with alpha -> 0)."""
    dt, rate = 2e-3, 1e-6
    if n == 2:
        motion = MotionParams(C2=1.0 / (2.0 * rate), beta=rate, var_c1=0.0)
    else:
        motion = MotionParams(kind="stationary_acceleration", A2=1.0 / (2.0 * rate), alpha=rate,
                              var_c1=0.0, var_c2=0.0)
    m = assemble(motion, {"p": SensorParams(kind="position", sigma2=1.0)})
    kf = run(m, dt, 25.0, ["p"])
    form = cf.integrator_chain(n, 1.0, 1.0)
    assert form.D_s == pytest.approx((math.sqrt(2.0), 2.0)[n - 2], rel=1e-12)
    k1 = form.values["k1"]
    assert kf.output(m.position)[1] == pytest.approx(form.D_s * (1.0 - k1 * dt / 2.0), rel=3e-3 * k1 * dt + 1e-4)


@pytest.mark.parametrize(("sigma2_3", "region", "kf_value", "T", "duration"), [
    (1e-6, 2, 770.0, 2481.0, 30000.0),
    (4e-4, 1, 6081.0, 316.0, 6000.0),
])
def test_position_astro_inertial_regions_10_1(sigma2_3: float, region: int, kf_value: float, T: float,
                                              duration: float) -> None:
    """(10.1): region 2 D = sigma1 sigma3/Omega (corrected; 806 against the optimum 770 m^2) and
    region 1 D = sigma1^(3/2) (2 sigma3)^(1/2) (6325 against 6081 m^2)."""
    dt = 2.0
    sensors = {"p": SensorParams(kind="position", sigma2=SIGMA2), "a": SensorParams(kind="acceleration", sigma2=sigma2_3)}
    m = assemble(MotionParams(**AIRCRAFT, var_c1=0.0), sensors)
    kf = run(m, dt, duration, ["p", "a"])
    Ds = kf.output(m.position)[1]
    optimum = design(MotionParams(**AIRCRAFT), sensors).D_s
    assert optimum == pytest.approx(kf_value, rel=1e-3)
    assert Ds == pytest.approx(optimum, rel=5e-3)
    form = cf.position_astro(sigma2_1=SIGMA2, sigma2_3=sigma2_3, **AIRCRAFT)
    assert form.name.endswith(f"region {region}") and form.invariant
    assert form.T == pytest.approx(T, rel=1e-3)
    assert 1.0 < form.D_s / Ds < 1.06


def _true_error_of_mistuned_kf(model: StateSpaceModel, dt: float, duration: float, f: float) -> float:
    """Position variance of a KF that assumes sigma2 * f, against data with sigma2: its gains, taken
    from the running filter, drive the true error covariance recursion."""
    m = model.measurements["p"]
    h = m.h
    r_true = m.sigma2 / dt
    Phi, Qd = van_loan(model.F, model.Qc, dt)
    kf = ContinuousDiscreteKF(model, t=0.0)
    P = None
    I = np.eye(model.n)
    for k in range(1, int(round(duration / dt)) + 1):
        kf.predict(k * dt)
        if P is not None:
            P = Phi @ P @ Phi.T + Qd
            K = kf.P @ h / (h @ kf.P @ h + f * r_true)
            P = (I - np.outer(K, h)) @ P @ (I - np.outer(K, h)).T + r_true * np.outer(K, K)
        kf.update(h, 0.0, f * r_true)
        if P is None:
            P = kf.P.copy()
    return float(h @ P @ h)


@pytest.mark.parametrize("edge", [0, 1])
def test_criticality_band_edges_are_40_percent_rms(edge: int) -> None:
    """(§6.5, 12.21 corrected): D/D_opt = (kappa^-3 + 3 kappa)/4 with kappa^2 = sigma/sigma_0; its
    40% rms band is kappa^2 in [0.296, 6.73]. The flattened model (beta -> 0, 2 beta C^2 = 0.2)."""
    lo, hi = cf.mistuning_band(0.4)
    assert lo == pytest.approx(0.29606, abs=1e-5) and hi == pytest.approx(6.73009, abs=1e-5)
    kappa2 = (lo, hi)[edge]
    f = kappa2**-2  # design sigma^2 / true sigma^2 = (sigma_0/sigma)^2
    assert cf.kappa_squared(f_sigma2=f) == pytest.approx(kappa2, rel=1e-12)
    assert cf.mistuning_ratio(kappa2) == pytest.approx(1.96, rel=1e-9)
    dt, beta = 0.5, 1e-6
    model = assemble(MotionParams(C2=0.2 / (2.0 * beta), beta=beta, var_c1=0.0),
                     {"p": SensorParams(kind="position", sigma2=SIGMA2)})
    D_opt = _true_error_of_mistuned_kf(model, dt, 4000.0, 1.0)
    D = _true_error_of_mistuned_kf(model, dt, 4000.0, f)
    assert D / D_opt == pytest.approx(1.96, rel=5e-3)
    fixed = cf.fixed_tuned_variance(model_C2 := 0.2 / (2.0 * beta), beta, SIGMA2, f * SIGMA2)
    assert fixed.D_s / cf.position_meter(model_C2, beta, SIGMA2).D_s == pytest.approx(1.96, rel=1e-9)
