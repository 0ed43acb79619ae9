"""Plain, JSON-able data of the fault-detection policy's state, and back (exactly: numbers are Python
floats, which JSON writes with every digit, and tuples come back as tuples)."""

from __future__ import annotations

from typing import Any

import numpy as np

from adaptnav.filters.kalman import FilterMark
from adaptnav.structure.detectors import cusum, stuck, window
from adaptnav.structure.pairs import PairMonitor, PairState, alarm_from_data, stream_from_data, stream_to_data
from adaptnav.structure.watch import SensorWatch, Signal
from adaptnav.types import Event, key_from_text, key_text


def _floats(xs: Any) -> tuple[float, ...]:
    return tuple(float(x) for x in xs)


def signal_to_data(s: Signal) -> dict:
    return {
        "scale": list(s.scale),
        "window": [list(s.window.squares), list(s.window.sums), list(s.window.times), s.window.above],
        "stuck": [None if s.stuck.last is None else list(s.stuck.last), s.stuck.run, s.stuck.since],
        "cusum": [list(part) for part in s.cusum],
        "period": s.period,
    }


def signal_from_data(d: dict) -> Signal:
    squares, sums, times, above = d["window"]
    last, run, since = d["stuck"]
    return Signal(
        _floats(d["scale"]),
        window.Window(_floats(squares), _floats(sums), _floats(times), bool(above)),
        stuck.Stuck(None if last is None else _floats(last), int(run), float(since)),
        cusum.Cusum(*(_floats(part) for part in d["cusum"])),
        float(d["period"]),
    )


def _event_from_data(d: list) -> Event:
    return Event(*d)


def watch_to_data(w: SensorWatch) -> dict:
    return {"name": w.name, "kind": w.kind, "axes": w.axes, "signal": signal_to_data(w.signal), **w.status()}


def watch_from_data(d: dict) -> SensorWatch:
    pending = d["pending"]
    return SensorWatch(
        name=d["name"], kind=d["kind"], axes=int(d["axes"]), signal=signal_from_data(d["signal"]),
        isolated=bool(d["isolated"]), cause=d["cause"], isolated_at=d["isolated_at"], agree_since=d["agree_since"],
        isolation_onset=d["isolation_onset"],
        pending=None if pending is None else (float(pending[0]), tuple(_event_from_data(e) for e in pending[1]),
                                              float(pending[2])),
        conflict=tuple(d["conflict"]), last_t=d["last_t"],
        conflict_nis=(float(d["conflict_nis"][0]), int(d["conflict_nis"][1])), pair_since=d["pair_since"],
        lone_alarm_t=d["lone_alarm_t"],
    )


def _mark_to_data(m: FilterMark) -> dict:
    return {"t": m.t, "x": m.x.tolist(), "P": m.P.tolist(), "Pinf": None if m.Pinf is None else m.Pinf.tolist(),
            "diffuse_rank": m.diffuse_rank, "unsymmetric": m.unsymmetric}


def _mark_from_data(d: dict, pair: PairMonitor) -> FilterMark:
    return FilterMark(d["t"], np.array(d["x"], dtype=float), np.array(d["P"], dtype=float),
                      None if d["Pinf"] is None else np.array(d["Pinf"], dtype=float),
                      int(d["diffuse_rank"]), int(d["unsymmetric"]), pair.model)


Saved = tuple[Signal | None, dict[tuple[str, str], PairState], PairState | None]
"""What a mark keeps: the sensor's own tests, its pairs and its conflict shadow."""


def _pair_state_to_data(p: PairState) -> dict:
    return {"filter": _mark_to_data(p.filter), "streams": [stream_to_data(s) for s in p.streams],
            "alarm": None if p.alarm is None else list(p.alarm)}


def _pair_state_from_data(d: dict, monitor: PairMonitor) -> PairState:
    a_stream, b_stream = (stream_from_data(s) for s in d["streams"])
    return PairState(_mark_from_data(d["filter"], monitor), (a_stream, b_stream),
                     None if d["alarm"] is None else alarm_from_data(d["alarm"]))


def saved_to_data(state: Saved) -> dict:
    signal, pairs, shadow = state
    return {"signal": None if signal is None else signal_to_data(signal),
            "pairs": {key_text(key): _pair_state_to_data(p) for key, p in pairs.items()},
            "shadow": None if shadow is None else _pair_state_to_data(shadow)}


def saved_from_data(d: dict, monitors: dict[tuple[str, str], PairMonitor], shadow: PairMonitor | None) -> Saved:
    pairs = {}
    for text, p in d["pairs"].items():
        key = key_from_text(text)
        pairs[key] = _pair_state_from_data(p, monitors[key])
    kept = None
    if d["shadow"] is not None and shadow is not None:
        kept = _pair_state_from_data(d["shadow"], shadow)
    return (None if d["signal"] is None else signal_from_data(d["signal"])), pairs, kept
