"""``adaptnav bench accuracy``, part 3: where the systematic variance B^2 comes from (section 12.6 a, b, c;
scenario 15) and the systematic error of a continuous meter from discrete fixes (12.24; scenario 12).

Method (printed with the figures):

* ``accuracy_bias_by_range``: a position meter whose slowly varying bias has B^2 growing linearly with
  the range to its station (400 m^2 at the start, 6400 m^2 at 216 km). Flight-to-flight variation: run
  k multiplies B^2 (and its growth) by a factor f_k drawn log-uniformly in [1/2, 2] (median 1). The
  filter is configured with the data-sheet B^2 (the average over the route and the flights). The
  honest indicator then takes B^2 from (a) that data sheet, (b) the range to the station (the table of
  the average flight), or (c) the bias it estimated over the first 300 s (the start is known exactly).
  Calibration (NEES, 2-sigma coverage) over the second half of every run, with the SE from the
  per-run spread (the bias is correlated over the whole run: each run is one sample).
* ``position_and_fixes``: the estimate of the continuous meter's B (true B = 100 m, a constant bias)
  from the fixes by (12.24), after the whole run, against each run's own bias |b| (each run draws one
  bias, so every fix sees the same b): the rms of both over the runs and of their difference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adaptnav.apps.bench import harness as h
from adaptnav.apps.bench.accuracy_contenders import with_accuracy
from adaptnav.config import EngineConfig, VehicleConfig
from adaptnav.engine import Engine
from adaptnav.settings.accuracy import AccuracySettings, SystematicSource
from adaptnav.sim import Scenario, simulate
from adaptnav.sim.timeline import NS
from adaptnav.types import Estimate

RANGE_SCENARIO = "accuracy_bias_by_range"
FIXES_SCENARIO = "position_and_fixes"
METER = "radio"
INITIAL_SEGMENT = 300.0
FLIGHT_SPREAD = 2.0


@dataclass(frozen=True)
class OptionResult:
    option: str
    nees: float
    nees_se: float
    coverage: float
    coverage_se: float
    runs: int


def flight(scenario: Scenario, factor: float) -> Scenario:
    """The scenario with the meter's B^2 (and its growth) times ``factor``."""
    vehicles = []
    for v in scenario.vehicles:
        sensors = []
        for s in v.sensors:
            if s.name == METER:
                changes = [c.model_copy(update={"to": c.to * factor}) if c.param == "B2" else c for c in s.changes]
                s = s.model_copy(update={"B2": s.B2 * factor, "changes": changes})
            sensors.append(s)
        vehicles.append(v.model_copy(update={"sensors": sensors}))
    return scenario.model_copy(update={"vehicles": vehicles})


def _route(scenario: Scenario) -> tuple[float, float, float, float]:
    """B^2 at the start and the end of the route, the speed, the duration (the average flight)."""
    s = next(s for s in scenario.vehicles[0].sensors if s.name == METER)
    end = next((c.to for c in s.changes if c.param == "B2"), s.B2)
    c1 = scenario.vehicles[0].truth.c1
    speed = float(c1 if isinstance(c1, float | int) else c1[0])  # type: ignore[index]
    return s.B2, end, speed, scenario.duration


def options(scenario: Scenario) -> dict[str, AccuracySettings]:
    b_start, b_end, speed, duration = _route(scenario)
    table = SystematicSource(source="auxiliary", station=(0.0,), ranges=(0.0, speed * duration),
                             B2_at=(b_start, b_end))
    return {
        "(a) data sheet": AccuracySettings(systematic={METER: SystematicSource(source="prior")}),
        "(b) range to station": AccuracySettings(systematic={METER: table}),
        "(c) initial segment": AccuracySettings(systematic={METER: SystematicSource(
            source="initial_segment", duration=INITIAL_SEGMENT)}),
    }


def datasheet(config: EngineConfig, scenario: Scenario) -> EngineConfig:
    """The true configuration with the meter's B^2 at the route's and flights' average."""
    b_start, b_end, _, _ = _route(scenario)
    mean_factor = (FLIGHT_SPREAD - 1.0 / FLIGHT_SPREAD) / (2.0 * math.log(FLIGHT_SPREAD))  # E f, log-uniform
    b2 = 0.5 * (b_start + b_end) * mean_factor
    vehicles = {name: VehicleConfig(axes=v.axes, motion=v.motion,
                                    sensors={s: p.replace(B2=b2) if s == METER else p for s, p in v.sensors.items()})
                for name, v in config.vehicles.items()}
    return config.model_copy(update={"vehicles": vehicles})


