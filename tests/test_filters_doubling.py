"""Steps of any length composed from tabulated ones, and steady covariances by doubling.

Oracles: the closed form of an OU step (2.26)-(2.27), one matrix exponential per step (Van Loan), and
scipy's discrete algebraic Riccati solver for a single sensor at one rate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

import adaptnav.filters.consistency as consistency
from adaptnav.filters.discretize import DiscretizationCache, StepTable, compose_steps, van_loan
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams


def test_composed_steps_equal_one_exponential_and_the_ou_closed_form():
    beta, q = 0.37, 2.0 * 0.37 * 4.0
    F, Qc = np.array([[-beta]]), np.array([[q]])
    steps = DiscretizationCache(F, Qc)
    for dt in (0.0123456789, 0.0209, 1.5, 3600.0):
        Phi, PhiT, Qd = steps.step(dt)
        t = round(dt * 1e9) * 1e-9
        assert Phi[0, 0] == pytest.approx(math.exp(-beta * t), rel=1e-12)
        assert Qd[0, 0] == pytest.approx(q * -math.expm1(-2.0 * beta * t) / (2.0 * beta), rel=1e-11)
        assert PhiT[0, 0] == Phi[0, 0]


def test_a_step_is_the_same_whatever_came_before():
    # (a restored filter continues bit for bit: no step depends on the lengths met before it)
    F = np.array([[0.0, 1.0], [0.0, -0.2]])
    Qc = np.diag([0.0, 0.4])

    def table() -> StepTable:
        return StepTable(lambda key: van_loan(F, Qc, key * 1e-9), compose_steps, lambda step: step)

    fresh, used = table(), table()
    for dt in np.random.default_rng(7).uniform(0.0, 0.05, 300):
        used.get(round(dt * 1e9))
    for key in (12_345_679, 20_876_827, 1_000_000_000):
        for a, b in zip(fresh.get(key), used.get(key), strict=True):
            assert np.array_equal(a, b)


def test_composed_steps_of_an_accelerometer_pair_equal_one_exponential():
    model = assemble(MotionParams(C2=1e-3, beta=0.5), {
        "lowg": SensorParams(kind="acceleration", sigma2=1e-5, Omega=0.0, period=0.02),
        "highg": SensorParams(kind="acceleration", sigma2=2e-4, B2=1e-4, gamma=0.01, Omega=0.0, period=1 / 47.9)})
    steps = DiscretizationCache(model.F, model.Qc)
    rng = np.random.default_rng(6)
    lengths = rng.uniform(0.0, 0.021, 200)
    worst = 0.0
    for dt in lengths:
        Phi, _, Qd = steps.step(float(dt))
        Phi_ref, Qd_ref = van_loan(model.F, model.Qc, round(dt * 1e9) * 1e-9)
        worst = max(worst, float(np.abs(Phi - Phi_ref).max() / np.abs(Phi_ref).max()),
                    float(np.abs(Qd - Qd_ref).max() / np.abs(Qd_ref).max()))
    assert worst < 1e-12


def _loop(design, truth, intervals, P):
    """The sample-by-sample recursion alone (the doubling switched off)."""
    saved = consistency._periodic_recursion
    consistency._periodic_recursion = lambda *args: None
    try:
        return consistency._schedule_recursion(design, truth, intervals, P)
    finally:
        consistency._periodic_recursion = saved


def test_one_sensor_at_one_rate_reaches_the_discrete_riccati_solution():
    # a position meter on an OU velocity, the constant velocity known to be zero (c1 has no variance
    # and no noise: it drops out, and the rest has a steady state)
    model = assemble(MotionParams(C2=4.0, beta=0.05, var_c1=0.0),
                     {"g": SensorParams(kind="position", sigma2=50.0, period=0.1)})
    keep = [i for i, name in enumerate(model.states) if name != "c1"]
    Phi, Qd = van_loan(model.F, model.Qc, 0.1)
    Phi, Qd = Phi[np.ix_(keep, keep)], Qd[np.ix_(keep, keep)]
    h = model.measurements["g"].h[keep]
    r = 50.0 / 0.1
    predicted = solve_discrete_are(Phi.T, h[:, None], Qd, np.array([[r]]))
    ph = predicted @ h
    expected = predicted - np.outer(ph, ph) / (h @ ph + r)
    P = model.P0 + np.diag(np.where(model.diffuse, 1e6, 0.0))
    got = consistency.steady_covariance(model, {"g": 0.1}, P)[np.ix_(keep, keep)]
    np.testing.assert_allclose(got, expected, rtol=1e-6)


@pytest.mark.parametrize("intervals", [{"g": 1.0, "v": 0.2}, {"g": 1.0, "v": 1 / 4.9}])
def test_doubling_agrees_with_the_sample_by_sample_recursion(intervals):
    sensors = {"g": SensorParams(kind="position", sigma2=1e4, period=1.0),
               "v": SensorParams(kind="velocity", sigma2=0.1, B2=1.0, gamma=0.05, period=intervals["v"])}
    motion = MotionParams(C2=100.0, beta=1e-3)
    truth = assemble(motion, sensors)
    design = assemble(motion, {k: v.replace(sigma2=30.0 * v.sigma2) for k, v in sensors.items()})
    P = truth.P0 + np.diag(np.where(truth.diffuse, 1e3, 0.0))
    fast = consistency._periodic_recursion(design, truth, intervals, P)
    assert fast is not None
    slow = _loop(design, truth, intervals, P)
    s, b = truth.states.index("s"), truth.states.index("v.b")
    for got, ref in zip(fast, slow, strict=True):
        # position and the velocity meter's slow error: converged in both, within 2 % (the second
        # schedule is taken as periodic with the velocity meter's interval 0.02 % off)
        assert got[s, s] == pytest.approx(ref[s, s], rel=0.02)
        assert got[b, b] == pytest.approx(ref[b, b], rel=0.02)


def test_incommensurate_clocks_are_taken_as_nearly_periodic():
    events = consistency._period({"a": 0.02, "b": 1 / 47.9})
    assert events is not None
    counts = {"a": 0, "b": 0}
    for _, names in events:
        for name in names:
            counts[name] += 1
    assert counts == {"a": 24, "b": 23}
    assert sum(step for step, _ in events) == 480_000_000
