"""The Allan variance of the sensor error model against its closed forms and against Monte Carlo with known
truth, and the empirical deviation's confidence interval against its coverage.

Monte Carlo bands: R independent series, so the mean of the R Allan variance estimates at one tau has the
standard error sd / sqrt(R) whatever the correlation inside a series; each octave checked is one whose band
(3 SE) rejects a model 20 % too large or too small.
"""

from __future__ import annotations

import math

import allantools
import numpy as np
import pytest
from scipy.signal import lfilter

from adaptnav.evaluation.allan import ONE_SIGMA, empirical_adev, octaves, ratio_table
from adaptnav.evaluation.allan_model import NoiseModel, integrated_ou_shape, ou_shape
from adaptnav.models.params import GyroDriftParams, SensorParams
from adaptnav.sim import Scenario, simulate

DT = 0.1


def _oavar(y: np.ndarray, m: int) -> np.ndarray:
    """Overlapping Allan variance of each row of ``y`` at averaging factor m: half the mean square difference
    of adjacent m-sample means, every start (IEEE Std 1139's overlapping estimator), written out."""
    c = np.concatenate([np.zeros((y.shape[0], 1)), np.cumsum(y, axis=1)], axis=1)
    means = (c[:, m:] - c[:, :-m]) / m
    return 0.5 * np.mean((means[:, m:] - means[:, :-m]) ** 2, axis=1)


def _ou(rng: np.random.Generator, r: int, n: int, B2: float, rho: float) -> np.ndarray:
    """r stationary AR(1) series: the OU of variance B2 sampled at rho = exp(-gamma dt), exactly."""
    e = rng.standard_normal((r, n))
    e[:, 0] /= math.sqrt(1.0 - rho ** 2)
    return lfilter([math.sqrt(B2 * (1.0 - rho ** 2))], [1.0, -rho], e, axis=1)


def _assert_mc(estimates: dict[int, np.ndarray], model: NoiseModel, dt: float, need: set[int]) -> None:
    """Per octave: the mean estimate / model within 3 SE of 1, where 3 SE rejects a model 20 % off; the
    octaves ``need`` (spanning the regimes) must be among those."""
    checked = set()
    for m, est in estimates.items():
        truth = float(model.avar([m], dt)[0])
        ratio, se = est.mean() / truth, est.std(ddof=1) / math.sqrt(est.size) / truth
        if abs(ratio / 1.2 - 1.0) <= 3 * se / 1.2 or abs(ratio / 0.8 - 1.0) <= 3 * se / 0.8:
            continue  # too few independent intervals here to tell a 20 % error
        checked.add(m)
        assert abs(ratio - 1.0) < 3.0 * se, f"m={m}: mean AVAR / model {ratio:.4f} +- {se:.4f}"
    assert need <= checked, f"octaves {sorted(need - checked)} could not be checked"


def test_point_samples_of_white_plus_ou_have_the_model_allan_variance():
    rng = np.random.default_rng(7)
    r, n, sigma2, B2, gamma = 400, 4096, 0.01, 1.0, 0.5
    rho = math.exp(-gamma * DT)
    y = rng.standard_normal((r, n)) * math.sqrt(sigma2 / DT) + _ou(rng, r, n, B2, rho)
    model = NoiseModel(sigma2, B2, gamma)
    # The estimator written out here is allantools' oadev (that --allan reports) on one series.
    _, adev, _, _ = allantools.oadev(y[0], rate=1 / DT, data_type="freq", taus=octaves(n) * DT)
    assert adev ** 2 == pytest.approx([_oavar(y[:1], int(m))[0] for m in octaves(n)], rel=1e-9)
    # gamma tau from 0.05 (OU a random walk, AVAR rising) to 12.8 (white of intensity 2 B2 / gamma); the
    # first octave is 3/2 of what interval means would give there.
    _assert_mc({int(m): _oavar(y, int(m)) for m in octaves(n)}, model, DT, need={1, 4, 16, 64, 256})


