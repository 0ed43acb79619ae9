"""Real recordings: what can be scored without a truth (issue 14).

Method (printed with the figures): each wire-v1 recording of tests/data/real (tests/data/README.md) is
replayed in-process exactly as ``adaptnav replay IN --output OUT`` does by default (the adaptive roles,
no configuration; its outputs are not written), with estimates carrying their optional innovation
fields (``innovations = true``, which changes nothing else).

* One-sensor-ahead NIS, per sensor and axis: each sample's innovation against the filter's prediction
  from every sample before it, squared over its predicted variance h P h' + r (the ``innovation``
  field squared); its mean over the second half of the recording (learning settled) and over the whole,
  each with its SE from batch means (about sqrt(n) batches of sqrt(n) samples; n_eff = var / SE^2).
  Target [0.8, 1.25].
* White levels, per sensor: the learned sigma2 of the last ParamReport as a per-sample variance
  (sigma2 / median dt) against the variance of the samples where the device rests, plus the floor
  step^2/12 of a quantised channel (the step: the lattice the values lie on; quantised when its
  levels are at most a quarter of its samples). Rest: 0.5 s windows from the vehicle's first sample;
  an accelerometer's window is flat when its variance is at most 2.5x half its mean square successive
  difference (no slow change in it) and at most 4x the variance of the channel's quietest such
  window; the device rests where every accelerometer is flat, in runs of >= 2 windows; the variance
  is pooled about each segment's mean. learned / (floor + rest): target [0.8, 4] for a quantised
  channel.
* Coarse/fine pair (two accelerometers of one vehicle): the learned per-sample variance of the
  quieter one over the other's; the data's answer is the same ratio of their rest variances. Target:
  learned 10x quieter (ratio <= 0.1) where the rest ratio is.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from adaptnav.config import EngineConfig, with_adaptive_roles
from adaptnav.evaluation.innovations import NIS_BAND, MeanSE, NisScore, innovation_series, nis_score
from adaptnav.evaluation.rest import Channel, rest_segments
from adaptnav.evaluation.white_levels import FINE_COARSE_TARGET, WHITE_BAND, WhiteLevel, fine_coarse, white_level

RECORDINGS = Path("tests") / "data" / "real"
"""Where a checkout keeps the real recordings: looked for from the working directory, then beside the
package (a checkout's ``adaptnav``)."""


def recordings_dir() -> Path:
    """The first of the places :data:`RECORDINGS` names that holds recordings (else the checkout's)."""
    places = [Path.cwd() / RECORDINGS, Path(__file__).resolve().parents[3] / RECORDINGS]
    return next((p for p in places if any(p.glob("*.mcap"))), places[-1])


@dataclass
class Samples:
    """One sensor's recorded samples."""

    kind: str
    t: list[float] = field(default_factory=list)
    values: list[tuple[float, ...]] = field(default_factory=list)

    def axis(self, a: int) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.t), np.array([v[a] for v in self.values])


@dataclass(frozen=True)
class VehicleScores:
    """What one vehicle of a recording scored."""

    recording: str
    vehicle: str
    axes: list[str]
    kinds: dict[str, str]
    """sensor -> the kind of its samples."""
    nis: list[NisScore]
    white: dict[int, list[WhiteLevel]]
    """Per axis, every sensor's white level."""
    rest: dict[int, list[tuple[float, float]]]
    """Per axis, the rest segments (s from the vehicle's first sample)."""
    t0: float
    delays: dict[str, tuple[float, float]] = field(default_factory=dict)
    """sensor -> (its time offset in the last ParamReport, SE), where it has one."""


def _samples(path: Path) -> dict[str, dict[str, Samples]]:
    """vehicle -> sensor -> its samples in the recording (well-formed ones, in log-time order)."""
    from adaptnav.io.mcap.recording import read_recording
    from adaptnav.wire.keys import parse_topic
    from adaptnav.wire.parse import parse_sample

    out: dict[str, dict[str, Samples]] = {}
    for m in read_recording(path):
        key = parse_topic(m.topic)
        if key is None or key.kind != "sensor" or key.sensor is None:
            continue
        try:
            sample = parse_sample(m.data)
        except ValueError:
            continue
        s = out.setdefault(key.vehicle, {}).setdefault(key.sensor, Samples(sample.kind))
        s.t.append(sample.t)
        s.values.append(tuple(sample.value))
    return out


