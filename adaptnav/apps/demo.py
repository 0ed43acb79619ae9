"""``adaptnav demo``: a simulated vehicle, the daemon and a client tool, all over Zenoh on loopback.

In one process: the daemon (router on ``--listen``) with a Rerun logger writing ``--rrd`` (the
dashboards of :mod:`adaptnav.io.rerun.blueprint` are in the file: ``rerun adaptnav-demo.rrd``
shows them); with ``--serve`` also a web viewer bound to loopback that shows them live, and with
``--screenshot FILE.png`` a headless picture of them at the end; a
:class:`SimPublisher` client that puts the scenario's sensor samples, truth and commands on the
wire and holds each sensor's liveliness token; and a client that subscribes to the estimates and
events. The estimator starts from its default priors (only the axis names are configured) and
learns the rest from the data. At the end it prints what went through and, per axis, the accuracy
check of the yardsticks of docs/design.md over the second half of the run (past the start-up transient, whose
huge initial variances would dominate): the RMS position error against the simulated truth, the RMS
of the predicted sigma, and ``adaptnav evaluate``'s verdict on the calibration, scored the same way
(:mod:`adaptnav.evaluation.scoring`): mean(err² / predicted variance), 1 for an honest accuracy
indication, and the share of errors inside 2 sigma, each with its SE from the effectively
independent samples, against their bands; ``ok``, ``few`` (off the band by less than 2 SE: too few
samples to tell) or ``OFF``. ``--strict`` exits 1 exactly when an axis is ``OFF``. The sensors'
departures at the end of the simulation (their publisher closing) are said to be that, in the
printout and in the recording's events. Runs headless; no viewer is started.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import subprocess
import sys
import time
from argparse import Namespace
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import zenoh

from adaptnav.config import ADAPTIVE_ROLES, EngineConfig, VehicleConfig, with_adaptive_roles
from adaptnav.engine import Engine
from adaptnav.evaluation.metrics import Calibration, calibration
from adaptnav.evaluation.scoring import COVERAGE_BAND, NEES_BAND, Score, ScoreAccumulator, verdict
from adaptnav.io.rerun.log import RerunLogger
from adaptnav.io.zenoh.collector import EstimateCollector
from adaptnav.io.zenoh.config import check_loopback_endpoint, zenoh_reason
from adaptnav.io.zenoh.daemon import Daemon
from adaptnav.io.zenoh.publisher import PublishStats, SimPublisher
from adaptnav.sim import SimMessage, TruthTrack, load_scenario, simulate
from adaptnav.types import Estimate, Mode, Truth

SILENCE_PERIODS = 5.0
"""A sensor silent for this many of its sample intervals drops its liveliness token (a dropout)."""


def _paired(
    estimates: Sequence[Estimate], truth: TruthTrack, vehicle: str, axes: Sequence[str], since: float
) -> Iterator[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """Per axis, the times, position errors and predicted variances of ``vehicle``'s estimates from
    ``since`` on, inside the truth's time span (the truth is reported at every sample time, so the
    interpolation is exact there); estimates still ``initializing`` are left out, as ``adaptnav
    evaluate`` leaves them out (their variance is a placeholder, not a prediction)."""
    mine = [e for e in estimates if e.vehicle == vehicle and e.mode != Mode.INITIALIZING]
    t_truth = truth.t_ns / 1e9
    t = np.array([e.t for e in mine])
    inside = (t >= max(since, t_truth[0])) & (t <= t_truth[-1]) if mine else np.zeros(0, dtype=bool)
    for k, axis in enumerate(axes):
        position = np.array([e.position[k] for e in mine])[inside]
        variance = np.array([e.var_position[k] for e in mine])[inside]
        yield axis, t[inside], position - np.interp(t[inside], t_truth, truth.position[:, k]), variance


def position_accuracy(
    estimates: Sequence[Estimate],
    truth: TruthTrack,
    vehicle: str,
    axes: Sequence[str],
    since: float = -math.inf,
) -> dict[str, Calibration]:
    """Per axis, the calibration of the position estimates of ``vehicle`` from ``since`` on; estimates
    with a zero predicted variance (a sensor with no noise) are left out."""
    result = {}
    for axis, _, err, variance in _paired(estimates, truth, vehicle, axes, since):
        positive = variance > 0
        if positive.any():
            result[axis] = calibration(err[positive], variance[positive])
    return result


def calibration_scores(
    estimates: Sequence[Estimate], truth: TruthTrack, vehicle: str, axes: Sequence[str], since: float
) -> dict[str, Score]:
    """Per axis, the calibration of the position estimates from ``since`` on with its standard error
    from the effectively independent samples (:class:`~adaptnav.evaluation.scoring.ScoreAccumulator`)."""
    scores = {}
    for axis, t, err, variance in _paired(estimates, truth, vehicle, axes, since):
        accumulator = ScoreAccumulator()
        accumulator.add(t, err, variance)
        score = accumulator.score()
        if score is not None:
            scores[axis] = score
    return scores


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="aircraft_pos_vel", help="built-in scenario name or TOML path")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    p.add_argument("--speed", type=float, default=0.0, help="real-time factor; 0 publishes as fast as possible")
    p.add_argument("--rrd", default="adaptnav-demo.rrd", help="Rerun recording to write")
    p.add_argument("--listen", default="tcp/127.0.0.1:7447", help="Zenoh endpoint for the daemon")
    p.add_argument("--serve", action="store_true", help="also show the dashboards live in a web viewer on loopback "
                                                        "(then keep serving until Ctrl-C)")
    p.add_argument("--web-port", type=int, default=9090, help="web viewer port with --serve")
    p.add_argument("--grpc-port", type=int, default=9877, help="Rerun gRPC proxy port with --serve")
    p.add_argument("--strict", action="store_true",
                   help="exit 1 when the accuracy indication is not calibrated (mean(err²/var) or the 2-sigma "
                        "coverage off its band by more than 2 SE)")
    p.add_argument("--screenshot", metavar="FILE.png", help="also render the dashboards headless to this PNG "
                                                            "(needs a Vulkan driver) (default: no)")


def verdict_line(score: Score) -> str:
    """``adaptnav evaluate``'s verdict on one axis, with the figures it rests on."""
    call = verdict(score)
    why = {"ok": "", "few": " (off its band by less than 2 SE: too few independent samples to tell)",
           "OFF": " (off its band by more than 2 SE)"}[call]
    return (f"calibration {call}{why}: mean(err²/var) {score.nees:.3g} ± {score.nees_se:.2g} "
            f"(band {NEES_BAND[0]}-{NEES_BAND[1]}), inside 2σ {100 * score.coverage:.1f}% "
            f"± {100 * score.coverage_se:.1f}% (band {100 * COVERAGE_BAND[0]:.0f}-{100 * COVERAGE_BAND[1]:.0f}%), "
            f"{score.n_eff:.0f} effectively independent samples")


