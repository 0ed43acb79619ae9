"""The shared benchmark harness and its scoring: efficiency, calibration, n_eff, segments.

Oracles: an exact covariance analysis of a mistuned filter (the expected error variance of a Kalman
filter fed data whose noise it gets wrong) and the book's mistuning law (12.21); Monte Carlo spreads
computed here from the per-run figures, independently of the scorer's own SE; autoregressive series whose
correlation time is known.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from bench_parts import harness as h
from bench_parts import nominal, scaled_white, white_only
from scipy.linalg import expm

from adaptnav.evaluation.scoring import ScoreAccumulator, pieces, ratio_with_se
from adaptnav.evaluation.segments import SegmentSpec, complement, mask, merge, scenario_segments
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.sim import load_scenario
from adaptnav.types import Estimate

FAST = "tests/data/fast_position.toml"
"""One position meter, sigma = 100 m s^1/2 at 2 Hz: errors decorrelate within ~30 s (T0 = 15 s)."""


class _Kept:
    """The ideal filter, keeping what each ``feed`` returned (``kept``: (vehicle, sensor, sample, outputs))."""

    def __init__(self, inner, kept: list) -> None:
        self.inner, self.kept = inner, kept

    def feed(self, vehicle, sensor, sample):
        outputs = self.inner.feed(vehicle, sensor, sample)
        self.kept.append((vehicle, sensor, sample, outputs))
        return outputs

    def __getattr__(self, name):  # finish, and whatever else the harness asks of the filter
        return getattr(self.inner, name)


class _Inflated:
    """The ideal filter publishing its variances times ``factor`` (a dishonest accuracy indication).

    The ideal filter is deterministic: its outputs on a run are those :class:`_Kept` kept when the
    ideal contender ran on it (the harness feeds every contender the same samples, checked here), so
    they are read back instead of being filtered again."""

    def __init__(self, kept: list, factor: float) -> None:
        self.kept, self.factor, self.fed = kept, factor, 0

    def feed(self, vehicle, sensor, sample):
        kept_vehicle, kept_sensor, kept_sample, outputs = self.kept[self.fed]
        assert (kept_vehicle, kept_sensor) == (vehicle, sensor) and kept_sample is sample, "not the ideal's run"
        self.fed += 1
        return [e._replace(var_position=tuple(v * self.factor for v in e.var_position))
                if isinstance(e, Estimate) else e for e in outputs]


def _ideal_and_inflated(*factors: tuple[str, float]) -> list[h.Contender]:
    """The ideal filter, then per (name, factor) the ideal filter inflated, each on the ideal's outputs
    of the same run (the harness runs the contenders of a run in their order)."""
    ideal = h.ideal()
    kept: dict[int, list] = {}

    def inflated(setup, factor: float) -> _Inflated:
        assert len(kept) == 1 and setup.seed in kept, "the ideal contender runs first on every run"
        return _Inflated(kept[setup.seed], factor)

    def build_ideal(setup) -> _Kept:
        kept.clear()  # one run at a time
        kept[setup.seed] = []
        return _Kept(ideal.build(setup), kept[setup.seed])

    return [h.Contender(ideal.name, build_ideal),
            *(h.Contender(name, lambda setup, factor=factor: inflated(setup, factor)) for name, factor in factors)]


@pytest.fixture(scope="module")
def fast_result() -> h.BenchmarkResult:
    return h.run_benchmark(FAST, [
        *_ideal_and_inflated(("ideal x1.2", 1.2), ("ideal /1.2", 1 / 1.2)),
        h.peer("nominal /10", "nominal", config=nominal(0.1)),
        h.peer("nominal /100", "nominal", config=nominal(0.01)),
    ], runs=12, progress=False, keep_tracks=True)


def _per_run_nees(result, name, t0=600.0):
    out = []
    for seed in range(1, result.runs + 1):
        tr = result.tracks[name, seed, "aircraft"]
        k = tr.t >= t0
        out.append(float(np.mean(tr.err_position[k] ** 2 / tr.var_position[k])))
    return np.array(out)


def test_calibration_of_the_ideal_filter_is_honest_and_a_20_percent_error_shows(fast_result):
    # 12 runs x 3000 s of steady state, errors correlated over ~30 s: the Monte Carlo SE of NEES (from the
    # spread of the 12 per-run values, independent of the scorer) is about 0.03, so the band 1 +- 0.1 holds
    # the honest filter and misses NEES = 1/1.2 = 0.83 and 1.2 of a variance 20 % off.
    per_run = _per_run_nees(fast_result, "ideal")
    se_mc = per_run.std(ddof=1) / math.sqrt(per_run.size)
    assert se_mc < 0.04
    honest = fast_result.row("ideal", "steady").score
    assert honest.nees == pytest.approx(1.0, abs=0.1)
    assert abs(honest.nees - 1.0) < 3.0 * se_mc
    assert honest.coverage == pytest.approx(0.9545, abs=0.015)
    too_large = fast_result.row("ideal x1.2", "steady").score
    too_small = fast_result.row("ideal /1.2", "steady").score
    assert too_large.nees == pytest.approx(honest.nees / 1.2, rel=1e-9)
    assert too_large.nees < 0.9 and too_small.nees > 1.1
    # The scorer's SE counts effectively independent samples: within a factor 0.7-2.2 of the Monte Carlo
    # SE (it is conservative: z^2 decorrelates faster than z).
    assert 0.7 * se_mc < honest.nees_se < 2.2 * se_mc
    assert 0.5 * honest.n_eff < honest.n / (honest.tau * 2.0) < 2.0 * honest.n_eff  # n_eff = samples / tau


def _mistuned_variance(factor: float, sigma2: float = 1e4, rate: float = 2.0, duration: float = 3600.0):
    """Exact expected position error variance, just after each update, of the Kalman filter that assumes
    sigma2 * factor for a position meter whose white intensity is sigma2 (its gain from its own Riccati
    recursion, the true error covariance propagated alongside with the true noise), from the same large
    prior as the peers. Plain scipy; shares nothing with the filters under test but the model."""
    model = assemble(MotionParams(C2=100.0, beta=1e-3), {"radio": SensorParams(kind="position", sigma2=sigma2)})
    n = model.n
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -model.F, model.Qc, model.F.T
    E = expm(M / rate)
    Phi = E[n:, n:].T
    Q = Phi @ E[:n, n:]
    hrow = model.measurements["radio"].h
    P = model.P0 + np.diag(np.where(model.diffuse, 1e10, 0.0))
    S = P.copy()
    r_filter, r_true = sigma2 * factor * rate, sigma2 * rate
    out = []
    for k in range(int(duration * rate)):
        if k:
            P, S = Phi @ P @ Phi.T + Q, Phi @ S @ Phi.T + Q
        K = P @ hrow / (hrow @ P @ hrow + r_filter)
        A = np.eye(n) - np.outer(K, hrow)
        P = A @ P @ A.T + r_filter * np.outer(K, K)
        S = A @ S @ A.T + r_true * np.outer(K, K)
        out.append(S[0, 0])
    return np.arange(int(duration * rate)) / rate, np.array(out)


@pytest.mark.parametrize("factor, name", [(0.1, "nominal /10"), (0.01, "nominal /100")])
def test_efficiency_of_a_mistuned_filter_is_what_covariance_analysis_and_the_book_predict(fast_result, factor,
                                                                                         name):
    t, ideal = _mistuned_variance(1.0)
    _, mistuned = _mistuned_variance(factor)
    steady = t >= 600.0
    expected = ideal[steady].mean() / mistuned[steady].mean()
    # An overconfident filter's errors decorrelate within ~10 s: 12 runs give an SE below 4 %, so +-3 SE
    # holds the expectation and misses an efficiency 20 % off.
    row = fast_result.row(name, "steady")
    assert row.efficiency_se < 0.04 * expected
    assert abs(row.efficiency - expected) < 3.0 * row.efficiency_se
    # The book's continuous-time law (12.21)/(theory oracle 14): D(sigma; sigma0) / D_opt = x^(-3/2)
    # (1/4 + 3 x^2 / 4), x = sigma / sigma0; the 2 Hz sampling moves it by a few per cent.
    x = 1.0 / math.sqrt(factor)
    assert expected == pytest.approx(1.0 / (x**-1.5 * (0.25 + 0.75 * x * x)), rel=0.05)


def test_an_engine_given_the_truth_is_as_efficient_as_the_ideal_filter():
    result = h.run_benchmark("aircraft_position", [h.ideal(), h.engine("adaptnav")], runs=2, duration=1200.0,
                             progress=False)
    for segment in ("whole", "steady", "learning"):
        assert result.row("adaptnav", segment).efficiency == pytest.approx(1.0, abs=1e-3), segment
    assert result.samples == 2 * 1200


def test_commands_reach_the_contenders_that_take_them_and_truth_never_does():
    seen = []

    class Recorder:
        def feed(self, vehicle, sensor, sample):
            seen.append(("sample", sample.t))
            return []

        def command(self, vehicle, command):
            seen.append(("command", command.type, command.sensor, command.t))
            return []

    h.run_benchmark("schedule_vpv", [h.ideal(), h.Contender("recorder", lambda setup: Recorder())], runs=1,
                    progress=False)
    scenario = load_scenario("schedule_vpv")
    announced = sorted((e, s.name) for s in scenario.vehicles[0].sensors if s.announced
                       for w in s.windows(scenario.duration) for e in w if 0.0 < e < scenario.duration)
    commands = [c for c in seen if c[0] == "command"]
    assert sorted((c[3], c[2]) for c in commands) == announced
    assert len(announced) >= 2
    samples = [c[1] for c in seen if c[0] == "sample"]
    assert samples == sorted(samples)


def test_the_integrated_autocorrelation_time_of_an_ar1_series():
    # tau = (1 + phi) / (1 - phi) samples for x_k = phi x_{k-1} + w_k.
    rng = np.random.default_rng(5)
    for phi in (0.0, 0.8, 0.95):
        acc = ScoreAccumulator()
        for _ in range(10):
            w = rng.standard_normal(6000) * math.sqrt(1 - phi**2)
            x = np.empty_like(w)
            x[0] = rng.standard_normal()
            for k in range(1, w.size):
                x[k] = phi * x[k - 1] + w[k]
            acc.add(np.arange(w.size, dtype=float), x, np.ones(w.size))
        expected = (1 + phi) / (1 - phi)
        assert acc.tau_samples() == pytest.approx(expected, rel=0.15)
        assert acc.score().n_eff == pytest.approx(60000 / expected, rel=0.15)


def test_errors_correlated_over_1000_s_are_not_2000_samples():
    # Ten 2000 s pieces of an OU error with a 1000 s correlation time, at 1 Hz: the integrated correlation
    # time is 2000 s, so each piece is about one independent sample, not 2000.
    rng = np.random.default_rng(2)
    a = math.exp(-1.0 / 1000.0)
    acc = ScoreAccumulator()
    for _ in range(10):
        x = np.empty(2000)
        x[0] = rng.standard_normal()
        for k in range(1, x.size):
            x[k] = a * x[k - 1] + math.sqrt(1 - a * a) * rng.standard_normal()
        acc.add(np.arange(x.size, dtype=float), x, np.ones(x.size))
    score = acc.score()
    assert score.n == 20000
    assert score.n_eff <= 20.0
    assert score.tau >= 1000.0


def test_the_ratio_estimators_se_is_the_spread_of_repeated_experiments():
    # Efficiency sum(a)/sum(b) over 8 runs, repeated 4000 times: the SE from one experiment's per-run
    # spread must match the spread of the ratio across experiments.
    rng = np.random.default_rng(11)
    ratios, ses = [], []
    for _ in range(4000):
        b = rng.gamma(4.0, 1.0, size=8)
        a = 0.6 * b * rng.gamma(25.0, 1 / 25.0, size=8)
        r, se = ratio_with_se(a, b)
        ratios.append(r)
        ses.append(se)
    assert np.mean(ratios) == pytest.approx(0.6, rel=0.01)
    assert np.sqrt(np.mean(np.square(ses))) == pytest.approx(np.std(ratios), rel=0.1)
    assert math.isnan(ratio_with_se([1.0], [2.0])[1])
    assert ratio_with_se([1.0, 1.0], [math.inf, 1.0])[0] == 0.0


def test_segments_of_a_scenario_with_faults_switches_and_drift():
    spec = SegmentSpec(learning=600.0, after_switch=300.0)
    faults = scenario_segments(load_scenario("three_channel_faults"), spec)["aircraft"]
    assert faults["fault"] == [(600.0, 900.0), (1200.0, 1500.0), (1800.0, 2100.0), (2400.0, 2700.0)]
    assert faults["recovery"] == [(900.0, 1200.0), (1500.0, 1800.0), (2100.0, 2400.0), (2700.0, 3000.0)]
    assert faults["learning"] == [(0.0, 600.0)]
    assert faults["steady"] == []
    drift = scenario_segments(load_scenario("sigma_drift"), spec)["aircraft"]
    assert drift["drift"] == [(600.0, 6600.0)]
    assert drift["steady"] == [(6600.0, 7200.0)]
    vpv = scenario_segments(load_scenario("schedule_vpv"), spec)
    (windows,) = vpv.values()
    assert windows["switch"] and all(b - a <= 300.0 for a, b in windows["switch"])
    t = np.linspace(0, load_scenario("schedule_vpv").duration, 5001)[:-1]
    assert not (mask(t, windows["steady"]) & mask(t, windows["switch"])).any()
    assert (mask(t, windows["steady"]) | mask(t, [w for k in ("learning", "switch", "fault", "recovery", "drift")
                                                  for w in windows[k]])).all()


def test_window_arithmetic():
    assert merge([(5, 7), (0, 2), (1, 3), (9, 9)]) == [(0, 3), (5, 7)]
    assert complement([(1, 2), (4, 6)], 0, 5) == [(0, 1), (2, 4)]
    assert [(s.start, s.stop) for s in pieces(np.array([1, 1, 0, 1, 0, 0, 1], bool))] == [(0, 2), (3, 4), (6, 7)]


def test_nominal_models_change_only_what_they_say():
    config = load_scenario("aircraft_pos_vel")
    from adaptnav.sim import simulate

    true = simulate(config.model_copy(update={"duration": 10.0}), seed=1).engine_config()
    scaled = scaled_white(true, 100.0)
    plain = white_only(true)
    for s in ("radio", "doppler"):
        p, q, w = (c.sensor_for("aircraft", s, "") for c in (true, scaled, plain))
        assert q.sigma2 == pytest.approx(100.0 * p.sigma2) and q.B2 == p.B2
        assert w.B2 == 0.0 and w.sigma2 == p.sigma2 and w.period == p.period
    assert true.motion_for("aircraft") == scaled.motion_for("aircraft") == plain.motion_for("aircraft")


def test_the_table_states_its_method_and_shows_every_row(fast_result):
    text = h.format_result(fast_result, segments=("whole", "steady"))
    assert text.startswith("Method:")
    assert "n_eff" in text and "MSE(ideal)" in text
    for name in fast_result.contenders:
        row = fast_result.row(name, "steady")
        line = next(li for li in text.splitlines() if li.startswith(name + " ") and " steady " in li)
        assert f"{row.score.nees:.3f}" in line
