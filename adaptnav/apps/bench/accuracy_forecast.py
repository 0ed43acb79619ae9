"""``adaptnav bench accuracy``, part 2: the tolerance forecast, predicted against actual crossing time,
and fixes taken when the indicator calls for them (book section 12.6, use case 3; scenario 11).

Method (printed with the figures): the scenario ``accuracy_fix_on_demand`` (two vehicles dead
reckoning on a velocity meter from a start known to 50 m: ``book``, the (12.23) example, sigma = 1,
B = 0.1 m/s, whose crossing of sigma0 = 300 m the formula puts at t* = 2908 s; ``route``, on which sigma
and B double between 1800 and 5400 s) is simulated ``runs`` times.

* Open loop (no fix is used): adaptnav's honest indicator with tolerance sigma0 forecasts, at the times
  listed, when the predicted RMS error will reach sigma0; the actual crossing is the first time the RMS
  error over the runs (the ensemble RMS at each sample time) reaches sigma0, with its SE from the
  spread of the crossing over bootstrap resamples of the runs. The indicator's own alarm time (its
  ``alarm`` event, code ``tolerance``) is reported too, with the configured parameters and with
  emulated learned ones (:mod:`.accuracy_contenders`), which follow the route's changes.
* Closed loop: the fixes (10 m rms, one available every 10 s) are given to the estimator only while
  its tolerance alarm is raised; reported are the fixes used per run and the largest ensemble RMS
  error over the run against sigma0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from adaptnav.apps.bench import harness as h
from adaptnav.apps.bench.accuracy_contenders import EmulatedLearning, LearningSchedule, with_accuracy
from adaptnav.engine import Engine
from adaptnav.settings.accuracy import AccuracySettings
from adaptnav.sim import simulate
from adaptnav.sim.timeline import NS
from adaptnav.types import Code, Estimate, Event, EventType

SCENARIO = "accuracy_fix_on_demand"
FIX = "fix"
SIGMA0 = 300.0
FORECAST_AT = (10.0, 600.0, 1500.0, 2400.0)
BOOK_T_STAR = 2908.0
"""(12.23) with the scenario's ``book`` vehicle: sigma = 1, B = 0.1 m/s, C0 = 50 m, sigma0 = 300 m."""
BOOTSTRAP = 200


@dataclass
class VehicleForecast:
    vehicle: str
    predicted: dict[float, list[float]] = field(default_factory=dict)
    """forecast time -> predicted crossing time per run."""
    alarm: list[float] = field(default_factory=list)
    alarm_learned: list[float] = field(default_factory=list)
    actual: float = math.nan
    actual_se: float = math.nan
    fixes: list[int] = field(default_factory=list)
    closed_rms_max: float = math.nan
    closed_over: float = math.nan
    """Share of the run with the ensemble RMS error above sigma0, closed loop."""


def _settings() -> AccuracySettings:
    return AccuracySettings(tolerance=SIGMA0)


def _first_crossing(t: np.ndarray, ms: np.ndarray, target: float) -> float:
    over = np.flatnonzero(ms >= target)
    return float(t[over[0]]) if over.size else math.nan


def _open_loop(feeder, sim, vehicles: Sequence[str]) -> tuple[dict, dict, dict]:
    """Feed every sample but the fixes; per vehicle: estimate errors^2 by time (ns), forecasts, alarm."""
    err2: dict[str, dict[int, float]] = {v: {} for v in vehicles}
    forecasts: dict[str, dict[float, float]] = {v: {} for v in vehicles}
    alarm: dict[str, float] = {}
    truth = {v: {int(k): float(p[0]) for k, p in zip(run.truth.t_ns, run.truth.position, strict=True)}
             for v, run in sim.vehicles.items()}
    pending = {v: list(FORECAST_AT) for v in vehicles}
    for m in sim.messages():
        if m.topic_kind != "sensor" or m.sensor == FIX:
            continue
        for o in feeder.feed(m.vehicle, m.sensor, m.payload):
            if isinstance(o, Estimate):
                k = round(o.t * NS)
                if k in truth[o.vehicle]:
                    err2[o.vehicle][k] = (o.position[0] - truth[o.vehicle][k]) ** 2
                due = pending[o.vehicle]
                tt = (o.extras or {}).get("time_to_tolerance")
                if due and o.t >= due[0] and o.mode != "initializing":
                    at = due.pop(0)
                    if tt and tt[0] is not None:
                        forecasts[o.vehicle][at] = o.t + tt[0]
            elif isinstance(o, Event) and o.code == Code.TOLERANCE and o.type == EventType.ALARM:
                alarm.setdefault(o.vehicle, o.t)
    return err2, forecasts, alarm


