"""``adaptnav bench peers``: the adaptive filters users pick today against the ideal filter.

What is measured, group by group (the project guide's statements about the peers): on simulated runs a
twenty-line Sage-Husa or variational-Bayes adaptive filter

* ``white``: recovers nearly all the accuracy when only white-noise levels are wrong;
* ``slow``: loses 70-90 % of it when a sensor has a slow error component;
* ``bias``: loses a quarter when one of three meters takes a lasting bias;
* ``fault``: loses nearly all when one freezes or spikes.

Each experiment is a scenario, the nominal model every contender but the ideal filter assumes, and the
segment the statement is about: ``white``, the true model with every sigma2 x 100 or / 100 (sigma wrong by
10), scored in steady state (after the first 600 s); ``slow``, the true white levels with the slow error
states left out (a white-noise model), steady state; ``bias`` and ``fault``, the true model (faults are
not in anyone's model), scored during the fault. Contenders: the ideal filter (true model, parameters and
schedule, faulty samples left out, :mod:`.ideal`), adaptnav's engine with the same nominal priors and its
configured roles, and the peers of this package with their documented constants. The figure of a
statement is the efficiency MSE(ideal) / MSE of the position in its segment; "lost" = 1 - efficiency.
How every figure is computed (:mod:`adaptnav.apps.bench.harness`) is printed above the tables.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass

from adaptnav.apps.bench import harness as h
from adaptnav.apps.bench.harness_configs import nominal
from adaptnav.config import EngineConfig
from adaptnav.sim import Scenario
from adaptnav.sim.scenario import BiasStep

CLAIMS: dict[str, tuple[str, float, float]] = {
    "white": ("recovers nearly all the accuracy when only white-noise levels are wrong", 0.90, math.inf),
    "slow": ("loses 70-90 % of it when a sensor has a slow error component", 0.10, 0.30),
    "bias": ("loses a quarter when one of three meters takes a lasting bias", 0.65, 0.85),
    "fault": ("loses nearly all when one freezes or spikes", 0.0, 0.10),
}
"""group -> (statement, lowest and highest efficiency it allows; an efficiency may exceed 1 by chance)."""

NAMED = ("sage_husa", "vbakf")
"""The methods the statements name."""
PEER_ORDER = ("sage_husa", "vbakf", "covariance_matching", "em_offline", "nominal", "mahalanobis_gate", "adaptnav")


@dataclass(frozen=True)
class Experiment:
    group: str
    scenario: str
    model: str
    config: Callable[[h.RunSetup], EngineConfig]
    segment: str
    bias: float | None = None
    """A ``bias_step`` value replacing the scenario's own (a variant of one scenario file)."""

    @property
    def label(self) -> str:
        return self.scenario + (f" (bias {self.bias:g} m)" if self.bias is not None else "")


EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment("white", "aircraft_position", "sigma2 x 100", nominal(100.0), "steady"),
    Experiment("white", "aircraft_position", "sigma2 / 100", nominal(0.01), "steady"),
    Experiment("white", "pos_vel_white", "sigma2 x 100", nominal(100.0), "steady"),
    Experiment("white", "pos_vel_white", "sigma2 / 100", nominal(0.01), "steady"),
    Experiment("slow", "pos_vel_slow", "no slow error states", nominal(slow=False), "steady"),
    Experiment("slow", "two_position_meters", "no slow error states", nominal(slow=False), "steady"),
    Experiment("slow", "coloured_noise", "no slow error states", nominal(slow=False), "steady"),
    Experiment("bias", "three_meters_bias", "true parameters", nominal(), "fault", bias=300.0),
    Experiment("bias", "three_meters_bias", "true parameters", nominal(), "fault", bias=1000.0),
    Experiment("fault", "three_meters_stuck", "true parameters", nominal(), "fault"),
    Experiment("fault", "three_meters_spikes", "true parameters", nominal(), "fault"),
    Experiment("fault", "three_channel_faults", "true parameters", nominal(), "fault"),
)