def test_interval_means_of_white_plus_gyro_drift_simulated_have_the_model_allan_variance():
    """An accelerometer's samples are interval means; its gyro drift (2.66), (2.75) integrates an OU rate into
    a random walk. 150 axes of one simulated vehicle are 150 independent series (the simulator's own exact
    discretisation of the model)."""
    axes, duration, rate = 150, 204.8, 10.0
    sensor = {"name": "imu", "kind": "acceleration", "rate": rate, "sigma2": 1e-8, "B2": 4e-6, "gamma": 0.2,
              "gyro": {"B2": 1e-6, "gamma": 0.1}}
    scenario = Scenario.model_validate({
        "name": "mc", "duration": duration, "vehicles": [{
            "name": "v", "axes": [f"a{i}" for i in range(axes)], "motion": {"C2": 1e-12, "beta": 1e-3},
            "truth": {"c0": 0.0, "c1": 0.0}, "sensors": [sensor]}]})
    values = np.array([m.payload.value for m in simulate(scenario, seed=5).messages() if m.topic_kind == "sensor"])
    y = values.T  # axes x samples
    model = NoiseModel.from_params(SensorParams.model_validate({k: v for k, v in sensor.items()
                                                                if k not in ("name", "rate")}))
    assert model.means and model.random_walk == pytest.approx(2e-5)
    _assert_mc({int(m): _oavar(y, int(m)) for m in octaves(y.shape[1])}, model, 1.0 / rate, need={1, 8, 32, 128})


def test_closed_forms_and_limits():
    tau = np.array([1e-4, 1e-3, 1e3, 1e4])
    # White: sigma2 / tau, for point samples and interval means alike.
    for means in (False, True):
        assert NoiseModel(2.0, means=means).avar([1, 3, 64], DT) == pytest.approx(2.0 / (np.array([1, 3, 64]) * DT))
    # OU (2.61), interval means: (2/3) B2 gamma tau as gamma tau -> 0, 2 B2 / (gamma tau) as gamma tau -> inf.
    B2, gamma = 3.0, 0.5
    ou = NoiseModel(1e-300, B2, gamma, means=True)
    small, large = ou._interval_avar(tau[:2]), ou._interval_avar(tau[2:])
    assert small == pytest.approx(2 / 3 * B2 * gamma * tau[:2], rel=1e-3)
    assert large == pytest.approx(2 * B2 / (gamma * tau[2:]), rel=4e-3)
    # Point samples: at m = 1 half the variogram 2 B2 (1 - rho); for many samples white like the interval
    # means, of the AR(1)'s spectral density at zero, B2 dt (1 + rho) / (1 - rho) = (2 B2 / gamma) h coth h,
    # h = gamma dt / 2.
    rho, h = math.exp(-gamma * DT), gamma * DT / 2
    assert NoiseModel(1e-300, B2, gamma).avar([1], DT)[0] == pytest.approx(B2 * (1 - rho), rel=1e-12)
    m = np.array([2 ** 16, 2 ** 18])
    assert NoiseModel(1e-300, B2, gamma).avar(m, DT) / ou.avar(m, DT) == pytest.approx(h / math.tanh(h), rel=1e-6)
    # A random constant (gamma = 0, (2.60)) cancels in the differences.
    assert NoiseModel(1.0, 5.0, 0.0).avar([1, 8], DT) == pytest.approx(NoiseModel(1.0).avar([1, 8], DT), rel=1e-15)
    # Gyro drift: a random ramp of slope variance A gives A tau^2 / 2; the integrated OU rate a ramp (B2 tau^2 / 2)
    # below 1/gamma and a random walk of diffusion q = 2 B2 / gamma (q tau / 3) beyond.
    for means in (False, True):
        assert NoiseModel(1e-300, ramp2=2.0, means=means).avar([1, 5, 100], DT) == pytest.approx(
            2.0 * (np.array([1, 5, 100]) * DT) ** 2 / 2, rel=1e-9)
    drift = NoiseModel(1e-300, drift2=B2, drift_gamma=gamma, means=True)
    assert drift._interval_avar(tau[:2]) == pytest.approx(B2 * tau[:2] ** 2 / 2, rel=1e-3)
    assert drift._interval_avar(tau[2:]) == pytest.approx(drift.random_walk * tau[2:] / 3, rel=4e-3)
    # Point samples of a random walk (the drift's, gamma dt = 1e4): (2 m^2 + 1) / (6 m) q dt.
    walk = NoiseModel(1e-300, drift2=B2 * 1e5, drift_gamma=1e5)
    m = np.array([1, 2, 7, 100])
    assert walk.avar(m, DT) == pytest.approx((2 * m ** 2 + 1) / (6 * m) * walk.random_walk * DT, rel=1e-3)
    # From SensorParams: an accelerometer's interval means with its gyro drift; a position meter's points.
    p = SensorParams(kind="acceleration", sigma2=1e-4, gyro=GyroDriftParams(B1_2=1e-9, B2=1e-8, gamma=0.05))
    got = NoiseModel.from_params(p)
    assert got.means and (got.ramp2, got.drift2, got.drift_gamma) == (1e-9, 1e-8, 0.05)
    assert not NoiseModel.from_params(SensorParams(kind="position", sigma2=1.0)).means


