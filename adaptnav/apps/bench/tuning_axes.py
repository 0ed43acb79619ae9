"""Per-axis runs: one simulated vehicle per axis, joined into one vehicle with several axes.

The simulator gives one set of true parameters per vehicle. A scenario of :data:`MERGED_AXES
<adaptnav.apps.bench.tuning_runs.MERGED_AXES>` therefore simulates each axis as a one-axis vehicle with
the same sensors and schedule (along-track and cross-track motion differ, a sensor is worse on one
axis); the samples of equal sensor and time are joined into one two-axis sample of one vehicle. The
ideal filter runs on each axis's own vehicle with its true parameters; adaptnav and the peers see only
the joined vehicle and must find that its axes differ.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from adaptnav.sim import Scenario, simulate
from adaptnav.sim.timeline import NS
from adaptnav.types import Estimate, SensorSample

JOINED = "vehicle"
"""The name of the joined vehicle."""


@dataclass
class JoinedRun:
    """One simulation joined: the inputs of the joined vehicle and the truth per axis."""

    inputs: list[tuple[str, SensorSample]]
    kinds: dict[str, str]
    truth_t_ns: np.ndarray
    truth: np.ndarray
    """(time, axis) true positions at ``truth_t_ns``."""
    per_axis: Any
    """The simulation of the one-axis vehicles."""


def join(scenario: Scenario, axes: Sequence[str], seed: int) -> JoinedRun:
    """Simulate ``scenario`` and join its vehicles ``axes`` (in that order) into one vehicle."""
    sim = simulate(scenario, seed=seed)
    runs = [sim.vehicles[a] for a in axes]
    kinds = dict(runs[0].kinds)
    inputs: list[tuple[int, str, SensorSample]] = []
    for sensor, kind in kinds.items():
        outs = [r.sensors[sensor] for r in runs]
        t_ns = outs[0].t_ns
        if any(o.t_ns.size != t_ns.size or np.any(o.t_ns != t_ns) for o in outs):
            raise ValueError(f"sensor {sensor}: the axes' vehicles must share its schedule")
        values = np.stack([o.value[:, 0] for o in outs], axis=1)
        for k in range(t_ns.size):
            inputs.append((int(t_ns[k]), sensor, SensorSample(t_ns[k] / NS, kind, tuple(values[k].tolist()))))
    inputs.sort(key=lambda x: (x[0], x[1]))
    tr = [r.truth for r in runs]
    return JoinedRun([(s, x) for _, s, x in inputs], kinds, tr[0].t_ns,
                     np.stack([t.position[:, 0] for t in tr], axis=1), sim)


@dataclass
class AxisScores:
    """Per contender: per-run sums of squared position errors over the whole run and its steady part,
    and the normalised errors for the calibration."""

    sse: dict[str, list[tuple[float, int, float, int]]] = field(default_factory=dict)
    nees: dict[str, list[float]] = field(default_factory=dict)
    inside: dict[str, list[float]] = field(default_factory=dict)


def paired_errors(estimates: Sequence[Estimate], t_ns: np.ndarray, truth: np.ndarray, axis: int | None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times, position errors, predicted variances) of ``estimates`` against the truth at ``t_ns``: all
    axes of a joined vehicle (``axis`` None), or one one-axis vehicle's against truth column ``axis``."""
    t = np.array([e.t for e in estimates])
    i = np.clip(np.searchsorted(t_ns, np.rint(t * NS).astype(np.int64)), 0, t_ns.size - 1)
    pos = np.array([e.position for e in estimates], dtype=float)
    var = np.array([e.var_position for e in estimates], dtype=float)
    if axis is not None:
        pos, var = pos[:, :1], var[:, :1]
        return t, pos - truth[i][:, axis:axis + 1], var
    return t, pos - truth[i], var


def run_joined(scenario: Scenario, axes: Sequence[str], seeds: Sequence[int], feeders: dict[str, Any],
               ideal: Any, learning: float) -> AxisScores:
    """Feed each contender (``feeders``: name -> build(setup-like) returning a feeder) the joined vehicle,
    the ideal (``ideal``: build(setup) of one-axis vehicles) the per-axis vehicles; collect errors."""
    from adaptnav.apps.bench.harness import RunSetup

    scores = AxisScores()
    for seed in seeds:
        run = join(scenario, axes, seed)
        sim = run.per_axis
        setup = RunSetup(scenario, seed, sim, sim.engine_config(),
                         {v: dict(r.kinds) for v, r in sim.vehicles.items()},
                         {v: len(r.axes) for v, r in sim.vehicles.items()})
        joined = RunSetup(scenario, seed, sim, sim.engine_config(), {JOINED: run.kinds}, {JOINED: len(axes)})
        # the ideal: each axis on its own vehicle
        ref = ideal(setup)
        per_axis: list[list[Estimate]] = [[] for _ in axes]
        for m in sim.messages():
            if m.topic_kind == "sensor" and m.vehicle in axes:
                for o in ref.feed(m.vehicle, m.sensor, m.payload):
                    if type(o) is Estimate:
                        per_axis[list(axes).index(m.vehicle)].append(o)
        parts = [paired_errors(per_axis[a], run.truth_t_ns, run.truth, a) for a in range(len(axes))]
        t = parts[0][0]
        err = np.concatenate([p[1] for p in parts], axis=1)
        var = np.concatenate([p[2] for p in parts], axis=1)
        _score(scores, "ideal", t, err, var, learning)
        for name, build in feeders.items():
            f = build(joined)
            ests = []
            for sensor, sample in run.inputs:
                for o in f.feed(JOINED, sensor, sample):
                    if type(o) is Estimate:
                        ests.append(o)
            finish = getattr(f, "finish", None)
            if finish is not None:
                ests += [o for o in finish() if type(o) is Estimate]
            t, err, var = paired_errors(ests, run.truth_t_ns, run.truth, None)
            _score(scores, name, t, err, var, learning)
    return scores


def _score(scores: AxisScores, name: str, t: np.ndarray, err: np.ndarray, var: np.ndarray, learning: float) -> None:
    steady = t >= learning
    e2 = err * err
    scores.sse.setdefault(name, []).append((float(e2.sum()), int(e2.size), float(e2[steady].sum()),
                                            int(e2[steady].size)))
    ok = var > 0.0
    z = np.where(ok, e2 / np.where(ok, var, 1.0), np.nan)
    scores.nees.setdefault(name, []).append(float(np.nanmean(z)))
    scores.inside.setdefault(name, []).append(float(np.nanmean(z < 4.0)))


def efficiency(scores: AxisScores, name: str, part: int) -> tuple[float, float]:
    """(efficiency, SE) of a contender over the whole runs (``part`` 0) or their steady parts (2)."""
    from adaptnav.evaluation.scoring import ratio_with_se

    ref = scores.sse["ideal"]
    mine = scores.sse[name]
    num = [r[part] / max(r[part + 1], 1) for r in ref]
    den = [m[part] / max(m[part + 1], 1) for m in mine]
    if not all(math.isfinite(d) and d > 0 for d in den):
        return 0.0, float("nan")
    return ratio_with_se(num, den)
