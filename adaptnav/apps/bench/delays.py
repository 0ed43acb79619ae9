"""``adaptnav bench delays``: sensors' time offsets learned online, on a randomized family with held-out seeds.

Method (printed with the figures). A stream is one vehicle, one axis, 180 s, observed by 2-4 sensors
drawn from a seed: each a position meter, a velocity meter or an accelerometer (Omega = 0), equally
likely, at a rate log-uniform over 20-100 Hz, with a white level log-uniform over two decades around
a level that makes its per-sample noise 0.3-3 % of the signal's spread in that kind, at least one of
them a position meter (else the position would drift unobserved); the motion has
C2 log-uniform over 1-100 m^2/s^2 and beta over 0.3-3 1/s. The first sensor is the time reference
(configured as ``time_reference``: the truth's clock is its clock); every other sensor's stamps are
late by a delay log-uniform over 1-50 ms. Each stream is run twice with the same draws: with the
delays, and with all delays 0.

Contenders: ``default`` (the roles ``adaptnav replay`` plays, from no knowledge but the reference's
name) and ``ideal`` (the true model, delays included). Figures, over the held-out seeds:

* per delayed sensor: the delay of the last ParamReport (0 when none was learned) against the truth:
  the share within max(10 %, 1 ms) (target >= 90 %), and of those with an estimate the share whose
  value +- 2 SE covers the truth (target 90-98 %);
* per sensor of the runs without delays: the share reported with a learned delay (target <= 5 %);
* per stream: efficiency = MSE(ideal) / MSE(default) of the position, the first 20 % of the run left
  out, with delays over the same without (target >= 0.95), and the 2-sigma coverage of the default's
  own variance with delays over the same without (calibration; target >= 0.95).

Seeds from :data:`TRAINING_SEEDS` on are training seeds; the figures come from seeds below it.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from adaptnav.config import EngineConfig, with_adaptive_roles
from adaptnav.engine import Engine
from adaptnav.settings.tuning import TuningSettings
from adaptnav.sim import Scenario, Simulation, simulate
from adaptnav.types import Estimate, ParamReport

TRAINING_SEEDS = 10_000
DURATION = 180.0
EXCLUDED_SHARE = 0.2
KINDS = ("position", "velocity", "acceleration")
TOLERANCE = (0.1, 1e-3)
"""A learned delay is right within max(10 % of the truth, 1 ms)."""


@dataclass(frozen=True)
class DrawnSensor:
    name: str
    kind: str
    rate: float
    sigma2: float
    delay: float


def draw(seed: int) -> tuple[dict, list[DrawnSensor]]:
    """The motion and sensors of stream ``seed`` (see the module docstring)."""
    rng = np.random.default_rng(seed)
    C2 = 10.0 ** rng.uniform(0.0, 2.0)
    beta = 10.0 ** rng.uniform(math.log10(0.3), math.log10(3.0))
    spread = {"position": math.sqrt(C2) / beta, "velocity": math.sqrt(C2), "acceleration": math.sqrt(2.0 * beta * C2)}
    sensors = []
    count = int(rng.integers(2, 5))
    for k in range(count):
        kind = KINDS[int(rng.integers(0, 3))]
        if k == count - 1 and all(s.kind != "position" for s in sensors):
            kind = "position"  # the position observable, as every real vehicle has it
        rate = 10.0 ** rng.uniform(math.log10(20.0), 2.0)
        noise = spread[kind] * 10.0 ** rng.uniform(math.log10(0.003), math.log10(0.03))
        if kind == "acceleration":
            noise *= math.sqrt(rate)  # a mean over 1/rate of white acceleration spreads like sqrt(rate)
        delay = 0.0 if k == 0 else 10.0 ** rng.uniform(-3.0, math.log10(0.05))
        sensors.append(DrawnSensor(f"s{k}", kind, rate, noise**2 / rate, delay))
    return {"C2": C2, "beta": beta}, sensors


def scenario(seed: int, motion: dict, sensors: Sequence[DrawnSensor], delays: bool) -> Scenario:
    return Scenario.model_validate({
        "name": f"delays-{seed}", "duration": DURATION, "seed": seed,
        "vehicles": [{"name": "v", "axes": ["x"], "motion": motion, "truth": {"c0": [0.0], "c1": [0.0]},
                      "sensors": [{"name": s.name, "kind": s.kind, "rate": s.rate, "sigma2": s.sigma2,
                                   "Omega": 0.0, "delay": s.delay if delays else 0.0} for s in sensors]}]})


@dataclass
class Run:
    mse: float
    coverage: float
    delays: dict[str, tuple[float, float]]
    """sensor -> (delay reported last, its SE)."""
    latest: dict[str, tuple[float, float]]
    """sensor -> the learner's latest estimate (value, SE), proposed or not."""


