"""A retune keeps the estimate (bumpless) and makes its covariance consistent with the new values."""

import numpy as np

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.filters.consistency import consistent_covariance, steady_covariance
from adaptnav.models import SensorParams
from adaptnav.sim import load_scenario, simulate
from adaptnav.types import Estimate


def test_the_steady_covariance_is_the_position_filters_riccati_value():
    """Position meter alone, sigma = 1e3 m s^1/2 at 1 Hz: the updated steady-state variance of the
    exact sampled filter, to be compared with the continuous Riccati value 2.89e4 m^2 (6.63) that
    the 1 Hz sampling approaches (its time constant is 47 s)."""
    sim = simulate(load_scenario("aircraft_position"), seed=1)
    engine = Engine(sim.engine_config())
    for m in list(sim.messages())[:50]:
        if m.topic_kind == "sensor":
            engine.feed(m.vehicle, m.sensor, m.payload)
    f = engine.vehicles["aircraft"].bank.filters[0]
    P = steady_covariance(f.model, {"radio": 1.0}, f.P)
    assert 0.9 * 2.89e4 < P[0, 0] < 1.02 * 2.89e4


def test_raising_to_the_steady_state_keeps_what_is_larger():
    rng = np.random.default_rng(1)
    A, B = rng.normal(size=(4, 4)), rng.normal(size=(4, 4))
    P, S = A @ A.T, B @ B.T
    R = consistent_covariance(P, S)
    assert np.linalg.eigvalsh(R - P).min() > -1e-9 and np.linalg.eigvalsh(R - S).min() > -1e-9
    np.testing.assert_allclose(consistent_covariance(P, P / 2), P)


def test_a_thirtyfold_sigma_retune_keeps_the_estimate_and_raises_its_variance_to_the_new_steady_state():
    sim = simulate(load_scenario("aircraft_position"), seed=2)
    engine = Engine(sim.engine_config())
    estimate = None
    for m in list(sim.messages())[:1200]:
        if m.topic_kind == "sensor":
            estimate = next(o for o in engine.feed(m.vehicle, m.sensor, m.payload) if isinstance(o, Estimate))
    v = engine.vehicles["aircraft"]
    before = v.bank.filters[0].x.copy(), float(v.bank.filters[0].P[0, 0])
    (radio,) = v.params.sensors["radio"]
    engine.set_params("aircraft", sensors={"radio": radio.replace(sigma2=radio.sigma2 * 900)}, t=estimate.t)
    f = v.bank.filters[0]
    np.testing.assert_array_equal(f.x, before[0])  # the mean does not move
    steady_new = steady_covariance(f.model, {"radio": 1.0}, f.P)[0, 0]
    assert f.P[0, 0] >= steady_new * (1 - 1e-5) and f.P[0, 0] > 10 * before[1]  # (converged to 1e-6)
    # and back to the smaller sigma: the (now larger) covariance is kept, not shrunk
    engine.set_params("aircraft", sensors={"radio": radio}, t=estimate.t)
    assert v.bank.filters[0].P[0, 0] >= f.P[0, 0] * (1 - 1e-12)


def test_an_operator_retune_between_two_samples_keeps_the_published_estimate():
    engine = Engine(EngineConfig(sensors={"p": SensorParams(kind="position", sigma2=1e4, period=1.0)}))
    from adaptnav.types import SensorSample

    for k in range(100):
        engine.feed("v1", "p", SensorSample(float(k), "position", (3.0 * k,)))
    before = engine.state("v1")["estimate"]
    engine.set_params("v1", sensors={"p": SensorParams(kind="position", sigma2=9e6, period=1.0)}, t=99.0)
    assert engine.state("v1")["estimate"] == before
