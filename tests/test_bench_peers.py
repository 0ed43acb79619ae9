"""The benchmark peers: each is the published method, correctly implemented.

Oracles: the independent reference filter (a matrix exponential per step and Joseph-form updates), the
book's steady-state variance of the position filter (6.59)/(12.20), the true white levels of simulated
runs (the adaptive methods must find them from a prior 100 times off), and the simulator's own record of
which samples it spiked.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from bench_parts import (
    PEERS,
    CovarianceMatchingKF,
    EMOffline,
    MahalanobisGateKF,
    NominalKF,
    ReferenceFilter,
    SageHusaKF,
    ScheduledReference,
    VBAdaptiveKF,
    bench_scenario,
    known_schedules,
    scaled_white,
)
from scipy.linalg import solve_continuous_are

from adaptnav.sim import load_scenario, simulate
from adaptnav.sim.timeline import NS
from adaptnav.types import Estimate, SensorSample

DATA = "tests/data"


def _feed_all(sim, filt, vehicle):
    out = []
    for m in sim.messages():
        if m.topic_kind == "sensor" and m.vehicle == vehicle:
            out += filt.feed(vehicle, m.sensor, m.payload)
    return out


def _short(name: str, duration: float):
    scenario = load_scenario(name)
    return scenario.model_copy(update={"duration": duration})


@pytest.mark.parametrize("scenario, duration", [("aircraft_pos_vel", 600.0), ("pos_astro_dropout", 300.0)])
def test_nominal_peer_given_the_truth_is_the_reference_filter(scenario, duration):
    # Two implementations of the same filter: position meter + velocity meter with biases on two axes, and
    # a position meter + an inertial accelerometer with its interval integrator.
    sim = simulate(_short(scenario, duration), seed=4)
    config = sim.engine_config()
    run = next(iter(sim.vehicles.values()))
    ref = _feed_all(sim, ReferenceFilter(config, run.name, run.kinds, len(run.axes)), run.name)
    peer = _feed_all(sim, NominalKF(config, run.name, run.kinds, len(run.axes)), run.name)
    assert len(ref) == len(peer) == sim.n_samples
    for field, scale in (("position", 1.0), ("velocity", 1e-2), ("var_position", 1e2), ("var_velocity", 1e-4)):
        a = np.array([getattr(e, field) for e in ref])[10:]
        b = np.array([getattr(e, field) for e in peer])[10:]
        assert np.max(np.abs(a - b) / (np.abs(a) + scale)) < 1e-6, field


def test_nominal_peer_settles_at_the_books_steady_state_variance():
    # Position meter alone, sigma = 1e3 m s^1/2, C = 10 m/s, beta = 1e-3: D = 2 (beta/2)^(1/4) C^(1/2)
    # sigma^(3/2) = 2.99e4 m^2 (12.20) in continuous time; the exact continuous Riccati value is 28924 m^2
    # (theory ch09-12 oracle 2). Sampled at 1 Hz, just after an update, the variance is lower by about
    # half a sample's worth of the filter's bandwidth (rho dt = 0.015): within 3 %.
    sim = simulate(load_scenario("aircraft_position"), seed=1)
    est = _feed_all(sim, NominalKF(sim.engine_config(), "aircraft", {"radio": "position"}, 1), "aircraft")
    assert est[-1].var_position[0] == pytest.approx(28924.0, rel=0.03)
    assert est[-1].var_position[0] == pytest.approx(est[-2].var_position[0], rel=1e-5)  # steady


def test_position_and_velocity_meters_settle_at_the_books_steady_state_variance():
    # pos_vel_white: sigma1 = 1e3 m s^1/2, sigma2 = 10 m s^-1/2, both at 1 Hz: the Kalman filter's steady
    # state is D = 9797 m^2 (theory ch09-12 oracle 2); sampled, the variance just after the position and
    # just after the velocity update bracket it within 1 %.
    scenario = bench_scenario("pos_vel_white").model_copy(update={"duration": 2000.0})
    sim = simulate(scenario, seed=1)
    peer = NominalKF(sim.engine_config(), "aircraft", sim.vehicles["aircraft"].kinds, 2)
    last = {}
    for m in sim.messages():
        if m.topic_kind == "sensor":
            last[m.sensor] = peer.feed("aircraft", m.sensor, m.payload)[0].var_position
    low, high = sorted(v[0] for v in last.values())
    assert last["radio"][0] == last["radio"][1]
    assert 0.99 * 9797.0 < low < 9797.0 < high < 1.01 * 9797.0


@pytest.mark.parametrize("cls", [SageHusaKF, CovarianceMatchingKF, VBAdaptiveKF])
def test_adaptive_peers_find_the_true_white_level_from_a_prior_100_times_too_large(cls):
    # The book's position meter, prior sigma2 x 100. Once converged the innovations are white, so the
    # 1800 samples of the second half of a run are independent: the run's mean estimate has a relative SD
    # of about sqrt(2/1800) = 3.3 %, and the mean of six runs 1.4 %. The band +-6 % (4 SE) fails a level
    # 20 % off.
    ratios = []
    for seed in range(1, 7):
        sim = simulate(load_scenario("aircraft_position"), seed=seed)
        peer = cls(scaled_white(sim.engine_config(), 100.0), "aircraft", {"radio": "position"}, 1)
        true_r = 1e6  # sigma2 / period
        seen = []
        for m in sim.messages():
            if m.topic_kind == "sensor":
                peer.feed("aircraft", "radio", m.payload)
                if m.t >= 1800.0:
                    seen.append(peer.r["radio"][0] / true_r)
        ratios.append(np.mean(seen))
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.06)
    assert np.std(ratios, ddof=1) < 0.08  # each run's estimate is itself near the truth


def test_em_offline_learns_both_levels_on_a_grid_where_one_sensor_is_missing_half_the_time():
    # Position meter at 1 Hz on the 2 Hz grid of the velocity meter: without the masked-data M-step the
    # position meter's level would come out halved. 1200 position and 2400 velocity samples per run: the
    # mean of two runs has SEs of 2.9 % and 2 %; the band +-10 % fails a level 20 % off.
    scenario = load_scenario(f"{DATA}/pos_vel_two_rates.toml").model_copy(update={"duration": 1200.0})
    ratios = {"radio": [], "doppler": []}
    for seed in (1, 2):
        sim = simulate(scenario, seed=seed)
        config = sim.engine_config()
        peer = EMOffline(scaled_white(config, 100.0), "aircraft", sim.vehicles["aircraft"].kinds, 1, n_iter=3)
        assert _feed_all(sim, peer, "aircraft") == []
        estimates = peer.finish()
        assert len(estimates) == sim.n_samples
        assert all(math.isfinite(e.position[0]) and e.var_position[0] > 0.0 for e in estimates)
        for s in ratios:
            p = config.sensor_for("aircraft", s, "")
            ratios[s].append(peer.r[s][0] / (p.sigma2 / p.period))
    for s, r in ratios.items():
        assert np.mean(r) == pytest.approx(1.0, abs=0.10), s


def test_the_ideal_filter_leaves_out_exactly_the_samples_the_gate_rejects_as_spikes():
    # radio3 spikes by +-1e4 m (10 sample sigmas) on 5 % of its 900 samples in [900, 1800]. The ideal filter
    # knows the spiked samples from the simulator (the same run without the fault); the gate finds them
    # from its innovations. Two independent routes to the same set.
    sim = simulate(load_scenario("adaptnav/apps/bench/scenarios/three_meters_spikes.toml"), seed=3)
    config = sim.engine_config()
    kinds = sim.vehicles["aircraft"].kinds
    ideal = ScheduledReference(config, "aircraft", kinds, 1, known_schedules(sim)["aircraft"])
    gate = MahalanobisGateKF(config, "aircraft", kinds, 1)
    for m in sim.messages():
        if m.topic_kind == "sensor":
            ideal.feed("aircraft", m.sensor, m.payload)
            gate.feed("aircraft", m.sensor, m.payload)
    spiked = ideal.left_out["radio3"]
    assert 900 * 0.05 - 4 * math.sqrt(900 * 0.05 * 0.95) < spiked < 900 * 0.05 + 4 * math.sqrt(900 * 0.05 * 0.95)
    assert gate.rejected["radio3"] == spiked
    assert ideal.left_out["radio1"] == ideal.left_out["radio2"] == 0
    assert gate.rejected["radio1"] == gate.rejected["radio2"] == 0


def _steady_position_variance(sigma2: float, C2: float = 100.0, beta: float = 1e-3) -> float:
    """The continuous position filter's steady-state error variance (the Riccati equation of s' = u,
    u' = -beta u + w, y = s + v; theory ch09-12 section 6), from scipy's CARE solver."""
    A = np.array([[0.0, 1.0], [0.0, -beta]])
    P = solve_continuous_are(A.T, np.array([[1.0], [0.0]]), np.diag([0.0, 2.0 * beta * C2]), np.array([[sigma2]]))
    return float(P[0, 0])


def test_the_ideal_filter_follows_the_true_noise_level_of_a_drifting_sensor():
    # Scenario 7: sigma2 rises geometrically from 1e4 to 3.6e9 over [600, 6600] s. The predicted variance
    # does not depend on the data: 600 s after the drift (1.6 filter time constants T0 = 1/(sqrt(2) rho) =
    # 370 s at the final sigma) it is the steady state of the final sigma2 within 5 %; a filter with the
    # t = 0 parameters stays at the steady state of sigma2 = 1e4, less up to rho dt = 5 % (its variance
    # just after a 1 Hz update). (The book's closed form (12.20) is 30 % above the Riccati value at the
    # final sigma, where rho = 1.9e-3 is no longer >> beta.)
    assert _steady_position_variance(1e6) == pytest.approx(28924.0, rel=1e-4)  # theory ch09-12 oracle 2
    sim = simulate(load_scenario("sigma_drift"), seed=1)
    config = sim.engine_config()
    ideal = ScheduledReference(config, "aircraft", {"radio": "position"}, 1, known_schedules(sim)["aircraft"])
    final = _feed_all(sim, ideal, "aircraft")[-1].var_position[0]
    assert final == pytest.approx(_steady_position_variance(3.6e9), rel=0.05)
    fixed = _feed_all(sim, NominalKF(config, "aircraft", {"radio": "position"}, 1), "aircraft")[-1]
    assert 0.94 < fixed.var_position[0] / _steady_position_variance(1e4) < 1.0


def test_the_ideal_filter_without_faults_or_changes_is_the_reference_filter():
    sim = simulate(_short("aircraft_pos_vel", 300.0), seed=2)
    config = sim.engine_config()
    kinds = sim.vehicles["aircraft"].kinds
    ref = _feed_all(sim, ReferenceFilter(config, "aircraft", kinds, 2), "aircraft")
    ideal = _feed_all(sim, ScheduledReference(config, "aircraft", kinds, 2, known_schedules(sim)["aircraft"]),
                      "aircraft")
    a, b = np.array([e.position for e in ref]), np.array([e.position for e in ideal])
    assert np.max(np.abs(a - b)) < 1e-6


@pytest.mark.parametrize("name", sorted(set(PEERS) - {"em_offline"}))
def test_a_peer_answers_every_sample_and_never_publishes_nan_or_a_negative_variance(name):
    sim = simulate(_short("aircraft_pos_vel", 30.0), seed=1)
    peer = PEERS[name](sim.engine_config(), "aircraft", sim.vehicles["aircraft"].kinds, 2)
    bad = [
        ("radio", SensorSample(5.5, "position", (math.nan, 1.0))),
        ("radio", SensorSample(5.6, "position", (1.0,))),
        ("unknown", SensorSample(5.7, "position", (1.0, 2.0))),
        ("radio", SensorSample(1.0, "position", (1e30, -1e30))),  # from the past, absurd
        ("doppler", SensorSample(math.inf, "velocity", (1.0, 1.0))),
    ]
    messages = [(m.sensor, m.payload) for m in sim.messages() if m.topic_kind == "sensor"]
    for sensor, sample in messages[:20] + bad + messages[20:]:
        out = peer.feed("aircraft", sensor, sample)
        assert len(out) == 1 and isinstance(out[0], Estimate)
        e = out[0]
        values = [*e.position, *e.velocity, *e.var_position, *e.var_velocity]
        assert all(math.isfinite(v) for v in values), (sensor, sample)
        assert min(e.var_position + e.var_velocity) >= 0.0


def test_known_schedules_reports_true_variances_and_the_noise_burst():
    # Jamming: radio sigma2 = 1e6 at 1 Hz, x400 over [900, 1500]: inside the burst the per-sample variance
    # is 400e6, before it 1e6; nothing is left out (a burst is a known variance, not a wrong value).
    sim = simulate(load_scenario("jamming"), seed=1)
    known = known_schedules(sim)["aircraft"].sensors["radio"]
    t = known.t_ns / NS
    assert not known.leave_out.any()
    assert np.allclose(known.variance[t < 899.0], 1e6)
    assert np.allclose(known.variance[(t > 901.0) & (t < 1499.0)], 400e6)
    assert np.allclose(known.variance[t > 1501.0], 1e6)