def _ratios(engine: Engine, sim, since: float) -> tuple[float, float]:
    """mean err^2 / var and the 2-sigma coverage over the estimates from ``since`` on."""
    run = next(iter(sim.vehicles.values()))
    truth = {int(k): p for k, p in zip(run.truth.t_ns, run.truth.position, strict=True)}
    z2 = []
    for m in sim.messages():
        if m.topic_kind != "sensor":
            continue
        for o in engine.feed(m.vehicle, m.sensor, m.payload):
            if isinstance(o, Estimate) and o.t >= since:
                k = round(o.t * NS)
                if k in truth:
                    z2 += [(o.position[a] - truth[k][a]) ** 2 / o.var_position[a] for a in range(len(o.position))]
    a = np.array(z2)
    return float(a.mean()), float((a < 4.0).mean())


def run_options(runs: int, duration: float | None = None) -> list[OptionResult]:
    base = h.bench_scenario(RANGE_SCENARIO)
    if duration is not None:
        base = base.model_copy(update={"duration": min(duration, base.duration)})
    opts = options(base)
    per: dict[str, list[tuple[float, float]]] = {k: [] for k in opts}
    rng = np.random.default_rng(15)
    for seed in range(1, runs + 1):
        factor = float(FLIGHT_SPREAD ** rng.uniform(-1.0, 1.0))
        sc = flight(base, factor)
        sim = simulate(sc, seed=seed)
        cfg = datasheet(sim.engine_config(), base)
        for name, settings in opts.items():
            per[name].append(_ratios(Engine(with_accuracy(cfg, "honest", settings)), sim, sc.duration / 2))
    out = []
    for name, vals in per.items():
        a = np.array(vals)
        n = len(a)
        se = a.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.full(2, math.nan)
        out.append(OptionResult(name, float(a[:, 0].mean()), float(se[0]), float(a[:, 1].mean()), float(se[1]), n))
    return out


def run_fixes(runs: int) -> tuple[float, float, float, int]:
    """(12.24): the rms over the runs of the meter's estimated B, the rms of the runs' own biases |b|
    (from the samples: the mean of z - s over the run) and the rms of the difference of the two, per run."""
    sc = h.bench_scenario(FIXES_SCENARIO)
    settings = AccuracySettings(systematic={METER: SystematicSource(source="fixes", fixes="fix")})
    estimates, biases = [], []
    for seed in range(1, runs + 1):
        sim = simulate(sc, seed=seed)
        engine = Engine(with_accuracy(sim.engine_config(), "honest", settings))
        last = None
        for m in sim.messages():
            if m.topic_kind == "sensor":
                for o in engine.feed(m.vehicle, m.sensor, m.payload):
                    if isinstance(o, Estimate) and o.extras and "systematic_rms" in o.extras:
                        last = o.extras["systematic_rms"][METER][0]
        run = next(iter(sim.vehicles.values()))
        out = run.sensors[METER]
        i = np.searchsorted(run.truth.t_ns, out.t_ns)
        if last is not None:
            estimates.append(last)
            biases.append(abs(float(np.mean(out.value[:, 0] - run.truth.position[i, 0]))))
    e, b = np.array(estimates), np.array(biases)
    if not e.size:
        return math.nan, math.nan, math.nan, 0
    return (float(np.sqrt(np.mean(e * e))), float(np.sqrt(np.mean(b * b))), float(np.sqrt(np.mean((e - b) ** 2))),
            int(e.size))


def format_options(results: list[OptionResult]) -> str:
    lines = [f"B^2 of the accuracy indication (section 12.6), {RANGE_SCENARIO}, second half of each run",
             f"{'option':24s} {'NEES':>6s} {'+-se':>6s} {'cover':>6s} {'+-se':>6s} {'runs':>5s}"]
    for r in results:
        lines.append(f"{r.option:24s} {r.nees:6.3f} {r.nees_se:6.3f} {r.coverage:6.3f} {r.coverage_se:6.3f} "
                     f"{r.runs:5d}")
    return "\n".join(lines)


def format_fixes(rms_estimate: float, rms_bias: float, rms_difference: float, n: int) -> str:
    return (f"(12.24) on {FIXES_SCENARIO}, {n} runs: rms of the estimated B of {METER} {rms_estimate:.1f} m, "
            f"rms of the runs' own |b| {rms_bias:.1f} m (the scenario's B = 100 m), rms per-run difference "
            f"{rms_difference:.1f} m")
