"""The scores of the real recordings (adaptnav bench real): the one-sensor-ahead NIS and its batch-means SE
against Monte Carlo with known truth, the rest detector and the lattice step on synthetic data, and the
real recordings through replay to finite scores."""

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest

from adaptnav.apps.bench.real import score_recording
from adaptnav.evaluation.innovations import batch_means
from adaptnav.evaluation.rest import Channel, lattice_step, quantisation_floor, rest_segments, rest_variance
from adaptnav.evaluation.white_levels import white_level

RECORDINGS = Path(__file__).parent / "data" / "real"


def _ar1(rng: np.random.Generator, runs: int, n: int, phi: float) -> np.ndarray:
    """``runs`` stationary AR(1) series of unit innovation variance."""
    x = np.empty((runs, n))
    x[:, 0] = rng.standard_normal(runs) / math.sqrt(1.0 - phi * phi)
    e = rng.standard_normal((runs, n))
    for i in range(1, n):
        x[:, i] = phi * x[:, i - 1] + e[:, i]
    return x


def test_batch_means_se_is_the_sd_of_the_mean_of_a_correlated_series():
    # AR(1), phi = 0.5: Var(mean) exactly sigma_x^2 / n^2 [n + 2 sum_k (n - k) phi^k]; the samples count
    # (1 - phi) / (1 + phi) = 1/3 each. Over 400 runs mean(SE^2) is known to 1 %: the band fails an SE
    # 20 % too large or too small (SE^2 off by 44 % or 36 %), and so would the naive sd / sqrt(n).
    n, phi, runs = 4096, 0.5, 400
    x = _ar1(np.random.default_rng(11), runs, n, phi)
    var_x = 1.0 / (1.0 - phi * phi)
    k = np.arange(1, n)
    var_mean = var_x / n**2 * (n + 2.0 * float(((n - k) * phi**k).sum()))
    scores = [batch_means(row) for row in x]
    ratio = np.mean([s.se**2 for s in scores]) / var_mean
    assert 0.85 <= ratio <= 1.15
    naive = np.mean([row.var(ddof=1) / n for row in x]) / var_mean
    assert not 0.85 <= naive <= 1.15
    n_eff = np.mean([s.n_eff for s in scores])
    assert n_eff == pytest.approx(n * (1.0 - phi) / (1.0 + phi), rel=0.15)


def _scaled(config, c: float):
    """The configuration with every noise intensity (the motion's C2, each sensor's sigma2 and B2) times c:
    the same gains, every predicted variance times c, so the mean NIS becomes 1/c of the true model's."""
    vehicles = {}
    for name, v in config.vehicles.items():
        motion = v.motion.model_copy(update={"C2": c * v.motion.C2, "A2": c * v.motion.A2})
        sensors = {s: p.model_copy(update={"sigma2": c * p.sigma2, "B2": c * p.B2}) for s, p in v.sensors.items()}
        vehicles[name] = v.model_copy(update={"motion": motion, "sensors": sensors})
    return config.model_copy(update={"vehicles": vehicles})


@pytest.fixture(scope="module")
def simulated_recording():
    from adaptnav.apps.simulate import write_simulation
    from adaptnav.io.mcap.recording import RecordingWriter
    from adaptnav.sim import simulate
    from adaptnav.sim.scenario import Scenario

    spec = {"name": "nis", "duration": 200.0, "seed": 5,
            "vehicles": [{"name": "car", "motion": {"C2": 1.0, "beta": 0.05}, "truth": {"c0": 0.0, "c1": 1.0},
                          "sensors": [{"name": "gnss", "kind": "position", "rate": 10.0, "sigma2": 0.5},
                                      {"name": "odo", "kind": "velocity", "rate": 10.0, "sigma2": 0.02}]}]}
    sc = Scenario.model_validate(spec)
    sim = simulate(sc, seed=sc.seed)
    config = sim.engine_config().model_copy(update={"tuning": "fixed", "structure": "gate", "accuracy": "covariance"})
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "in.mcap"
        with RecordingWriter(path) as w:
            write_simulation(sim, w)
        yield path, config


def test_one_sensor_ahead_nis_of_the_true_model_is_one_and_a_20_percent_variance_error_shows(simulated_recording):
    # Under the true model each NIS is chi-square(1), white: mean 1 with SE sqrt(2 / n) (about 0.032 for
    # the 2,000 samples of a sensor); the band of 3 SE excludes 1/1.2 and 1.2, what a predicted variance
    # 20 % too large or too small gives.
    path, config = simulated_recording
    for c, inside in ((1.0, True), (1.2, False), (1 / 1.2, False)):
        (vehicle,) = score_recording(path, _scaled(config, c))
        assert {s.sensor for s in vehicle.nis} == {"gnss", "odo"}
        for s in vehicle.nis:
            n = s.whole.n
            assert n >= 1990 and s.used == n
            band = 3.0 * math.sqrt(2.0 / n)
            assert (abs(s.whole.mean - 1.0) <= band) is inside, (c, s.sensor, s.whole)
            if inside:  # the batch-means SE sees white innovations: about sqrt(2 / n)
                assert s.whole.se == pytest.approx(math.sqrt(2.0 / n), rel=0.35)


