"""``adaptnav demo``: the whole live path in one process, and its accuracy summary."""

from __future__ import annotations

import socket
import sys
from argparse import Namespace
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

import adaptnav.apps.demo as demo
from adaptnav.apps.demo import (
    calibration_scores,
    calibration_warnings,
    position_accuracy,
    run_demo,
    verdict_line,
    viewer_command,
)
from adaptnav.evaluation.scoring import Score, verdict
from adaptnav.io.rerun.readback import entity_rows
from adaptnav.sim import TruthTrack, load_scenario, simulate
from adaptnav.types import Estimate


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _args(tmp_path: Path, **overrides: object) -> Namespace:
    args = {"scenario": "aircraft_pos_vel", "duration": 60.0, "speed": 0.0, "rrd": str(tmp_path / "demo.rrd")}
    return Namespace(**{**args, "listen": _free_endpoint(), **overrides})


def test_demo_estimates_every_sample_and_writes_the_recording(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = _args(tmp_path)
    assert run_demo(args) == 0
    out = capsys.readouterr().out
    sim = simulate(load_scenario("aircraft_pos_vel"))
    sent = [m for m in sim.messages() if m.t < 60.0]
    n_samples = sum(1 for m in sent if m.topic_kind == "sensor")
    n_truth = sum(1 for m in sent if m.topic_kind == "truth")
    assert n_samples == 60 * (1 + 5)  # radio at 1 Hz, doppler at 5 Hz
    assert f"sent {n_samples} samples" in out
    assert f"received {n_samples} estimates" in out
    # the publisher leaving at the end drops both tokens: said to be the simulation's end, not a loss
    assert "2 sensor_left at t = 59.8 s: the simulation ended, its publisher closed; not a loss" in out
    assert "accuracy over the second half of the run (t >= 30 s)" in out
    lines = out.splitlines()
    for axis in ("along", "cross"):
        i = next(i for i, line in enumerate(lines) if f"aircraft/{axis}:" in line)
        assert "RMS position error" in lines[i] and "predicted RMS sigma" in lines[i]
        verdict = lines[i + 1].split()
        assert verdict[0] == "calibration" and verdict[1].rstrip(":") in ("ok", "few", "OFF")  # evaluate's
        assert "mean(err²/var)" in lines[i + 1] and "(band 0.85-1.2)" in lines[i + 1] and "±" in lines[i + 1]
        assert "inside 2σ" in lines[i + 1] and "effectively independent samples" in lines[i + 1]
    assert f"(open it with: {viewer_command(args.rrd)})" in out
    texts = [r.value[0] for r in entity_rows(args.rrd, "TextLog:text")["/aircraft/events"]]
    assert not [t for t in texts if "filter uses nothing" in t]  # the end is not shown as a loss
    assert sum("the simulation ended" in t for t in texts) == 2

    rows = entity_rows(args.rrd)
    estimates = [r.value for r in rows["/aircraft/along/position/estimate"]]
    assert n_samples - 10 < len(estimates) < n_samples  # the first ones, still initializing, are not drawn
    assert len(rows["/aircraft/cross/position/truth"]) == n_truth
    assert len(rows["/aircraft/along/position/radio"]) == 60
    assert all(lo <= mid <= hi for lo, mid, hi in estimates)
    # the daemon asked the engine for innovations: the dashboards plot them, one per estimate drawn
    innovations = sum(len(rows.get(f"/aircraft/along/innovation/{s}", [])) for s in ("radio", "doppler"))
    assert len(estimates) - 5 <= innovations <= len(estimates)
    # (sent again whenever a new parameter kind gets a line to draw: every one is adaptnav's)
    assert {b.application_id for b in RrdReader(args.rrd).blueprints()} == {"adaptnav"}


def test_demo_refuses_bad_arguments(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_demo(_args(tmp_path, scenario="no_such_scenario")) == 2
    assert "unknown scenario 'no_such_scenario'" in capsys.readouterr().err
    assert run_demo(_args(tmp_path, listen="tcp/0.0.0.0:7447")) == 2
    assert "not a loopback" in capsys.readouterr().err
    assert run_demo(_args(tmp_path, speed=-1.0)) == 2
    assert run_demo(_args(tmp_path, duration=30.0, rrd=str(tmp_path / "missing" / "demo.rrd"))) == 2
    assert "Failed to create file" in capsys.readouterr().err
    assert not (tmp_path / "demo.rrd").exists()


def test_demo_reports_a_busy_port(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        args = _args(tmp_path, listen=f"tcp/127.0.0.1:{s.getsockname()[1]}")
        assert run_demo(args) == 1
    assert "cannot listen" in capsys.readouterr().err


def _estimate(t: float, position: tuple[float, ...], var: tuple[float, ...]) -> Estimate:
    zeros = (0.0,) * len(position)
    return Estimate("v1", t, 0, position, zeros, var, zeros, ("p",), "normal")


def test_position_accuracy_against_hand_computed_values() -> None:
    truth = TruthTrack(
        t_ns=np.array([0, 1_000_000_000, 2_000_000_000, 3_000_000_000]),
        position=np.array([[0.0, 5.0], [10.0, 5.0], [20.0, 5.0], [30.0, 5.0]]),
        velocity=np.array([[10.0, 0.0]] * 4),
    )
    estimates = [
        _estimate(0.5, (5.0 + 3.0, 5.0), (9.0, 1.0)),  # truth interpolated to 5.0: error 3 = 1 sigma
        _estimate(1.0, (10.0 - 4.0, 5.0 + 1.0), (4.0, 1.0)),  # error -4 = 2 sigma
        _estimate(2.0, (20.0 + 6.0, 5.0), (4.0, 0.0)),  # error 6 = 3 sigma; zero variance on axis 1
        _estimate(9.0, (0.0, 0.0), (1.0, 1.0)),  # after the truth ends: left out
    ]
    result = position_accuracy(estimates, truth, "v1", ("along", "cross"))
    along, cross = result["along"], result["cross"]
    assert (along.n, cross.n) == (3, 2)  # the zero-variance estimate is left out
    assert along.rmse == pytest.approx(np.sqrt((9 + 16 + 36) / 3))
    assert along.predicted_rms == pytest.approx(np.sqrt((9 + 4 + 4) / 3))
    assert along.nees == pytest.approx((1 + 4 + 9) / 3)
    assert along.inside_2sigma == pytest.approx(1 / 3)  # |err| < 2 sigma strictly: only the first
    assert cross.rmse == pytest.approx(np.sqrt(1 / 2))
    assert cross.nees == pytest.approx((0 + 1) / 2)
    assert cross.inside_2sigma == pytest.approx(1.0)
    assert position_accuracy(estimates, truth, "other", ("along",)) == {}
    late = position_accuracy(estimates, truth, "v1", ("along", "cross"), since=1.0)["along"]
    assert late.n == 2 and late.nees == pytest.approx((4 + 9) / 2)


def _estimates_with_errors(scale: float, n: int = 4000, seed: int = 7) -> tuple[list[Estimate], TruthTrack]:
    """Independent errors of standard deviation ``scale`` against a predicted variance of 1 (one per
    second, so every sample is effectively independent)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    truth = TruthTrack(t_ns=(t * 1e9).astype(np.int64), position=np.zeros((n, 1)), velocity=np.zeros((n, 1)))
    estimates = [Estimate("v", float(ti), i, (float(e),), (0.0,), (1.0,), (1.0,), ("a",), "normal")
                 for i, (ti, e) in enumerate(zip(t, scale * rng.standard_normal(n), strict=True))]
    return estimates, truth


@pytest.mark.parametrize(("scale", "flagged"), [(1.0, False), (1.25, True), (0.8, True)])
def test_the_demo_says_plainly_when_the_predicted_sigma_is_off_by_a_quarter(scale: float, flagged: bool) -> None:
    estimates, truth = _estimates_with_errors(scale)
    scores = calibration_scores(estimates, truth, "v", ("x",), since=0.0)
    assert scores["x"].n_eff == pytest.approx(4000, rel=0.1)
    warnings = calibration_warnings({("v", "x"): scores["x"]})
    assert bool(warnings) is flagged
    if flagged:
        assert "calibration is OFF for v/x" in warnings[0] and "not to be trusted" in warnings[0]


def _score(nees: float, nees_se: float, coverage: float = 0.954, coverage_se: float = 0.01) -> Score:
    return Score(n=1000, n_eff=200.0, tau=1.0, duration=100.0, mse=1.0, rmse=1.0, nees=nees, nees_se=nees_se,
                 coverage=coverage, coverage_se=coverage_se)


@pytest.mark.parametrize(("score", "call"), [(_score(1.0, 0.05), "ok"), (_score(0.7, 0.1), "few"),
                                             (_score(0.5, 0.05), "OFF")])
def test_the_verdict_line_is_evaluates(score: Score, call: str) -> None:
    assert verdict(score) == call
    line = verdict_line(score)
    assert line.startswith(f"calibration {call}") and "200 effectively independent samples" in line
    assert f"{score.nees:.3g} ± {score.nees_se:.2g} (band 0.85-1.2)" in line
    assert bool(calibration_warnings({("v", "x"): score})) is (call == "OFF")


@pytest.mark.parametrize(("call", "code"), [("ok", 0), ("few", 0), ("OFF", 1)])
def test_strict_exits_1_exactly_when_an_axis_is_off(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                    capsys: pytest.CaptureFixture[str], call: str, code: int) -> None:
    score = {"ok": _score(1.0, 0.05), "few": _score(0.7, 0.1), "OFF": _score(0.5, 0.05)}[call]
    monkeypatch.setattr(demo, "calibration_scores", lambda *a, **k: {"along": score, "cross": _score(1.0, 0.05)})
    assert run_demo(_args(tmp_path, duration=20.0, strict=True)) == code
    out = capsys.readouterr().out
    assert f"calibration {call}" in out
    assert run_demo(_args(tmp_path, duration=20.0, strict=False)) == 0  # without --strict: said, not failed


def test_the_viewer_command_is_the_one_beside_this_python(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    venv = tmp_path / "venv" / "bin"
    venv.mkdir(parents=True)
    (venv / "python").write_text("")
    monkeypatch.setattr("sys.executable", str(venv / "python"))
    monkeypatch.chdir(tmp_path)
    assert viewer_command("run.rrd") == f"{sys.executable} -m rerun run.rrd"  # no rerun script there
    script = venv / "rerun"
    script.write_text("#!/bin/sh\n")
    script.chmod(0o755)
    assert viewer_command("my run.rrd") == "venv/bin/rerun 'my run.rrd'"  # relative below the working dir
    monkeypatch.chdir(tmp_path / "venv")
    assert viewer_command("a.rrd") == "bin/rerun a.rrd"