def _closed_loop(engine: Engine, sim, vehicles: Sequence[str]) -> tuple[dict, dict]:
    """Fixes are used only while the vehicle's tolerance alarm is raised."""
    err2: dict[str, dict[int, float]] = {v: {} for v in vehicles}
    used = dict.fromkeys(vehicles, 0)
    alarmed = dict.fromkeys(vehicles, False)
    truth = {v: {int(k): float(p[0]) for k, p in zip(run.truth.t_ns, run.truth.position, strict=True)}
             for v, run in sim.vehicles.items()}
    for m in sim.messages():
        if m.topic_kind != "sensor":
            continue
        if m.sensor == FIX:
            if not alarmed[m.vehicle]:
                continue
            used[m.vehicle] += 1
        for o in engine.feed(m.vehicle, m.sensor, m.payload):
            if isinstance(o, Estimate):
                k = round(o.t * NS)
                if k in truth[o.vehicle]:
                    err2[o.vehicle][k] = (o.position[0] - truth[o.vehicle][k]) ** 2
            elif isinstance(o, Event) and o.code == Code.TOLERANCE:
                alarmed[o.vehicle] = o.type == EventType.ALARM
    return err2, used


def _ensemble(per_run: list[dict[int, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Sample times common to every run, and the squared errors (run x time)."""
    keys = sorted(set.intersection(*(set(d) for d in per_run)))
    return np.array(keys, dtype=float) / NS, np.array([[d[k] for k in keys] for d in per_run])


def run_forecast(runs: int, duration: float | None = None, seed0: int = 1) -> list[VehicleForecast]:
    sc = h.bench_scenario(SCENARIO)
    if duration is not None:
        sc = sc.model_copy(update={"duration": min(duration, sc.duration)})
    vehicles = [v.name for v in sc.vehicles]
    out = {v: VehicleForecast(v) for v in vehicles}
    open_err: dict[str, list] = {v: [] for v in vehicles}
    closed_err: dict[str, list] = {v: [] for v in vehicles}
    for seed in range(seed0, seed0 + runs):
        sim = simulate(sc, seed=seed)
        cfg = with_accuracy(sim.engine_config(), "honest", _settings())
        err2, forecasts, alarm = _open_loop(Engine(cfg), sim, vehicles)
        setup = h.RunSetup(sc, seed, sim, sim.engine_config(), {v: dict(r.kinds) for v, r in sim.vehicles.items()},
                           {v: len(r.axes) for v, r in sim.vehicles.items()})
        _, _, alarm_learned = _open_loop(EmulatedLearning(setup, "honest", LearningSchedule(), _settings()), sim,
                                         vehicles)
        closed, used = _closed_loop(Engine(cfg), sim, vehicles)
        for v in vehicles:
            open_err[v].append(err2[v])
            closed_err[v].append(closed[v])
            for at, t_star in forecasts[v].items():
                out[v].predicted.setdefault(at, []).append(t_star)
            out[v].alarm.append(alarm.get(v, math.nan))
            out[v].alarm_learned.append(alarm_learned.get(v, math.nan))
            out[v].fixes.append(used[v])
    rng = np.random.default_rng(0)
    target = SIGMA0 * SIGMA0
    for v in vehicles:
        t, e2 = _ensemble(open_err[v])
        f = out[v]
        f.actual = _first_crossing(t, e2.mean(axis=0), target)
        boot = [_first_crossing(t, e2[rng.integers(0, len(e2), len(e2))].mean(axis=0), target)
                for _ in range(BOOTSTRAP)]
        boot = [b for b in boot if math.isfinite(b)]
        f.actual_se = float(np.std(boot)) if len(boot) > 1 else math.nan
        _, c2 = _ensemble(closed_err[v])
        ms = c2.mean(axis=0)
        f.closed_rms_max = float(np.sqrt(ms.max())) if ms.size else math.nan
        f.closed_over = float((ms > target).mean()) if ms.size else math.nan
    return list(out.values())


def _stat(values: Sequence[float]) -> str:
    a = np.array([v for v in values if math.isfinite(v)])
    if not a.size:
        return "none"
    return f"{a.mean():7.0f} +- {a.std(ddof=1) / math.sqrt(a.size) if a.size > 1 else math.nan:4.0f}"


def format_forecast(results: Sequence[VehicleForecast], runs: int) -> str:
    lines = [f"tolerance forecast, sigma0 = {SIGMA0:g} m, {runs} runs (book (12.23): t* = {BOOK_T_STAR:g} s "
             "for vehicle 'book')",
             f"{'vehicle':8s} {'forecast at':>11s} {'predicted t*':>16s} {'actual t* (ensemble RMS)':>26s}"]
    for f in results:
        for at in sorted(f.predicted):
            lines.append(f"{f.vehicle:8s} {at:11.0f} {_stat(f.predicted[at]):>16s} "
                         f"{f.actual:16.0f} +- {f.actual_se:4.0f}")
        lines.append(f"{f.vehicle:8s} {'alarm':>11s} {_stat(f.alarm):>16s}   (configured parameters)")
        lines.append(f"{f.vehicle:8s} {'alarm':>11s} {_stat(f.alarm_learned):>16s}   (emulated learned parameters)")
    lines.append("fixes on demand (closed loop): fixes used per run, largest ensemble RMS error / sigma0, "
                 "share of the run above sigma0")
    for f in results:
        lines.append(f"{f.vehicle:8s} fixes {np.mean(f.fixes):6.1f} +- {np.std(f.fixes):4.1f}   max RMS / sigma0 "
                     f"{f.closed_rms_max / SIGMA0:5.2f}   above {100 * f.closed_over:5.1f} %")
    return "\n".join(lines)