def replay_outputs(path: Path, config: EngineConfig | None = None) -> Iterator[tuple[str, str, dict]]:
    """(vehicle, kind, payload) of every output of the replay of ``path`` with ``config`` (default: none,
    as ``adaptnav replay`` with no ``--config``) and the adaptive roles it leaves unset, innovations on."""
    from adaptnav.apps.replay import replay_messages
    from adaptnav.io.mcap.recording import read_recording
    from adaptnav.wire.ingest import Ingest
    from adaptnav.wire.keys import parse_topic

    config = (config or EngineConfig()).model_copy(update={"innovations": True})
    ingest = Ingest(with_adaptive_roles(config))
    for topic, _, payload in replay_messages(read_recording(path), ingest):
        key = parse_topic(topic)
        if key is not None:
            yield key.vehicle, key.kind, json.loads(payload)


def _per_axis(p: dict, a: int, key: str = "value") -> float:
    """Axis ``a`` of a ParamReport parameter's ``value`` or ``se`` (a list per axis, or one for all)."""
    value = p.get(key, 0.0)
    return float(value[a] if isinstance(value, list) else value)


def score_recording(path: Path, config: EngineConfig | None = None) -> list[VehicleScores]:
    """Replay one recording (with ``config``, default none: see :func:`replay_outputs`) and score each
    of its vehicles (see the module docstring)."""
    from adaptnav.io.mcap.recording import recording_axes

    samples = _samples(path)
    estimates: dict[str, list[dict]] = {}
    params: dict[str, dict] = {}
    for vehicle, kind, payload in replay_outputs(path, config):
        if kind == "estimate":
            estimates.setdefault(vehicle, []).append(payload)
        elif kind == "params":
            params[vehicle] = payload
    names = recording_axes(path)
    out = []
    for vehicle, sensors in samples.items():
        n_axes = len(next(iter(sensors.values())).values[0])
        t0 = min(s.t[0] for s in sensors.values())
        t1 = max(s.t[-1] for s in sensors.values())
        nis = [nis_score(sensor, axis, *series, span=(t0, t1))
               for (sensor, axis), series in sorted(innovation_series(estimates.get(vehicle, [])).items())]
        learned = params.get(vehicle, {}).get("sensors", {})
        white: dict[int, list[WhiteLevel]] = {}
        rest: dict[int, list[tuple[float, float]]] = {}
        for a in range(n_axes):
            channels = {name: Channel(*s.axis(a), votes=s.kind == "acceleration") for name, s in sensors.items()}
            rest[a] = rest_segments(channels)
            white[a] = [white_level(name, c.t, c.v, _per_axis(learned[name]["sigma2"], a),
                                    _per_axis(learned[name]["sigma2"], a, "se"), rest[a])
                        for name, c in channels.items() if name in learned]
        axes = names.get(vehicle) or [str(a) for a in range(n_axes)]
        kinds = {name: s.kind for name, s in sensors.items()}
        delays = {name: (_per_axis(p["delay"], 0), _per_axis(p["delay"], 0, "se"))
                  for name, p in learned.items() if "delay" in p}
        out.append(VehicleScores(path.stem, vehicle, list(axes), kinds, nis, white, rest, t0, delays))
    return out


def _mean(m: MeanSE) -> str:
    if m.n == 0:
        return "-"
    se = f" +- {m.se:.2g}" if math.isfinite(m.se) else ""
    n_eff = f" ({m.n_eff:.0f})" if math.isfinite(m.n_eff) else ""
    return f"{m.mean:.3g}{se}{n_eff}"


def _verdict(value: float, band: tuple[float, float]) -> str:
    return "met" if band[0] <= value <= band[1] else "NOT met"