def calibration_warnings(scores: dict[tuple[str, str], Score]) -> list[str]:
    """A plain line for each vehicle axis whose accuracy indication is off its calibration bands."""
    return [
        f"adaptnav demo: calibration is OFF for {vehicle}/{axis}: mean(err²/var) {s.nees:.3g} +- {s.nees_se:.2g} "
        f"(target {NEES_BAND[0]}-{NEES_BAND[1]}), {100 * s.coverage:.1f}% inside 2 sigma "
        f"(target {100 * COVERAGE_BAND[0]:.0f}-{100 * COVERAGE_BAND[1]:.0f}%), {s.n_eff:.0f} effectively "
        f"independent samples: the predicted variance is not to be trusted"
        for (vehicle, axis), s in scores.items() if verdict(s) == "OFF"
    ]


def run_live(
    sim_messages: Sequence[SimMessage],
    axes: dict[str, tuple[str, ...]],
    listen: str,
    logger: RerunLogger,
    speed: float = 0.0,
    prefix: str = "adaptnav",
    config: EngineConfig | None = None,
) -> tuple[PublishStats, EstimateCollector]:
    """Daemon + publisher + collector over loopback, everything logged to ``logger`` (not closed).

    ``config`` holds the estimator's priors; by default only the axes are configured, every sensor
    gets the prior of its kind, and the adaptive roles learn the rest (:data:`~adaptnav.config.ADAPTIVE_ROLES`)."""
    config = config or with_adaptive_roles(EngineConfig(vehicles={v: VehicleConfig(axes=names)
                                                                  for v, names in axes.items()}))
    engine = Engine(config.model_copy(update={"innovations": True}))  # the dashboards plot them
    # The daemon never reads truth; the dashboards show it next to the estimates, and the estimates'
    # errors against it (logged first, so that every estimate finds its truth when it is drawn).
    for message in sim_messages:
        if isinstance(message.payload, Truth):
            logger.log_truth(message.vehicle, message.payload)
    with Daemon(engine, listen, prefix, rerun=logger), EstimateCollector(listen, prefix) as collector:
        with SimPublisher(listen, prefix, speed=speed, silence_periods=SILENCE_PERIODS) as publisher:
            stats = publisher.publish(sim_messages)
            collector.wait(stats.samples, timeout=60.0 + stats.wall_s)
        # the sensors' departures: their tokens went with the publisher
        sensors = {(m.vehicle, m.sensor) for m in sim_messages if m.topic_kind == "sensor"}
        collector.wait_for_events("sensor_left", len(sensors) + stats.tokens_dropped, timeout=5.0)
        collector.sync()
    return stats, collector


