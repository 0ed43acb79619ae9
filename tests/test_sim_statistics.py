"""Monte Carlo with known truth: the simulated data have exactly the statistics of the book's models.

Axes are independent realisations of one model, so a vehicle with many axes is a Monte Carlo
ensemble: at any fixed time, the values across axes are i.i.d. Sample variances are checked
against chi-square bands at the 1e-4 level on each side.
"""

import math

import numpy as np
import pytest
from scipy import stats

from adaptnav.engine import Engine
from adaptnav.sim import Scenario, simulate
from adaptnav.types import Estimate

N_AXES = 2000


def _run(sensors, motion, duration, truth=None, n_axes=N_AXES, seed=3, **vehicle):
    scenario = Scenario.model_validate({
        "name": "mc", "duration": duration,
        "vehicles": [{"name": "v", "axes": [f"a{i}" for i in range(n_axes)], "motion": motion,
                      "truth": truth or {}, "sensors": sensors, **vehicle}],
    })
    return simulate(scenario, seed=seed).vehicles["v"]


def _truth_at(run, t_ns, what="position"):
    i = np.searchsorted(run.truth.t_ns, t_ns)
    assert (run.truth.t_ns[i] == t_ns).all()
    return getattr(run.truth, what)[i]


def _assert_variance(x, expected, mean=0.0):
    """Sample variance about a known mean of i.i.d. N(mean, expected) draws, in the chi-square band."""
    x = np.asarray(x, dtype=float).ravel()
    n = x.size
    ratio = float(np.sum((x - mean) ** 2)) / expected
    lo, hi = stats.chi2.ppf(1e-4, n), stats.chi2.ppf(1 - 1e-4, n)
    assert lo < ratio < hi, f"variance {ratio / n * expected:.6g} vs expected {expected:.6g} (n={n})"


def _assert_correlation(x, y, expected):
    r = float(np.corrcoef(x, y)[0, 1])
    assert abs(r - expected) < 4 * (1 - expected**2) / math.sqrt(x.size) + 1e-12, (r, expected)


KNOWN_START = {"C2": 4.0, "beta": 0.1, "var_c0": 0.0, "var_c1": 0.0}
"""s(0) = 0 and c1 = 0: the motion is r(t) alone."""


def test_point_sensor_white_noise_has_per_sample_variance_sigma2_over_period():
    run = _run([{"name": "p", "kind": "position", "rate": 10.0, "sigma2": 4.0}], KNOWN_START, 5.0, n_axes=400)
    out = run.sensors["p"]
    err = out.value - _truth_at(run, out.t_ns)
    _assert_variance(err, 4.0 * 10.0)
    _assert_correlation(err[:-1].ravel(), err[1:].ravel(), 0.0)
    assert abs(err.mean()) < 4 * math.sqrt(40.0 / err.size)


def test_ou_velocity_is_stationary_with_variance_C2_and_correlation_exp_minus_beta_tau():
    run = _run([{"name": "p", "kind": "position", "rate": 1.0, "sigma2": 1.0}], KNOWN_START, 41.0)
    v = run.truth.velocity
    for t in (0, 20, 40):
        _assert_variance(v[t], 4.0)
    _assert_correlation(v[10], v[20], math.exp(-0.1 * 10))
    _assert_correlation(v[5], v[35], math.exp(-0.1 * 30))


@pytest.mark.parametrize(("motion", "what", "expected"), [
    # (2.39): Var r(t) = (2 C2 / beta) [t - (1 - exp(-beta t)) / beta]
    (KNOWN_START, "position", 2 * 4.0 / 0.1 * (30.0 - (1 - math.exp(-3.0)) / 0.1)),
    # stationary acceleration (2.40): the velocity integrates an OU acceleration of variance A2
    ({"kind": "stationary_acceleration", "A2": 0.01, "alpha": 0.1, "var_c0": 0.0, "var_c1": 0.0},
     "velocity", 2 * 0.01 / 0.1 * (30.0 - (1 - math.exp(-3.0)) / 0.1)),
])
def test_integrated_ou_variance_grows_as_the_book_says(motion, what, expected):
    run = _run([{"name": "p", "kind": "position", "rate": 1.0, "sigma2": 1.0}], motion, 31.0)
    _assert_variance(getattr(run.truth, what)[30], expected)


