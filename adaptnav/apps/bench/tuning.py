"""``adaptnav bench tuning``: self-tuning (book §12.1-12.4) side by side with the estimators users pick
today, on the same simulated samples, and the figures of the self-tuning issue.

Method (printed with the figures):

* Scenarios: the built-in ``tuning_*`` scenarios (adaptnav/sim/scenarios/README.md): two position
  meters, one with a slow error component; a position and a velocity meter whose error has a slow
  component; a position meter's sigma ramping 100x; a sigma stepping 30x at once; three position meters;
  two axes with different motion and sensor parameters (one simulated vehicle per axis, joined into one
  two-axis vehicle); a robot streaming in units of g at 50 Hz.
* Contenders, all starting from no knowledge (the defaults of adaptnav.models.params, which fit none of
  the scenarios): adaptnav with ``tuning = "auto"``; the same record replayed twice
  (``--two-pass``, the offline "full use of information" bound of §12.2); a Kalman filter with the
  nominal parameters; Sage-Husa; Myers-Tapley covariance matching; the variational-Bayes adaptive
  Kalman filter (Sarkka-Nummenmaa 2009); pykalman's EM over the whole record (offline). The ideal
  filter (true model, parameters and their changes) is the yardstick.
* Efficiency = sum over runs of MSE(ideal) / sum of MSE(contender), position, all axes, over the whole
  run and over its steady part (after the first 600 s of learning, outside 300 s after a step and
  outside ramps), +- the SE from the per-run spread (adaptnav.apps.bench.harness).
* Parameter accuracy: adaptnav's last ParamReport of each run against the true values at the end of
  the run, for every parameter it reports as learned (se > 0): bias and RMSE relative to the truth, and
  the share of runs where value +- 2 se covers the truth.
* Re-learning a stepped sigma: the time after the step until the sigma2 in use is within +-20 % of the
  new truth, against the record length the correlation-accuracy formula says a white level needs
  (SE / sigma^2 = sqrt(2 b / n) for n second differences, b = 1.944 Bartlett's factor: within 20 % at
  1 SE needs n = 97 cells, at 2 SE n = 389).
* Throughput: ``adaptnav replay`` of the throughput scenario with tuning off and on, and the filterpy
  loop of ``adaptnav bench throughput``, interleaved, best of 5 in CPU time of the process (the machine
  is shared: wall time swings by 2x).
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adaptnav.apps.bench.tuning_runs import (
    MERGED_AXES,
    SCENARIOS,
    Published,
    auto_config,
    harness,
    peer_contenders,
    recording_contender,
)
from adaptnav.config import EngineConfig

QUICK = {"runs": 2, "duration_share": 0.25}
STEP_SCENARIO = "tuning_sigma_step"
STEP_SENSOR = "gnss"
TARGET_STEADY = 0.97
TARGET_WHOLE = 0.93
THROUGHPUT_COST = 0.30


def _two_pass_contender(h):
    from adaptnav.apps.two_pass import TwoPassEngine

    return h.Contender("adaptnav two-pass", lambda setup: TwoPassEngine(EngineConfig()))


EM_MAX_SAMPLES = 100_000
"""pykalman's EM (offline, ~1.5 ms per sample and iteration pass) is left out of scenarios with more samples
per run than this (tuning_g_50hz: 108 000; it would take most of the benchmark's time)."""


def efficiency_section(h, name: str, runs: int, duration: float | None, stores: dict[int, Published]) -> str:
    """One scenario's table: every contender, whole and steady."""
    peers, missing = peer_contenders(h)
    samples = _samples_per_run(name, duration)
    if samples > EM_MAX_SAMPLES and any(p.name == "em_offline" for p in peers):
        peers = [p for p in peers if p.name != "em_offline"]
        missing.append(f"em_offline (not run: {samples} samples per run, more than {EM_MAX_SAMPLES})")
    contenders = [h.ideal(), recording_contender(h, "adaptnav", auto_config(), stores), _two_pass_contender(h),
                  *peers]
    result = h.run_benchmark(name, contenders, runs=runs, duration=duration)
    lines = [h.format_result(result, segments=("whole", "steady"), with_method=False)]
    if missing:
        lines.append("not available: " + ", ".join(missing))
    lines.append(_verdict(result))
    return "\n".join(lines)


def _samples_per_run(name: str, duration: float | None) -> int:
    from adaptnav.sim import load_scenario

    sc = load_scenario(name)
    length = min(duration, sc.duration) if duration is not None else sc.duration
    return int(sum(s.rate * length for v in sc.vehicles for s in v.sensors if s.rate))


def _verdict(result) -> str:
    """Whether adaptnav meets the issue's targets on one scenario."""
    out = []
    for segment, target in (("whole", TARGET_WHOLE), ("steady", TARGET_STEADY)):
        r = result.row("adaptnav", segment)
        if r is None:
            continue
        peers = [result.row(n, segment) for n in result.contenders
                 if n not in ("ideal", "adaptnav", "adaptnav two-pass", "em_offline")]
        best = max((p.efficiency for p in peers if p is not None and math.isfinite(p.efficiency)), default=0.0)
        out.append(f"{segment}: {r.efficiency:.3f} (target {target}: {'met' if r.efficiency >= target else 'NOT met'};"
                   f" best online peer {best:.3f}: {'beaten' if r.efficiency >= best else 'NOT beaten'})")
    return "adaptnav " + "; ".join(out)


def joined_section(name: str, runs: int, duration: float | None) -> str:
    """The per-axis scenario: one vehicle per axis, joined (:mod:`.tuning_axes`)."""
    h = harness()
    from adaptnav.apps.bench.tuning_axes import efficiency, run_joined
    from adaptnav.sim import load_scenario

    sc = load_scenario(name)
    if duration is not None:
        sc = sc.model_copy(update={"duration": min(duration, sc.duration)})
    peers, missing = peer_contenders(h)
    feeders = {"adaptnav": lambda setup: h.engine("adaptnav", auto_config()).build(setup)}
    for p in peers:
        feeders[p.name] = p.build
    learning = 600.0
    scores = run_joined(sc, MERGED_AXES[name], list(range(1, runs + 1)), feeders, h.ideal().build, learning)
    lines = [f"{name}: {runs} runs of {sc.duration:g} s, axes {', '.join(MERGED_AXES[name])} joined into one vehicle",
             f"{'':28s} {'whole':>6s} {'+-se':>6s} {'steady':>7s} {'+-se':>6s} {'NEES':>7s} {'cover':>6s}"]
    for n in scores.sse:
        w, ws = efficiency(scores, n, 0)
        s, ss = efficiency(scores, n, 2)
        lines.append(f"{n:28s} {w:6.3f} {ws:6.3f} {s:7.3f} {ss:6.3f} {np.mean(scores.nees[n]):7.3f} "
                     f"{np.mean(scores.inside[n]):6.3f}")
    if missing:
        lines.append("not available: " + ", ".join(missing))
    return "\n".join(lines)


@dataclass
class ParamAccuracy:
    key: str
    runs: int
    bias: float
    rmse: float
    coverage: float


def parameter_accuracy(name: str, stores: dict[int, Published], duration: float | None) -> list[ParamAccuracy]:
    """Learned parameters of the last ParamReport of each run against the truth at the run's end."""
    from adaptnav.sim import load_scenario, simulate

    sc = load_scenario(name)
    if duration is not None:
        sc = sc.model_copy(update={"duration": min(duration, sc.duration)})
    rows: dict[str, list[tuple[float, float, float]]] = {}
    for seed, store in stores.items():
        if not store.reports:
            continue
        report = store.reports[-1]
        truth = simulate(sc, seed=seed).engine_config(sc.duration - 1e-9)
        vc = truth.vehicles.get(report.vehicle)
        if vc is None:
            continue
        true_values = {("motion", "C2"): vc.motion.C2, ("motion", "beta"): vc.motion.beta}
        for s, p in vc.sensors.items():
            true_values.update({(s, "sigma2"): p.sigma2, (s, "B2"): p.B2, (s, "gamma"): p.gamma})
        reported = {("motion", k): v for k, v in report.motion.items()}
        for s, params in report.sensors.items():
            reported.update({(s, k): v for k, v in params.items()})
        for key, pv in reported.items():
            true = true_values.get(key)
            values = pv.value if isinstance(pv.value, tuple) else (pv.value,)
            ses = pv.se if isinstance(pv.se, tuple) else (pv.se,) * len(values)
            for v, se in zip(values, ses, strict=False):
                if true is None or not se > 0.0 or not true > 0.0:
                    continue
                rows.setdefault(f"{key[0]}.{key[1]}", []).append((v, se, true))
    out = []
    for key, vals in sorted(rows.items()):
        rel = np.array([(v - t) / t for v, _, t in vals])
        cover = np.mean([abs(v - t) <= 2.0 * se for v, se, t in vals])
        out.append(ParamAccuracy(key, len(vals), float(rel.mean()), float(np.sqrt((rel**2).mean())), float(cover)))
    return out


def relearn_times(stores: dict[int, Published], scenario: str = STEP_SCENARIO) -> list[float]:
    """Seconds after the step until the stepped sensor's sigma2 in use is within +-20 % of the new truth."""
    from adaptnav.sim import load_scenario

    sc = load_scenario(scenario)
    sensor = next(s for v in sc.vehicles for s in v.sensors if s.name == STEP_SENSOR)
    change = sensor.changes[0]
    out = []
    for store in stores.values():
        t_hit = math.inf
        for r in store.reports:
            if r.t <= change.t0:
                continue
            pv = r.sensors.get(STEP_SENSOR, {}).get("sigma2")
            if pv is None:
                continue
            values = pv.value if isinstance(pv.value, tuple) else (pv.value,)
            if all(abs(v / change.to - 1.0) <= 0.2 for v in values):
                t_hit = r.t - change.t0
                break
        out.append(t_hit)
    return out


def throughput_section(repeat: int, quick: bool) -> str:
    """Replay with tuning off and on, and the filterpy loop, interleaved (best of ``repeat``)."""
    from adaptnav.apps.bench.throughput import SCENARIO, _filterpy_loop
    from adaptnav.apps.replay import replay
    from adaptnav.apps.simulate import write_simulation
    from adaptnav.io.mcap.recording import RecordingWriter
    from adaptnav.sim import load_scenario, simulate

    scenario = load_scenario(SCENARIO)
    if quick:
        scenario = scenario.model_copy(update={"duration": scenario.duration / 4})
    sim = simulate(scenario, seed=1)
    samples = [(m.vehicle, m.sensor, m.payload) for m in sim.messages() if m.topic_kind == "sensor"]
    baseline = _filterpy_loop(samples, sim.engine_config())
    best = {"filterpy": math.inf, "replay, tuning off": math.inf, "replay, tuning auto": math.inf}
    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "in.mcap"
        with RecordingWriter(rec) as w:
            write_simulation(sim, w)
        runs = {
            "filterpy": baseline,
            "replay, tuning off": lambda: replay(rec, Path(tmp) / "off.mcap", EngineConfig()),
            "replay, tuning auto": lambda: replay(rec, Path(tmp) / "auto.mcap", auto_config()),
        }
        for _ in range(repeat):
            for name, fn in runs.items():
                t0 = time.process_time()
                fn()
                best[name] = min(best[name], time.process_time() - t0)
    n = len(samples)
    off, on = n / best["replay, tuning off"], n / best["replay, tuning auto"]
    cost = off / on - 1.0
    lines = [f"throughput, {SCENARIO} ({n} samples), samples per CPU second of this process (best of {repeat} "
             "interleaved; CPU time, as the machine is shared)"]
    for name, wall in best.items():
        lines.append(f"  {name:22s} {n / wall:10.0f}  x filterpy {(n / wall) / (n / best['filterpy']):5.2f}")
    lines.append(f"  tuning costs {100 * cost:.1f} % of the replay's time (target <= {100 * THROUGHPUT_COST:.0f} %: "
                 f"{'met' if cost <= THROUGHPUT_COST else 'NOT met'})")
    return "\n".join(lines)


def run(args) -> int:
    """``adaptnav bench tuning [--runs N] [--quick]``."""
    h = harness()
    if h is None:
        print("adaptnav bench tuning: the benchmark harness (adaptnav.apps.bench.harness) is not available")
        return 1
    runs = args.runs or (QUICK["runs"] if args.quick else 10)
    print("self-tuning benchmark")
    print(__doc__.split("Method (printed with the figures):", 1)[1].strip())
    print(h.method())
    all_accuracy: list[tuple[str, ParamAccuracy]] = []
    step_times: list[float] = []
    for name in SCENARIOS:
        from adaptnav.sim import load_scenario

        full = load_scenario(name).duration
        # the step scenario keeps its length: the step is at 1800 s
        duration = full * QUICK["duration_share"] if args.quick and name != STEP_SCENARIO else None
        print()
        sys.stdout.flush()
        if name in MERGED_AXES:
            print(joined_section(name, runs, duration))
            continue
        stores: dict[int, Published] = {}
        print(efficiency_section(h, name, runs, duration, stores))
        all_accuracy += [(name, a) for a in parameter_accuracy(name, stores, duration)]
        if name == STEP_SCENARIO:
            step_times = relearn_times(stores)
    print()
    print("parameter accuracy of adaptnav's last ParamReport (learned parameters, relative to the truth)")
    print(f"{'scenario':24s} {'parameter':22s} {'n':>4s} {'bias':>8s} {'RMSE':>8s} {'2SE cover':>9s}")
    for name, a in all_accuracy:
        print(f"{name:24s} {a.key:22s} {a.runs:4d} {a.bias:8.3f} {a.rmse:8.3f} {a.coverage:9.2f}")
    if step_times:
        finite = [x for x in step_times if math.isfinite(x)]
        med = float(np.median(step_times)) if step_times else math.nan
        print()
        print(f"re-learning the 30x sigma step ({STEP_SCENARIO}, sensor {STEP_SENSOR}): within +-20 % after "
              f"{', '.join(f'{x:.0f}' if math.isfinite(x) else 'never' for x in step_times)} s "
              f"(median {med:.0f} s; {len(finite)}/{len(step_times)} runs); the formula needs 97 cells (1 SE) "
              f"to 389 cells (2 SE) of 1 s")
    print()
    print(throughput_section(2 if args.quick else 5, args.quick))
    return 0
