"""The continuous-discrete Kalman filter: discretisation, updates, diffuse start, structure change."""

import math

import numpy as np
import pytest

from adaptnav.filters import ContinuousDiscreteKF, van_loan
from adaptnav.models import MotionParams, SensorParams, assemble


def test_van_loan_matches_the_ou_closed_form():
    gamma, B2, dt = 0.3, 4.0, 0.7
    Phi, Qd = van_loan(np.array([[-gamma]]), np.array([[2 * gamma * B2]]), dt)
    assert Phi[0, 0] == pytest.approx(math.exp(-gamma * dt), rel=1e-13)
    assert Qd[0, 0] == pytest.approx(B2 * (1 - math.exp(-2 * gamma * dt)), rel=1e-12)


def test_van_loan_matches_the_integrated_white_noise_closed_form():
    q, dt = 2.5, 0.4
    Phi, Qd = van_loan(np.array([[0.0, 1.0], [0.0, 0.0]]), np.diag([0.0, q]), dt)
    np.testing.assert_allclose(Phi, [[1, dt], [0, 1]], atol=1e-15)
    np.testing.assert_allclose(Qd, q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]), rtol=1e-12)


def _position_model(**motion):
    return assemble(MotionParams(**motion), {"p": SensorParams(kind="position", sigma2=100.0)})


def test_first_sample_of_a_diffuse_coordinate_sets_it_exactly():
    m = _position_model()
    kf = ContinuousDiscreteKF(m)
    kf.predict(5.0)
    kf.update(m.measurements["p"].h, 1234.5, 25.0)
    mean, var = kf.output(m.position)
    assert mean == pytest.approx(1234.5)
    assert var == pytest.approx(25.0)
    assert not kf.is_diffuse(m.position)
    assert kf.is_diffuse(m.velocity)  # one position sample says nothing about the velocity


def test_two_samples_resolve_the_velocity_by_finite_difference():
    m = _position_model(C2=0.0, var_c1=None)
    kf = ContinuousDiscreteKF(m)
    h = m.measurements["p"].h
    kf.predict(0.0)
    kf.update(h, 10.0, 4.0)
    kf.predict(2.0)
    kf.update(h, 16.0, 4.0)
    v, var_v = kf.output(m.velocity)
    assert v == pytest.approx(3.0)
    assert var_v == pytest.approx(8.0 / 4.0)  # (4 + 4) / dt^2
    assert kf.Pinf is None


def test_covariance_stays_symmetric_positive_semidefinite_with_nearly_exact_measurements():
    m = assemble(MotionParams(), {"p": SensorParams(kind="position", sigma2=1e-12),
                                  "v": SensorParams(kind="velocity", sigma2=1e-12, B2=1.0, gamma=1e-3)})
    kf = ContinuousDiscreteKF(m)
    rng = np.random.default_rng(0)
    for k in range(2000):
        kf.predict(k * 0.01)
        name = "p" if k % 2 else "v"
        kf.update(m.measurements[name].h, rng.normal(), 1e-12 / 0.01)
        assert np.abs(kf.P - kf.P.T).max() <= 1e-14 * np.abs(kf.P).max()
    assert np.linalg.eigvalsh(kf.P).min() > -1e-9 * np.abs(kf.P).max()


def test_adding_a_sensor_block_is_bumpless():
    m1 = _position_model()
    kf = ContinuousDiscreteKF(m1)
    h = m1.measurements["p"].h
    rng = np.random.default_rng(3)
    for k in range(100):
        kf.predict(k * 1.0)
        kf.update(h, rng.normal(0, 10), 100.0)
    before = kf.output(m1.position), kf.output(m1.velocity)
    P_motion = kf.P[:3, :3].copy()
    m2 = assemble(MotionParams(), {"p": SensorParams(kind="position", sigma2=100.0),
                                   "ins": SensorParams(kind="acceleration", sigma2=1e-4, B2=1e-6, gamma=1e-3)})
    kf.set_model(m2)
    assert (kf.output(m2.position), kf.output(m2.velocity)) == before
    idx = [m2.index(s) for s in ("s", "c1", "u")]
    np.testing.assert_array_equal(kf.P[np.ix_(idx, idx)], P_motion)
    assert kf.P[m2.index("ins.b"), m2.index("ins.b")] == 1e-6  # a new block starts from its prior
    kf.set_model(m1)  # and removing it marginalises it out
    assert (kf.output(m1.position), kf.output(m1.velocity)) == before


def test_gate_rejects_an_outlier_and_leaves_the_state_alone():
    m = _position_model()
    kf = ContinuousDiscreteKF(m)
    h = m.measurements["p"].h
    for k in range(20):
        kf.predict(float(k))
        kf.update(h, 0.0, 100.0, gate=5.0)
    x, P = kf.x.copy(), kf.P.copy()
    kf.predict(20.0)
    res = kf.update(h, 1e6, 100.0, gate=5.0)
    assert not res.applied and abs(res.normalized) > 5.0
    kf2 = ContinuousDiscreteKF(m)
    kf2.x, kf2.P, kf2.t, kf2.Pinf = x, P, 19.0, None
    kf2.predict(20.0)
    np.testing.assert_array_equal(kf.x, kf2.x)


def test_snapshot_restores_the_filter_exactly():
    m = _position_model()
    kf = ContinuousDiscreteKF(m)
    kf.predict(0.0)
    kf.update(m.measurements["p"].h, 3.0, 1.0)
    snap = kf.snapshot()
    other = ContinuousDiscreteKF(m)
    other.restore(snap)
    for f in (kf, other):
        f.predict(1.0)
        f.update(m.measurements["p"].h, 4.0, 1.0)
    np.testing.assert_array_equal(kf.x, other.x)
    np.testing.assert_array_equal(kf.P, other.P)