def with_bias(scenario: Scenario, value: float) -> Scenario:
    """The scenario with every ``bias_step`` fault's value replaced by ``value``."""
    vehicles = []
    for v in scenario.vehicles:
        sensors = [s.model_copy(update={"faults": [f.model_copy(update={"value": value}) if isinstance(f, BiasStep)
                                                   else f for f in s.faults]}) for s in v.sensors]
        vehicles.append(v.model_copy(update={"sensors": sensors}))
    return scenario.model_copy(update={"vehicles": vehicles})


def contenders(config: Callable[[h.RunSetup], EngineConfig], offline: bool = True) -> list[h.Contender]:
    """The ideal filter, adaptnav and the peers, all but the ideal one assuming ``config``."""
    names = ["nominal", "sage_husa", "covariance_matching", "vbakf", "mahalanobis_gate"]
    if offline:
        names.append("em_offline")
    return [h.ideal(), h.engine("adaptnav", config), *(h.peer(n, config=config) for n in names)]


@dataclass(frozen=True)
class Finding:
    experiment: Experiment
    result: h.BenchmarkResult


def run_experiment(e: Experiment, runs: int, offline: bool = True, progress: bool | None = None) -> Finding:
    scenario = h.bench_scenario(e.scenario)
    if e.bias is not None:
        scenario = with_bias(scenario, e.bias)
    result = h.run_benchmark(scenario, contenders(e.config, offline), runs=runs, progress=progress)
    return Finding(e, result)


def _verdict(eff: float, se: float, low: float, high: float) -> str:
    """"yes" inside the claimed range, "no" when eff +- 2 SE misses it, "?" otherwise."""
    if not math.isfinite(eff):
        return "?"
    if low <= eff <= high:
        return "yes"
    margin = 2.0 * se if math.isfinite(se) else 0.0
    return "no" if eff + margin < low or eff - margin > high else "?"


def summary(findings: list[Finding]) -> str:
    """One line per experiment: efficiency of every contender in the statement's segment."""
    present = [n for n in PEER_ORDER if any(n in f.result.contenders for f in findings)]
    lines = ["efficiency in the statement's segment (+- SE over runs); lost = 1 - efficiency; "
             "in range: yes / no (eff +- 2 SE outside) / ?",
             f"{'group':6s} {'scenario':38s} {'nominal model':21s} {'segment':8s} {'n_eff':>6s} "
             + " ".join(f"{n[:13]:>13s}" for n in present) + "  claimed    in range (" + ", ".join(NAMED) + ")"]
    for f in findings:
        e, r = f.experiment, f.result
        ideal = r.row("ideal", e.segment)
        cells = []
        for n in present:
            row = r.row(n, e.segment)
            cells.append(f"{row.efficiency:6.3f}+-{row.efficiency_se:5.3f}" if row is not None else f"{'-':>13s}")
        _, low, high = CLAIMS[e.group]
        claimed = f">={low:.2f}" if high == math.inf else f"{low:.2f}-{high:.2f}"
        verdicts = []
        for n in NAMED:
            row = r.row(n, e.segment)
            verdicts.append(_verdict(row.efficiency, row.efficiency_se, low, high) if row is not None else "?")
        n_eff = f"{ideal.score.n_eff:6.0f}" if ideal is not None else f"{'-':>6s}"
        lines.append(f"{e.group:6s} {e.label:38s} {e.model:21s} {e.segment:8s} {n_eff} " + " ".join(cells)
                     + f"  {claimed:9s}  " + ", ".join(verdicts))
    lines.append("claims: " + "; ".join(f"{g}: {text}" for g, (text, _, _) in CLAIMS.items()))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """``adaptnav bench peers [--runs N] [--quick]``: quick = 2 runs, without the offline EM peer."""
    runs = args.runs or (2 if args.quick else 10)
    print(__doc__.split("\n\n", 1)[1].strip())
    print()
    print(h.method())
    findings = []
    for e in EXPERIMENTS:
        f = run_experiment(e, runs, offline=not args.quick)
        findings.append(f)
        print()
        print(f"[{e.group}] {e.label}, nominal model: {e.model}")
        print(h.format_result(f.result, segments=("whole", e.segment), with_method=False))
    print()
    print(summary(findings))
    return 0
