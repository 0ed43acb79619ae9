"""The ``auto`` tuner in the engine: the scale-free start, per-axis parameters, bumpless retunes, a
stepped sigma re-learned, exact resumption from a snapshot, and bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from bench_parts import JOINED, join

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.sim import load_scenario, parse_scenario, simulate
from adaptnav.tuning import TUNERS, AutoTuner, Observation
from adaptnav.types import Estimate, Event, ParamReport, SensorSample
from adaptnav.vehicle import Vehicle

AUTO = EngineConfig(tuning="auto")


def _run(sc, seed=1, until=None, config=AUTO):
    sim = simulate(sc, seed=seed)
    eng = Engine(config)
    outputs = []
    for m in sim.messages():
        if until is not None and m.t > until:
            break
        if m.topic_kind == "sensor":
            outputs += eng.feed(m.vehicle, m.sensor, m.payload)
    return sim, eng, outputs


def test_registered():
    assert TUNERS["auto"] is AutoTuner
    assert "two_level" in TUNERS


def test_scale_free_start_g_units_at_50_hz():
    """A robot streaming in units of g at 50 Hz, nothing configured: the defaults are off by 1e5 (the
    position meter's sigma2) to 40x (the motion); within a few minutes the white levels are within 30 %
    and the motion's level q = 2 beta C2 within a factor 3 (the filter depends on it as q^(1/4), 6.59),
    all reported as learned with their SE."""
    sc = load_scenario("tuning_g_50hz").model_copy(update={"duration": 240.0})
    sim, eng, outputs = _run(sc)
    v = eng.vehicles["robot"]
    truth = sim.engine_config().vehicles["robot"]
    uwb = v.params.sensors["uwb"][0].sigma2
    assert uwb == pytest.approx(truth.sensors["uwb"].sigma2, rel=0.3)
    m = v.params.motion[0]
    assert abs(math.log(m.beta * m.C2 / (truth.motion.beta * truth.motion.C2))) < math.log(3.0)
    report = [o for o in outputs if isinstance(o, ParamReport)][-1]
    assert report.source in ("learned", "mixed")
    assert report.sensors["uwb"]["sigma2"].se > 0


TIDE = """
name = "tide"
duration = 2592000.0
[[vehicles]]
name = "gauge"
[vehicles.motion]
C2 = 2.5e-3
beta = 1e-4
[vehicles.truth]
c0 = 0.0
c1 = 0.0
[[vehicles.sensors]]
name = "level"
kind = "position"
rate = 2.777777777777778e-4
sigma2 = 3.6e5
"""


def test_scale_free_start_tide_gauge_in_mm_hourly():
    """A tide gauge in mm, one sample an hour, 30 days, nothing configured: the motion's time scale
    (beta = 1e-4 1/s, against the aircraft default 1e-3) and level are learned within 50 %; the
    estimates are as accurate as the defaults' (which here let every sample through, nearly the
    optimum). The gauge's white level is not identifiable from samples whose hour-to-hour change the
    tide dominates: it keeps its prior, the published variance errs on the safe side."""
    sc = parse_scenario(TIDE)
    sim, eng, outputs = _run(sc)
    m = eng.vehicles["gauge"].params.motion[0]
    assert m.beta == pytest.approx(1e-4, rel=0.5)
    assert 2 * m.beta * m.C2 == pytest.approx(5e-7, rel=0.5)
    truth = {x.t: x.payload.position[0] for x in sim.messages() if x.topic_kind == "truth"}

    def errors(outs):
        ests = [o for o in outs if isinstance(o, Estimate) and o.t > 864000.0]
        return (np.array([e.position[0] - truth[e.t] for e in ests]),
                np.array([e.var_position[0] for e in ests]))

    err, var = errors(outputs)
    err_fixed, _ = errors(_run(sc, config=EngineConfig())[2])
    assert np.mean(err**2) < 1.05 * np.mean(err_fixed**2)
    assert 0.25 < float(np.mean(err**2 / var)) < 1.5


def test_per_axis_parameters_split_the_filters():
    """Along- and cross-track motion differ and the GNSS is 3x worse cross-track: the joined two-axis
    vehicle learns each axis's GNSS sigma2 within 30 %, and its axes no longer share one filter."""
    sc = load_scenario("tuning_two_axes").model_copy(update={"duration": 1200.0})
    run = join(sc, ("along", "cross"), seed=1)
    eng = Engine(AUTO)
    for sensor, sample in run.inputs:
        eng.feed(JOINED, sensor, sample)
    v = eng.vehicles[JOINED]
    gnss = [p.sigma2 for p in v.params.sensors["gnss"]]
    assert gnss[0] == pytest.approx(100.0, rel=0.3)
    assert gnss[1] == pytest.approx(900.0, rel=0.3)
    assert len(v.bank.groups) == 2
    report = v.params.report(JOINED, 0.0)
    assert isinstance(report.sensors["gnss"]["sigma2"].value, tuple)


