"""Efficiency benchmark: MSE of the ideal filter / MSE of adaptnav on the same simulated runs.

Method (printed with the figures): for each built-in scenario without faults, ``runs`` independent
simulations (seeds 1..runs). On every run three estimators see the same samples: the ideal filter
(:class:`~adaptnav.apps.bench.reference.ReferenceFilter`, true model and parameters), adaptnav's engine
given the true parameters as priors, and the engine given priors wrong by a factor 10 in every sensor's
sigma (sigma2 x 100 and / 100). The MSE of the position over all axes and over the second half of each
run, summed over runs, gives efficiency = MSE_ideal / MSE; its standard error comes from the spread of
the per-run ratios.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adaptnav.apps.bench.reference import ReferenceFilter
from adaptnav.config import EngineConfig, VehicleConfig
from adaptnav.engine import Engine
from adaptnav.evaluation.metrics import efficiency
from adaptnav.evaluation.tracks import run_against_truth

SCENARIOS = ("aircraft_position", "aircraft_pos_vel", "aircraft_pos_vel_ins", "ship")
MISTUNINGS = {"true priors": 1.0, "sigma x10": 100.0, "sigma /10": 0.01}


@dataclass(frozen=True)
class EfficiencyRow:
    scenario: str
    priors: str
    efficiency: float
    se: float
    runs: int
    nees: float
    """mean err^2/var of the engine's own predicted position variance on the same samples."""


def scaled_sigma2(config: EngineConfig, factor: float) -> EngineConfig:
    """The same configuration with every sensor's white intensity multiplied by ``factor``."""
    vehicles = {
        name: VehicleConfig(
            axes=v.axes, motion=v.motion,
            sensors={s: p.replace(sigma2=p.sigma2 * factor) for s, p in v.sensors.items()},
        )
        for name, v in config.vehicles.items()
    }
    return config.model_copy(update={
        "vehicles": vehicles,
        "sensors": {s: p.replace(sigma2=p.sigma2 * factor) for s, p in config.sensors.items()},
    })


def _reference_feed(config: EngineConfig, axes: dict[str, int]):
    filters = {
        vehicle: ReferenceFilter(config, vehicle, {s: p.kind for s, p in v.sensors.items()}, axes[vehicle])
        for vehicle, v in config.vehicles.items()
    }
    return lambda vehicle, sensor, sample: filters[vehicle].feed(vehicle, sensor, sample)


def _mse_and_nees(tracks, t0: float) -> tuple[float, float]:
    errs, ratios = [], []
    for tr in tracks.values():
        part = tr.after(t0)
        e = part.position_error
        errs.append(e.ravel() ** 2)
        ratios.append((e**2 / part.var_position).ravel())
    return float(np.concatenate(errs).mean()), float(np.concatenate(ratios).mean())


def efficiency_rows(runs: int = 20, scenarios: tuple[str, ...] = SCENARIOS, duration: float | None = None
                    ) -> list[EfficiencyRow]:
    """Measure efficiency for each scenario and priors variant (see the module docstring)."""
    from adaptnav.sim import load_scenario, simulate

    rows = []
    for name in scenarios:
        scenario = load_scenario(name)
        if duration is not None:
            scenario = scenario.model_copy(update={"duration": min(duration, scenario.duration)})
        per: dict[str, list[tuple[float, float, float]]] = {k: [] for k in MISTUNINGS}
        for seed in range(1, runs + 1):
            sim = simulate(scenario, seed=seed)
            messages = list(sim.messages())
            truth_cfg = sim.engine_config()
            axes = {v: len(a) for v, a in sim.axes.items()}
            t0 = scenario.duration / 2
            mse_ideal, _ = _mse_and_nees(run_against_truth(messages, feed=_reference_feed(truth_cfg, axes)), t0)
            for label, factor in MISTUNINGS.items():
                tracks = run_against_truth(messages, Engine(scaled_sigma2(truth_cfg, factor)))
                mse, nees = _mse_and_nees(tracks, t0)
                per[label].append((mse_ideal, mse, nees))
        for label, vals in per.items():
            a = np.array(vals)
            ratios = a[:, 0] / a[:, 1]
            rows.append(EfficiencyRow(
                name, label, efficiency(float(a[:, 0].sum()), float(a[:, 1].sum())),
                float(ratios.std(ddof=1) / np.sqrt(len(ratios))) if len(ratios) > 1 else float("nan"),
                len(ratios), float(a[:, 2].mean()),
            ))
    return rows


def print_efficiency(rows: list[EfficiencyRow]) -> None:
    print("efficiency = MSE(ideal filter) / MSE(adaptnav), position, all axes, second half of each run")
    print(__doc__.split("Method (printed with the figures): ", 1)[1].strip())
    print(f"{'scenario':24s} {'priors':12s} {'efficiency':>10s} {'+-se':>8s} {'runs':>5s} {'NEES':>7s}")
    for r in rows:
        print(f"{r.scenario:24s} {r.priors:12s} {r.efficiency:10.4f} {r.se:8.4f} {r.runs:5d} {r.nees:7.3f}")


def run(args) -> int:
    """``adaptnav bench efficiency``."""
    runs = args.runs or (3 if args.quick else 20)
    print_efficiency(efficiency_rows(runs=runs, duration=600.0 if args.quick else None))
    return 0
