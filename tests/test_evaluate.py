"""``adaptnav evaluate``: a replay scored against the recording's truth, per segment, with --strict."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest
from bench_parts import scaled_white
from rerun.chunk import RrdReader

from adaptnav.apps.evaluate import VehicleRecord, add_arguments, pair, run_evaluate
from adaptnav.apps.replay import replay
from adaptnav.apps.simulate import write_simulation
from adaptnav.engine import Engine
from adaptnav.evaluation.metrics import calibration
from adaptnav.evaluation.segments import SegmentSpec, event_segments
from adaptnav.evaluation.tracks import run_against_truth
from adaptnav.io.mcap.recording import RecordingWriter
from adaptnav.sim import load_scenario, simulate
from adaptnav.types import Estimate, Event, Truth
from adaptnav.wire.encode import encode_estimate, encode_truth

SCENARIO = "tests/data/fast_position.toml"


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(list(argv))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory):
    """A simulated recording, its replay with the true parameters and one with sigma2 / 100 (overconfident)."""
    d = tmp_path_factory.mktemp("evaluate")
    sim = simulate(load_scenario(SCENARIO), seed=3)
    with RecordingWriter(d / "in.mcap") as w:
        write_simulation(sim, w)
    truth = sim.engine_config()
    replay(d / "in.mcap", d / "true.mcap", truth)
    replay(d / "in.mcap", d / "overconfident.mcap", scaled_white(truth, 0.01))
    return d, sim, truth


def test_a_replay_with_the_true_parameters_is_calibrated_and_scored_as_an_independent_pairing_does(
        recorded, capsys):
    d, sim, truth = recorded
    assert run_evaluate(_args(str(d / "in.mcap"), str(d / "true.mcap"), "--strict")) == 0
    out = capsys.readouterr().out
    assert out.startswith("Method:")
    line = next(li for li in out.splitlines() if " position whole " in li)
    fields = line.split()
    n, nees, coverage, verdict = int(fields[4]), float(fields[7]), float(fields[9]), fields[-1]
    # The same engine fed directly, paired by adaptnav.evaluation.tracks, scored by the metrics module.
    track = run_against_truth(sim.messages(), Engine(truth))["aircraft"]
    drawn = np.array([m != "initializing" for m in track.modes])
    ref = calibration(track.position_error[drawn], track.var_position[drawn])
    assert n == ref.n
    assert nees == pytest.approx(ref.nees, abs=5e-4)
    assert coverage == pytest.approx(ref.inside_2sigma, abs=5e-4)
    assert verdict in ("ok", "few")
    # 3600 s with errors correlated over ~30 s: about 130 independent samples, NEES +- 0.12.
    assert nees == pytest.approx(1.0, abs=0.3)


def test_an_overconfident_replay_fails_strict_and_says_so(recorded, capsys):
    d, _, _ = recorded
    args = (str(d / "in.mcap"), str(d / "overconfident.mcap"))
    assert run_evaluate(_args(*args)) == 0  # without --strict only the table says it
    out = capsys.readouterr().out
    assert " OFF" in out
    assert run_evaluate(_args(*args, "--strict")) == 1
    out = capsys.readouterr().out
    off = [li for li in out.splitlines() if li.startswith("calibration off:")]
    assert any("position whole" in li for li in off) and any("position steady" in li for li in off)
    nees = float(next(li for li in off if "position whole" in li).split("NEES ")[1].split()[0])
    assert nees > 20.0  # sigma / 10: the published variance is far too small
    assert run_evaluate(_args(*args, "--strict", "--strict-segments", "recovery")) == 0  # none: nothing to judge


def test_plot_writes_each_axis_error_with_its_two_sigma_band(recorded, capsys):
    d, _, _ = recorded
    rrd = d / "plot.rrd"
    assert run_evaluate(_args(str(d / "in.mcap"), str(d / "true.mcap"), "--plot", str(rrd))) == 0
    n = int(next(li for li in capsys.readouterr().out.splitlines() if " position whole " in li).split()[4])
    df = RrdReader(rrd).store().stream().collect().reader(index="sensor_time", contents="/**").to_pandas()
    rows = [c for c in df["/aircraft/along/position/error:Scalars:scalars"] if c is not None]
    assert len(rows) == n
    lower, err, upper = np.array([np.asarray(r, dtype=float) for r in rows]).T
    assert np.all(upper > 0) and np.allclose(lower, -upper)
    assert 0.9 < np.mean(np.abs(err) < upper) <= 1.0


@pytest.mark.parametrize("make, reason", [
    (lambda d: ("missing.mcap", str(d / "true.mcap")), "no such file"),
    (lambda d: (str(d / "true.mcap"), str(d / "true.mcap")), "no truth channel"),
    (lambda d: (str(d / "in.mcap"), str(d / "in.mcap")), "no estimate channel"),
    (lambda d: (str(d / "text.mcap"), str(d / "true.mcap")), "not an MCAP file"),
    (lambda d: (str(d / "cut.mcap"), str(d / "true.mcap")), "truncated"),
])
def test_an_input_it_cannot_evaluate_exits_1_with_a_one_line_reason(recorded, capsys, make, reason):
    """The CLI's policy: 1 = could not do its work (2 is for usage errors)."""
    d, _, _ = recorded
    (d / "text.mcap").write_text("not a recording\n")
    (d / "cut.mcap").write_bytes((d / "in.mcap").read_bytes()[:5000])  # cut before anything is readable
    assert run_evaluate(_args(*make(d))) == 1
    err = capsys.readouterr().err.strip()
    assert reason in err and "\n" not in err