def test_retunes_are_bumpless(monkeypatch):
    """A retune hands the filter new parameters between two samples: the state's mean is carried
    unchanged, and the next estimate moves no more than an update normally does."""
    carried = []
    original = Vehicle._retune

    def watched(self, *args, **kwargs):
        before = [f.x.copy() for f in self.bank.filters] if self.bank is not None else None
        out = original(self, *args, **kwargs)
        if before is not None:
            after = [f.x for f in self.bank.filters]
            names = self.bank.filters[0].model.states
            carried.append((before, after, names))
        return out

    monkeypatch.setattr(Vehicle, "_retune", watched)
    sc = load_scenario("tuning_three_position").model_copy(update={"duration": 600.0})
    outputs = _run(sc)[2]
    assert carried, "no retune happened"
    for before, after, _ in carried:
        for b, a in zip(before, after, strict=False):
            np.testing.assert_array_equal(b[: min(len(b), len(a))][:1], a[:1])   # the coordinate itself
    ests = [o for o in outputs if isinstance(o, Estimate)]
    retune_t = [o.t for o in outputs if isinstance(o, Event) and o.type == "retune"]
    steps = np.abs(np.diff([e.position[0] for e in ests]))
    times = np.array([e.t for e in ests])
    for t in retune_t:
        k = int(np.searchsorted(times, t))
        if 0 < k < len(steps):
            # against the steps around it (the first seconds' steps are large whatever the parameters)
            typical = np.median(np.r_[steps[max(0, k - 20):k], steps[k + 1:k + 21]])
            assert steps[k] < 20 * typical


def test_a_stepped_sigma_is_relearned():
    """The precise meter's sigma steps 30x at t = 1800 s: the jump is seen within 6 s (in the samples the
    gate leaves out, two or three of them, once they are final: the 2 s reorder window) and the sigma2 in
    use is within 30 % of the new value within 300 s (the correlation-accuracy formula needs 97 cells of
    1 s for +-20 % at 1 SE, 389 at 2 SE)."""
    sc = load_scenario("tuning_sigma_step").model_copy(update={"duration": 2200.0})
    _, eng, outputs = _run(sc)
    v = eng.vehicles["aircraft"]
    seen = [t for t, _, names in v.tuner.changes if "gnss" in names and t > 1800.0]
    assert seen and seen[0] < 1806.0
    reports = [o for o in outputs if isinstance(o, ParamReport) and o.t > 1800.0]
    hit = [r.t for r in reports if abs(r.sensors["gnss"]["sigma2"].value / 8.1e5 - 1.0) <= 0.3]
    assert hit and hit[0] - 1800.0 < 300.0


def test_snapshot_resumes_exactly():
    sc = load_scenario("tuning_two_position").model_copy(update={"duration": 700.0})
    sim = simulate(sc, seed=2)
    msgs = [m for m in sim.messages() if m.topic_kind == "sensor"]
    a = Engine(AUTO)
    cut = len(msgs) // 2
    for m in msgs[:cut]:
        a.feed(m.vehicle, m.sensor, m.payload)
    snap = json.loads(json.dumps(a.snapshot()))
    b = Engine(AUTO)
    b.restore(snap)
    for m in msgs[cut:]:
        oa = a.feed(m.vehicle, m.sensor, m.payload)
        ob = b.feed(m.vehicle, m.sensor, m.payload)
        assert repr(oa) == repr(ob)


def _obs(t, value, used=True, kind="position", sensor="s"):
    return Observation(sensor, kind, SensorSample(t, kind, value), (), ((0,),), used)


def test_left_out_samples_are_not_learned_from():
    """Samples the structure policy left out (a fault) never enter the statistics."""
    from adaptnav.models.params import MotionParams, SensorParams
    from adaptnav.models.state import ParamState

    params = ParamState.uniform(MotionParams(), 1).with_sensor("s", SensorParams(kind="position", sigma2=1e6), "prior")
    t = AutoTuner("v")
    rng = np.random.default_rng(1)
    for k in range(300):
        t.observe(_obs(float(k), (float(rng.normal(0, 30.0)),), used=False), params)
    assert not t.sets and not t.own.get("s")


def test_bad_input_never_breaks_the_tuner():
    """Huge, constant or wildly scaled values: no exception, and nothing non-finite in what it reports."""
    for values in (lambda k: 1e300 * (-1) ** k, lambda k: 5.0, lambda k: 1e-300 * k, lambda k: 1e15 * math.sin(k)):
        eng = Engine(AUTO)
        out = []
        for k in range(400):
            out += eng.feed("v", "p", SensorSample(float(k), "position", (values(k),)))
            out += eng.feed("v", "q", SensorSample(float(k) + 0.5, "position", (values(k) * 0.5,)))
        for o in out:
            if isinstance(o, ParamReport):
                for group in [o.motion, *o.sensors.values()]:
                    for pv in group.values():
                        vals = pv.value if isinstance(pv.value, tuple) else (pv.value,)
                        ses = pv.se if isinstance(pv.se, tuple) else (pv.se,)
                        assert all(math.isfinite(x) and x >= 0 for x in (*vals, *ses))
            if isinstance(o, Estimate):
                assert all(math.isfinite(x) and x >= 0 for x in o.var_position)


def test_a_frozen_output_is_not_learned_as_a_noiseless_sensor():
    """structure_stuck: radio2 repeats its last value from 600 to 1200 s. Its noise must not be learned
    from the repeats (sigma2 would go to zero and the filter would follow the frozen value)."""
    from adaptnav.config import EngineConfig
    from adaptnav.engine import Engine
    from adaptnav.sim import load_scenario, simulate
    from adaptnav.types import ParamReport

    sim = simulate(load_scenario("structure_stuck"), seed=1)
    engine = Engine(EngineConfig(tuning="auto"))
    learned = []
    for m in sim.messages():
        if m.topic_kind == "sensor" and m.t < 1200.0:
            learned += [o.sensors["radio2"]["sigma2"].value for o in engine.feed(m.vehicle, m.sensor, m.payload)
                        if isinstance(o, ParamReport) and "radio2" in o.sensors]
    values = [v if isinstance(v, float) else min(v) for v in learned]
    assert min(values) > 1e5  # the truth is 1e6; learning from the repeats took it to 1e-18
