"""The reorder history: late samples taken in their time order from states kept for the window, or
from the checkpoint before them; memory that grows with samples, not with states."""

import json

import numpy as np

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.filters.history import Entry, ReorderHistory
from adaptnav.models import SensorParams
from adaptnav.types import Estimate, SensorSample

SENSORS = {"p": SensorParams(kind="position", sigma2=1e4),
           "v": SensorParams(kind="velocity", sigma2=0.01, B2=0.01, gamma=1e-3),
           "q": SensorParams(kind="position", sigma2=1e2)}
CONFIG = EngineConfig(structure="fdi", reorder_window=1.0, sensors=SENSORS)


def _stream(n=2000):
    """p and v alternately every 0.1 s; q, a sparse fix, every 30 s."""
    rng = np.random.default_rng(3)
    out = []
    for k in range(n):
        t = 0.1 * k
        sensor, kind = ("p", "position") if k % 2 == 0 else ("v", "velocity")
        if k % 300 == 5:
            sensor, kind = "q", "position"
        out.append((sensor, SensorSample(t, kind, (float(rng.normal()) + (0.0 if kind == "velocity" else t),))))
    return out


def _estimates(outputs):
    return [o for o in outputs if isinstance(o, Estimate)]


def test_a_sample_late_by_more_than_the_window_is_taken_in_its_time_order_from_a_checkpoint():
    stream = _stream()
    in_order = Engine(CONFIG)
    by_t = {x.t: _estimates(in_order.feed("v1", s, x))[0] for s, x in stream}
    shuffled = list(stream)
    (fix,) = [i for i, (s, x) in enumerate(stream) if s == "q" and 90.0 < x.t < 91.0]
    shuffled.insert(fix + 200, shuffled.pop(fix))  # 20 s late: beyond the 1 s window, within the lookback
    late = Engine(CONFIG)
    assert late.vehicles == {} and late.config.structure_settings.lookback > 20.0
    for s, x in shuffled:
        (est,) = _estimates(late.feed("v1", s, x))
        if x.t == stream[fix][1].t:
            assert est.position == by_t[x.t].position
    f_in, f_late = in_order.vehicles["v1"].bank.filters[0], late.vehicles["v1"].bank.filters[0]
    np.testing.assert_array_equal(f_in.x, f_late.x)
    np.testing.assert_array_equal(f_in.P, f_late.P)


def test_only_the_window_and_the_checkpoints_keep_states():
    engine = Engine(CONFIG)
    for s, x in _stream():
        engine.feed("v1", s, x)
    history = engine.vehicles["v1"].history
    marked = sum(e.mark is not None for e in history.entries)
    checkpoints = sum(e.full is not None for e in history.entries)
    span = history.entries[-1].t - history.entries[0].t
    assert len(history.entries) > 250 and span > 25.0
    assert marked <= 11 and span - 1 <= checkpoints <= span + 2  # 1 s of states, a checkpoint a second


def test_a_snapshot_without_history_is_small_and_resumes_all_but_going_back():
    engine = Engine(CONFIG.model_copy(update={"structure": "gate", "reorder_window": 30.0}))
    stream = _stream()
    for s, x in stream[:1500]:
        engine.feed("v1", s, x)
    full, lean = engine.snapshot(), engine.snapshot(history=False)
    assert len(json.dumps(lean)) * 5 < len(json.dumps(full))
    resumed = Engine(engine.config)
    resumed.restore(json.loads(json.dumps(lean)))
    for s, x in stream[1500:]:
        a, b = _estimates(engine.feed("v1", s, x)), _estimates(resumed.feed("v1", s, x))
        assert a[0].position == b[0].position and a[0].var_position == b[0].var_position


def test_entries_beyond_the_limit_become_final_sooner():
    history = ReorderHistory(window=1.0, lookback=1e9, max_entries=100)
    final = []
    for k in range(1000):
        entry = Entry(float(k), "p", SensorSample(float(k), "position", (0.0,)), ("state",))
        if history.wants_checkpoint(entry.t):
            entry.full = ("whole state",)
        final += history.record(entry)
    assert len(history.entries) <= 100 and len(final) >= 900
    assert [e.t for e in final] == sorted(e.t for e in final)
