"""``adaptnav evaluate IN.mcap OUT.mcap [--strict] [--plot FILE.rrd] [--allan]``: score a replay against the truth.

IN.mcap is a recording with a ``<prefix>/<vehicle>/truth`` channel (a simulated one, ``adaptnav
simulate``); OUT.mcap the replay's outputs (``adaptnav replay IN.mcap -o OUT.mcap``), whose
``<prefix>/<vehicle>/estimate`` and ``/event`` channels are read. Each estimate is paired with the truth at
its time (linear interpolation between truth records at most ``--max-truth-gap`` seconds apart; exact at a
simulated recording's sample times) and scored per vehicle, quantity (position, velocity; all axes
pooled) and segment (:func:`adaptnav.evaluation.segments.event_segments`, from the events the estimator
published):

* learning: before the first ``retune`` event, or the first ``--learning`` seconds when there is none;
* switch: ``--switch-window`` seconds after each ``structure``, ``sensor_joined``, ``sensor_left`` event;
* fault: from a sensor's ``fault`` or ``alarm`` event to its ``recovered`` event; recovery: after it;
* steady: the rest; whole: everything.

Figures (docs/design.md, "How we measure", :mod:`adaptnav.evaluation.scoring`): RMS error, calibration
NEES = mean(err^2 / var) of the published variance (1 is honest) and the 2-sigma coverage (0.954), each
with its SE from n_eff, the number of effectively independent samples (the errors are correlated over the
filter's time constants). A row is flagged ``OFF`` when NEES lies outside [0.85, 1.2] or the coverage
outside [0.93, 0.97] by more than two SE, that is, when enough independent samples exist to tell; ``few``
when it is outside the band but within two SE of it.

``--strict`` exits 1, saying which rows are off, when a row of the ``--strict-segments`` (default whole and
steady) is ``OFF``. ``--plot FILE.rrd`` writes a Rerun recording of every axis's error with the published
+-2 sigma band (no viewer is started). Exit codes (the CLI's policy, :mod:`adaptnav.apps.cli`): 0 scored;
1 calibration off with ``--strict``, or an input that cannot be evaluated (missing, not MCAP, truncated
before anything could be read, no truth or no estimates to pair); 2 bad arguments. Each failure is one
line on stderr. A file damaged after some messages is scored up to there, with a warning.

``--allan`` adds each sensor axis's overlapping Allan deviation beside its noise model's, per octave of tau
(:mod:`adaptnav.apps.evaluate_allan`); it needs no truth channel, so a real recording can be checked
(the truth scoring is then skipped). ``--config`` names the configuration the replay ran with, for the
gyro drift no ParamReport carries; ``--plot`` then holds the log-log curves too, and ``--allan-png
FILE.png`` draws them with matplotlib (the extra ``plot``).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from adaptnav.evaluation.scoring import COVERAGE_BAND, NEES_BAND, Score, ScoreAccumulator, pieces, verdict
from adaptnav.evaluation.segments import SEGMENTS, SegmentSpec, Windows, event_segments, mask, total
from adaptnav.io.mcap.recording import RecordingError, read_recording, recording_axes
from adaptnav.types import Event, Mode
from adaptnav.wire.keys import parse_topic
from adaptnav.wire.schema import decode_estimate, decode_event, decode_truth

if TYPE_CHECKING:
    from adaptnav.config import EngineConfig

QUANTITIES = ("position", "velocity")


class EvaluateError(Exception):
    """Arguments that cannot be evaluated (the message is the one-line reason): a usage error, exit 2."""


class InputError(EvaluateError):
    """An input that cannot be evaluated (missing, unreadable, nothing to pair): exit 1."""


# ---------------------------------------------------------------- reading


@dataclass
class VehicleRecord:
    """Truth, estimates and events of one vehicle (``key`` = prefix/vehicle)."""

    key: str
    truth_t: list[float] = field(default_factory=list)
    truth: dict[str, list[tuple[float, ...]]] = field(default_factory=lambda: {q: [] for q in QUANTITIES})
    t: list[float] = field(default_factory=list)
    estimate: dict[str, list[tuple[float, ...]]] = field(default_factory=lambda: {q: [] for q in QUANTITIES})
    variance: dict[str, list[tuple[float, ...]]] = field(default_factory=lambda: {q: [] for q in QUANTITIES})
    initializing: list[bool] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)


@dataclass
class Reading:
    vehicles: dict[str, VehicleRecord] = field(default_factory=dict)
    malformed: int = 0
    warnings: list[str] = field(default_factory=list)


def topic_messages(path: str, kinds: tuple[str, ...], warnings: list[str]
                   ) -> Iterable[tuple[str, str, str | None, bytes]]:
    """(prefix/vehicle, kind, sensor, payload) of the wanted kinds; a file damaged after some messages is
    a warning (in ``warnings``), one damaged before any an :class:`InputError`."""
    count = 0
    try:
        for m in read_recording(path):
            parts = parse_topic(m.topic)
            if parts is not None and parts.kind in kinds:
                count += 1
                yield f"{parts.prefix}/{parts.vehicle}", parts.kind, parts.sensor, m.data
    except RecordingError as e:
        if count == 0:
            raise InputError(str(e)) from e
        warnings.append(f"{e}; using the {count} {'/'.join(kinds)} messages read before")


def read(truth_path: str, output_path: str) -> Reading:
    """The truth of ``truth_path`` and the estimates and events of ``output_path``, per vehicle."""
    reading = Reading()

    def record(key: str) -> VehicleRecord:
        return reading.vehicles.setdefault(key, VehicleRecord(key))

    for key, _, _, data in topic_messages(truth_path, ("truth",), reading.warnings):
        try:
            tr = decode_truth(data)
        except ValueError:
            reading.malformed += 1
            continue
        r = record(key)
        r.truth_t.append(tr.t)
        r.truth["position"].append(tr.position)
        r.truth["velocity"].append(tr.velocity)
    for key, kind, _, data in topic_messages(output_path, ("estimate", "event"), reading.warnings):
        vehicle = key.rsplit("/", 1)[1]
        try:
            if kind == "event":
                record(key).events.append(decode_event(data, vehicle))
                continue
            e = decode_estimate(data, vehicle)
        except ValueError:
            reading.malformed += 1
            continue
        r = record(key)
        r.t.append(e.t)
        r.estimate["position"].append(e.position)
        r.estimate["velocity"].append(e.velocity)
        r.variance["position"].append(e.var_position)
        r.variance["velocity"].append(e.var_velocity)
        r.initializing.append(e.mode == Mode.INITIALIZING)
    return reading


# ---------------------------------------------------------------- pairing


@dataclass(frozen=True, eq=False)
class Paired:
    """A vehicle's estimates with the truth at their times (time x axis)."""

    t: np.ndarray
    error: dict[str, np.ndarray]
    variance: dict[str, np.ndarray]
    unpaired: int
    """Estimates without a truth record close enough (or of another axis count)."""
    initializing: int
    """Estimates of mode ``initializing`` left out: their variance is a placeholder for "not determined
    yet" (a still-diffuse coordinate), not a prediction."""


