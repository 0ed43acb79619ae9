"""Snapshots of a vehicle as plain, JSON-able data, and their restoration.

A snapshot holds everything a vehicle knows: its sensors and their timing, the parameters in use with
their standard errors, the filters (means, covariances, diffuse parts), the reorder history with the
states kept to go back to, the roles' own state (structure policy, tuner, accuracy indicator) and the
output counters. Numbers are Python floats, which JSON writes with enough digits to read them back
exactly: a vehicle restored from a snapshot gives bit-identical outputs to the one it was taken of.

A snapshot is read back as untrusted data (a file on disk may be damaged or edited): restoring
checks what the filters would run on, every mean and covariance of the filters and of the states kept
to go back to, against the model (:func:`check_state`: shapes, finite numbers, covariances symmetric
and positive semi-definite), and the last estimate and ``seq``; anything else that does not fit fails
in the roles' own restoration. Any failure raises (ValueError for what the checks find), so that
the caller can start that vehicle afresh instead.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from adaptnav.filters.bank import FilterBank
from adaptnav.filters.history import Entry
from adaptnav.filters.kalman import FilterMark, UpdateResult
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import ParamState
from adaptnav.structure.presence import Presence
from adaptnav.tuning.seam import ParamProposal
from adaptnav.types import Estimate, SensorSample, key_from_text, key_text

if TYPE_CHECKING:
    from adaptnav.vehicle import Vehicle

SNAPSHOT_VERSION = 1


def _array(a: np.ndarray | None) -> list | None:
    return None if a is None else a.tolist()


# ---------------------------------------------------------------- parameters


def params_to_data(p: ParamState) -> dict:
    return {
        "motion": [m.model_dump() for m in p.motion],
        "sensors": {name: [s.model_dump() for s in per_axis] for name, per_axis in p.sensors.items()},
        "se": {key_text(k): list(v) for k, v in p.se.items()},
        "n": {key_text(k): v for k, v in p.n.items()},
        "sources": dict(p.sources),
    }


def params_from_data(d: dict) -> ParamState:
    return ParamState(
        motion=tuple(MotionParams.model_validate(m) for m in d["motion"]),
        sensors={name: tuple(SensorParams.model_validate(s) for s in per_axis)
                 for name, per_axis in d["sensors"].items()},
        se={key_from_text(k): tuple(v) for k, v in d["se"].items()},
        n={key_from_text(k): int(v) for k, v in d["n"].items()},
        sources=dict(d["sources"]),
    )


def _proposal_to_data(p: ParamProposal | None) -> dict | None:
    if p is None:
        return None
    return {
        "motion": None if p.motion is None else [m.model_dump() for m in p.motion],
        "sensors": None if p.sensors is None else {k: [s.model_dump() for s in v] for k, v in p.sensors.items()},
        "se": None if p.se is None else {key_text(k): list(v) for k, v in p.se.items()},
        "n": None if p.n is None else {key_text(k): v for k, v in p.n.items()},
        "reason": p.reason, "evidence": p.evidence,
    }


def _proposal_from_data(d: dict | None) -> ParamProposal | None:
    if d is None:
        return None
    return ParamProposal(
        motion=None if d["motion"] is None else tuple(MotionParams.model_validate(m) for m in d["motion"]),
        sensors=None if d["sensors"] is None else {
            k: tuple(SensorParams.model_validate(s) for s in v) for k, v in d["sensors"].items()},
        se=None if d["se"] is None else {key_from_text(k): tuple(v) for k, v in d["se"].items()},
        n=None if d["n"] is None else {key_from_text(k): int(v) for k, v in d["n"].items()},
        reason=d["reason"], evidence=d["evidence"],
    )


# ---------------------------------------------------------------- history


def _mark_to_data(m: FilterMark) -> dict:
    return {"t": m.t, "x": m.x.tolist(), "P": m.P.tolist(), "Pinf": _array(m.Pinf),
            "diffuse_rank": m.diffuse_rank, "unsymmetric": m.unsymmetric}


def _mark_from_data(d: dict, bank: FilterBank, group: int) -> FilterMark:
    return FilterMark(d["t"], np.array(d["x"], dtype=float), np.array(d["P"], dtype=float),
                      None if d["Pinf"] is None else np.array(d["Pinf"], dtype=float),
                      int(d["diffuse_rank"]), int(d["unsymmetric"]), bank.filters[group].model)


def _result_to_data(r: UpdateResult) -> list:
    return [r.innovation.tolist(), r.variance, r.gain.tolist(), r.applied, r.diffuse, r.worst]


def _result_from_data(d: list) -> UpdateResult:
    innovation, variance, gain, applied, diffuse, worst = d
    return UpdateResult(np.array(innovation, dtype=float), float(variance), np.array(gain, dtype=float),
                        bool(applied), bool(diffuse), float(worst))


def sample_to_data(s: SensorSample) -> list:
    return [s.t, s.kind, list(s.value), s.seq, None if s.std is None else list(s.std)]


def sample_from_data(d: list) -> SensorSample:
    t, kind, value, seq, std = d
    return SensorSample(float(t), kind, tuple(float(x) for x in value), seq,
                        None if std is None else tuple(float(x) for x in std))


def _entry_to_data(e: Entry) -> dict:
    data: dict[str, Any] = {"t": e.t, "sensor": e.sensor, "sample": sample_to_data(e.sample)}
    if e.mark is not None:
        marks, timing, policy_mark = e.mark
        data["mark"] = {"filters": [_mark_to_data(m) for m in marks], "timing": list(timing),
                        "policy": policy_mark}
    if e.full is not None:
        marks, timings, policy_marks = e.full
        data["full"] = {"filters": [_mark_to_data(m) for m in marks],
                        "timings": {name: list(timing) for name, timing in timings.items()},
                        "policies": policy_marks}
    if e.result is not None:
        results, used = e.result
        data["result"] = {"results": [_result_to_data(r) for r in results], "used": used}
    return data


def _entry_from_data(d: dict, bank: FilterBank) -> Entry:
    mark = None
    if "mark" in d:
        m = d["mark"]
        marks = tuple(_mark_from_data(f, bank, i) for i, f in enumerate(m["filters"]))
        mark = (marks, tuple(m["timing"]), m["policy"])
    entry = Entry(float(d["t"]), d["sensor"], sample_from_data(d["sample"]), mark)
    if "full" in d:
        f = d["full"]
        entry.full = (tuple(_mark_from_data(m, bank, i) for i, m in enumerate(f["filters"])),
                      {name: tuple(timing) for name, timing in f["timings"].items()}, f["policies"])
    if "result" in d:
        entry.result = (tuple(_result_from_data(r) for r in d["result"]["results"]), bool(d["result"]["used"]))
    return entry


# ---------------------------------------------------------------- estimates


def _estimate_to_data(e: Estimate | None) -> dict | None:
    if e is None:
        return None
    return {"t": e.t, "seq": e.seq, "position": list(e.position), "velocity": list(e.velocity),
            "var_position": list(e.var_position), "var_velocity": list(e.var_velocity),
            "sensors": list(e.sensors), "mode": str(e.mode), "extras": e.extras}


def _estimate_from_data(vehicle: str, d: dict | None) -> Estimate | None:
    if d is None:
        return None
    return Estimate(vehicle, d["t"], d["seq"], tuple(d["position"]), tuple(d["velocity"]), tuple(d["var_position"]),
                    tuple(d["var_velocity"]), tuple(d["sensors"]), d["mode"], d["extras"])


# ---------------------------------------------------------------- checks

_PSD_TOLERANCE = 1e-9
"""Relative to a covariance's largest magnitude: how negative an eigenvalue or a variance may be from
rounding alone."""


def check_state(what: str, x: np.ndarray, P: np.ndarray, Pinf: np.ndarray | None, n: int, signals: int) -> None:
    """Raise ValueError unless ``x`` (n x signals), ``P`` and ``Pinf`` (n x n) fit the model and are
    finite, and the covariances are symmetric and positive semi-definite (within rounding)."""
    if x.shape != (n, signals):
        raise ValueError(f"{what}: x has shape {x.shape}, the model needs {(n, signals)}")
    if not np.isfinite(x).all():
        raise ValueError(f"{what}: x is not finite")
    for name, m in (("P", P), ("Pinf", Pinf)):
        if m is None:
            continue
        if m.shape != (n, n):
            raise ValueError(f"{what}: {name} has shape {m.shape}, the model needs {(n, n)}")
        if not np.isfinite(m).all():
            raise ValueError(f"{what}: {name} is not finite")
        scale = float(np.abs(m).max()) if m.size else 0.0
        tolerance = _PSD_TOLERANCE * max(scale, 1e-300)
        if not np.allclose(m, m.T, rtol=0.0, atol=1e3 * tolerance):
            raise ValueError(f"{what}: {name} is not symmetric")
        if m.size and float(np.diag(m).min()) < -tolerance:
            raise ValueError(f"{what}: {name} has a negative variance")
        if m.size and float(np.linalg.eigvalsh(0.5 * (m + m.T)).min()) < -1e3 * tolerance:
            raise ValueError(f"{what}: {name} is not positive semi-definite")


def _check_bank(v: Vehicle) -> None:
    """Every filter of ``v`` and every filter state its history keeps fit their models (:func:`check_state`)."""
    bank = v.bank
    assert bank is not None
    sizes = [(f.model.n, len(group)) for f, group in zip(bank.filters, bank.groups, strict=True)]
    for i, f in enumerate(bank.filters):
        if f.t is not None and not np.isfinite(f.t):
            raise ValueError(f"filter {i}: t is not finite")
        check_state(f"filter {i}", f.x, f.P, f.Pinf, *sizes[i])
    for e in v.history.entries:
        if not np.isfinite(e.t):
            raise ValueError("a kept state's t is not finite")
        for marks in (e.mark[0] if e.mark is not None else (), e.full[0] if e.full is not None else ()):
            if len(marks) > len(sizes):
                raise ValueError(f"a kept state has {len(marks)} filters, the bank {len(sizes)}")
            for i, m in enumerate(marks):
                check_state(f"kept state at t={e.t:g}, filter {i}", m.x, m.P, m.Pinf, *sizes[i])


def _check_estimate(e: Estimate | None, n_axes: int) -> None:
    if e is None:
        return
    if type(e.seq) is not int or e.seq < 0:
        raise ValueError(f"last estimate: seq {e.seq!r}")
    for name in ("position", "velocity", "var_position", "var_velocity"):
        values = getattr(e, name)
        if len(values) != n_axes or not all(type(x) in (int, float) and np.isfinite(x) for x in values):
            raise ValueError(f"last estimate: {name} is not {n_axes} finite numbers")
        if name.startswith("var") and min(values) < 0:
            raise ValueError(f"last estimate: {name} is negative")


# ---------------------------------------------------------------- vehicles


def snapshot_vehicle(v: Vehicle, history: bool = True) -> dict:
    """Plain data of everything ``v`` knows; without ``history``, the samples kept to go back to are
    left out (a restored vehicle then takes a late sample at the current time, and its tuner does
    not see the samples that were not final yet)."""
    return {
        "version": SNAPSHOT_VERSION,
        "name": v.name,
        "axes": v.n_axes,
        "presence": v.presence.snapshot(),
        "params": params_to_data(v.params),
        "bank": None if v.bank is None else v.bank.snapshot(),
        "history": {
            "floor": v.history.floor if history or v.bank is None or v.bank.t is None
            else max(v.history.floor, v.bank.t),
            "entries": [_entry_to_data(e) for e in v.history.entries] if history else [],
        },
        "seq": v.seq,
        "last_estimate": _estimate_to_data(v.last_estimate),
        "next_params_t": v._next_params_t,
        "proposal": _proposal_to_data(v._proposal),
        "policy": v.policy.snapshot(),
        "tuner": v.tuner.snapshot(),
        "indicator": v.indicator.snapshot(),
    }


def restore_vehicle(v: Vehicle, snap: dict) -> None:
    """Load a :func:`snapshot_vehicle` into a new vehicle of the same name and axis count; raises
    (ValueError for what the checks find, see the module docstring) if it is damaged or does not fit."""
    if snap.get("version") != SNAPSHOT_VERSION:
        raise ValueError(f"snapshot version {snap.get('version')!r}, expected {SNAPSHOT_VERSION}")
    if snap["name"] != v.name or snap["axes"] != v.n_axes:
        raise ValueError(f"snapshot of {snap['name']} ({snap['axes']} axes) does not fit {v.name} ({v.n_axes})")
    v.presence = Presence.from_snapshot(snap["presence"])
    v.params = params_from_data(snap["params"])
    if snap["bank"] is not None:
        v.bank = FilterBank(v.params)
        v.bank.restore(snap["bank"], v.params)
        v.history.restore([_entry_from_data(e, v.bank) for e in snap["history"]["entries"]],
                          float(snap["history"]["floor"]))
    else:
        v.history.floor = float(snap["history"]["floor"])
    if v.bank is not None:
        _check_bank(v)
    if type(snap["seq"]) is not int or snap["seq"] < 0:
        raise ValueError(f"seq {snap['seq']!r} is not a count")
    v.seq = snap["seq"]
    v.last_estimate = _estimate_from_data(v.name, snap["last_estimate"])
    _check_estimate(v.last_estimate, v.n_axes)
    v._next_params_t = snap["next_params_t"]
    v._proposal = _proposal_from_data(snap["proposal"])
    v.policy.restore(snap["policy"])
    v.tuner.restore(snap["tuner"])
    v.indicator.restore(snap["indicator"])