def test_the_console_command_on_a_missing_or_cut_file_exits_1_in_one_line(recorded, tmp_path):
    import subprocess
    import sys

    d, _, _ = recorded
    (tmp_path / "cut.mcap").write_bytes((d / "in.mcap").read_bytes()[:5000])
    for inputs in (("missing.mcap", str(d / "true.mcap")), (str(tmp_path / "cut.mcap"), str(d / "true.mcap"))):
        result = subprocess.run([sys.executable, "-m", "adaptnav.apps.cli", "evaluate", *inputs],
                                capture_output=True, text=True, timeout=120)
        assert result.returncode == 1, result.stderr
        assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
        assert ".rs:" not in result.stderr


@pytest.mark.parametrize("extra, reason", [
    (("--plot", "errors.png"), ".rrd"),
    (("--strict-segments", "whole,bogus"), "unknown segment bogus"),
    (("--learning", "-5"), "--learning"),
    (("--max-truth-gap", "nan"), "--max-truth-gap"),
])
def test_bad_arguments_exit_2(recorded, capsys, extra, reason):
    d, _, _ = recorded
    assert run_evaluate(_args(str(d / "in.mcap"), str(d / "true.mcap"), *extra)) == 2
    assert reason in capsys.readouterr().err


def test_a_plot_it_cannot_write_exits_1(recorded, capsys):
    d, _, _ = recorded
    assert run_evaluate(_args(str(d / "in.mcap"), str(d / "true.mcap"), "--plot", str(d / "no" / "x.rrd"))) == 1
    assert "cannot write" in capsys.readouterr().err


def test_segments_from_the_events_a_replay_published():
    spec = SegmentSpec(learning=600.0, after_switch=100.0)
    events = [
        Event("v", 50.0, "sensor_joined", "gps"),
        Event("v", 250.0, "retune", None, code="params"),
        Event("v", 400.0, "retune", None, code="params"),
        Event("v", 1000.0, "fault", "gps", code="cusum"),
        Event("v", 1100.0, "alarm", "gps", code="gate"),
        Event("v", 1300.0, "recovered", "gps", code="readmitted"),
        Event("v", 2000.0, "alarm", "dvl", code="gate"),
        Event("v", 2500.0, "alarm", None, code="tolerance"),  # accuracy: not a sensor fault
        Event("v", 3000.0, "structure", None, code="command"),
        Event("v", 3500.0, "fault", "dvl", code="stuck"),  # never recovers
    ]
    s = event_segments(events, 0.0, 4000.0, spec)
    assert s["learning"] == [(0.0, 250.0)]
    assert s["switch"] == [(50.0, 150.0), (3000.0, 3100.0)]
    assert s["fault"] == [(1000.0, 1300.0), (2000.0, 2100.0), (3500.0, 4000.0)]
    assert s["recovery"] == [(1300.0, 1400.0)]
    assert s["steady"] == [(250.0, 1000.0), (1400.0, 2000.0), (2100.0, 3000.0), (3100.0, 3500.0)]
    no_retune = event_segments([], 10.0, 100.0, spec)
    assert no_retune["learning"] == [(10.0, 100.0)] and no_retune["steady"] == []