def _same_width(rows: Sequence[tuple[float, ...]], width: int) -> np.ndarray:
    return np.array([r if len(r) == width else (math.nan,) * width for r in rows], dtype=float).reshape(-1, width)


def pair(r: VehicleRecord, max_gap: float) -> Paired | None:
    """Estimates paired with the truth interpolated at their times (None: nothing pairs)."""
    if not r.t or len(r.truth_t) < 1:
        return None
    width = len(r.truth["position"][0])
    good = [k for k in range(len(r.truth_t))
            if len(r.truth["position"][k]) == width and len(r.truth["velocity"][k]) == width
            and all(map(math.isfinite, (r.truth_t[k], *r.truth["position"][k], *r.truth["velocity"][k])))]
    if not good:
        return None
    order = np.array(good)[np.argsort(np.asarray(r.truth_t, dtype=float)[good], kind="stable")]
    tt = np.asarray(r.truth_t, dtype=float)[order]
    t = np.asarray(r.t, dtype=float)
    i = np.clip(np.searchsorted(tt, t), 1, max(tt.size - 1, 1))
    lo, hi = tt[i - 1] if tt.size > 1 else tt[0], tt[i] if tt.size > 1 else tt[0]
    exact = np.isclose(t, lo, rtol=0.0, atol=1e-9) | np.isclose(t, hi, rtol=0.0, atol=1e-9)
    inside = (t >= tt[0]) & (t <= tt[-1]) & ((hi - lo) <= max_gap)
    ok = exact | inside
    initializing = np.asarray(r.initializing, dtype=bool)
    error, variance = {}, {}
    for q in QUANTITIES:
        truth = _same_width([r.truth[q][k] for k in order], width)
        est = _same_width(r.estimate[q], width)
        var = _same_width(r.variance[q], width)
        at = np.column_stack([np.interp(t, tt, truth[:, a]) for a in range(width)]) if tt.size > 1 else \
            np.repeat(truth, t.size, axis=0)
        error[q], variance[q] = est - at, var
        ok &= np.isfinite(est).all(axis=1)
    keep = ok & ~initializing
    if not keep.any():
        return None
    return Paired(t[keep], {q: e[keep] for q, e in error.items()}, {q: v[keep] for q, v in variance.items()},
                  int((~ok).sum()), int((ok & initializing).sum()))