def run_ends(sim_messages: Sequence[SimMessage]) -> dict[str, float]:
    """Per vehicle, the time of its last sensor sample: where the simulated run ends."""
    ends: dict[str, float] = {}
    for m in sim_messages:
        if m.topic_kind == "sensor":
            ends[m.vehicle] = max(ends.get(m.vehicle, -math.inf), m.t)
    return ends


def viewer_command(rrd: str | Path) -> str:
    """The command that opens ``rrd`` in the Rerun viewer of the environment adaptnav runs in: the
    ``rerun`` script beside this Python (a venv's ``.venv/bin/rerun``, relative when it is below the
    working directory), else ``python -m rerun`` with this Python."""
    here = Path(sys.executable).parent  # not resolved: a venv's python is a link out of the venv
    script = here / "rerun"
    if script.is_file() and os.access(script, os.X_OK):
        relative = os.path.relpath(script)
        launcher = [relative if not relative.startswith("..") else str(script)]
        if os.sep not in launcher[0]:
            launcher[0] = f".{os.sep}{launcher[0]}"
    else:
        launcher = [sys.executable, "-m", "rerun"]
    return shlex.join([*launcher, str(rrd)])


def _summary(
    scenario_name: str,
    duration: float,
    stats: PublishStats,
    collector: EstimateCollector,
    accuracy: dict[tuple[str, str], Calibration],
    scores: dict[tuple[str, str], Score],
    since: float,
    rrd: str | Path,
    ends: dict[str, float] | None = None,
) -> str:
    rejected = sum(1 for e in collector.events if e.type == "input_rejected")
    left = [e for e in collector.events if e.type == "sensor_left"]
    at_end = [e for e in left if ends and e.vehicle in ends and e.t >= ends[e.vehicle]]
    departures = f"{len(left) - len(at_end)} sensor_left during the run" if len(left) > len(at_end) else ""
    if at_end:
        times = ", ".join(sorted({f"{e.t:g}" for e in at_end}))
        ended = (f"{len(at_end)} sensor_left at t = {times} s: the simulation ended, its publisher closed; "
                 "not a loss")
        departures = f"{departures}; {ended}" if departures else ended
    lines = [
        f"adaptnav demo: scenario {scenario_name}, {duration:g} s simulated",
        f"  sent {stats.samples} samples, {stats.commands} commands and {stats.truths} truth messages"
        f" in {stats.wall_s:.2f} s; {stats.tokens_dropped} liveliness tokens dropped in dropouts",
        f"  received {len(collector.estimates)} estimates, {collector.params_reports} parameter reports,"
        f" {len(collector.events)} events ({rejected} input_rejected" + (f"; {departures})" if departures else ")"),
    ]
    roles = ", ".join(f"{role} {name}" for role, name in ADAPTIVE_ROLES.items())
    lines.append(f"  priors: none but the axes' names; roles: {roles}")
    lines.append(f"  accuracy over the second half of the run (t >= {since:g} s), against the truth, scored as "
                 "`adaptnav evaluate` scores it:")
    for key in sorted(set(accuracy) | set(scores)):
        vehicle, axis = key
        c, score = accuracy.get(key), scores.get(key)
        head = f"    {vehicle}/{axis}:"
        if c is not None:
            head += f" RMS position error {c.rmse:.4g} m, predicted RMS sigma {c.predicted_rms:.4g} m"
        lines.append(head)
        lines.append("      " + (verdict_line(score) if score is not None else "calibration: nothing to score"))
    lines.append(f"  wrote {rrd} (open it with: {viewer_command(rrd)})")
    return "\n".join(lines)