def test_truth_is_interpolated_between_close_records_only():
    r = VehicleRecord("p/v")
    for t in (0.0, 1.0, 2.0, 5.0):
        r.truth_t.append(t)
        r.truth["position"].append((3.0 * t,))
        r.truth["velocity"].append((3.0,))
    for t in (0.5, 1.0, 1.75, 3.0, 6.0):
        r.t.append(t)
        r.estimate["position"].append((3.0 * t + 1.0,))
        r.estimate["velocity"].append((3.0,))
        r.variance["position"].append((1.0,))
        r.variance["velocity"].append((1.0,))
        r.initializing.append(False)
    p = pair(r, max_gap=1.0)
    assert p.t.tolist() == [0.5, 1.0, 1.75]  # 3.0 lies in a 3 s gap, 6.0 after the last record
    assert np.allclose(p.error["position"], 1.0)
    assert p.unpaired == 2
    assert pair(r, max_gap=3.0).t.tolist() == [0.5, 1.0, 1.75, 3.0]


def test_the_command_writes_nothing_but_what_it_is_asked_to(recorded, tmp_path):
    d, _, _ = recorded
    before = sorted(p.name for p in Path(d).iterdir())
    assert run_evaluate(_args(str(d / "in.mcap"), str(d / "true.mcap"))) == 0
    assert sorted(p.name for p in Path(d).iterdir()) == before


def test_malformed_and_mismatched_messages_are_skipped_not_fatal(tmp_path, capsys):
    truth_rows = [Truth(float(t), (10.0 * t,), (10.0,)) for t in range(200)]
    with RecordingWriter(tmp_path / "in.mcap") as w:
        for tr in truth_rows:
            w.write("adaptnav/v/truth", encode_truth(tr), int(tr.t * 1e9), int(tr.t * 1e9))
        w.write("adaptnav/v/truth", b'{"t": 300.5, "position": [1.0, 2.0], "velocity": [1.0, 2.0]}', 300, 300)
        w.write("adaptnav/v/truth", b"{not json", 301, 301)
    rng = np.random.default_rng(1)
    with RecordingWriter(tmp_path / "out.mcap") as w:
        for k, tr in enumerate(truth_rows):
            e = Estimate("v", tr.t, k, (tr.position[0] + rng.standard_normal(),), (10.0 + rng.standard_normal(),),
                         (1.0,), (1.0,), ("gps",), "normal")
            w.write("adaptnav/v/estimate", encode_estimate(e), int(tr.t * 1e9), int(tr.t * 1e9))
        bad = Estimate("v", 50.5, 999, (1.0, 2.0), (1.0, 2.0), (1.0, 1.0), (1.0, 1.0), ("gps",), "normal")
        w.write("adaptnav/v/estimate", encode_estimate(bad), 50, 50)  # two axes: truth has one
        w.write("adaptnav/v/estimate", b'{"t": 7.0, "var_position": [-1.0]}', 51, 51)
    assert run_evaluate(_args(str(tmp_path / "in.mcap"), str(tmp_path / "out.mcap"))) == 0
    out = capsys.readouterr().out
    assert "2 malformed messages skipped" in out
    assert "1 estimates without truth" in out
    whole = next(li for li in out.splitlines() if " position whole " in li).split()
    assert int(whole[4]) == 200 and 0.7 < float(whole[7]) < 1.4  # unit-variance errors, unit variance