# ---------------------------------------------------------------- scoring


@dataclass(frozen=True)
class EvalRow:
    vehicle: str
    quantity: str
    segment: str
    duration: float
    score: Score
    verdict: str
    """``ok``, ``OFF`` (outside the band by more than 2 SE) or ``few`` (outside, within 2 SE)."""


def score(reading: Reading, spec: SegmentSpec, max_gap: float) -> tuple[list[EvalRow], list[str]]:
    """Rows per vehicle, quantity and segment, and notes (vehicles with nothing to pair, unpaired counts)."""
    rows, notes = [], []
    for key in sorted(reading.vehicles):
        r = reading.vehicles[key]
        p = pair(r, max_gap)
        if p is None:
            if r.t or r.truth_t:
                notes.append(f"{key}: {len(r.t)} estimates, {len(r.truth_t)} truth records, none paired")
            continue
        if p.unpaired:
            notes.append(f"{key}: {p.unpaired} estimates without truth within {max_gap:g} s, left out")
        if p.initializing:
            notes.append(f"{key}: {p.initializing} estimates of mode initializing (no variance yet), left out")
        segments = event_segments(r.events, float(p.t[0]), float(np.nextafter(p.t[-1], np.inf)), spec)
        for segment in SEGMENTS:
            windows: Windows = segments.get(segment, [])
            inside = mask(p.t, windows)
            if not inside.any():
                continue
            for q in QUANTITIES:
                acc = ScoreAccumulator()
                for s in pieces(inside):
                    acc.add(p.t[s], p.error[q][s], p.variance[q][s])
                sc = acc.score()
                if sc is not None:
                    rows.append(EvalRow(key, q, segment, total(windows), sc, verdict(sc)))
    return rows, notes