def test_markov_bias_has_autocovariance_B2_exp_minus_gamma_tau():
    run = _run([{"name": "p", "kind": "position", "rate": 1.0, "sigma2": 1e-6, "B2": 25.0, "gamma": 0.05}],
               KNOWN_START, 41.0)
    out = run.sensors["p"]
    err = out.value - _truth_at(run, out.t_ns)
    for t in (0, 40):
        _assert_variance(err[t], 25.0 + 1e-6)
    _assert_correlation(err[0], err[10], math.exp(-0.5))
    _assert_correlation(err[10], err[40], math.exp(-1.5))


def test_a_random_constant_bias_stays_put_under_the_white_noise():
    run = _run([{"name": "v", "kind": "velocity", "rate": 2.0, "sigma2": 0.5, "B2": 9.0}], KNOWN_START, 30.0)
    out = run.sensors["v"]
    err = out.value - _truth_at(run, out.t_ns, "velocity")
    _assert_variance(err[0], 9.0 + 0.5 * 2.0)
    _assert_variance(err[-1] - err[0], 2 * 0.5 * 2.0)


def test_accelerometer_output_is_the_interval_mean_of_s_double_dot_plus_noise():
    """Omega = 0: the output times the interval is the velocity increment plus white noise, with
    the process noise shared exactly (a separately drawn one would add 2 beta C2 dt)."""
    run = _run([{"name": "p", "kind": "position", "rate": 2.0, "sigma2": 1.0},
                {"name": "a", "kind": "acceleration", "rate": 2.0, "sigma2": 1e-4, "Omega": 0.0}],
               {"C2": 100.0, "beta": 0.5, "var_c0": 0.0, "var_c1": 0.0}, 20.0, n_axes=1000)
    out = run.sensors["a"]
    v = _truth_at(run, np.concatenate([[0], out.t_ns]), "velocity")
    dt = 0.5
    residual = out.value - np.diff(v, axis=0) / dt
    _assert_variance(residual, 1e-4 / dt)
    _assert_variance(np.sum(out.value * dt, axis=0) - (v[-1] - v[0]), 1e-4 * out.t_ns[-1] / 1e9)


def test_accelerometer_sees_omega_squared_times_the_interval_mean_of_s():
    run = _run([{"name": "p", "kind": "position", "rate": 1.0, "sigma2": 1.0},
                {"name": "a", "kind": "acceleration", "rate": 1.0, "sigma2": 1e-20, "Omega": 0.05}],
               {"C2": 0.0, "beta": 0.1}, 20.0, truth={"c0": [100.0, -50.0], "c1": [2.0, 3.0]}, n_axes=2)
    out = run.sensors["a"]
    t_mid = out.t_ns / 1e9 - 0.5
    expected = 0.05**2 * (np.array([100.0, -50.0]) + np.outer(t_mid, [2.0, 3.0]))
    np.testing.assert_allclose(out.value, expected, rtol=1e-9, atol=1e-9)


def test_gyro_drift_grows_from_its_prior_when_first_switched_on():
    """n4 = g phi0 + g omega0 t (2.75) with B2 = 0; the accelerometer is switched on at 50 s, where
    its drift starts from the prior (what the estimator assumes when it joins)."""
    gyro = {"B0_2": 4.0, "B1_2": 0.01, "gamma": 0.1}
    run = _run([{"name": "a", "kind": "acceleration", "rate": 1.0, "sigma2": 1e-12, "Omega": 0.0,
                 "gyro": gyro, "on": [[50.0, 80.0]]}], {"C2": 0.0, "beta": 0.1}, 80.0,
               truth={"c0": 0.0, "c1": 0.0})
    value = run.sensors["a"].value
    assert run.sensors["a"].t_ns[0] == 51 * 10**9
    for k in (0, 28):
        t_mid = k + 0.5
        _assert_variance(value[k], 4.0 + 0.01 * t_mid**2)


