"""``adaptnav bench structure``: automatic structure change (book 12.5) against the ideal filter.

Method (printed with the figures): every case of :data:`~adaptnav.apps.bench.structure_cases.CASES`
(the book's V / V+P / V schedule announced, known in advance and unannounced; a position dropout
bridged by dead reckoning on a velocity meter with a slow bias; three position meters with one
failing by a bias step of 3 and of 10 per-sample sigmas, a ramp, a stuck value, a noise burst x30 and
spikes; two meters in a conflict no third sensor resolves) and the clean 10-hour run, simulated with
seeds 1..runs, is run through the shared harness (:mod:`adaptnav.apps.bench.harness`) by: the ideal
filter (true model, knows the schedule, leaves out the faulty samples); adaptnav with the ``fdi``
policy; adaptnav with today's default ``gate``; and the ``mahalanobis_gate`` peer (a fixed 5-sigma
Mahalanobis gate, as robot_localization does). All get the true parameters. Efficiency and NEES per
segment are the harness's; detection delays, missed detections, false alarms and the excursion at
switches are defined in :mod:`adaptnav.apps.bench.structure_metrics`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from adaptnav.apps.bench import harness as h
from adaptnav.apps.bench.structure_cases import CASES, CLEAN, Case
from adaptnav.apps.bench.structure_metrics import (
    EXCURSION_WINDOW,
    Detection,
    detections,
    false_alarms,
    switch_times,
    worst_excursion,
)
from adaptnav.settings.structure import StructureSettings
from adaptnav.sim import simulate
from adaptnav.sim.timeline import NS

FDI = "adaptnav fdi"
GATE = "adaptnav gate (today)"
MAHALANOBIS = "mahalanobis_gate"
SEGMENTS = ("whole", "fault", "recovery", "switch")


@dataclass
class CaseResult:
    case: Case
    result: h.BenchmarkResult
    detections: dict[str, list[Detection]] = field(default_factory=dict)
    false_alarms: dict[str, int] = field(default_factory=dict)
    excursion: dict[str, float] = field(default_factory=dict)
    degraded_s: float = 0.0
    hours: float = 0.0
    sensors: int = 0


def contenders(case: Case, scenario) -> list[h.Contender]:
    return [h.ideal(),
            h.engine(FDI, lambda setup: case.config(setup.true_config, scenario, "fdi")),
            h.engine(GATE, lambda setup: case.config(setup.true_config, scenario, "gate")),
            h.peer(MAHALANOBIS)]


def run_case(case: Case, runs: int) -> CaseResult:
    """Run one case and measure everything the issue asks for."""
    scenario = case.load()
    result = h.run_benchmark(scenario, contenders(case, scenario), runs=runs, keep_tracks=True, progress=False)
    out = CaseResult(case, result, hours=runs * scenario.duration / 3600.0)
    expected = case.expected(scenario)
    grace = StructureSettings().readmit_after + EXCURSION_WINDOW
    for name in result.contenders:
        if name == "ideal":
            continue
        found: list[Detection] = []
        wrong, worst = 0, 0.0
        for seed in range(1, runs + 1):
            events = result.events.get((name, seed), [])
            sim = simulate(scenario, seed=seed)
            for vehicle, run in sim.vehicles.items():
                times = {s: o.t_ns / NS for s, o in run.sensors.items()}
                out.sensors = len(times)
                mine = [e for e in events if e.vehicle == vehicle]
                found += detections(expected, mine, times)
                wrong += len(false_alarms(expected, mine, grace))
                track = result.tracks.get((name, seed, vehicle))
                if track is None:
                    continue
                edges = [c.t for c in run.commands if c.t is not None] + [s.t for s in case.schedule(scenario)]
                ratio, _ = worst_excursion(track.t, track.err_position, track.var_position,
                                           switch_times(expected, mine, edges))
                worst = max(worst, ratio)
                if name == FDI:
                    dt = np.diff(track.t, append=track.t[-1])
                    out.degraded_s += float(dt[[m in ("degraded", "memory") for m in track.modes]].sum())
        out.detections[name] = found
        out.false_alarms[name] = wrong
        out.excursion[name] = worst
    return out


def _row(r: CaseResult, name: str, segment: str) -> str:
    row = r.result.row(name, segment)
    if row is None:
        return f"{'-':>6s} {'':6s} {'-':>6s}"
    return f"{row.efficiency:6.3f} {row.efficiency_se:6.3f} {row.score.nees:6.2f}"


def _delays(found: list[Detection]) -> str:
    by: dict[str, list[Detection]] = {}
    for d in found:
        by.setdefault(d.expected.label, []).append(d)
    parts = []
    for label, ds in by.items():
        hit = [d for d in ds if d.delay is not None]
        missed = len(ds) - len(hit)
        if hit:
            delay = np.median([d.delay for d in hit])
            samples = np.median([d.samples for d in hit])
            codes = ",".join(sorted({str(d.code) for d in hit}))
            parts.append(f"{label}: {delay:.3g} s / {samples:.0f} samples (median, {codes}), missed {missed}/{len(ds)}")
        else:
            parts.append(f"{label}: missed {missed}/{len(ds)}")
    return "; ".join(parts) or "-"


def print_case(r: CaseResult) -> None:
    res = r.result
    print(f"\n{r.case.label} [{r.case.scenario}, learned from {r.case.learn}]: {res.runs} runs of {res.duration:g} s")
    head = "".join(f" {seg + ' eff':>10s} {'+-se':>6s} {'NEES':>6s}" for seg in SEGMENTS)
    print(f"  {'estimator':24s}{head} {'excursion':>9s} {'false':>5s}")
    for name in res.contenders:
        if name == "ideal":
            continue
        cells = "".join(f" {_row(r, name, seg):>24s}" for seg in SEGMENTS)
        print(f"  {name:24s}{cells} {r.excursion.get(name, float('nan')):9.2f} {r.false_alarms.get(name, 0):5d}")
    for name in (FDI, GATE):  # the peer publishes no events
        if name in r.detections:
            print(f"  detection by {name}: {_delays(r.detections[name])}")
    if r.degraded_s:
        print(f"  {FDI} in memory or degraded mode: {r.degraded_s / res.runs:.0f} s per run")
    cost = ", ".join(f"{n} {1e6 * res.wall_s[n] / max(res.samples, 1):.0f}" for n in res.contenders)
    print(f"  wall time per sample (us, this machine, shared): {cost}")


def print_summary(results: list[CaseResult], clean: CaseResult | None) -> None:
    print("\nSummary (efficiency over the whole run, per case; overall = mean over the cases):")
    names = [n for n in results[0].result.contenders if n != "ideal"]
    for name in names:
        effs = [r.result.row(name, "whole").efficiency for r in results if r.result.row(name, "whole")]
        excursion = max(r.excursion.get(name, 0.0) for r in results)
        line = (f"  {name:24s} overall eff {np.mean(effs):.3f} (min {np.min(effs):.3f}), worst excursion "
                f"{excursion:.2f} x predicted RMS")
        if name != MAHALANOBIS:
            missed = sum(d.delay is None for r in results for d in r.detections.get(name, []))
            total = sum(len(r.detections.get(name, [])) for r in results)
            line += f", missed {missed}/{total}"
        print(line)
    if clean is not None:
        per = clean.hours * max(clean.sensors, 1) / 10.0
        print(f"  false alarms on {clean.hours:g} h of clean data ({clean.sensors} sensors), per sensor per 10 h: " +
              ", ".join(f"{n} {clean.false_alarms.get(n, 0) / per:.2f}" for n in names if n != MAHALANOBIS))


def run(args) -> int:
    """``adaptnav bench structure [--runs N] [--quick]``."""
    runs = args.runs or (1 if args.quick else 5)
    print(__doc__.split("Method (printed with the figures): ", 1)[1].strip())
    print(h.method())
    from adaptnav.apps.bench import structure_metrics

    print(structure_metrics.__doc__.strip())
    results = []
    for case in CASES:
        r = run_case(case, runs)
        print_case(r)
        results.append(r)
    clean_case = CLEAN if not args.quick else Case(CLEAN.label.replace("10 h", "2 h"), CLEAN.scenario,
                                                   duration=7200.0)
    clean = run_case(clean_case, runs)
    print_case(clean)
    print_summary(results, clean)
    return 0