def format_rows(rows: Sequence[EvalRow]) -> str:
    head = (f"{'vehicle':24s} {'quantity':8s} {'segment':9s} {'length s':>9s} {'n':>7s} {'n_eff':>7s} "
            f"{'RMS error':>10s} {'NEES':>7s} {'+-se':>6s} {'cover':>6s} {'+-se':>5s}  calibration")
    lines = [head]
    for r in rows:
        s = r.score
        lines.append(f"{r.vehicle:24s} {r.quantity:8s} {r.segment:9s} {r.duration:9.0f} {s.n:7d} {s.n_eff:7.0f} "
                     f"{s.rmse:10.4g} {s.nees:7.3f} {s.nees_se:6.3f} {s.coverage:6.3f} {s.coverage_se:5.3f}  "
                     f"{r.verdict}")
    return "\n".join(lines)


METHOD = (
    "Method: every estimate (but those still initializing) is paired with the truth at its time; per\n"
    "vehicle, quantity (all axes pooled) and segment: RMS error, NEES = mean(err^2/var) of the published\n"
    "variance (1 = honest) and the share of errors inside +-2 sigma (0.954), +- their SE from n_eff =\n"
    "effectively independent samples (samples / integrated correlation time of err/sigma).\n"
    "calibration: ok = NEES in {nees} and coverage in {cov}; OFF = outside by more than 2 SE;\n"
    "few = outside but within 2 SE. Segments from the published events: learning = before the first\n"
    "retune (or the first {learning:g} s), switch = {after:g} s after structure/sensor_joined/sensor_left,\n"
    "fault = from fault/alarm to recovered, recovery = {after:g} s after it, steady = the rest."
)


# ---------------------------------------------------------------- plotting


def plot(reading: Reading, path: str, max_gap: float, axes: dict[str, list[str]] | None = None,
         extra: Callable[[Any], list[str]] | None = None) -> int:
    """Write a Rerun recording: per vehicle, axis and quantity the error with -2 sigma and +2 sigma, as three
    series of one entity (``/<vehicle>/<axis>/<quantity>/error``, axes named by ``axes`` when given), and
    what ``extra(stream)`` logs (the Allan curves; it returns their 2D spaces, which then get a blueprint
    with a view each beside the errors'); returns the number of error series written."""
    import rerun as rr

    from adaptnav.io.rerun.entities import axis_names

    stream = rr.RecordingStream("adaptnav-evaluate", recording_id="adaptnav-evaluate")
    stream.set_sinks(rr.FileSink(path))
    spaces = extra(stream) if extra is not None else None
    written: list[str] = []
    for key in sorted(reading.vehicles):
        p = pair(reading.vehicles[key], max_gap)
        if p is None:
            continue
        vehicle = key.rsplit("/", 1)[1]
        t_ns = np.rint(p.t * 1e9).astype("int64").astype("datetime64[ns]")
        names = axis_names(p.error["position"].shape[1], (axes or {}).get(vehicle))
        for q in QUANTITIES:
            for a, axis in enumerate(names):
                entity = f"/{vehicle}/{axis}/{q}/error"
                two_sigma = 2.0 * np.sqrt(np.maximum(p.variance[q][:, a], 0.0))
                values = np.column_stack([-two_sigma, p.error[q][:, a], two_sigma])
                stream.log(entity, rr.SeriesLines(names=["-2 sigma", "error", "+2 sigma"],
                                                  colors=[[120, 170, 255], [230, 60, 0], [120, 170, 255]]),
                           static=True)
                stream.send_columns(entity, indexes=[rr.TimeColumn("sensor_time", timestamp=t_ns)],
                                    columns=rr.Scalars.columns(scalars=values))
                written.append(entity)
    if spaces is not None:
        from adaptnav.io.rerun.allan import blueprint

        stream.send_blueprint(blueprint(written, spaces))
    stream.flush()
    stream.disconnect()
    return len(written)


