"""``adaptnav bench accuracy``, part 1: is the predicted variance honest, in every kind of segment?

Method (printed with the figures): each scenario of the tuning and structure benchmarks (and the
accuracy scenarios) is simulated ``runs`` times (seeds 1..runs) and run through the shared harness
(:mod:`adaptnav.apps.bench.harness`) by the contenders of :mod:`.accuracy_contenders`: adaptnav with
the filter's own covariance (``covariance``) and with the honest indicator (``honest``), each with the
true parameters and with emulated learned ones (values drawn as a learned estimate's, with their
standard errors); the honest indicator with wrong fixed parameters (sigma2 and B2 a quarter of the
truth); adaptnav learning every parameter with its self-tuner from no knowledge (when installed),
with each indicator, and with the honest one behind the fault-detection policy ``fdi`` (the intended
defaults: "adaptnav honest, auto-tuned, fdi"); and the peers a user picks today with the same wrong
parameters: a Kalman filter that keeps them, and Sage-Husa, which adapts the white noise. Per segment
(steady, learning, switch, fault, recovery, drift; :mod:`adaptnav.evaluation.segments`) the harness
gives calibration NEES = mean(err^2 / predicted variance) of the position and the share of errors
inside the 2-sigma band,
each with its SE from the effectively independent samples n_eff (Sokal's integrated autocorrelation
time of err/sigma; errors correlated over the whole run count once per run and axis). Targets: NEES
in [0.85, 1.2], coverage in [0.93, 0.97]; a cell is "on target" when its interval (figure +- 2 SE)
meets the target band, and "resolved" when the interval is narrower than the band.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from adaptnav.apps.bench import harness as h
from adaptnav.apps.bench.accuracy_contenders import contenders

NEES_TARGET = (0.85, 1.2)
COVERAGE_TARGET = (0.93, 0.97)
SEGMENTS = ("steady", "learning", "switch", "fault", "recovery", "drift")

TUNING_SCENARIOS = ("aircraft_position", "aircraft_pos_vel", "sigma_drift", "region_drift", "coloured_noise",
                    "two_position_meters", "ship")
STRUCTURE_SCENARIOS = ("schedule_vpv", "velocity_then_fix", "pos_astro_dropout", "pos_astro_vel_failure",
                       "three_channel_faults", "jamming", "periodic_fixes", "position_and_fixes")
ACCURACY_SCENARIOS = ("accuracy_bias_by_range",)
QUICK_SCENARIOS = ("aircraft_pos_vel", "jamming", "velocity_then_fix")


def _from_module(module: str, attribute: str) -> list[str]:
    """Scenario names another benchmark lists, if it is installed."""
    try:
        mod = importlib.import_module(module)
    except ImportError:
        return []
    value = getattr(mod, attribute, ())
    names = []
    for item in value:
        name = getattr(item, "scenario", item)
        if isinstance(name, str):
            names.append(name)
    return names


def scenarios() -> list[str]:
    """The tuning and structure benchmarks' scenarios (theirs when they are installed, else the built-in
    ones they exercise) and the accuracy scenarios, each once."""
    names = list(TUNING_SCENARIOS) + _from_module("adaptnav.apps.bench.tuning", "SCENARIOS")
    names += list(STRUCTURE_SCENARIOS) + _from_module("adaptnav.apps.bench.structure_cases", "CASES")
    names += list(ACCURACY_SCENARIOS)
    seen: list[str] = []
    for n in names:
        if n not in seen:
            try:
                h.bench_scenario(n)
            except (ValueError, FileNotFoundError, OSError):
                continue
            seen.append(n)
    return seen


@dataclass(frozen=True)
class Cell:
    scenario: str
    estimator: str
    segment: str
    nees: float
    nees_se: float
    coverage: float
    coverage_se: float
    n_eff: float

    def _meets(self, value: float, se: float, band: tuple[float, float]) -> bool:
        return value + 2.0 * se >= band[0] and value - 2.0 * se <= band[1]

    @property
    def on_target(self) -> bool:
        return self._meets(self.nees, self.nees_se, NEES_TARGET) and \
            self._meets(self.coverage, self.coverage_se, COVERAGE_TARGET)

    @property
    def resolved(self) -> bool:
        return 4.0 * self.nees_se < NEES_TARGET[1] - NEES_TARGET[0]


def cells(result: h.BenchmarkResult, segments: Sequence[str] = SEGMENTS) -> list[Cell]:
    out = []
    for r in result.position:
        if r.segment in segments and r.estimator != result.reference:
            s = r.score
            out.append(Cell(result.scenario, r.estimator, r.segment, s.nees, s.nees_se, s.coverage,
                            s.coverage_se, s.n_eff))
    return out


def _f(x: float) -> str:
    return "   -  " if x != x else (f"{x:6.2f}" if abs(x) < 1e3 else f"{x:6.0e}")


def table(result: h.BenchmarkResult, segments: Sequence[str] = SEGMENTS) -> str:
    """One scenario: per contender, NEES +- SE / coverage / n_eff per segment."""
    present = [s for s in segments if any(r.segment == s for r in result.position)]
    head = f"{'':30s}" + "".join(f" {s:>27s}" for s in present)
    sub = f"{'contender':30s}" + "".join(f" {'NEES':>6s} {'+-se':>6s} {'cover':>6s} {'n_eff':>6s}" for _ in present)
    lines = [f"{result.scenario}: {result.runs} runs of {result.duration:g} s", head, sub]
    for name in result.contenders:
        if name == result.reference:
            continue
        line = f"{name:30s}"
        for seg in present:
            r = result.row(name, seg)
            if r is None:
                line += f" {'':27s}"
                continue
            s = r.score
            line += f" {_f(s.nees)} {_f(s.nees_se)} {s.coverage:6.3f} {s.n_eff:6.0f}"
        lines.append(line)
    return "\n".join(lines)


def summary(all_cells: Sequence[Cell], names: Sequence[str], segments: Sequence[str] = SEGMENTS) -> str:
    """Per contender and segment: cells on target / cells, over the scenarios, and how many resolved."""
    lines = ["calibration on target (NEES in [0.85, 1.2] and coverage in [0.93, 0.97] within 2 SE) / scenarios, "
             "(resolved: 4 SE narrower than the NEES band)",
             f"{'contender':30s}" + "".join(f" {s:>12s}" for s in segments)]
    for name in names:
        line = f"{name:30s}"
        for seg in segments:
            mine = [c for c in all_cells if c.estimator == name and c.segment == seg]
            if not mine:
                line += f" {'-':>12s}"
                continue
            ok = sum(c.on_target for c in mine)
            res = sum(c.resolved for c in mine)
            line += f" {f'{ok}/{len(mine)} ({res})':>12s}"
        lines.append(line)
    return "\n".join(lines)


def run_calibration(runs: int, quick: bool, names: Sequence[str] | None = None, progress: bool | None = None
                    ) -> Iterator[h.BenchmarkResult]:
    """The harness's result of every scenario, one after the other (``quick``: three scenarios, 1200 s)."""
    for name in names or (QUICK_SCENARIOS if quick else scenarios()):
        yield h.run_benchmark(name, contenders(), runs=runs, duration=1200.0 if quick else None, progress=progress)
