"""The tangent recursion of the accuracy indicator (adaptnav.accuracy.shadow) against the filter itself.

Oracles: central finite differences of the Kalman filter's own covariance, run again with a parameter
moved (no derivative taken anywhere); Euler's theorem for the budget (P is homogeneous of degree one
in the intensities); and the book's steady state of a position meter, D = 2 (beta/2)^(1/4) C^(1/2)
sigma^(3/2) (6.63)/(12.20), whose elasticities are 1/4 in C^2, 1/4 in beta and 3/4 in sigma^2, and
whose exact OU form D = sigma^2 (sqrt(4 rho^2 + beta^2) - beta) (theory ch05-08, oracle 3) gives them
to second order.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from adaptnav.accuracy.parameters import FLUCTUATION, INITIAL, SYSTEMATIC, parameters
from adaptnav.accuracy.shadow import GroupShadow
from adaptnav.filters.kalman import ContinuousDiscreteKF
from adaptnav.filters.measurement import innovate, restart_integrator
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import MOTION

MOTION_PARAMS = MotionParams(C2=100.0, beta=1e-3, var_c0=2500.0)
SENSORS = {
    "radio": SensorParams(kind="position", sigma2=1e6, B2=2500.0, gamma=1e-3, period=1.0),
    "doppler": SensorParams(kind="velocity", sigma2=4.0, B2=0.04, gamma=1e-3, period=0.5),
    "ins": SensorParams(kind="acceleration", sigma2=1e-4, period=0.5),
}


def _with(motion, sensors, owner, name, value):
    if owner == MOTION:
        return motion.replace(**{name: value}), sensors
    return motion, {**sensors, owner: sensors[owner].replace(**{name: value})}


def _run(motion, sensors, duration=300.0, rates=(), second=False):
    """The filter of ``motion``/``sensors`` over a periodic schedule (measured values do not change P),
    with the tangent recursion alongside when ``rates`` is not None."""
    model = assemble(motion, sensors)
    f = ContinuousDiscreteKF(model)
    shadow = None
    if rates is not None:
        plist = parameters(model, motion, sensors, rates)
        shadow = GroupShadow(model, plist, second=list(range(len(plist))) if second else ())
    times = sorted((round(k * p.period, 9), name) for name, p in sensors.items()
                   for k in range(1, int(duration / p.period) + 1))
    for t, name in times:
        m = model.measurements[name]
        f.predict(t)
        result = f.apply(innovate(f, m, np.zeros(1), sensors[name].period))
        if shadow is not None:
            shadow.predict(t)
            shadow.update(name, result)
        if m.integrated:
            restart_integrator(f, m)
            if shadow is not None:
                shadow.reset_state(m.integrator)
        if shadow is not None:
            shadow.anchor(f.P)
    return f, shadow


def _finite_difference(motion, sensors, owner, name, value, order):
    h = abs(value) * (1e-3 if order == 1 else 1e-2)
    hi = _run(*_with(motion, sensors, owner, name, value + h), rates=None)[0].P
    lo = _run(*_with(motion, sensors, owner, name, value - h), rates=None)[0].P
    if order == 1:
        return (hi - lo) / (2.0 * h)
    mid = _run(motion, sensors, rates=None)[0].P
    return (hi - 2.0 * mid + lo) / (h * h)


RATES = [(MOTION, "beta"), ("radio", "gamma"), ("doppler", "gamma")]


def test_the_derivatives_of_the_covariance_equal_finite_differences_of_the_filter():
    f, shadow = _run(MOTION_PARAMS, SENSORS, rates=RATES)
    assert {p.key for p in shadow.params} >= {(MOTION, "C2"), (MOTION, "beta"), (MOTION, "var_c0"),
                                              ("radio", "sigma2"), ("radio", "B2"), ("radio", "gamma"),
                                              ("doppler", "sigma2"), ("ins", "sigma2")}
    hv = shadow.model.velocity
    for j, p in enumerate(shadow.params):
        fd = _finite_difference(MOTION_PARAMS, SENSORS, p.owner, p.name, p.value, 1)
        for got, want in ((shadow.D[j][0, 0], fd[0, 0]), (hv @ shadow.D[j] @ hv, hv @ fd @ hv)):
            assert got == pytest.approx(want, rel=2e-4, abs=1e-12 * abs(f.P[0, 0]) / p.value), p.key


def test_the_second_derivatives_of_the_intensities_equal_finite_differences():
    _, shadow = _run(MOTION_PARAMS, SENSORS, rates=[], second=True)
    assert shadow.second.size == len(shadow.params)
    for k, j in enumerate(shadow.second.tolist()):
        p = shadow.params[j]
        fd = _finite_difference(MOTION_PARAMS, SENSORS, p.owner, p.name, p.value, 2)
        assert shadow.H[k][0, 0] == pytest.approx(fd[0, 0], rel=2e-3), p.key
        assert shadow.H[k][0, 0] <= 0.0, "the optimal variance is concave in every intensity"


def test_the_error_budget_sums_to_the_filter_covariance():
    f, shadow = _run(MOTION_PARAMS, SENSORS, rates=RATES)
    total = sum(p.value * shadow.D[j] for j, p in enumerate(shadow.params) if p.intensity)
    np.testing.assert_allclose(total, f.P, rtol=1e-9, atol=1e-9 * np.abs(f.P).max())
    parts = {p.part for p in shadow.params}
    assert {FLUCTUATION, SYSTEMATIC, INITIAL} <= parts


def _ou_steady(C2: float, beta: float, sigma2: float) -> float:
    """Exact steady state of a continuous position meter on OU velocity (theory ch05-08, oracle 3)."""
    rho = (beta / 2.0) ** 0.25 * C2**0.25 * sigma2**-0.25
    return sigma2 * (math.sqrt(4.0 * rho * rho + beta * beta) - beta)


@pytest.mark.parametrize("name, book", [("C2", 0.25), ("beta", 0.25), ("sigma2", 0.75)])
def test_steady_state_elasticities_are_those_of_the_book(name, book):
    motion = MotionParams(C2=100.0, beta=1e-3)
    sensors = {"radio": SensorParams(kind="position", sigma2=1e6, period=1.0)}
    _, shadow = _run(motion, sensors, duration=3000.0, rates=[(MOTION, "beta")])
    j = next(k for k, p in enumerate(shadow.params) if p.name == name)
    p = shadow.params[j]
    elasticity = p.value * shadow.D[j][0, 0] / shadow.P[0, 0]
    values = {"C2": 100.0, "beta": 1e-3, "sigma2": 1e6}
    h = 1e-4
    up = dict(values, **{name: values[name] * (1 + h)})
    down = dict(values, **{name: values[name] * (1 - h)})
    exact = (math.log(_ou_steady(**up)) - math.log(_ou_steady(**down))) / (2 * h)
    assert abs(exact - book) < 0.03  # the flattened model's exponents (6.63), to O(beta / rho) = 0.07
    assert elasticity == pytest.approx(exact, abs=0.01)  # 1 Hz samples against the continuous meter


def test_the_systematic_share_of_a_slow_bias_is_its_part_of_12_20():
    """(12.20): a bias much slower than the filter adds its B^2 to the fluctuation part."""
    motion = MotionParams(C2=100.0, beta=1e-3)
    B2 = 1e4
    sensors = {"radio": SensorParams(kind="position", sigma2=1e6, B2=B2, gamma=1e-5, period=1.0)}
    _, shadow = _run(motion, sensors, duration=3000.0)
    j = next(k for k, p in enumerate(shadow.params) if p.key == ("radio", "B2"))
    systematic = B2 * shadow.D[j][0, 0]
    fluctuation = shadow.P[0, 0] - systematic
    assert fluctuation == pytest.approx(_ou_steady(100.0, 1e-3, 1e6), rel=0.02)
    assert systematic == pytest.approx(B2, rel=0.03)


def test_the_books_steady_state_formula_12_20():
    """(12.20) with the nominal values: 2 (beta/2)^(1/4) C^(1/2) sigma^(3/2) = 29 907 m^2 (the flattened
    model, theory ch05-08 oracle 3); the 1 Hz filter's is the exact OU model's 28 924 m^2 to 1 %, 4 % below."""
    from adaptnav.accuracy.formulas import steady_position_variance

    fluctuation, systematic = steady_position_variance(100.0, 1e-3, 1e6, B2=2500.0)
    assert fluctuation == pytest.approx(29907.0, rel=1e-4) and systematic == 2500.0
    f, _ = _run(MotionParams(C2=100.0, beta=1e-3), {"radio": SensorParams(kind="position", sigma2=1e6, period=1.0)},
                duration=3000.0, rates=None)
    assert f.P[0, 0] == pytest.approx(_ou_steady(100.0, 1e-3, 1e6), rel=0.01)
    assert f.P[0, 0] == pytest.approx(fluctuation, rel=0.05)


@pytest.mark.parametrize("x", [0.5, 2.0])
def test_a_fixed_tuned_filters_error_follows_12_21_corrected(x):
    """A position-meter filter tuned for sigma0 meeting sigma = x sigma0: (12.21) corrected,
    1/2 (beta/2)^(1/4) C^(1/2) sigma0^(3/2) (1 + 3 x^2), against the actual error of that filter on data
    of sigma (joint covariance of state and estimate, no formula), to the flattened model's few %."""
    from accuracy_oracles import actual_error, periodic

    from adaptnav.accuracy.formulas import fixed_tuned_variance, steady_position_variance

    motion = MotionParams(C2=100.0, beta=1e-3, var_c0=1e8, var_c1=1e4)
    tuned = {"radio": SensorParams(kind="position", sigma2=1e6, period=1.0)}
    true = {"radio": SensorParams(kind="position", sigma2=1e6 * x * x, period=1.0)}
    schedule = periodic({"radio": 1.0}, 3000.0)
    actual = actual_error(assemble(motion, true), assemble(motion, tuned), {"radio": 1.0}, schedule)[0, 0]
    predicted = fixed_tuned_variance(100.0, 1e-3, 1e6 * x * x, 1e6)
    assert actual == pytest.approx(predicted, rel=0.05)
    optimal, _ = steady_position_variance(100.0, 1e-3, 1e6 * x * x)
    assert predicted / optimal == pytest.approx(x**-1.5 * (0.25 + 0.75 * x * x), rel=1e-12)  # oracle 14