# ---------------------------------------------------------------- command


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``adaptnav evaluate`` (for the command-line parser)."""
    p.add_argument("input", help="recording with the truth channel (e.g. from adaptnav simulate)")
    p.add_argument("output", help="the replay's outputs (adaptnav replay INPUT -o OUTPUT)")
    p.add_argument("--strict", action="store_true",
                   help="exit 1 if calibration is off (NEES outside [0.85, 1.2] or coverage outside [0.93, 0.97] "
                        "by more than 2 SE) in a --strict-segments row")
    p.add_argument("--strict-segments", default="whole,steady",
                   help="segments --strict judges, comma-separated (default: whole,steady)")
    p.add_argument("--plot", metavar="FILE.rrd", help="write the errors and +-2 sigma bands to a Rerun recording "
                                                      "(with --allan also the Allan deviation curves)")
    p.add_argument("--allan", action="store_true",
                   help="print each sensor axis's overlapping Allan deviation (raw samples and residuals against the "
                        "estimate) beside its learned noise model's, per octave; works without a truth channel")
    p.add_argument("--config", metavar="CONFIG.toml",
                   help="with --allan: the configuration the replay ran with (the gyro drift of a gyro-inertial "
                        "accelerometer, which no ParamReport carries)")
    p.add_argument("--allan-png", metavar="FILE.png",
                   help="write the Allan deviation curves as a PNG (implies --allan; needs matplotlib, extra 'plot')")
    p.add_argument("--learning", type=float, default=600.0,
                   help="seconds of learning at the start when no retune event ends it (default 600)")
    p.add_argument("--switch-window", type=float, default=300.0,
                   help="seconds after a switch or a recovery scored apart (default 300)")
    p.add_argument("--max-truth-gap", type=float, default=1.0,
                   help="longest truth interval (s) to interpolate an estimate's truth across (default 1)")


def _check(args: argparse.Namespace) -> tuple[SegmentSpec, tuple[str, ...]]:
    for name in ("learning", "switch_window", "max_truth_gap"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value >= 0.0):
            raise EvaluateError(f"--{name.replace('_', '-')} must be a non-negative number, got {value}")
    strict = tuple(s.strip() for s in args.strict_segments.split(",") if s.strip())
    unknown = [s for s in strict if s not in SEGMENTS]
    if unknown:
        raise EvaluateError(f"unknown segment {', '.join(unknown)} in --strict-segments ({', '.join(SEGMENTS)})")
    if args.plot is not None and Path(args.plot).suffix != ".rrd":
        raise EvaluateError(f"--plot writes a Rerun recording: give a .rrd file, not {args.plot}")
    if args.allan_png is not None and Path(args.allan_png).suffix.lower() != ".png":
        raise EvaluateError(f"--allan-png writes a PNG image: give a .png file, not {args.allan_png}")
    for path in (args.input, args.output):
        if not Path(path).is_file():
            raise InputError(f"{path}: no such file")
    if args.config is not None and not (args.allan or args.allan_png is not None):
        raise EvaluateError("--config is read with --allan only")
    if args.allan_png is not None:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise InputError(f"cannot write {args.allan_png}: matplotlib is not installed "
                             "(pip install 'adaptnav[plot]')") from None
        if not Path(args.allan_png).parent.is_dir():
            raise InputError(f"cannot write {args.allan_png}: no such directory")
    return SegmentSpec(learning=args.learning, after_switch=args.switch_window), strict


def _axis_names(*paths: str) -> dict[str, list[str]]:
    """Axis names per vehicle from the recordings' metadata (none when it cannot be read)."""
    try:
        return {k: v for p in paths for k, v in recording_axes(p).items()}
    except RecordingError:
        return {}


def _config(args: argparse.Namespace) -> EngineConfig | None:
    """The ``--config`` file's estimator configuration (None without one)."""
    if args.config is None:
        return None
    from adaptnav.apps.serve_config import engine_config_from_toml

    try:
        return engine_config_from_toml(args.config)
    except ValueError as e:
        raise EvaluateError(str(e).splitlines()[0]) from None


