"""Steady-state Riccati synthesis against exact closed forms and the book's worked Riccati examples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adaptnav.models import (
    SCHULER_OMEGA,
    GyroDriftParams,
    Measurement,
    MotionParams,
    SensorParams,
    StateSpaceModel,
    assemble,
)
from adaptnav.synthesis import closed_forms as cf
from adaptnav.synthesis import design, discrete_steady_state, steady_state
from adaptnav.synthesis.system import continuous_system

AIRCRAFT = MotionParams(C2=100.0, beta=1e-3)
POS = SensorParams(kind="position", sigma2=1e6)


def chain(n: int, A2: float, sigma2: float) -> StateSpaceModel:
    """n-fold integrated white noise of intensity A2, observed in white noise sigma2 (3.104)-(3.106)."""
    states = ("s", *(f"x{i}" for i in range(2, n + 1)))
    F = np.diag(np.ones(n - 1), 1)
    Qc = np.zeros((n, n))
    Qc[-1, -1] = A2
    h = np.eye(n)[0]
    meas = {"p": Measurement("p", "position", h, sigma2, h, sigma2, np.zeros(n))}
    return StateSpaceModel(states, F, Qc, np.zeros((n, n)), np.zeros(n, dtype=bool), h,
                           np.eye(n)[1] if n > 1 else np.zeros(n), meas)


def test_position_meter_is_the_exact_ou_optimum() -> None:
    """(6.51)-(6.57) in Kalman form: gains k1, k2, poles of s^2 + sqrt(4 rho^2 + beta^2) s + 2 rho^2."""
    ss = design(AIRCRAFT, {"p": POS})
    exact = cf.position_meter_exact(100.0, 1e-3, 1e6)
    rho, k1, k2 = exact.values["rho"], exact.values["k1"], exact.values["k2"]
    assert ss.states == ("s", "u") and ss.constants.learned == ("c1",)
    assert ss.D_s == pytest.approx(exact.D_s, rel=1e-12)
    assert ss.D_v == pytest.approx(exact.D_v, rel=1e-10)
    assert ss.gains["p"] == pytest.approx([k1, k2], rel=1e-10)
    poles = np.sort_complex(np.roots([1.0, math.sqrt(4 * rho**2 + 1e-6), 2 * rho**2]))
    assert np.sort_complex(ss.poles) == pytest.approx(poles, rel=1e-10)
    assert ss.time_constant == pytest.approx(66.84, abs=0.01)
    assert ss.D_s == pytest.approx(28924.0, abs=1.0)  # theory oracle 3


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_integrator_chains_follow_the_butterworth_lemma(n: int) -> None:
    """D = sigma^2 omega_0 / sin(pi/2n), poles on the circle of radius omega_0, gains a_i omega_0^i."""
    A2, sigma2 = 3.0, 0.5
    ss = steady_state(chain(n, A2, sigma2))
    form = cf.integrator_chain(n, A2, sigma2)
    w0 = form.values["omega0"]
    assert ss.D_s == pytest.approx(form.D_s, rel=1e-10)
    assert np.abs(ss.poles) == pytest.approx(np.full(n, w0), rel=1e-8)
    gains = [form.values[f"k{i}"] for i in range(1, n + 1)]
    assert ss.K[:, 0] == pytest.approx(gains, rel=1e-8)
    assert ss.D_s == pytest.approx(sigma2 * ss.K[0, 0], rel=1e-10)  # white-noise identity, oracle 16


@pytest.mark.parametrize(("sigma2_2", "D"), [(1.0, math.sqrt(3.0) / 2.0), (0.09, 0.29898)])
def test_three_meter_example_position_and_velocity(sigma2_2: float, D: float) -> None:
    """Theory ch01-04 oracle 11 (4.46)-(4.49): S_ss = A^2/omega^4 with A = sigma1 = 1; the exact
    two-channel optimum sqrt(3)/2 (0.29898 at sigma2 = 0.3), poles of
    s^2 + sqrt(rho2^2 + 2 rho1 rho2) s + rho1 rho2, rho1 = sigma2/sigma1, rho2 = A/sigma2; the
    invariant (4.49) gives sigma1 sigma2 = 1 at sigma2 = 1: 7.5% more in rms than the optimum
    (6.9% more than the filter (4.47), D = 0.875: the book's "6%")."""
    model = chain(2, 1.0, 1.0)
    n = model.n
    hv = np.eye(n)[1]
    meas = {**model.measurements, "v": Measurement("v", "velocity", hv, sigma2_2, hv, sigma2_2, np.zeros(n))}
    model = StateSpaceModel(model.states, model.F, model.Qc, model.P0, model.diffuse, model.position,
                            model.velocity, meas)
    ss = steady_state(model)
    assert ss.D_s == pytest.approx(D, abs=1e-5)
    r1, r2 = math.sqrt(sigma2_2), 1.0 / math.sqrt(sigma2_2)
    expected = np.roots([1.0, math.sqrt(r2 * r2 + 2 * r1 * r2), r1 * r2])
    assert np.sort_complex(ss.poles) == pytest.approx(np.sort_complex(expected), rel=1e-9)
    if sigma2_2 == 1.0:
        assert math.sqrt(1.0 / ss.D_s) == pytest.approx(1.0746, abs=1e-4)


@pytest.mark.parametrize(("n", "D"), [(1, 1.4), (2, 1.171324), (3, 1.390604)])
def test_integrator_chain_numbers(n: int, D: float) -> None:
    """Theory ch01-04 oracle 2: A_k = 2, B = 0.7."""
    assert steady_state(chain(n, 4.0, 0.49)).D_s == pytest.approx(D, abs=2e-6)


def test_velocity_meter_dead_reckoning_gains_and_growth() -> None:
    """(8.21)-(8.24): k_u = rho - beta, k_s = (rho - beta)/rho, D_v = sigma^2 (rho - beta), and the
    position variance grows by sigma^2 (rho^2 - beta^2)/rho^2 per second (8.22)."""
    ss = design(AIRCRAFT, {"v": SensorParams(kind="velocity", sigma2=2.0)})
    form = cf.velocity_meter(100.0, 1e-3, 2.0)
    rho = form.values["rho"]
    assert math.isinf(ss.D_s) and ss.D_v == pytest.approx(form.D_v, rel=1e-10)
    assert ss.gains["v"] == pytest.approx([(rho - 1e-3) / rho, rho - 1e-3], rel=1e-9)
    assert ss.growth_s == pytest.approx(form.values["slope"], rel=1e-9)
    assert ss.time_constant == pytest.approx(1.0 / rho, rel=1e-9)


@pytest.mark.parametrize(("var_c0", "added"), [(None, 2500.0), (2500.0, 1250.0), (0.0, 0.0)])
def test_constant_position_bias_is_not_learned(var_c0: float | None, added: float) -> None:
    """(6.49)-(6.50): only c0 + b is observable, so D_s0 = D_r + C0^2 B^2/(C0^2 + B^2) (the exact form
    of the book's min(C0^2, B^2)); the velocity is unaffected."""
    base = design(AIRCRAFT, {"p": POS})
    ss = design(AIRCRAFT.replace(var_c0=var_c0), {"p": POS.replace(B2=2500.0)})
    assert ss.constants.unlearned == ("p.b",)
    assert ss.D_s == pytest.approx(base.D_s + added, rel=1e-12)
    assert ss.D_v == pytest.approx(base.D_v, rel=1e-12)


def test_slow_ou_bias_passes_through_the_position_filter() -> None:
    """(6.63): an OU bias with gamma << rho adds about B^2 (K_s(0) = 1)."""
    base = design(AIRCRAFT, {"p": POS})
    ss = design(AIRCRAFT, {"p": POS.replace(B2=2500.0, gamma=1e-5)})
    assert ss.constants.learned == ("c1",) and ss.states == ("s", "u", "p.b")
    assert ss.D_s - base.D_s == pytest.approx(2500.0, rel=1e-3)


def test_velocity_bias_entangled_with_mean_velocity() -> None:
    """Velocity meter alone: c1 and a constant bias are not separable; D_v gains B^2 (8.24) with a
    diffuse c1, the harmonic combination with a finite one."""
    meter = SensorParams(kind="velocity", sigma2=1.0, B2=0.01)
    base = design(AIRCRAFT, {"v": meter.replace(B2=0.0)})
    ss = design(AIRCRAFT, {"v": meter})
    assert set(ss.constants.unlearned) == {"c1", "v.b"}
    assert ss.D_v == pytest.approx(base.D_v + 0.01, rel=1e-12)
    assert math.isinf(ss.D_s) and ss.growth_s is None  # the bias makes it grow as B^2 t^2
    finite = design(AIRCRAFT.replace(var_c1=0.04), {"v": meter})
    assert finite.D_v == pytest.approx(base.D_v + 0.01 * 0.04 / 0.05, rel=1e-12)


@pytest.mark.parametrize(("sigma2_2", "D", "poles"), [
    (1.0, 1000.0, (-0.001, -0.447214)), (9.0, 2999.0, None), (100.0, 9797.0, None), (1e4, 28042.0, None),
])
def test_position_velocity_table(sigma2_2: float, D: float, poles: tuple[float, float] | None) -> None:
    """Theory ch09-12 §1.3 table and oracle 2: C = 10, beta = 1e-3, sigma1 = 1e3."""
    ss = design(AIRCRAFT, {"p": POS, "v": SensorParams(kind="velocity", sigma2=sigma2_2)})
    assert ss.D_s == pytest.approx(D, rel=4e-4)
    if poles is not None:
        assert np.sort(ss.poles.real)[::-1] == pytest.approx(poles, rel=1e-4)


def test_constant_velocity_bias_is_learned_with_a_position_meter() -> None:
    """(9.39)-(9.40): the slow pole removes a constant velocity bias; the position bias stays."""
    base = design(AIRCRAFT, {"p": POS, "v": SensorParams(kind="velocity", sigma2=1.0)})
    ss = design(AIRCRAFT, {"p": POS.replace(B2=2500.0),
                           "v": SensorParams(kind="velocity", sigma2=1.0, B2=0.01)})
    assert "v.b" in ss.constants.learned and ss.constants.unlearned == ("p.b",)
    assert ss.D_s == pytest.approx(base.D_s + 2500.0, rel=1e-12)


def test_astro_inertial_alone_with_correlated_noise() -> None:
    """Theory ch05-08 oracle 8: beta = 1e-5, C = 10, sigma^2 = 2e-5: P11 = 1.053e5, poles
    -6.16e-5 +- 1.2354e-3 j, close to the corrected (8.58) (2 beta)^1/2 C sigma / Omega^3."""
    motion = MotionParams(C2=100.0, beta=1e-5)
    ss = design(motion, {"a": SensorParams(kind="acceleration", sigma2=2e-5)})
    assert ss.D_s == pytest.approx(1.053e5, rel=2e-3)
    p = ss.poles[np.argmax(ss.poles.imag)]
    assert p.real == pytest.approx(-6.2e-5, rel=0.01) and p.imag == pytest.approx(1.2354e-3, rel=1e-3)
    assert cf.astro_inertial(100.0, 1e-5, 2e-5).D_s == pytest.approx(ss.D_s, rel=6e-3)
    biased = design(motion, {"a": SensorParams(kind="acceleration", sigma2=2e-5, B2=1e-12)})
    assert biased.D_s - ss.D_s == pytest.approx(1e-12 / SCHULER_OMEGA**4, rel=1e-9)  # b/Omega^2
    known = design(motion.replace(var_c0=0.2), {"a": SensorParams(kind="acceleration", sigma2=2e-5, B2=1e-12)})
    assert known.D_s - ss.D_s == pytest.approx(1.0 / (1.0 / 0.2 + SCHULER_OMEGA**4 / 1e-12), rel=1e-9)


@pytest.mark.parametrize(("sigma2_2", "D"), [(0.01, 65.0), (1.0, 650.0)])
def test_astro_velocity_damping(sigma2_2: float, D: float) -> None:
    """Theory ch09-12 oracle 7: D = sigma2 sigma3/Omega^2 within 0.1%, |xi_1 xi_2| = Omega^2."""
    ss = design(AIRCRAFT, {"v": SensorParams(kind="velocity", sigma2=sigma2_2),
                           "a": SensorParams(kind="acceleration", sigma2=1e-6)})
    assert ss.D_s == pytest.approx(math.sqrt(sigma2_2) * 1e-3 / SCHULER_OMEGA**2, rel=1e-3)
    assert ss.D_s == pytest.approx(D, rel=2e-3)
    assert abs(np.prod(ss.poles)) == pytest.approx(SCHULER_OMEGA**2, rel=1e-4)


@pytest.mark.parametrize(("beta", "gamma", "sigma2_1", "B2_4", "D", "T"), [
    (1e-4, 1e-2, 0.01, 1e-6, 0.00496, None),
    (1e-4, 1.0, 1e4, 1e-10, 102.2, 391.0),
    (1e-5, 0.1, 1e8, 1e-16, 566.0, 6.5e5),
])
def test_position_gyro_inertial_table(beta: float, gamma: float, sigma2_1: float, B2_4: float, D: float,
                                      T: float | None) -> None:
    """Theory ch09-12 §2.2 Riccati cross-checks for regions 1-3 of §10.2."""
    motion = MotionParams(C2=100.0, beta=beta)
    gyro = GyroDriftParams(B2=B2_4, gamma=gamma)
    ss = design(motion, {"p": SensorParams(kind="position", sigma2=sigma2_1),
                         "a": SensorParams(kind="acceleration", sigma2=1e-14, gyro=gyro)})
    assert ss.D_s == pytest.approx(D, rel=5e-3)
    if T is not None:
        assert ss.time_constant == pytest.approx(T, rel=0.01)


@pytest.mark.parametrize(("a", "b", "D"), [
    ((1e6, 9e4, 1e-3), (9e4, 900.0, 1e-3), 5496.0),
    ((1e6, 1e4, 1e-2), (1e4, 1e4, 1e-4), 3023.0),
    ((1e6, 2500.0, 1e-3), (1e4, 4e4, 1e-3), 10518.0),
    ((9e4, 900.0, 1e-4), (900.0, 900.0, 1e-3), 674.0),
])
def test_two_position_meters_table(a: tuple[float, float, float], b: tuple[float, float, float],
                                   D: float) -> None:
    """Theory ch09-12 §2.4 examples (OU biases (sigma2, B2, gamma))."""
    sensors = {"a": SensorParams(kind="position", sigma2=a[0], B2=a[1], gamma=a[2]),
               "b": SensorParams(kind="position", sigma2=b[0], B2=b[1], gamma=b[2])}
    assert design(AIRCRAFT, sensors).D_s == pytest.approx(D, rel=1e-3)


def test_stationary_acceleration_position_meter() -> None:
    """(7.17)-(7.24), alpha -> 0: third-order Butterworth, D_s = 2 rho sigma^2, D_v = 3 rho^3 sigma^2."""
    motion = MotionParams(kind="stationary_acceleration", A2=1e4, alpha=1e-8, var_c2=None)
    ss = design(motion, {"p": POS})
    form = cf.position_meter_acceleration(1e4, 1e-8, 1e6)
    assert "c2" in ss.constants.learned
    assert ss.D_s == pytest.approx(form.D_s, rel=1e-5)
    assert ss.D_v == pytest.approx(form.D_v, rel=1e-5)


def test_subset_design_equals_the_smaller_sensor_set() -> None:
    sensors = {"p": POS, "v": SensorParams(kind="velocity", sigma2=1.0, B2=0.01)}
    sub = steady_state(assemble(AIRCRAFT, sensors), ["p"])
    alone = design(AIRCRAFT, {"p": POS})
    assert sub.states == alone.states
    assert sub.D_s == pytest.approx(alone.D_s, rel=1e-14)


def test_two_accelerometers_share_the_motion_noise() -> None:
    """R_ij = g^T Q g = 2 beta C^2 off the diagonal: the motion's s'' noise is common to both."""
    sensors = {"a1": SensorParams(kind="acceleration", sigma2=1e-4),
               "a2": SensorParams(kind="acceleration", sigma2=4e-4)}
    sys = continuous_system(assemble(AIRCRAFT, sensors))
    q = 2.0 * 1e-3 * 100.0
    assert pytest.approx(np.array([[q + 1e-4, q], [q, q + 4e-4]]), rel=1e-12) == sys.R
    both = design(AIRCRAFT, sensors)
    one = design(AIRCRAFT, {"a1": sensors["a1"]})
    assert both.D_s < one.D_s


def test_discrete_predictor_is_the_11_13_filter() -> None:
    """With exact samples the DARE closed loop has the poles {0, mu} of K(z) = (A0 z + A1)/(z - mu)."""
    form = cf.sampled_predictor(100.0, 1e-3, 10.0, 1)
    d = discrete_steady_state(assemble(AIRCRAFT, {"p": POS}), 10.0, sample_variance={"p": 0.0})
    assert np.sort(d.poles.real) == pytest.approx([form.values["mu"], 0.0], abs=1e-9)
    assert d.D_s(1) == pytest.approx(form.D_s, rel=1e-10)
    assert d.D_s(0) == pytest.approx(0.0, abs=1e-6)
    assert d.D_s(3) == pytest.approx(cf.sampled_predictor(100.0, 1e-3, 10.0, 3).D_s, rel=1e-10)


def test_bad_requests_are_value_errors() -> None:
    model = assemble(AIRCRAFT, {"p": POS, "a": SensorParams(kind="acceleration", sigma2=1e-4)})
    with pytest.raises(ValueError, match="unknown sensors"):
        steady_state(model, ["x"])
    with pytest.raises(ValueError, match="no sensors"):
        steady_state(model, [])
    with pytest.raises(ValueError, match="position and velocity meters only"):
        discrete_steady_state(model, 1.0)
    with pytest.raises(ValueError, match="step"):
        discrete_steady_state(model, 0.0, ["p"])
    with pytest.raises(ValueError, match="sample variances"):
        discrete_steady_state(model, 1.0, ["p"], sample_variance={"p": -1.0})