def print_scores(scores: list[VehicleScores]) -> None:
    print("real recordings: the one-sensor-ahead NIS and the learned white levels against rest (no truth needed)")
    print(__doc__.split("Method (printed with the figures): ", 1)[1].strip())
    print()
    print(f"one-sensor-ahead NIS, mean +- SE (n_eff); target [{NIS_BAND[0]}, {NIS_BAND[1]}]")
    print(f"{'recording':10s} {'sensor':7s} {'axis':4s} {'n':>5s} {'used':>5s} {'2nd half':>20s} {'whole':>20s} "
          f"{'verdict':8s}")
    for v in scores:
        for s in v.nis:
            print(f"{v.recording:10s} {s.sensor:7s} {v.axes[s.axis]:4s} {s.whole.n:5d} {s.used:5d} "
                  f"{_mean(s.settled):>20s} {_mean(s.whole):>20s} {_verdict(s.settled.mean, NIS_BAND)}")
    print()
    print("white levels per sample (learned sigma2/dt; 'prior': its SE is 0, not learned) against the variance "
          f"where the device rests;\nlearned/(floor+rest) target [{WHITE_BAND[0]}, {WHITE_BAND[1]}] for a quantised "
          "channel")
    print(f"{'recording':10s} {'sensor':7s} {'axis':4s} {'dt s':>7s} {'learned':>9s} {'+- SE':>8s} "
          f"{'step':>8s} {'floor':>9s} {'rest var':>9s} {'+- SE':>8s} {'n rest':>6s} {'ratio':>7s} verdict")
    for v in scores:
        for a, levels in v.white.items():
            where = ", ".join(f"{s - v.t0:.1f}-{e - v.t0:.1f}" for s, e in v.rest[a]) or "none found"
            print(f"  {v.recording}/{v.vehicle} axis {v.axes[a]}: rest segments (s from the first sample) {where}")
            for w in levels:
                step = f"{w.step:.3g}" if w.step is not None else "-"
                rv, rse, rn = ((f"{w.rest.variance:.3g}", f"{w.rest.se:.2g}", str(w.rest.samples))
                               if w.rest is not None else ("-", "-", "0"))
                verdict = (_verdict(w.ratio, WHITE_BAND) if w.quantised and math.isfinite(w.ratio)
                           else "(not quantised)" if not w.quantised else "no rest")
                se = f"{w.learned_se:8.2g}" if w.learned_se > 0.0 else f"{'prior':>8s}"
                print(f"{v.recording:10s} {w.sensor:7s} {v.axes[a]:4s} {w.dt:7.4f} {w.learned:9.3g} "
                      f"{se} {step:>8s} {w.floor:9.3g} {rv:>9s} {rse:>8s} {rn:>6s} "
                      f"{w.ratio:7.3g} {verdict}")
    print()
    print(f"coarse/fine pairs: learned fine/coarse per-sample variance against the rest data's ratio; "
          f"target: learned <= 1/{FINE_COARSE_TARGET:g} where the rest ratio is")
    pairs = 0
    for v in scores:
        for a, levels in v.white.items():
            accel = sorted((w for w in levels if w.rest is not None and v.kinds[w.sensor] == "acceleration"),
                           key=lambda w: w.rest.variance if w.rest is not None else math.inf)
            if len(accel) < 2:
                continue
            fine, coarse = accel[0], accel[-1]
            learned, rest = fine_coarse(fine, coarse)
            pairs += 1
            says = rest <= 1.0 / FINE_COARSE_TARGET
            verdict = ("met" if learned <= 1.0 / FINE_COARSE_TARGET else "NOT met") if says else "(data: not 10x)"
            print(f"  {v.recording}/{v.vehicle} axis {v.axes[a]}: {fine.sensor}/{coarse.sensor} learned "
                  f"{learned:.3g} (1/{1 / learned:.3g}), rest data {rest:.3g} (1/{1 / rest:.3g}): {verdict}")
    if not pairs:
        print("  none")
    print()
    print("time offsets learned (the last ParamReport's optional delay, against the vehicle's time reference)")
    for v in scores:
        said = ", ".join(f"{s} {d * 1e3:.2f} +- {se * 1e3:.2f} ms" for s, (d, se) in sorted(v.delays.items()))
        print(f"  {v.recording}/{v.vehicle}: {said or 'none'}")


def run(args) -> int:
    """``adaptnav bench real``."""
    where = recordings_dir()
    paths = sorted(where.glob("*.mcap"))
    if not paths:
        print(f"adaptnav bench real: no recordings in {where} (run it in a checkout: tests/data/real; "
              "tests/data/real/remake.sh makes them)", file=sys.stderr)
        return 1
    scores = []
    for path in paths:
        scores += score_recording(path)
    print_scores(scores)
    return 0
