"""Quantised channels: a lattice of values detected from the data with its step's SE, no detection on
continuous channels (float64, float32, values written with a few decimals where that is no lattice a
filter notices), the floor q^2 dt / 12 (3.165) kept by the ``auto`` tuner, and the optional ``quantum``
of the ParamReport."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import ParamState
from adaptnav.settings.tuning import TuningSettings
from adaptnav.sim import parse_scenario, simulate
from adaptnav.tuning import quanta
from adaptnav.tuning.estimates import Learned
from adaptnav.tuning.policy import RetunePolicy
from adaptnav.tuning.quanta import Floor
from adaptnav.tuning.quantization import MAX_INTERVAL, LatticeDetector
from adaptnav.types import ParamReport, ParamValue
from adaptnav.wire.encode import encode_output, encode_params
from adaptnav.wire.schema import decode_params

SEEDS = 400


def _quantised(seed: int, ratio: float, n: int = 600, decimals: int = 6) -> tuple[float, np.ndarray]:
    """A wandering signal plus white noise of SD ``ratio`` q on a lattice of random step q and offset,
    written with ``decimals`` decimals (as an export does)."""
    rng = np.random.default_rng(seed)
    q = 0.05 * (1.0 + 0.2 * rng.random())
    x = np.cumsum(rng.normal(0.0, 0.3 * q, n)) + ratio * q * rng.standard_normal(n)
    return q, np.round(rng.random() + q * np.round(x / q), decimals)


def _detect(values: np.ndarray) -> LatticeDetector:
    d = LatticeDetector()
    d.extend(values)
    return d


@pytest.mark.parametrize("ratio", [0.3, 1.0, 3.0])
def test_quantised_channels_are_detected_with_their_step(ratio):
    """Noise from 0.3 to 3 steps (5 to 60 levels in 600 samples): none missed on 100 seeds, q to 1e-4."""
    for seed in range(100):
        q, v = _quantised(seed, ratio)
        e = _detect(v).estimate()
        assert e is not None, seed
        assert e.q == pytest.approx(q, rel=1e-4)


def test_the_step_se_covers_the_truth():
    """z = (q_hat - q) / SE over 400 independent seeds (each its own step and offset): mean z^2 within
    [0.8, 1.25] (its SD is about 0.07 here: an SE 20 % too large gives 0.69, 20 % too small 1.56) and
    q_hat +- 2 SE covering q on 92-98.5 % (ideal 95.4 %; 20 % off gives 89 % or 98.4 %)."""
    z = []
    for seed in range(SEEDS):
        q, v = _quantised(10_000 + seed, 1.0)
        e = _detect(v).estimate()
        assert e is not None and math.isfinite(e.se) and e.se > 0.0
        z.append((e.q - q) / e.se)
    z = np.array(z)
    assert 0.8 <= float(np.mean(z * z)) <= 1.25
    assert 0.92 <= float(np.mean(np.abs(z) <= 2.0)) <= 0.985


@pytest.mark.parametrize("kind", ["float64", "float32", "float32 near zero", "held", "few decimals, large values"])
def test_continuous_channels_are_not_taken_for_quantised(kind):
    """No detection in 200 seeds of 2000 samples: float64; float32 (a lattice within each binade, at 1.2e-7
    of the values: no sensor's quantisation); a zero-order hold (each value 4 times); values of 1e4 written
    with 3 decimals (a lattice of 1e-7 of them)."""
    detected = 0
    for seed in range(200):
        rng = np.random.default_rng(seed)
        x = np.cumsum(rng.normal(0.0, 0.01, 2000)) + 0.01 * rng.standard_normal(2000)
        if kind == "float64":
            v = 9.81 + x
        elif kind == "float32":
            v = (9.81 + x).astype(np.float32).astype(float)
        elif kind == "float32 near zero":
            v = x.astype(np.float32).astype(float)
        elif kind == "held":
            v = np.repeat(9.81 + x[:500], 4)
        else:
            v = np.round(1e4 + 100.0 * x, 3)
        detected += _detect(v).detected
    assert detected == 0


def test_a_few_decimals_are_a_lattice_whose_floor_is_harmless():
    """A continuous channel written with 4 decimals is on a lattice of 1e-4, and is reported so; its
    floor (1e-8 dt / 12) is 1e-5 of the noise it carries, and its rare repeats are still taken for a
    frozen output (the repeat share stays far below the 10 % at which repeats count as noise)."""
    rng = np.random.default_rng(3)
    v = np.round(0.3 + np.cumsum(rng.normal(0.0, 1e-3, 3000)) + 3e-3 * rng.standard_normal(3000), 4)
    d = _detect(v)
    assert d.detected and d.step == pytest.approx(1e-4, rel=1e-6)
    assert d.estimate().floor_intensity(1.0) / (3e-3) ** 2 < 1e-4
    assert d.repeat_share < quanta.REPEAT_SHARE


def test_few_coarse_levels_are_a_lattice_and_a_few_held_values_are_not():
    """A steady signal with noise of 0.7 steps visits 5-7 levels, again and again: detected on 100 seeds
    (five or more contiguous levels). Six continuous values, each held for a long time, are not (200 seeds)."""
    for seed in range(100):
        rng = np.random.default_rng(seed)
        q = 0.05 * (1.0 + 0.2 * rng.random())
        v = np.round(q * np.round(0.7 * rng.standard_normal(1000)), 6)
        assert 5 <= len(np.unique(v)) < 10
        e = _detect(v).estimate()
        assert e is not None and e.q == pytest.approx(q, rel=1e-4)
    held = 0
    for seed in range(200):
        rng = np.random.default_rng(seed)
        held += _detect(np.repeat(rng.normal(0.0, 1.0, 6), 170)).detected
    assert held == 0


def test_bounded_memory_and_amortised_searches():
    """A 200 000-sample continuous stream: the detector keeps its buffer and searches O(log n + n /
    MAX_INTERVAL) times."""
    rng = np.random.default_rng(4)
    d = LatticeDetector()
    n = 200_000
    d.extend(rng.standard_normal(n))
    assert len(d._recent) == d.buffer
    assert d.searches <= math.log2(MAX_INTERVAL) + n / MAX_INTERVAL + 1
    assert len(json.dumps(d.snapshot())) < 40_000


def test_snapshot_resumes_exactly():
    _, v = _quantised(7, 1.0, n=1200)
    a = _detect(v[:500])
    b = LatticeDetector.from_snapshot(json.loads(json.dumps(a.snapshot())))
    a.extend(v[500:])
    b.extend(v[500:])
    assert a.estimate() == b.estimate() and a.snapshot() == b.snapshot()


# -- the retune policy -------------------------------------------------------------------------------
def _params(sigma2: float, source: str = "learned") -> ParamState:
    return ParamState.uniform(MotionParams(), 1).with_sensor("s", SensorParams(kind="position", sigma2=sigma2), source)


def test_the_policy_never_proposes_a_white_level_below_the_floor():
    policy = RetunePolicy(TuningSettings())
    floors = {"s": (Floor(100.0, 5.0),)}
    low = {("s", "sigma2"): [Learned(10.0, 0.1, True, 500, "spectral fit")]}
    # an estimate far below the floor: the floor, with the estimate's SE
    p = policy.propose(low, _params(1000.0), 0.0, 0.0, {}, floors=floors)
    assert p.sensors["s"][0].sigma2 == 100.0 and p.se[("s", "sigma2")][0] == pytest.approx(10.0)
    # a value in use 10 % below the floor and an estimate that does not move it: still raised
    same = {("s", "sigma2"): [Learned(90.0, 0.3, True, 500, "spectral fit")]}
    p = policy.propose(same, _params(90.0), 0.0, 0.0, {}, floors=floors)
    assert p.sensors["s"][0].sigma2 == 100.0
    # above the floor: the floor changes nothing
    high = {("s", "sigma2"): [Learned(300.0, 0.1, True, 500, "spectral fit")]}
    with_floor = policy.propose(high, _params(1000.0), 0.0, 0.0, {}, floors=floors)
    without = policy.propose(high, _params(1000.0), 0.0, 0.0, {})
    assert with_floor.sensors == without.sensors and with_floor.se == without.se


# -- the tuner on a stream ---------------------------------------------------------------------------
PAIR = """
name = "quantised_pair"
duration = 1200.0
[[vehicles]]
name = "aircraft"
[vehicles.motion]
C2 = 100.0
beta = 1e-3
[vehicles.truth]
c0 = 0.0
c1 = 3.0
[[vehicles.sensors]]
name = "gnss"
kind = "position"
rate = 1.0
sigma2 = 100.0
[[vehicles.sensors]]
name = "radio"
kind = "position"
rate = 1.0
sigma2 = {white}
"""


def _pair(white: float, step: float | None, seed: int = 1, engine: Engine | None = None, decimals=None):
    """Two position meters at 1 Hz, the radio written on a lattice of ``step`` (or with ``decimals``):
    the engine (auto tuning) and its ParamReports."""
    sim = simulate(parse_scenario(PAIR.format(white=white)), seed=seed)
    eng = engine or Engine(EngineConfig(tuning="auto"))
    reports = []
    for m in sim.messages():
        if m.topic_kind != "sensor":
            continue
        s = m.payload
        if m.sensor == "radio" and step is not None:
            s = s._replace(value=tuple(step * round(v / step) for v in s.value))
        if m.sensor == "radio" and decimals is not None:
            s = s._replace(value=tuple(round(v, decimals) for v in s.value))
        reports += [o for o in eng.feed(m.vehicle, m.sensor, s) if isinstance(o, ParamReport)]
    return eng, reports


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_tuner_learns_floor_plus_white_on_a_coarse_channel(seed):
    """The radio (white 1e4 m^2 s, sigma 100 m) on a 300 m lattice: floor 7500 m^2 s. Learned: at least
    the floor, and within [0.7, 1.4] of floor + white (the quantisation error of a noisy signal is
    white of variance q^2 / 12); q reported with its SE."""
    _, reports = _pair(1e4, 300.0, seed)
    last = reports[-1].sensors["radio"]
    s2 = last["sigma2"].value
    assert s2 >= 7500.0
    assert 0.7 <= s2 / (7500.0 + 1e4) <= 1.4
    assert last["quantum"].value == pytest.approx(300.0) and last["quantum"].se >= 0.0


def test_the_floor_holds_where_the_data_alone_would_go_below_it(monkeypatch):
    """The radio almost noiseless (white 1 m^2 s) on a 300 m lattice, the signal crossing a level every
    100 s: the quantisation error is a slow sawtooth, not white. With the floor the white level in use
    is never below 7500; without it (the floors switched off) the tuner goes 20x below."""
    _, reports = _pair(1.0, 300.0)
    used = [r.sensors["radio"]["sigma2"].value for r in reports if "quantum" in r.sensors.get("radio", {})]
    assert used and min(used) >= 7500.0
    monkeypatch.setattr(quanta.Quanta, "floors", lambda self, periods: {})
    _, bare = _pair(1.0, 300.0)
    assert bare[-1].sensors["radio"]["sigma2"].value < 7500.0 / 20.0


def test_a_few_decimals_change_nothing_but_the_report(monkeypatch):
    """The radio (sigma 100 m) written in whole metres (a lattice of 1 m, floor 1 / 12 m^2 s, 1e-5 of its
    white level): every white level in use is the same as with the detection off; the report carries
    quantum 1."""
    _, reports = _pair(1e4, None, decimals=0)
    assert reports[-1].sensors["radio"]["quantum"].value == pytest.approx(1.0)
    monkeypatch.setattr(quanta.Quanta, "add", lambda self, sensor, value: False)
    _, bare = _pair(1e4, None, decimals=0)
    strip = [{s: {k: v for k, v in p.items() if k != "quantum"} for s, p in r.sensors.items()} for r in reports]
    assert strip == [r.sensors for r in bare]


def test_the_tuner_resumes_exactly_from_a_snapshot():
    sim = simulate(parse_scenario(PAIR.format(white=1e4)), seed=5)
    msgs = [m for m in sim.messages() if m.topic_kind == "sensor"][:1200]
    msgs = [m if m.sensor != "radio" else m._replace(payload=m.payload._replace(
        value=tuple(300.0 * round(v / 300.0) for v in m.payload.value))) for m in msgs]
    a = Engine(EngineConfig(tuning="auto"))
    for m in msgs[:600]:
        a.feed(m.vehicle, m.sensor, m.payload)
    b = Engine(EngineConfig(tuning="auto"))
    b.restore(json.loads(json.dumps(a.snapshot())))
    for m in msgs[600:]:
        assert repr(a.feed(m.vehicle, m.sensor, m.payload)) == repr(b.feed(m.vehicle, m.sensor, m.payload))


# -- the wire ----------------------------------------------------------------------------------------
def test_quantum_round_trips_on_the_wire_and_is_absent_without_a_lattice():
    quantum = ParamValue((0.48, 0.0), (1e-7, 0.0), 480)
    report = ParamReport("v", 1.0, {"C2": ParamValue(1.0, 0.0)},
                         {"imu": {"sigma2": ParamValue(2.0, 0.1), "quantum": quantum}})
    data = encode_params(report)
    assert decode_params(data, "v") == report
    _, reports = _pair(1e4, 300.0)
    payloads = [json.loads(encode_output(r)[1]) for r in reports]
    radio = payloads[-1]["sensors"]["radio"]
    assert "quantum" in radio and "quantum" not in payloads[-1]["sensors"]["gnss"]
    assert radio["quantum"]["value"] == pytest.approx(300.0) and radio["quantum"]["se"] > 0.0
    _, plain = _pair(1e4, None)
    assert not any("quantum" in p for r in plain for p in r.sensors.values())
