"""Throughput benchmark: samples per second on one core, as ratios against a baseline in the same run.

Method (printed with the figures): the scenario ``aircraft_pos_vel_ins`` (one vehicle, two axes, three sensors:
position, velocity, astro-inertial accelerometer) is simulated once. Three loops process its samples:

* baseline: a filterpy ``KalmanFilter`` per axis on the same assembled model (the book's decoupled
  axes), ``predict()`` + ``update(z, R, H)`` per sample and axis, with the Van Loan matrices of each
  step length precomputed (so it does the minimum a Kalman filter must do);
* engine: ``Engine.feed`` for every sample (validation, structure, predict, update, estimate and
  variance, events);
* replay: ``adaptnav replay`` of the recorded MCAP file, end to end (read and decode, validate, engine,
  encode, write the output MCAP).

Each loop runs ``repeat`` times interleaved; the best time of each counts (the machine is shared).
"""

from __future__ import annotations

import itertools
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adaptnav.engine import Engine
from adaptnav.filters.discretize import DiscretizationCache
from adaptnav.models.assembly import assemble

SCENARIO = "aircraft_pos_vel_ins"
REPLAY_TARGET = 30_000.0
ENGINE_TARGET_RATIO = 2.0


@dataclass(frozen=True)
class Throughput:
    samples: int
    baseline: float
    engine: float
    replay: float

    @property
    def engine_ratio(self) -> float:
        return self.engine / self.baseline

    @property
    def replay_ratio(self) -> float:
        return self.replay / self.baseline


def _filterpy_loop(samples, config):
    """The baseline: one filterpy KalmanFilter per axis (the book's decoupled axes), same model."""
    from filterpy.kalman import KalmanFilter

    vehicle = samples[0][0]
    sensors = {}
    for _, sensor, s in samples:
        sensors.setdefault(sensor, s.kind)
    params = {name: config.sensor_for(vehicle, name, kind) for name, kind in sensors.items()}
    model = assemble(config.motion_for(vehicle), params)
    steps = DiscretizationCache(model.F, model.Qc)
    axes = len(samples[0][2].value)
    filters = []
    for _ in range(axes):
        kf = KalmanFilter(dim_x=model.n, dim_z=1)
        kf.P = model.P0 + np.diag(np.where(model.diffuse, 1e10, 0.0))
        filters.append(kf)
    H = {name: model.measurements[name].h.reshape(1, -1) for name in sensors}
    R = {name: np.array([[params[name].sigma2 / (params[name].period or 0.1)]]) for name in sensors}
    mats = {}
    for dt in {round(b[2].t - a[2].t, 9) for a, b in itertools.pairwise(samples)}:
        Phi, _, Qd = steps.step(dt)
        mats[dt] = (Phi, Qd)
    z = np.zeros(1)

    def run():
        t_prev = samples[0][2].t
        for _, sensor, s in samples:
            dt = round(s.t - t_prev, 9)
            t_prev = s.t
            for kf, value in zip(filters, s.value, strict=True):
                if dt > 0:
                    kf.F, kf.Q = mats[dt]
                    kf.predict()
                z[0] = value
                kf.update(z, R=R[sensor], H=H[sensor])

    return run


def measure(repeat: int = 3, quick: bool = False) -> Throughput:
    """Run the three loops (see the module docstring) and return samples per second of each."""
    from adaptnav.apps.replay import replay
    from adaptnav.apps.simulate import write_simulation
    from adaptnav.io.mcap.recording import RecordingWriter
    from adaptnav.sim import load_scenario, simulate

    scenario = load_scenario(SCENARIO)
    if quick:
        scenario = scenario.model_copy(update={"duration": scenario.duration / 10})
    sim = simulate(scenario, seed=1)
    samples = [(m.vehicle, m.sensor, m.payload) for m in sim.messages() if m.topic_kind == "sensor"]
    config = sim.engine_config()
    baseline_run = _filterpy_loop(samples, config)

    def engine_run():
        e = Engine(config)
        feed = e.feed
        for vehicle, sensor, s in samples:
            feed(vehicle, sensor, s)

    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "in.mcap"
        with RecordingWriter(rec) as w:
            write_simulation(sim, w)

        def replay_run():
            replay(rec, Path(tmp) / "out.mcap")

        best = {"baseline": np.inf, "engine": np.inf, "replay": np.inf}
        for _ in range(repeat):
            for name, fn in (("baseline", baseline_run), ("engine", engine_run), ("replay", replay_run)):
                t0 = time.perf_counter()
                fn()
                best[name] = min(best[name], time.perf_counter() - t0)
    n = len(samples)
    return Throughput(n, n / best["baseline"], n / best["engine"], n / best["replay"])


def print_throughput(r: Throughput) -> None:
    print("throughput, samples per second on one core (best of interleaved repeats)")
    print(__doc__.split("Method (printed with the figures): ", 1)[1].strip())
    print(f"samples per loop: {r.samples}")
    print(f"{'loop':10s} {'samples/s':>12s} {'x baseline':>11s}  target")
    print(f"{'baseline':10s} {r.baseline:12.0f} {1.0:11.2f}")
    print(f"{'engine':10s} {r.engine:12.0f} {r.engine_ratio:11.2f}  >= {ENGINE_TARGET_RATIO:.1f}x baseline: "
          f"{'met' if r.engine_ratio >= ENGINE_TARGET_RATIO else 'NOT met'}")
    print(f"{'replay':10s} {r.replay:12.0f} {r.replay_ratio:11.2f}  >= {REPLAY_TARGET:.0f}/s: "
          f"{'met' if r.replay >= REPLAY_TARGET else 'NOT met'}")


def run(args) -> int:
    """``adaptnav bench throughput``."""
    print_throughput(measure(repeat=1 if args.quick else 3, quick=args.quick))
    return 0
