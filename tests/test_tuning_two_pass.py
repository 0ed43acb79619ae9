"""``adaptnav replay --two-pass``: the offline "full use of information" bound (§12.2)."""

from __future__ import annotations

import numpy as np

from adaptnav.apps.replay import replay
from adaptnav.apps.simulate import write_simulation
from adaptnav.apps.two_pass import TwoPassEngine, two_pass_replay
from adaptnav.config import EngineConfig
from adaptnav.io.mcap.recording import RecordingWriter, read_recording
from adaptnav.sim import load_scenario, simulate
from adaptnav.types import Estimate, ParamReport
from adaptnav.wire.keys import parse_topic
from adaptnav.wire.schema import decode_estimate, decode_params


def _sse(path, truth):
    se, n, sources = 0.0, 0, set()
    for m in read_recording(path):
        p = parse_topic(m.topic)
        if p is None:
            continue
        if p.kind == "estimate":
            e = decode_estimate(m.data, p.vehicle)
            se += float(((np.array(e.position) - truth[e.t]) ** 2).sum())
            n += 1
        elif p.kind == "params":
            sources.add(decode_params(m.data, p.vehicle).source)
    return se, n, sources


def test_two_pass_replay_refilters_each_stretch_with_what_it_learned(tmp_path):
    """A sigma stepping 30x: the first pass finds the stretches and their parameters; the second pass
    filters every sample (one estimate each) with them from the start and beats the single pass, which
    loses at the start and at the step until it has re-learned."""
    sc = load_scenario("tuning_sigma_step").model_copy(update={"duration": 2400.0})
    sim = simulate(sc, seed=1)
    rec = tmp_path / "in.mcap"
    with RecordingWriter(rec) as w:
        write_simulation(sim, w)
    replay(rec, tmp_path / "one.mcap", EngineConfig(tuning="auto"))
    stats = two_pass_replay(rec, tmp_path / "two.mcap")
    assert stats.stretches["adaptnav/aircraft"] >= 2
    truth = {m.t: np.array(m.payload.position) for m in sim.messages() if m.topic_kind == "truth"}
    one, n_one, _ = _sse(tmp_path / "one.mcap", truth)
    two, n_two, sources = _sse(tmp_path / "two.mcap", truth)
    assert n_one == n_two == sim.n_samples
    assert two < one
    assert "learned" in sources or "mixed" in sources


def test_engine_level_two_pass_matches_the_recording_path():
    """The benchmark's in-memory two passes give one estimate per sample, like the replay."""
    sc = load_scenario("tuning_three_position").model_copy(update={"duration": 300.0})
    sim = simulate(sc, seed=2)
    tp = TwoPassEngine(EngineConfig())
    n = 0
    for m in sim.messages():
        if m.topic_kind == "sensor":
            assert tp.feed(m.vehicle, m.sensor, m.payload) == []
            n += 1
    out = tp.finish()
    assert sum(isinstance(o, Estimate) for o in out) == n
    assert any(isinstance(o, ParamReport) and o.source != "prior" for o in out)
