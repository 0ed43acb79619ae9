"""Snapshot and restore of the ``auto`` tuner as plain JSON-able data (for Engine.snapshot/restore):
a restored tuner continues exactly as the snapshotted one would have."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.tuning.channels import ChannelSet
from adaptnav.tuning.estimates import Learned
from adaptnav.tuning.grid import CellGrid
from adaptnav.tuning.jump import JumpWatch
from adaptnav.tuning.matching import InnovationMatching
from adaptnav.tuning.quanta import Quanta
from adaptnav.tuning.spectra import Channel
from adaptnav.tuning.start import OwnRateResiduals
from adaptnav.tuning.whittle import FitResult, Layout
from adaptnav.types import key_from_text, key_text

if TYPE_CHECKING:
    from adaptnav.tuning.auto import AutoTuner


def _fit_to_data(f: FitResult | None) -> dict | None:
    if f is None:
        return None
    return {"names": [list(k) for k in f.layout.names], "theta": f.theta.tolist(), "cov": f.cov.tolist(),
            "prior_sd": f.prior_sd.tolist(), "nll": f.nll, "iterations": f.iterations, "converged": f.converged,
            "ordinates": f.ordinates}


def _fit_from_data(d: dict | None) -> FitResult | None:
    if d is None:
        return None
    layout = Layout(tuple((a, b) for a, b in d["names"]))
    return FitResult(layout, np.array(d["theta"], dtype=float), np.array(d["cov"], dtype=float),
                     np.array(d["prior_sd"], dtype=float), float(d["nll"]), int(d["iterations"]),
                     bool(d["converged"]), float(d["ordinates"]))


def _origin_to_data(origin: tuple) -> list:
    values, source = origin
    return [[p.model_dump() for p in values], source]


def _origin_from_data(owner: str, d: list) -> tuple:
    cls = MotionParams if owner == "motion" else SensorParams
    return tuple(cls.model_validate(p) for p in d[0]), d[1]


def snapshot_auto(t: AutoTuner) -> dict:
    return {
        "axes": t.axes,
        "grid": None if t.grid is None else t.grid.snapshot(),
        "sets": {k: {"channels": [list(c) for c in cs.channels], "T": cs.T, "state": cs.snapshot()}
                 for k, cs in t.sets.items()},
        "origin": {owner: _origin_to_data(o) for owner, o in t.origin.items()},
        "hints": t.hints,
        "carried": [{key_text(k): list(v) for k, v in c.items()} for c in t.carried],
        "fits": [_fit_to_data(f) for f in t.fits],
        "structure": t.structure, "selected_at": t._selected_at,
        "guesses": {k: list(v) for k, v in t.guesses.items()},
        "matching": {k: m.snapshot() for k, m in t.matching.items()},
        "own": {k: [o.order, o.snapshot()] for k, o in t.own.items()},
        "last_t": t._last_t, "cells": t._cells, "next_fit": t._next_fit, "early": t._early,
        "change": t._change, "due": t._due, "policy": t.policy.snapshot(),
        "changes": [list(c) for c in t.changes], "t_now": t._t_now, "apart": t._apart,
        "jumps": {k: w.snapshot() for k, w in t.jumps.items()},
        "jump": None if t._jump is None else [t._jump[0], list(t._jump[1]), t._jump[2]],
        "seen_t": t._seen_t,
        "last_value": {k: list(v) for k, v in t._last_value.items()},
        "limits": {str(a): [[list(k), list(v)] for k, v in lim.items()] for a, lim in t._limits.items()},
        "quanta": t.quanta.snapshot(),
    }


def restore_auto(t: AutoTuner, snap: dict) -> None:
    if not snap:
        return
    t.axes = int(snap["axes"])
    t.grid = None
    if snap["grid"] is not None:
        t.grid = CellGrid(t.axes, t._on_cell)
        t.grid.restore(snap["grid"])
    st = t.settings
    t.sets = {}
    for k, d in snap["sets"].items():
        channels = tuple(Channel(c[0], c[1], float(c[2]), float(c[3]), float(c[4])) for c in d["channels"])
        cs = ChannelSet(channels, float(d["T"]), t.axes, st.memory, st.change_ratio, st.change_threshold,
                        st.change_reference_cells)
        cs.restore(d["state"])
        t.sets[k] = cs
    t.origin = {owner: _origin_from_data(owner, o) for owner, o in snap["origin"].items()}
    t.hints = {k: list(v) for k, v in snap["hints"].items()}
    t.carried = [{key_from_text(k): (float(v[0]), float(v[1])) for k, v in c.items()} for c in snap["carried"]]
    t.fits = [_fit_from_data(f) for f in snap["fits"]]
    t.structure = [list(x) for x in snap["structure"]]
    t._selected_at = int(snap["selected_at"])
    t.guesses = {k: (float(v[0]), float(v[1])) for k, v in snap["guesses"].items()}
    t.matching = {}
    for k, m in snap["matching"].items():
        im = InnovationMatching(t.axes)
        im.restore(m)
        t.matching[k] = im
    t.own = {}
    for k, (order, o) in snap["own"].items():
        res = OwnRateResiduals("position" if order == 2 else "velocity", t.axes)
        res.restore(o)
        t.own[k] = res
    t._last_t = {k: float(v) for k, v in snap["last_t"].items()}
    t._cells, t._next_fit, t._early = int(snap["cells"]), int(snap["next_fit"]), int(snap["early"])
    t._change, t._due = snap["change"], bool(snap["due"])
    t.changes = [(float(a), float(b), tuple(c)) for a, b, c in snap["changes"]]
    t._t_now = float(snap["t_now"])
    t._apart = bool(snap["apart"])
    t.jumps = {}
    for k, w_snap in snap["jumps"].items():
        w = JumpWatch()
        w.restore(w_snap)
        t.jumps[k] = w
    j = snap["jump"]
    t._jump = None if j is None else (j[0], [float(x) for x in j[1]], int(j[2]))
    t._seen_t = {k: float(v) for k, v in snap.get("seen_t", {}).items()}
    t._last_value = {k: tuple(float(x) for x in v) for k, v in snap.get("last_value", {}).items()}
    t._limits = {int(a): {(k[0], k[1]): Learned(*v) for k, v in lim} for a, lim in snap["limits"].items()}
    t.policy.restore(snap["policy"])
    t.quanta = Quanta(t.axes)
    t.quanta.restore(snap.get("quanta", {}))
