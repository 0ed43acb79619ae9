"""``adaptnav bench family``: learning judged on a randomized family of streams, with held-out seeds.

Each stream is drawn by :func:`~adaptnav.apps.bench.family_streams.draw_stream` (what the family covers
and what it does not is said there and in the README). Every contender sees the same samples and
commands of the stream, from no knowledge unless said otherwise:

* ``default``: adaptnav with the roles ``adaptnav replay`` plays (:data:`adaptnav.config.ADAPTIVE_ROLES`);
* ``fixed``: the same roles with ``tuning = "fixed"``: the book's priors of each kind, never changed;
* ``fdi`` (or ``gate`` once ``fdi`` is the default): the default roles with the other structure policy;
* ``sage_husa``, ``vbakf``: the adaptive white-noise filters users pick, on the default model;
* ``sage_husa_ts``, ``vbakf_ts``: the same given the **true state structure**: the slow error states of
  the truth, with their true B2 and gamma (white levels and motion still at the priors), so that a
  score is not lost by construction;
* ``em_ts`` (with ``--offline``): pykalman's EM over the whole record on the true structure, learning
  Q and R offline: the offline maximum-likelihood bound of a white-level learner;
* ``ideal``: the Kalman filter with the true model, parameters and schedule (1.0 by definition).

Per stream: efficiency = MSE(ideal) / MSE(contender) of the position over every axis, the first 10 %
of the run excluded; NEES = mean(err^2/var) and the 2-sigma coverage of the contender's own predicted
variance. Over the family: the median, 10th percentile and worst efficiency, the share of streams
where ``default`` is below ``fixed`` (and by more than 10 %) and below the best online peer, the
calibration band's share, the fault streams' median, and the parameters that ``default`` reported last
against the truth at the end of the run.

Seeds from :data:`~adaptnav.apps.bench.family_streams.TRAINING_SEEDS` on are training seeds: every
constant of the tuner is chosen on them. Quoted figures come from held-out seeds below it
(``--split test``, the default).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from adaptnav.apps.bench.family_streams import TRAINING_SEEDS, Stream, draw_stream
from adaptnav.apps.bench.harness import Input, PerVehicle, run_contender
from adaptnav.apps.bench.peers import PEERS
from adaptnav.apps.bench.peers.ideal import ScheduledReference, known_schedules
from adaptnav.apps.bench.tuning_axes import JOINED, paired_errors
from adaptnav.apps.bench.tuning_runs import Published, RecordingEngine
from adaptnav.config import ADAPTIVE_ROLES, EngineConfig, VehicleConfig, with_adaptive_roles
from adaptnav.engine import Engine
from adaptnav.evaluation.scoring import Score, ScoreAccumulator, pieces, verdict
from adaptnav.models.params import DEFAULT_SIGMA2, SensorParams
from adaptnav.sim import Simulation, simulate
from adaptnav.sim.timeline import NS
from adaptnav.types import ParamReport, SensorSample

EXCLUDED_SHARE = 0.1
"""The first share of each run is left out of every figure (the start from no knowledge)."""
ONLINE_PEERS = ("sage_husa", "vbakf", "sage_husa_ts", "vbakf_ts")

# ---------------------------------------------------------------- the stream's inputs


@dataclass
class Prepared:
    """One stream simulated: the joined vehicle's inputs, the per-axis vehicles' inputs, the truth."""

    stream: Stream
    sim: Simulation
    joined: list[Input]
    per_axis: list[Input]
    kinds: dict[str, str]
    truth_t_ns: np.ndarray
    truth: np.ndarray


def prepare(stream: Stream) -> Prepared:
    """Simulate ``stream`` and join its one-axis vehicles into one vehicle :data:`JOINED`."""
    sim = simulate(stream.scenario(), seed=stream.seed)
    axes = stream.axis_names()
    runs = [sim.vehicles[a] for a in axes]
    kinds = dict(runs[0].kinds)
    joined: list[tuple[float, Input]] = []
    for sensor, kind in kinds.items():
        outs = [r.sensors[sensor] for r in runs]
        t_ns = outs[0].t_ns
        values = np.stack([o.value[:, 0] for o in outs], axis=1)
        for k in range(t_ns.size):
            t = t_ns[k] / NS
            joined.append((t, (True, JOINED, sensor, SensorSample(t, kind, tuple(values[k].tolist())))))
    per_axis: list[Input] = []
    for m in sim.messages():
        if m.topic_kind == "truth":
            continue
        per_axis.append((m.topic_kind == "sensor", m.vehicle, m.sensor, m.payload))
        if m.topic_kind == "command" and m.vehicle == axes[0]:
            joined.append((m.t, (False, JOINED, None, m.payload)))
    # in time order, at equal times commands before samples, samples by sensor (as the simulator orders them)
    joined.sort(key=lambda x: (x[0], x[1][0], x[1][2] or ""))
    truth = np.stack([r.truth.position[:, 0] for r in runs], axis=1)
    return Prepared(stream, sim, [x for _, x in joined], per_axis, kinds, runs[0].truth.t_ns, truth)


# ---------------------------------------------------------------- contenders


Build = Callable[[Prepared], object]


def true_structure(p: Prepared) -> EngineConfig:
    """The priors of every kind, with the true slow error states (B2, gamma) of the sensors that have one."""
    sensors = {}
    for s in p.stream.sensors:
        kind = s.estimator_kind
        sensors[s.name] = SensorParams(kind=kind, sigma2=DEFAULT_SIGMA2[kind],  # type: ignore[arg-type]
                                       B2=s.B2, gamma=s.gamma)
    return EngineConfig(vehicles={JOINED: VehicleConfig(sensors=sensors)})


def _peer(name: str, config: Callable[[Prepared], EngineConfig]) -> Build:
    def build(p: Prepared) -> object:
        return PEERS[name](config(p), JOINED, p.kinds, p.stream.axes)
    return build


def contenders(offline: bool) -> dict[str, Build]:
    """The contenders by name (see the module docstring)."""
    def default_config(_: Prepared) -> EngineConfig:
        return EngineConfig()

    other = "gate" if ADAPTIVE_ROLES["structure"] == "fdi" else "fdi"
    out: dict[str, Build] = {
        "default": lambda p: RecordingEngine(with_adaptive_roles(), Published()),
        "fixed": lambda p: Engine(with_adaptive_roles(EngineConfig(tuning="fixed"))),
        other: lambda p: Engine(with_adaptive_roles(EngineConfig(structure=other))),
        "sage_husa": _peer("sage_husa", default_config),
        "vbakf": _peer("vbakf", default_config),
        "sage_husa_ts": _peer("sage_husa", true_structure),
        "vbakf_ts": _peer("vbakf", true_structure),
    }
    if offline:
        out["em_ts"] = _peer("em_offline", true_structure)
    return out


# ---------------------------------------------------------------- scoring


@dataclass(frozen=True)
class StreamScore:
    """One contender on one stream."""

    efficiency: float
    calibration: Score | None
    seconds: float

    @property
    def nees(self) -> float:
        return self.calibration.nees if self.calibration is not None else math.inf

    @property
    def coverage(self) -> float:
        return self.calibration.coverage if self.calibration is not None else 0.0

    @property
    def calibrated(self) -> bool:
        """Not OFF: NEES and coverage inside their bands or within 2 SE of them."""
        return self.calibration is not None and verdict(self.calibration) != "OFF"


def _figures(t: np.ndarray, err: np.ndarray, var: np.ndarray, start: float) -> tuple[float, Score | None]:
    """(MSE, calibration score with its SEs from the effectively independent samples) after ``start``."""
    keep = t >= start
    e, v = err[keep], var[keep]
    if e.size == 0 or not np.isfinite(e).all():
        return math.inf, None
    mse = float(np.mean(e * e))
    if not (np.isfinite(v).all() and (v > 0.0).all()):
        return mse, None  # an unbounded (dead-reckoning) or broken variance: not calibrated
    acc = ScoreAccumulator()
    for piece in pieces(np.ones(t[keep].size, dtype=bool)):
        acc.add(t[keep][piece], e[piece], v[piece])
    return mse, acc.score()


@dataclass
class StreamResult:
    """Everything measured on one stream."""

    stream: Stream
    scores: dict[str, StreamScore]
    samples: int = 0
    params: dict[str, list[float]] = field(default_factory=dict)
    """Parameter checks of ``default`` (see :func:`_parameter_checks`)."""


def _parameter_checks(p: Prepared, reports: Sequence[ParamReport]) -> dict[str, list[float]]:
    """From the last ParamReport: |ln(sigma2_hat / sigma2)| and whether value +- 2 SE covers the truth
    (sigma2 of every sensor and axis), whether a slow component is reported learned (SE below the value)
    for a sensor that has none, and |ln(C2_hat / C2)| per axis."""
    out: dict[str, list[float]] = {"ln_sigma2": [], "covered": [], "false_slow": [], "ln_C2": []}
    if not reports:
        return out
    last = reports[-1]
    end = p.stream.duration
    for a, axis in enumerate(p.stream.axis_names()):
        motion, sensors = p.sim.vehicles[axis].params.at(end)
        c2 = last.motion.get("C2")
        if c2 is not None:
            out["ln_C2"].append(abs(math.log(_axis(c2.value, a) / motion.C2)))
        for s in p.stream.sensors:
            reported = last.sensors.get(s.name, {})
            v = reported.get("sigma2")
            if v is None:
                continue
            value, se = _axis(v.value, a), _axis(v.se, a)
            if 0.0 < se < value:
                truth = sensors[s.name].sigma2
                out["ln_sigma2"].append(abs(math.log(value / truth)))
                out["covered"].append(float(abs(value - truth) <= 2.0 * se))
            if not s.has_slow and s.kind != "fixes":
                b2 = reported.get("B2")
                learned = b2 is not None and 0.0 < _axis(b2.se, a) < _axis(b2.value, a)
                out["false_slow"].append(float(learned))
    return out


def _axis(value: float | Sequence[float], a: int) -> float:
    return float(value[a] if isinstance(value, (list, tuple)) else value)


def run_stream(stream: Stream, builds: dict[str, Build]) -> StreamResult:
    """Every contender and the ideal filter on one stream."""
    p = prepare(stream)
    start = EXCLUDED_SHARE * stream.duration
    # the ideal filter: each axis on its own one-axis vehicle with its true parameters and schedule
    began = time.perf_counter()
    schedules = known_schedules(p.sim)
    config = p.sim.engine_config()

    reference = PerVehicle({v: ScheduledReference(config, v, dict(p.sim.vehicles[v].kinds), 1, schedules[v])
                            for v in stream.axis_names()})
    ideal, _ = run_contender(reference, p.per_axis)
    parts = [paired_errors(ideal.get(v, []), p.truth_t_ns, p.truth, a) for a, v in enumerate(stream.axis_names())]
    t = parts[0][0]
    mse_ideal, calibration = _figures(t, np.concatenate([x[1] for x in parts], axis=1),
                                      np.concatenate([x[2] for x in parts], axis=1), start)
    scores = {"ideal": StreamScore(1.0, calibration, time.perf_counter() - began)}
    result = StreamResult(stream, scores, p.sim.n_samples)
    for name, build in builds.items():
        began = time.perf_counter()
        feeder = build(p)
        estimates = run_contender(feeder, p.joined)[0].get(JOINED, [])
        seconds = time.perf_counter() - began
        if not estimates:
            scores[name] = StreamScore(0.0, None, seconds)
            continue
        mse, calibration = _figures(*paired_errors(estimates, p.truth_t_ns, p.truth, None), start)
        eff = mse_ideal / mse if mse > 0.0 and math.isfinite(mse) else 0.0
        scores[name] = StreamScore(eff, calibration, seconds)
        if name == "default":
            result.params = _parameter_checks(p, feeder.store.reports)  # type: ignore[attr-defined]
    return result


# ---------------------------------------------------------------- the family


def seeds(split: str, first: int, n: int) -> list[int]:
    """``n`` seeds of the split from ``first`` (an offset within the split)."""
    base = TRAINING_SEEDS if split == "train" else 1
    out = [base + first + i for i in range(n)]
    if split == "test" and out[-1] >= TRAINING_SEEDS:
        raise ValueError(f"held-out seeds stop below {TRAINING_SEEDS}")
    return out


def _q(values: Sequence[float], q: float) -> float:
    return float(np.quantile(np.asarray(values, dtype=float), q)) if values else math.nan


def summary(results: Sequence[StreamResult], names: Sequence[str]) -> str:
    """The family's distribution and the targets' shares."""
    lines = [f"{'contender':14s} {'median':>7s} {'p10':>7s} {'worst':>7s} {'NEES med':>9s} {'calib ok':>9s} "
             f"{'us/sample':>10s}"]
    samples = sum(r.samples for r in results)
    for name in ["ideal", *names]:
        effs = [r.scores[name].efficiency for r in results if name in r.scores]
        nees = [r.scores[name].nees for r in results if name in r.scores]
        ok = [r.scores[name].calibrated for r in results if name in r.scores]
        secs = sum(r.scores[name].seconds for r in results if name in r.scores)
        lines.append(f"{name:14s} {_q(effs, 0.5):7.3f} {_q(effs, 0.1):7.3f} {min(effs):7.3f} "
                     f"{_q(nees, 0.5):9.3f} {np.mean(ok):9.2f} {1e6 * secs / max(samples, 1):10.1f}")
    d = [r.scores["default"].efficiency for r in results]
    f = [r.scores["fixed"].efficiency for r in results]
    online = [n for n in ONLINE_PEERS if n in names]
    best = [max(r.scores[n].efficiency for n in online) for r in results]
    n = len(results)
    lines.append("")
    lines.append(f"streams {n}; default below fixed on {sum(a < b for a, b in zip(d, f, strict=True)) / n:.0%}"
                 f" (by more than 10 %: {sum(a < 0.9 * b for a, b in zip(d, f, strict=True)) / n:.0%}),"
                 f" below the best online peer on {sum(a < b for a, b in zip(d, best, strict=True)) / n:.0%}")
    faults = [r.scores["default"].efficiency for r in results if r.stream.has_fault]
    if faults:
        lines.append(f"fault streams {len(faults)}: default median {_q(faults, 0.5):.3f}")
    params: dict[str, list[float]] = {}
    for r in results:
        for k, v in r.params.items():
            params.setdefault(k, []).extend(v)
    if params.get("ln_sigma2"):
        lines.append(f"parameters (default, last ParamReport): median |ln(sigma2_hat/sigma2)| "
                     f"{_q(params['ln_sigma2'], 0.5):.3f} over {len(params['ln_sigma2'])} learned levels, "
                     f"2-SE coverage {np.mean(params['covered']):.2f}; slow component reported learned for "
                     f"{np.mean(params['false_slow']) if params['false_slow'] else math.nan:.1%} of "
                     f"{len(params['false_slow'])} sensor-axes without one; C2 within 1.5x on "
                     f"{np.mean(np.array(params['ln_C2']) <= math.log(1.5)) if params['ln_C2'] else math.nan:.0%}"
                     f" of {len(params['ln_C2'])} axes")
    return "\n".join(lines)


def stream_row(r: StreamResult, names: Sequence[str]) -> str:
    cells = " ".join(f"{r.scores[n].efficiency:6.3f}" for n in names)
    d = r.scores["default"]
    return f"{r.stream.seed:6d} {r.stream.describe():44s} {cells}  {d.nees:6.2f} {d.coverage:5.3f}"


METHOD = (
    "Method: streams drawn at random (adaptnav/apps/bench/family_streams.py: 1-4 axes, 2-5 sensors of\n"
    "the kinds position, velocity, accelerometer and fixes, levels log-uniform over four decades around\n"
    "the defaults, a slow error in about half of the sensors and none in the rest, motion C2 and beta\n"
    "each 10^[-2,2] off the defaults per axis, steps, ramps, dropouts and faults in stated shares).\n"
    "Every contender sees the same samples from no knowledge; eff = MSE(ideal) / MSE, position over all\n"
    "axes, the first 10 % of each run excluded; NEES and 2-sigma coverage of the contender's own\n"
    "variance (calib ok: NEES in [0.85, 1.2] and coverage in [0.93, 0.97], or within 2 SE of them, the SE\n"
    "from the effectively independent samples of the stream). Training seeds are\n"
    f">= {TRAINING_SEEDS}; held-out seeds (the figures quoted) are below it."
)


def _stream(seed: int, offline: bool) -> StreamResult:
    return run_stream(draw_stream(seed), contenders(offline))


def _results(seeds: Sequence[int], jobs: int, offline: bool) -> Iterator[StreamResult]:
    """The streams' results in seed order, from ``jobs`` processes (this one when 1)."""
    one = partial(_stream, offline=offline)
    if jobs <= 1:
        yield from map(one, seeds)
        return
    with ProcessPoolExecutor(jobs) as pool:
        yield from pool.map(one, seeds)


def run(args: argparse.Namespace) -> int:
    n = getattr(args, "streams", None) or 24
    split = getattr(args, "split", None) or "test"
    first = getattr(args, "seed", None) or 0
    builds = contenders(bool(getattr(args, "offline", False)))
    names = list(builds)
    print(METHOD)
    print(f"split {split}, streams {n} from seed offset {first}")
    print(f"{'seed':>6s} {'stream':44s} " + " ".join(f"{x[:6]:>6s}" for x in names) + "  NEES  cover")
    jobs = max(1, int(getattr(args, "jobs", None) or 1))
    results = []
    for r in _results(seeds(split, first, n), jobs, bool(getattr(args, "offline", False))):
        results.append(r)
        print(stream_row(r, names), flush=True)
    print()
    print(summary(results, names))
    sys.stdout.flush()
    return 0