def run_once(sim: Simulation, config: EngineConfig | None, reference: str) -> Run:
    config = config or with_adaptive_roles(EngineConfig(tuning_settings=TuningSettings(time_reference=reference)))
    engine = Engine(config)
    truth: dict[int, float] = {}
    errors, variances = [], []
    last: ParamReport | None = None
    start = EXCLUDED_SHARE * DURATION
    pending: list[Estimate] = []
    for m in sim.messages():
        if m.topic_kind == "truth":
            truth[round(m.t * 1e9)] = m.payload.position[0]
        elif m.topic_kind == "sensor":
            for o in engine.feed(m.vehicle, m.sensor, m.payload):
                if type(o) is Estimate and o.t >= start:
                    pending.append(o)
                elif type(o) is ParamReport:
                    last = o
    for e in pending:
        x = truth.get(round(e.t * 1e9))
        if x is not None:
            errors.append(e.position[0] - x)
            variances.append(e.var_position[0])
    err, var = np.array(errors), np.array(variances)
    with np.errstate(over="ignore"):  # (a contender that diverged scores inf)
        mse, coverage = float(np.mean(err**2)), float(np.mean(np.abs(err) <= 2.0 * np.sqrt(var)))
    delays = {}
    for name, values in (last.sensors if last else {}).items():
        d = values.get("delay")
        if d is not None:
            delays[name] = (float(d.value), float(d.se))  # type: ignore[arg-type]
    learner = getattr(engine.vehicles["v"].tuner, "delays", None)
    latest = {s: (e.value, e.se) for s, e in learner.estimates.items()} if learner is not None else {}
    return Run(mse, coverage, delays, latest)


@dataclass
class StreamResult:
    seed: int
    sensors: list[DrawnSensor]
    runs: dict[str, Run]

    @property
    def efficiency_ratio(self) -> float:
        with_d = self.runs["ideal"].mse / self.runs["default"].mse
        without = self.runs["ideal0"].mse / self.runs["default0"].mse
        return with_d / without

    @property
    def calibration_ratio(self) -> float:
        return self.runs["default"].coverage / max(self.runs["default0"].coverage, 1e-12)


def run_stream(seed: int) -> StreamResult:
    motion, sensors = draw(seed)
    reference = sensors[0].name
    runs = {}
    for delays, suffix in ((True, ""), (False, "0")):
        sim = simulate(scenario(seed, motion, sensors, delays))
        runs["default" + suffix] = run_once(sim, None, reference)
        runs["ideal" + suffix] = run_once(sim, sim.engine_config(), reference)
    return StreamResult(seed, sensors, runs)


def _q(values: Sequence[float], q: float) -> float:
    return float(np.quantile(np.asarray(values), q)) if values else math.nan


def summary(results: Sequence[StreamResult]) -> list[str]:
    within, covered, estimated, false_learned, others = 0, 0, 0, 0, 0
    rows = []
    for r in results:
        for s in r.sensors[1:]:
            others += 1
            d, se = r.runs["default"].delays.get(s.name, (0.0, 0.0))
            ok = abs(d - s.delay) <= max(TOLERANCE[0] * s.delay, TOLERANCE[1])
            within += ok
            if se > 0.0:
                estimated += 1
                covered += abs(d - s.delay) <= 2.0 * se
            seen = r.runs["default"].latest.get(s.name)
            latest = f"(latest estimate {seen[0] * 1e3:7.2f} +- {seen[1] * 1e3:5.2f})" if seen else "(no estimate)"
            rows.append(f"  {r.seed:>6} {s.name:>3} {s.kind:>12} {s.rate:6.1f} Hz  true {s.delay * 1e3:7.2f} ms  "
                        f"learned {d * 1e3:7.2f} +- {se * 1e3:5.2f} ms {latest}  {'ok' if ok else 'MISSED'}")
            false_learned += r.runs["default0"].delays.get(s.name, (0.0, 0.0))[0] != 0.0
    for r in results:
        m = {k: v.mse for k, v in r.runs.items()}
        rows.append(f"  {r.seed:>6} MSE ideal {m['ideal']:.3g} default {m['default']:.3g}; without delays ideal "
                    f"{m['ideal0']:.3g} default {m['default0']:.3g}: efficiency ratio {r.efficiency_ratio:.3f}, "
                    f"coverage {r.runs['default'].coverage:.3f} / {r.runs['default0'].coverage:.3f}")
    eff = [r.efficiency_ratio for r in results]
    cal = [r.calibration_ratio for r in results]
    n = max(others, 1)
    lines = [f"delays of {others} sensors in {len(results)} streams (held-out seeds)", *rows,
             f"within max(10%, 1 ms): {within}/{others} = {within / n:.0%} (target >= 90%)",
             f"value +- 2 SE covers the truth: {covered}/{estimated} = {covered / max(estimated, 1):.0%} "
             "of those estimated (target 90-98%)",
             f"learned on the streams without delays: {false_learned}/{others} = {false_learned / n:.1%} "
             "(target <= 5%)",
             f"efficiency with delays / without: median {_q(eff, 0.5):.3f}, 10th pct {_q(eff, 0.1):.3f}, "
             f"worst {min(eff):.3f}; >= 0.95 on {np.mean(np.array(eff) >= 0.95):.0%}",
             f"2-sigma coverage with delays / without: median {_q(cal, 0.5):.3f}, 10th pct {_q(cal, 0.1):.3f}, "
             f"worst {min(cal):.3f}; >= 0.95 on {np.mean(np.array(cal) >= 0.95):.0%}"]
    return lines


def run(args: argparse.Namespace) -> int:
    """``adaptnav bench delays [--streams N] [--split test|train] [--seed K]``."""
    n = args.streams or (4 if args.quick else 16)
    first = (args.seed or 0) + (TRAINING_SEEDS if args.split == "train" else 0)
    print(__doc__.split("\n\n", 1)[1].strip())
    print()
    started = time.perf_counter()
    results = [run_stream(seed) for seed in range(first, first + n)]
    print("\n".join(summary(results)))
    print(f"({time.perf_counter() - started:.0f} s)")
    return 0
