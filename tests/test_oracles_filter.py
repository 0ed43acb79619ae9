"""The time-varying ContinuousDiscreteKF against the book's closed forms (its worked examples as test oracles).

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
from scipy.linalg import solve_discrete_lyapunov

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
    for k in range(1, round(duration / dt) + 1):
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
    """(9.34)-(9.39) region 1: D = sigma1 sigma2 = 3000 m^2 at sigma2 = 3 m s^-1/2, T = sigma1/sigma2.

    The sampled filter sits 0.12% below at dt = 0.5 s (the DARE of the same discretisation, matched
    exactly), and the gap closes as dt -> 0."""
    dt = 0.5
    sensors = {"p": SensorParams(kind="position", sigma2=SIGMA2),
               "v": SensorParams(kind="velocity", sigma2=9.0)}
    m = assemble(MotionParams(**AIRCRAFT, var_c1=0.0), sensors)
    kf = run(m, dt, 4000.0, ["p", "v"])
    Ds = kf.output(m.position)[1]
    assert Ds == pytest.approx(discrete_steady_state(m, dt).D_s(0), rel=1e-9)
    book = cf.position_velocity(sigma2_1=SIGMA2, sigma2_2=9.0, **AIRCRAFT)
    assert book.D_s == pytest.approx(3000.0, rel=1e-12) and book.invariant
    assert abs(book.T * 3.0 / 1000.0 - 1.0) < 1e-12
    assert Ds == pytest.approx(book.D_s, rel=2e-3)
    gaps = [abs(discrete_steady_state(m, h).D_s(0) / book.D_s - 1.0) for h in (0.5, 0.05, 0.005)]
    assert gaps[2] < gaps[1] < gaps[0] and gaps[2] < 5e-4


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
    kf.predict(t)  # one step, however long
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
    m = assemble(MotionParams(C2=0.0, var_c0=None, var_c1=None),
                 {"p": SensorParams(kind="position", sigma2=SIGMA2)})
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


@pytest.mark.parametrize(("T", "N", "expected"),
                         [(10.0, 1, 123.165), (10.0, 2, 751.129), (1000.0, 5, 7.4528e8)])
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
    # a posteriori, half a step of information below the continuous value, to first order
    assert kf.output(m.position)[1] == pytest.approx(form.D_s * (1.0 - k1 * dt / 2.0), rel=1e-4)


@pytest.mark.parametrize(("C2", "sigma2_3", "region", "duration"),
                         [(1.0, 1e-6, 2, 30000.0), (100.0, 4e-4, 1, 6000.0)])
def test_position_astro_inertial_regions_10_1(C2: float, sigma2_3: float, region: int,
                                              duration: float) -> None:
    """(10.1): region 2 D = sigma1 sigma3/Omega (corrected from /Omega^2), region 1
    D = sigma1^(3/2) (2 sigma3)^(1/2); the book's values are within 5% of the optimum.

    Sampled every dt, the KF is within k1 dt of the continuous optimum (k1 its position gain). The
    averaged accelerometer sample also loses the path of the white motion acceleration inside the
    interval, a q dt^2 term that is +5% at C = 10 in region 2 (T = 2500 s): that case runs at C = 1,
    where it is 100 times smaller (the region-2 D does not depend on C)."""
    dt = 2.0
    motion = MotionParams(C2=C2, beta=1e-3)
    sensors = {"p": SensorParams(kind="position", sigma2=SIGMA2),
               "a": SensorParams(kind="acceleration", sigma2=sigma2_3)}
    m = assemble(motion.replace(var_c1=0.0), sensors)
    kf = run(m, dt, duration, ["p", "a"])
    Ds = kf.output(m.position)[1]
    optimum = design(motion, sensors)
    k1 = optimum.gains["p"][optimum.states.index("s")]
    assert Ds == pytest.approx(optimum.D_s, rel=k1 * dt)
    form = cf.position_astro(C2, 1e-3, SIGMA2, sigma2_3)
    assert form.name.endswith(f"region {region}") and form.invariant and form.valid
    assert 1.0 < form.D_s / optimum.D_s < 1.05
    if C2 == 100.0:
        assert optimum.D_s == pytest.approx(6081.0, rel=1e-4)  # theory oracle: KF 6081 vs 6325
        assert form.D_s == pytest.approx(6325.0, rel=1e-4)


def _sampled_true_error(model: StateSpaceModel, dt: float, f: float) -> float:
    """Steady position variance, just after a sample, of the sampled filter designed for sigma2 * f
    (its DARE gain) against data with sigma2: a discrete Lyapunov equation."""
    h = model.measurements["p"].h
    r = model.measurements["p"].sigma2 / dt
    design_ss = discrete_steady_state(model, dt, sample_variance={"p": f * r})
    Phi, Qd = van_loan(model.F, model.Qc, dt)
    keep = [model.states.index(s) for s in design_ss.system.states]
    Phi, Qd, h = Phi[np.ix_(keep, keep)], Qd[np.ix_(keep, keep)], h[keep]
    K = design_ss.K[:, 0]
    A = np.eye(len(keep)) - np.outer(K, h)
    prior = solve_discrete_lyapunov(Phi @ A, Qd + r * np.outer(Phi @ K, Phi @ K))
    post = A @ prior @ A.T + r * np.outer(K, K)
    return float(h @ post @ h)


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
    for k in range(1, round(duration / dt) + 1):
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
    C2 = 0.2 / (2.0 * beta)
    model = assemble(MotionParams(C2=C2, beta=beta, var_c1=0.0),
                     {"p": SensorParams(kind="position", sigma2=SIGMA2)})
    D_opt = _true_error_of_mistuned_kf(model, dt, 4000.0, 1.0)
    D = _true_error_of_mistuned_kf(model, dt, 4000.0, f)
    assert D_opt == pytest.approx(_sampled_true_error(model, dt, 1.0), rel=1e-9)
    assert abs(D / _sampled_true_error(model, dt, f) - 1.0) < 1e-9
    # the sampled ratio tends to the book's as dt -> 0 (within 0.6% at dt = 0.5 s, k1 dt < 0.04)
    assert D / D_opt == pytest.approx(1.96, rel=1e-2)
    fine = _sampled_true_error(model, 0.005, f) / _sampled_true_error(model, 0.005, 1.0)
    assert fine == pytest.approx(1.96, rel=1e-3)
    fixed = cf.fixed_tuned_variance(C2, beta, SIGMA2, f * SIGMA2)  # (12.21 corrected)
    assert fixed.D_s / cf.position_meter(C2, beta, SIGMA2).D_s == pytest.approx(1.96, rel=1e-9)