def run_evaluate(args: argparse.Namespace) -> int:
    """``adaptnav evaluate``: 0 scored, 1 calibration off with ``--strict`` or an input it cannot evaluate,
    2 bad arguments. With ``--allan`` a recording without truth is not an error: only the Allan part runs."""
    allan = args.allan or args.allan_png is not None
    entries: list[Any] = []
    try:
        spec, strict = _check(args)
        config = _config(args)
        reading = read(args.input, args.output)
        has_truth = any(r.truth_t for r in reading.vehicles.values())
        if not has_truth and not allan:
            raise InputError(f"{args.input}: no truth channel (<prefix>/<vehicle>/truth)")
        if not any(r.t for r in reading.vehicles.values()) and not allan:
            raise InputError(f"{args.output}: no estimate channel (<prefix>/<vehicle>/estimate)")
        rows, notes = score(reading, spec, args.max_truth_gap) if has_truth else ([], [])
        if has_truth and not rows and not allan:
            raise InputError("no estimate has a truth record at its time: "
                             + ("; ".join(notes) or "vehicles do not match"))
        axes = _axis_names(args.input, args.output)
        if allan:
            from adaptnav.apps.evaluate_allan import compute_allan

            entries, allan_inputs = compute_allan(args.input, args.output, reading.vehicles, axes, config)
            if not entries and not rows:
                raise InputError(f"{args.input}: no sensor channel (<prefix>/<vehicle>/sensor/<sensor>)")
    except EvaluateError as e:
        print(f"adaptnav evaluate: {e}", file=sys.stderr)
        return 1 if isinstance(e, InputError) else 2
    for w in reading.warnings:
        print(f"adaptnav evaluate: warning: {w}", file=sys.stderr)
    if rows:
        print(METHOD.format(nees=list(NEES_BAND), cov=list(COVERAGE_BAND), learning=spec.learning,
                            after=spec.after_switch))
        print(format_rows(rows))
    elif has_truth:
        print("note: no estimate has a truth record at its time: the truth scoring was skipped")
    else:
        print(f"note: {args.input} has no truth channel: the truth scoring was skipped")
    for note in notes:
        print(f"note: {note}")
    if reading.malformed:
        print(f"note: {reading.malformed} malformed messages skipped")
    if allan:
        from adaptnav.apps.evaluate_allan import print_allan, write_allan_png

        print_allan(entries, allan_inputs)
    if args.plot is not None:
        try:
            extra = None
            if allan:
                from adaptnav.io.rerun.allan import log_allan

                def extra(stream: Any) -> list[str]:
                    return log_allan(stream, entries)
            n = plot(reading, args.plot, args.max_truth_gap, axes, extra)
        except (OSError, RuntimeError) as e:  # rerun reports a file it cannot create as RuntimeError
            reason = e.strerror if isinstance(e, OSError) and e.strerror else str(e).splitlines()[0]
            print(f"adaptnav evaluate: cannot write {args.plot}: {reason}", file=sys.stderr)
            return 1
        print(f"wrote {n} error series with their +-2 sigma bands"
              + (f" and the Allan curves of {len(entries)} sensor axes" if allan else "") + f" to {args.plot}")
    if args.allan_png is not None:
        failure = write_allan_png(entries, args.allan_png)
        if failure:
            print(f"adaptnav evaluate: cannot write {args.allan_png}: {failure}", file=sys.stderr)
            return 1
        print(f"wrote the Allan curves of {len(entries)} sensor axes to {args.allan_png}")
    off = [r for r in rows if r.verdict == "OFF" and r.segment in strict]
    if off:
        for r in off:
            print(f"calibration off: {r.vehicle} {r.quantity} {r.segment}: NEES {r.score.nees:.3f} "
                  f"(+-{r.score.nees_se:.3f}, band {list(NEES_BAND)}), coverage {r.score.coverage:.3f} "
                  f"(+-{r.score.coverage_se:.3f}, band {list(COVERAGE_BAND)}), n_eff {r.score.n_eff:.0f}")
        if args.strict:
            return 1
    return 0
