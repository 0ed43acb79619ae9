"""The book's fixed-gain filters: transfer functions and invariance."""

import cmath

import numpy as np
import pytest

from adaptnav.filters import complementary_filter, complementary_with_bias, position_filter


def _steady_sine_gain(filt, omega, dt, periods=40):
    """Amplitude and phase of the position output for a unit sine on the (single) input."""
    n = int(periods * 2 * np.pi / omega / dt)
    t = np.arange(n) * dt
    y = np.array([filt.feed(filt.inputs[0], tk, np.sin(omega * tk))[0] for tk in t])
    tail = slice(n // 2, n)
    # least-squares fit a sin + b cos on the second half (the transient has died out)
    M = np.column_stack([np.sin(omega * t[tail]), np.cos(omega * t[tail])])
    a, b = np.linalg.lstsq(M, y[tail], rcond=None)[0]
    return complex(a, b)


def test_position_filter_has_the_transfer_function_6_59():
    rho = 0.05
    omega = 0.07
    got = _steady_sine_gain(position_filter(rho), omega, dt=0.05)
    s = 1j * omega
    want = (2 * rho * s + 2 * rho**2) / (s**2 + 2 * rho * s + 2 * rho**2)
    # sampled input with a zero-order hold adds half a sample of delay
    want *= cmath.exp(-0.5j * omega * 0.05)
    assert abs(got - want) < 2e-3


def test_complementary_filter_is_invariant_to_the_motion_9_35():
    rho = 0.2
    f = complementary_filter(rho)
    dt = 0.01
    t = np.arange(0, 200, dt)
    s = 50 * np.sin(0.3 * t) + 3 * t**1.5
    v = 15 * np.cos(0.3 * t) + 4.5 * t**0.5
    f.initialize(s[0])
    out = []
    for k in range(len(t)):
        f.feed("position", t[k], s[k])
        out.append(f.feed("velocity", t[k], v[k]))
    pos = np.array([o[0] for o in out])
    vel = np.array([o[1] for o in out])
    # the only error is the hold of the inputs over one step, below dt * |v|: a filter that is not
    # invariant would lag this accelerating motion by metres
    assert np.max(np.abs(pos[1000:] - s[1000:])) < dt * np.max(np.abs(v))
    np.testing.assert_allclose(vel, v)


def test_complementary_with_bias_removes_a_constant_velocity_bias_9_40():
    f = complementary_with_bias(rho=0.5, nu=0.05)
    dt = 0.05
    for k in range(int(600 / dt)):
        tk = k * dt
        f.feed("position", tk, 2.0 * tk)
        pos, vel = f.feed("velocity", tk, 2.0 + 0.7)
    assert pos == pytest.approx(2.0 * tk - 2.0 * dt / 2, abs=5e-3)  # half a step of hold delay
    assert vel == pytest.approx(2.0, abs=1e-3)