def _rest_motion_rest(rng: np.random.Generator, rate: float, sd: float, step: float | None, offset: float):
    """A board at rest for 3 s, moving for 3 s (a 1 Hz swing much larger than the noise), at rest 4 s."""
    t = offset + np.arange(0.0, 10.0, 1.0 / rate)
    signal = np.where((t >= 3.0) & (t < 6.0), 2.0 * np.sin(2 * np.pi * (t - 3.0)), 0.0) + np.where(t >= 6.0, 0.3, 0.0)
    v = signal + sd * rng.standard_normal(t.size)
    if step is not None:
        v = step * np.round(v / step) + 0.1234
    return t, v


def test_rest_detector_finds_the_rests_of_a_synthetic_board_and_their_variance():
    # A fine channel (100 Hz, sd 0.01) and a coarse quantised one (47.9 Hz, sd 0.05, step 0.049) on their
    # own clocks: the rests are [0, 3) and [6, 10), found to within one 0.5 s window, and the fine
    # channel's rest variance (about 690 degrees of freedom: SE 5 %) within 15 % of the truth.
    rng = np.random.default_rng(3)
    fine = _rest_motion_rest(rng, 100.0, 0.01, None, 0.0)
    coarse = _rest_motion_rest(rng, 47.9, 0.05, 0.049, 0.004)
    channels = {"fine": Channel(*fine, votes=True), "coarse": Channel(*coarse, votes=True)}
    segments = rest_segments(channels)
    assert len(segments) == 2
    (a0, b0), (a1, b1) = segments
    assert a0 == pytest.approx(0.0, abs=0.5) and b0 == pytest.approx(3.0, abs=0.5)
    assert a1 == pytest.approx(6.0, abs=0.5) and b1 == pytest.approx(10.0, abs=0.5)
    rest = rest_variance(*fine, segments)
    assert rest is not None and rest.variance == pytest.approx(0.01**2, rel=0.15)
    assert rest.se == pytest.approx(rest.variance * math.sqrt(2.0 / (rest.samples - 2)))
    level = white_level("coarse", *coarse, sigma2=0.05**2 / 47.9, sigma2_se=0.0, segments=segments)
    assert level.quantised and level.step == pytest.approx(0.049, rel=1e-6)
    assert level.floor == pytest.approx(0.049**2 / 12)
    assert level.learned == pytest.approx(0.05**2, rel=1e-3)


def test_rest_detector_finds_no_rest_in_a_board_that_always_moves():
    # A slow swing (20 s period) with a varying amplitude, never still, plus a little noise: the windows at
    # its turning point are the quietest by far and within 4x of each other (variance alone would call
    # them a rest), but they are smooth, not white, so none is taken for rest.
    t = np.arange(0.0, 10.0, 0.01)
    v = 2.0 * np.sin(2 * np.pi * 0.05 * t) * (1.0 + 0.5 * np.sin(2 * np.pi * 0.07 * t))
    v = v + 1e-3 * np.random.default_rng(0).standard_normal(t.size)
    assert rest_segments({"a": Channel(t, v, votes=True)}) == []


def test_lattice_step_of_a_quantised_channel_and_none_for_a_continuous_one():
    rng = np.random.default_rng(5)
    step = 0.049 * 9.80665
    v = step * np.round(rng.normal(0.0, 0.3, 500) / step) - 0.111852 * 9.80665
    assert lattice_step(v) == pytest.approx(step, rel=1e-9)
    assert quantisation_floor(lattice_step(v)) == pytest.approx(step**2 / 12, rel=1e-8)
    assert lattice_step(rng.normal(0.0, 0.3, 500)) is None
    assert lattice_step(np.array([1.0, 1.0, 2.0])) is None


@pytest.mark.parametrize("name", ["ximu3", "ngimu"])
def test_real_recordings_replay_to_finite_scores(name):
    # Not the targets (they wait for the time offsets and the quantisation): the recordings load, pass
    # through the default replay and every score is a finite number; each device's rest is found.
    (vehicle,) = score_recording(RECORDINGS / f"{name}.mcap")
    sensors = {"ximu3": {"accel", "highg"}, "ngimu": {"accel", "baro"}}[name]
    assert {s.sensor for s in vehicle.nis} == sensors
    for s in vehicle.nis:
        assert s.whole.n > 150 and all(math.isfinite(x) for x in (s.whole.mean, s.whole.se, s.settled.mean,
                                                                  s.settled.se))
    assert vehicle.rest[0]
    for w in vehicle.white[0]:
        assert w.rest is not None and math.isfinite(w.ratio) and w.ratio > 0.0


def test_the_scored_replay_is_the_default_replay_with_innovation_fields_only(tmp_path):
    # bench real replays as `adaptnav replay IN --output OUT` does with no configuration: the same
    # outputs, in the same order, the estimates with the optional innovation fields added.
    import json

    from adaptnav.apps.bench.real import replay_outputs
    from adaptnav.apps.replay import replay
    from adaptnav.config import with_adaptive_roles
    from adaptnav.io.mcap.recording import read_recording

    path = RECORDINGS / "ngimu.mcap"
    replay(path, tmp_path / "out.mcap", with_adaptive_roles(None))
    plain = [json.loads(m.data) for m in read_recording(tmp_path / "out.mcap")]
    scored = [payload for _, _, payload in replay_outputs(path)]
    assert len(scored) == len(plain) > 700
    extra = {"innovation", "innovation_sensor", "innovation_used"}
    assert sum("innovation" in p for p in scored) >= 700
    assert [{k: v for k, v in p.items() if k not in extra} for p in scored] == plain