def test_series_and_closed_forms_agree_where_they_meet():
    x = np.array([0.1 * (1 - 1e-12), 0.1 * (1 + 1e-12)])
    assert ou_shape(x)[0] == pytest.approx(ou_shape(x)[1], rel=1e-9)
    assert integrated_ou_shape(x)[0] == pytest.approx(integrated_ou_shape(x)[1], rel=1e-9)
    # Leading terms, from the series of e^{-x} and e^{-2x}.
    x = np.array([1e-3, 1e-2])
    assert ou_shape(x) == pytest.approx(2 / 3 * x - x ** 2 / 2 + 7 / 30 * x ** 3 - x ** 4 / 12, rel=1e-9)
    assert integrated_ou_shape(x) == pytest.approx(x ** 2 / 2 - 7 / 30 * x ** 3 + x ** 4 / 12 - 31 / 1260 * x ** 5,
                                                    rel=1e-9)


def test_model_standard_error_by_the_delta_method():
    """AVAR is linear in sigma2 and B2: an SE of 10 % in sigma2 alone (white only) is 5 % of the ADEV."""
    model = NoiseModel(2.0, sigma2_se=0.2)
    assert model.adev_se([1, 8], DT) == pytest.approx(0.05 * model.adev([1, 8], DT), rel=1e-12)
    ou = NoiseModel(1e-300, 3.0, 0.5, B2_se=0.3, gamma_se=0.05)
    h = 1e-6
    dg = (NoiseModel(1e-300, 3.0, 0.5 + h).avar([4], DT) - NoiseModel(1e-300, 3.0, 0.5 - h).avar([4], DT)) / (2 * h)
    avar = ou.avar([4], DT)
    expected = math.sqrt((0.1 * avar[0]) ** 2 + (0.05 * dg[0]) ** 2) / (2 * math.sqrt(avar[0]))
    assert ou.adev_se([4], DT)[0] == pytest.approx(expected, rel=1e-5)


@pytest.mark.parametrize("walk", [False, True], ids=["white", "random_walk"])
def test_the_interval_covers_the_true_deviation_as_often_as_it_says(walk):
    """600 series: the 68 % interval (Greenhall edf of the identified noise type) covers the truth in
    68.3 % +- 1.9 % of them at each octave; an interval from an SE 20 % too small or too large would cover
    59.5 % or 77.0 %, outside the 3-SE band."""
    rng = np.random.default_rng(11 if walk else 12)
    r, n, ms = 600, 1024, np.array([1, 4, 16, 64])
    e = rng.standard_normal((r, n))
    y = np.cumsum(e, axis=1) * math.sqrt(DT) if walk else e / math.sqrt(DT)  # q = 1 or sigma2 = 1
    model = NoiseModel(1e-300, drift2=5e4, drift_gamma=1e5) if walk else NoiseModel(1.0)  # q = 2 B2 / gamma = 1
    truth = model.adev(ms, DT)
    covered = np.zeros(ms.size)
    for row in y:
        c = empirical_adev(row, DT, m=ms)
        covered += (c.lo <= truth) & (truth <= c.hi)
    share, se = covered / r, math.sqrt(ONE_SIGMA * (1 - ONE_SIGMA) / r)
    assert np.all(np.abs(share - ONE_SIGMA) < 3 * se), share


def test_ratio_table_divides_by_the_model_and_widens_by_its_se():
    rng = np.random.default_rng(3)
    y = rng.standard_normal(4096) / math.sqrt(DT)
    curve = empirical_adev(y, DT)
    rows = ratio_table(curve, NoiseModel(4.0))  # the truth is sigma2 = 1: every ratio near 1/2
    assert [r.m for r in rows] == list(curve.m)
    for r, lo, hi in zip(rows, curve.lo, curve.hi, strict=True):
        assert r.ratio == pytest.approx(r.empirical / r.model) and r.model == pytest.approx(math.sqrt(4.0 / r.tau))
        assert r.ratio_lo == pytest.approx(lo / r.model) and r.ratio_hi == pytest.approx(hi / r.model)
    assert abs(rows[0].ratio - 0.5) < 0.02
    wide = ratio_table(curve, NoiseModel(4.0, sigma2_se=0.4))  # the model's ADEV +-5 %: intervals wider
    assert all(w.ratio_lo < r.ratio_lo and w.ratio_hi > r.ratio_hi for w, r in zip(wide, rows, strict=True))
