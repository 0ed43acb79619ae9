"""``adaptnav demo``: the whole live path in one process, and its accuracy summary."""

from __future__ import annotations

import socket
from argparse import Namespace
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from adaptnav.apps.demo import calibration_scores, calibration_warnings, position_accuracy, run_demo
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
    assert "2 sensor_left" in out  # the publisher leaving at the end drops both tokens
    assert "accuracy over the second half of the run (t >= 30 s)" in out
    for axis in ("along", "cross"):
        line = next(line for line in out.splitlines() if f"aircraft/{axis}:" in line)
        assert "RMS position error" in line and "predicted RMS sigma" in line
        assert "calibration mean(err²/var)" in line

    rows = entity_rows(args.rrd)
    estimates = [r.value for r in rows["/aircraft/along/position/estimate"]]
    assert n_samples - 10 < len(estimates) < n_samples  # the first ones, still initializing, are not drawn
    assert len(rows["/aircraft/cross/position/truth"]) == n_truth
    assert len(rows["/aircraft/along/position/radio"]) == 60
    assert all(lo <= mid <= hi for lo, mid, hi in estimates)
    # the daemon asked the engine for innovations: the dashboards plot them, one per estimate drawn
    innovations = sum(len(rows.get(f"/aircraft/along/innovation/{s}", [])) for s in ("radio", "doppler"))
    assert len(estimates) - 5 <= innovations <= len(estimates)
    assert [b.application_id for b in RrdReader(args.rrd).blueprints()] == ["adaptnav"]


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