class WebViewer:
    """``rerun --serve-web`` bound to loopback (no file arguments: given one it spins a core), stopped on exit."""

    def __init__(self, grpc_port: int, web_port: int) -> None:
        from adaptnav.io.rerun.screenshot import viewer_binary

        binary = viewer_binary()
        if binary is None:
            raise RuntimeError("the Rerun viewer is not installed")
        self.grpc_url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        self.page = (f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc_port}%2Fproxy")
        self._process = subprocess.Popen(
            [binary, "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc_port), "--web-viewer-port",
             str(web_port)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(1.0)
        if self._process.poll() is not None:
            raise RuntimeError(f"the web viewer did not start (ports {grpc_port}, {web_port} taken?)")

    def close(self) -> None:
        from adaptnav.io.rerun.screenshot import stop_process

        stop_process(self._process)


def run_demo(args: Namespace) -> int:
    """``adaptnav demo`` (args: scenario, duration, speed, rrd, listen, serve, screenshot, strict); 0 when
    every sample was estimated (and, with ``strict``, the accuracy indication is calibrated)."""
    serve, screenshot = getattr(args, "serve", False), getattr(args, "screenshot", None)
    try:
        listen = check_loopback_endpoint(args.listen)
        scenario = load_scenario(args.scenario)
        if args.speed < 0 or (args.duration is not None and not args.duration > 0):
            raise ValueError("--speed must be >= 0 and --duration > 0")
    except ValueError as exc:
        print(f"adaptnav demo: {exc}", file=sys.stderr)
        return 2
    duration = scenario.duration if args.duration is None else min(args.duration, scenario.duration)
    sim = simulate(scenario)
    sim_messages = [m for m in sim.messages() if m.t < duration]
    viewer = None
    ends = run_ends(sim_messages)
    try:
        logger = RerunLogger(f"adaptnav-demo-{scenario.name}", axes=sim.axes, run_ends=ends).save(args.rrd)
        if serve:
            viewer = WebViewer(args.grpc_port, args.web_port)
            logger.connect_grpc(viewer.grpc_url)
            print(f"adaptnav demo: dashboards live at {viewer.page}", flush=True)
    except RuntimeError as exc:  # rerun reports a file it cannot create as RuntimeError
        print(f"adaptnav demo: {exc}", file=sys.stderr)
        return 2
    try:
        # No parameters are given: the estimator learns them (self-tuning) and watches for faults.
        stats, collector = run_live(sim_messages, sim.axes, listen, logger, speed=args.speed)
    except zenoh.ZError as exc:
        print(f"adaptnav demo: cannot listen on {listen}: {zenoh_reason(exc)} (is `adaptnav serve` running "
              "there? give the demo another --listen)", file=sys.stderr)
        logger.close()
        if viewer is not None:
            viewer.close()
        return 1
    logger.close()
    since = duration / 2  # the second half of the run: past the start-up transient
    accuracy = {
        (vehicle, axis): c
        for vehicle, run in sim.vehicles.items()
        for axis, c in position_accuracy(collector.estimates, run.truth, vehicle, run.axes, since).items()
    }
    scores = {
        (vehicle, axis): score
        for vehicle, run in sim.vehicles.items()
        for axis, score in calibration_scores(collector.estimates, run.truth, vehicle, run.axes, since).items()
    }
    print(_summary(scenario.name, duration, stats, collector, accuracy, scores, since, args.rrd, ends))
    warnings = calibration_warnings(scores)
    for line in warnings:
        print(line)
    if screenshot:
        _screenshot(args.rrd, screenshot)
    if viewer is not None:
        _serve_until_interrupted(viewer)
    if not accuracy or not all(math.isfinite(c.nees) for c in accuracy.values()):
        print("adaptnav demo: no usable estimates came back", file=sys.stderr)
        return 1
    return 1 if warnings and getattr(args, "strict", False) else 0


def _screenshot(rrd: str, png: str) -> None:
    from adaptnav.io.rerun.screenshot import render

    try:
        views = render(rrd, png)
    except (RuntimeError, TimeoutError, OSError) as exc:
        print(f"adaptnav demo: no screenshot: {exc}", file=sys.stderr)
        return
    print(f"  rendered {len(views)} dashboard views to {png}")


def _serve_until_interrupted(viewer: WebViewer) -> None:
    print(f"adaptnav demo: serving the dashboards at {viewer.page} until Ctrl-C", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