def test_a_step_of_C2_is_followed_exactly_by_the_velocity_variance():
    run = _run([{"name": "p", "kind": "position", "rate": 1.0, "sigma2": 1.0}],
               {"C2": 100.0, "beta": 0.05, "var_c0": 0.0, "var_c1": 0.0}, 31.0,
               motion_changes=[{"param": "C2", "t0": 10.0, "to": 400.0}])
    v = run.truth.velocity
    _assert_variance(v[10], 100.0)
    _assert_variance(v[30], 400.0 + (100.0 - 400.0) * math.exp(-2 * 0.05 * 20.0))


@pytest.mark.parametrize(("shape", "expected"), [
    ("linear", [1.0, 3.0, 5.0, 9.0]),
    ("geometric", [1.0, 3.0, 9.0, 81.0]),
])
def test_a_sigma2_ramp_sets_the_noise_variance_at_each_sample(shape, expected):
    ramp = {"param": "sigma2", "t0": 10.0, "t1": 30.0, "to": expected[-1], "shape": shape}
    run = _run([{"name": "p", "kind": "position", "rate": 1.0, "sigma2": 1.0, "changes": [ramp]}],
               KNOWN_START, 41.0)
    out = run.sensors["p"]
    err = out.value - _truth_at(run, out.t_ns)
    for t, sigma2 in zip((5, 15, 20, 40), expected, strict=True):
        _assert_variance(err[t], sigma2)


def test_the_estimator_that_knows_the_true_parameters_is_exactly_calibrated():
    """Position meter with an OU bias, velocity meter on (60, 160) s, gyro-inertial accelerometer on the
    Schuler axis: the ideal filter's predicted variance matches the actual squared error."""
    sensors = [
        {"name": "radio", "kind": "position", "rate": 1.0, "sigma2": 1e4, "B2": 100.0, "gamma": 0.01},
        {"name": "doppler", "kind": "velocity", "rate": 2.0, "sigma2": 1.0, "B2": 0.01,
         "on": [[60.0, 160.0]]},
        {"name": "ins", "kind": "acceleration", "rate": 2.0, "sigma2": 1e-3, "B2": 1e-4, "gamma": 0.02,
         "gyro": {"B0_2": 1e-4, "B1_2": 1e-8, "B2": 1e-8, "gamma": 0.05}},
    ]
    checkpoints = {10.0: [], 59.0: [], 120.0: [], 199.0: []}
    for seed in range(30):
        sim = simulate(Scenario.model_validate({
            "name": "calibration", "duration": 200.0,
            "vehicles": [{"name": "v", "axes": [f"a{i}" for i in range(40)],
                          "motion": {"C2": 100.0, "beta": 1e-2}, "truth": {"c0_std": 100.0, "c1_std": 3.0},
                          "sensors": sensors}],
        }), seed=seed)
        engine = Engine(sim.engine_config())
        estimate = None
        for m in sim.messages():
            if m.topic_kind == "sensor":
                outputs = engine.feed(m.vehicle, m.sensor, m.payload)
                estimate = next(o for o in outputs if isinstance(o, Estimate))
            elif m.t in checkpoints:
                assert estimate.t == m.t and estimate.mode != "initializing"
                for field in ("position", "velocity"):
                    err = np.subtract(getattr(estimate, field), getattr(m.payload, field))
                    checkpoints[m.t].append(err / np.sqrt(getattr(estimate, f"var_{field}")))
    for t, normalized in checkpoints.items():
        z = np.array(normalized)
        for field, errors in (("position", z[0::2]), ("velocity", z[1::2])):
            n = errors.size
            ratio = float(np.sum(errors**2))
            assert stats.chi2.ppf(1e-4, n) < ratio < stats.chi2.ppf(1 - 1e-4, n), (t, field, ratio / n)
