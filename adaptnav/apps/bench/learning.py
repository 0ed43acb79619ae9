"""Learning at the filter's speed: what the default roles cost against the same replay without learning.

Method (printed with the figures): two streams, simulated once each and written to an MCAP file:

* ``two_1hz``: one axis, two position meters at 1 Hz on one clock (3 h, 21,600 samples);
* ``accel_pair``: one axis, two accelerometers on their own clocks at 50 and 47.9 Hz (a low-g and a
  high-g channel, 20x apart in noise; 600 s, 58,738 samples): a new step length at nearly every sample.

Each is replayed end to end (``adaptnav replay``: read, decode, engine, encode, write) with the roles
``replay`` plays (:data:`adaptnav.config.ADAPTIVE_ROLES`, learning on) and with the same roles but
``tuning = "fixed"``, interleaved, ``repeat`` times; the best time of each counts (the machine is
shared). The ratio is fixed time / default time (1: learning costs nothing). The stall is the longest
time one sample spent in ``Engine.feed`` with learning on (a fit, a retune and its covariance all run
on the sample that triggers them), from one more run that times every call; p99.9 beside it.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adaptnav.config import EngineConfig, with_adaptive_roles
from adaptnav.sim.scenario import Scenario

RATIO_TARGET = 0.7
RATE_TARGET = 5000.0
"""samples/s of the accelerometer pair with learning on."""
STALL_TARGET_S = 0.020

STREAMS: dict[str, dict] = {
    "two_1hz": {
        "duration": 10800.0, "seed": 3,
        "vehicles": [{"name": "car", "motion": {"C2": 30.0, "beta": 3e-3}, "truth": {"c0": 0.0, "c1": 1.0},
                      "sensors": [{"name": "gnss", "kind": "position", "rate": 1.0, "sigma2": 25.0},
                                  {"name": "radio", "kind": "position", "rate": 1.0, "sigma2": 2500.0}]}]},
    "accel_pair": {
        "duration": 600.0, "seed": 3,
        "vehicles": [{"name": "board", "motion": {"C2": 1e-3, "beta": 0.5}, "truth": {"c0": 0.0, "c1": 0.0},
                      "sensors": [{"name": "lowg", "kind": "acceleration", "rate": 50.0, "sigma2": 1e-5,
                                   "Omega": 0.0},
                                  {"name": "highg", "kind": "acceleration", "rate": 47.9, "sigma2": 2e-4,
                                   "Omega": 0.0}]}]},
}


@dataclass(frozen=True)
class LearningCost:
    stream: str
    samples: int
    fixed: float
    """samples/s of the replay with tuning fixed"""
    default: float
    """samples/s of the replay with the default roles"""
    stall: float
    """longest single Engine.feed with learning on, s"""
    stall_p999: float
    learned: dict[str, tuple[float, float, float]]
    """sensor -> (learned sigma2, its SE, the truth)"""

    @property
    def ratio(self) -> float:
        return self.default / self.fixed


def scenario(name: str, quick: bool = False) -> Scenario:
    spec = dict(STREAMS[name], name=name)
    if quick:
        spec["duration"] = spec["duration"] / 10
    return Scenario.model_validate(spec)


def _stalls(path: Path, config: EngineConfig) -> tuple[np.ndarray, dict[str, tuple[float, float]]]:
    """Seconds each sample spent in ``Engine.feed``, in order, and each sensor's learned white level
    at the end with its standard error (first axis)."""
    from adaptnav.engine import Engine
    from adaptnav.io.mcap.recording import read_recording
    from adaptnav.wire.keys import parse_topic
    from adaptnav.wire.parse import parse_sample

    engine = Engine(config)
    out = []
    for m in read_recording(path):
        key = parse_topic(m.topic)
        if key is None or key.kind != "sensor":
            continue
        sample = parse_sample(m.data)
        t0 = time.perf_counter()
        engine.feed(key.vehicle, key.sensor, sample, m.log_time_ns * 1e-9)
        out.append(time.perf_counter() - t0)
    learned = {}
    for vehicle in engine.vehicles.values():
        params = vehicle.params
        for name, per_axis in params.sensors.items():
            se = params.se.get((name, "sigma2"), (0.0,))
            learned[name] = (per_axis[0].sigma2, se[0] if se else 0.0)
    return np.array(out), learned


def measure(name: str, repeat: int = 3, quick: bool = False) -> LearningCost:
    """Replay one stream both ways (see the module docstring)."""
    from adaptnav.apps.replay import replay
    from adaptnav.apps.simulate import write_simulation
    from adaptnav.io.mcap.recording import RecordingWriter
    from adaptnav.sim import simulate

    sc = scenario(name, quick)
    sim = simulate(sc, seed=sc.seed)
    configs = {"fixed": with_adaptive_roles(EngineConfig(tuning="fixed")), "default": with_adaptive_roles()}
    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "in.mcap"
        with RecordingWriter(rec) as w:
            write_simulation(sim, w)
        best = dict.fromkeys(configs, np.inf)
        samples = 0
        for _ in range(repeat):
            for role, config in configs.items():
                t0 = time.perf_counter()
                stats = replay(rec, Path(tmp) / "out.mcap", config)
                best[role] = min(best[role], time.perf_counter() - t0)
                samples = stats.samples
        stalls, learned = _stalls(rec, configs["default"])
    truth = {s.name: s.sigma2 for v in sc.vehicles for s in v.sensors}
    return LearningCost(name, samples, samples / best["fixed"], samples / best["default"], float(stalls.max()),
                        float(np.quantile(stalls, 0.999)),
                        {k: (*v, truth[k]) for k, v in learned.items() if k in truth})


def print_costs(costs: list[LearningCost]) -> None:
    print("learning at the filter's speed: replay with the default roles against tuning fixed")
    print(__doc__.split("Method (printed with the figures): ", 1)[1].strip())
    print(f"{'stream':12s} {'samples':>8s} {'fixed/s':>9s} {'default/s':>10s} {'ratio':>6s} "
          f"{'stall ms':>9s} {'p99.9 ms':>9s}")
    for c in costs:
        print(f"{c.stream:12s} {c.samples:8d} {c.fixed:9.0f} {c.default:10.0f} {c.ratio:6.2f} "
              f"{1e3 * c.stall:9.1f} {1e3 * c.stall_p999:9.2f}")
    print("learned white levels at the end (sigma2 +- SE, the truth):")
    for c in costs:
        print(f"  {c.stream}: " + ", ".join(f"{k} {v:.3g} +- {se:.2g} ({t:.3g})"
                                            for k, (v, se, t) in sorted(c.learned.items())))
    print(f"targets: ratio >= {RATIO_TARGET} on both; accel_pair >= {RATE_TARGET:.0f} samples/s with learning; "
          f"no sample stalls more than {1e3 * STALL_TARGET_S:.0f} ms")
    for c in costs:
        verdicts = [f"ratio {'met' if c.ratio >= RATIO_TARGET else 'NOT met'}",
                    f"stall {'met' if c.stall <= STALL_TARGET_S else 'NOT met'}"]
        if c.stream == "accel_pair":
            verdicts.append(f"rate {'met' if c.default >= RATE_TARGET else 'NOT met'}")
        print(f"  {c.stream}: {', '.join(verdicts)}")


def run(args) -> int:
    """``adaptnav bench learning``."""
    quick = bool(getattr(args, "quick", False))
    print_costs([measure(name, repeat=1 if quick else 3, quick=quick) for name in STREAMS])
    return 0
