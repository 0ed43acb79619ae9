"""``adaptnav evaluate --allan``: the Allan deviation table, its Rerun plot and PNG, on a simulated device at
rest replayed with its true parameters (the simulation is the truth: the ratios are near 1) and on the
real x-IMU3 and NGIMU recordings (no truth channel)."""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from adaptnav.apps.evaluate import add_arguments, run_evaluate
from adaptnav.apps.replay import replay
from adaptnav.apps.simulate import write_simulation
from adaptnav.config import with_adaptive_roles
from adaptnav.io.mcap.recording import RecordingWriter
from adaptnav.io.rerun.readback import entity_rows
from adaptnav.sim import load_scenario, simulate

DATA = Path(__file__).parent / "data"
SCENARIO = DATA / "allan_bench.toml"
RECORDINGS = DATA / "real"
HEADING = re.compile(r"^(\S+) (\S+) \((\w+)\) axis (\S+): (\d+) samples, dt (\S+) s; model (.*)$")
RATIO = re.compile(r"^\s*(\S+)\s+(\S+)\s+\[\s*(\S+),\s*(\S+)\]\s*$")


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(list(argv))


def _part(text: str) -> dict[str, float] | None:
    m = RATIO.match(text)
    if m is None:
        return None
    adev, ratio, lo, hi = map(float, m.groups())
    return {"adev": adev, "ratio": ratio, "lo": lo, "hi": hi}


def tables(out: str) -> dict[str, dict]:
    """The printed Allan tables by sensor: heading fields and one row per octave."""
    found: dict[str, dict] = {}
    current: dict | None = None
    for line in out.splitlines():
        if (h := HEADING.match(line)) is not None:
            current = {"kind": h[3], "n": int(h[5]), "dt": float(h[6]), "model": h[7], "notes": [], "rows": []}
            found[h[2]] = current
        elif current is not None and line.startswith("  note: "):
            current["notes"].append(line[8:])
        elif current is not None and line.startswith("  ") and "|" in line and "ADEV" not in line:
            left, raw, resid = line.split("|")
            tau, model, se = (float(x) for x in left.split())
            current["rows"].append({"tau": tau, "model": model, "se": se, "raw": _part(raw), "resid": _part(resid)})
        elif not line.startswith("  "):
            current = None
    return found


def _z(part: dict[str, float]) -> float:
    """The log ratio in units of its 1-sigma interval's half on the side of 1."""
    r = part["ratio"]
    return math.log(r) / (math.log(r / part["lo"]) if r > 1 else math.log(part["hi"] / r))


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory):
    """The device at rest, replayed with its true parameters (the fixed tuner reports them), and a
    configuration naming the accelerometer's gyro drift (which no ParamReport carries)."""
    d = tmp_path_factory.mktemp("allan")
    scenario = load_scenario(SCENARIO)
    sim = simulate(scenario, seed=3)
    with RecordingWriter(d / "in.mcap") as w:
        write_simulation(sim, w)
    replay(d / "in.mcap", d / "out.mcap", sim.engine_config())
    imu = sim.engine_config().sensor_for("bench", "imu", "acceleration")
    assert imu.gyro is not None
    (d / "config.toml").write_text(
        f'[vehicles.bench.sensors.imu]\nkind = "acceleration"\nsigma2 = {imu.sigma2!r}\n'
        f"[vehicles.bench.sensors.imu.gyro]\nB2 = {imu.gyro.B2!r}\ngamma = {imu.gyro.gamma!r}\n")
    return d


def test_the_table_has_every_octave_and_ratios_near_one_where_the_model_is_the_truth(bench, capsys):
    d = bench
    assert run_evaluate(_args(str(d / "in.mcap"), str(d / "out.mcap"), "--allan", "--config",
                              str(d / "config.toml"))) == 0
    out = capsys.readouterr().out
    t = tables(out)
    assert set(t) == {"gnss", "imu"}
    gnss, imu = t["gnss"], t["imu"]
    assert (gnss["kind"], gnss["n"], gnss["dt"]) == ("position", 6000, 0.2)
    assert (imu["kind"], imu["n"], imu["dt"]) == ("acceleration", 11999, 0.1)
    assert "point samples" in gnss["model"] and "interval means" in imu["model"]
    assert "random walk q 4e-07" in imu["model"]  # 2 B2 / gamma of the drift rate (2.66)
    for table in (gnss, imu):
        # Octaves tau = dt 2^k up to a quarter of the record.
        taus = [r["tau"] for r in table["rows"]]
        top = int(math.log2(table["n"] // 4))
        assert taus == pytest.approx([table["dt"] * 2 ** k for k in range(top + 1)], rel=1e-3)
        for r in table["rows"]:
            assert abs(_z(r["raw"])) < 3.0, r  # the ratio's interval counts the edf (independent intervals)
        for r in table["rows"][:4]:  # there the interval rejects a model 20 % off in variance
            assert 3.0 * math.log(r["raw"]["hi"] / r["raw"]["lo"]) / 2 < math.log(math.sqrt(1.2)), r
    # The models add: white at tau = dt (per sample 1 and 1e-3), the drift's random walk far beyond.
    assert gnss["rows"][0]["model"] == pytest.approx(math.sqrt(1.0 + (1 - math.exp(-0.02 * 0.2))), rel=1e-3)
    assert imu["rows"][-1]["model"] ** 2 == pytest.approx(4e-7 * imu["rows"][-1]["tau"] / 3, rel=0.05)
    # Residuals for the position meter only: the samples less the estimate keep nearly all the white noise.
    assert all(r["resid"] is None for r in imu["rows"]) and "no residual" in imu["notes"][0]
    assert 0.95 < gnss["rows"][0]["resid"]["ratio"] < 1.0


def test_without_the_drift_the_long_taus_say_the_model_misses_a_random_walk(bench, capsys):
    d = bench
    assert run_evaluate(_args(str(d / "in.mcap"), str(d / "out.mcap"), "--allan")) == 0
    imu = tables(capsys.readouterr().out)["imu"]
    assert "drift" not in imu["model"]
    assert abs(_z(imu["rows"][0]["raw"])) < 3.0
    assert imu["rows"][-1]["raw"]["lo"] > 3.0  # white only: sqrt(1e-4 / tau) against sqrt(q tau / 3)


def test_plot_and_png_hold_the_table_curves(bench, capsys):
    d = bench
    rrd, png = d / "allan.rrd", d / "allan.png"
    assert run_evaluate(_args(str(d / "in.mcap"), str(d / "out.mcap"), "--allan", "--config", str(d / "config.toml"),
                              "--plot", str(rrd), "--allan-png", str(png))) == 0
    out = capsys.readouterr().out
    assert "Allan curves of 2 sensor axes to" in out
    gnss = tables(out)["gnss"]
    strips = entity_rows(rrd, "LineStrips2D:strips")
    base = "/allan/bench/gnss/along/loglog"
    assert {f"{base}/{p}" for p in ("model", "raw", "raw/interval", "residual", "residual/interval")} <= set(strips)
    assert "/allan/bench/imu/along/loglog/raw" in strips and "/allan/bench/imu/along/loglog/residual" not in strips
    for name, key in (("raw", "raw"), ("residual", "resid"), ("model", None)):
        (row,) = strips[f"{base}/{name}"]
        assert row.time_ns is None  # static
        xy = np.asarray(row.value[0], dtype=float)
        assert xy[:, 0] == pytest.approx(np.log10([r["tau"] for r in gnss["rows"]]), abs=1e-3)
        want = [r[key]["adev"] if key else r["model"] for r in gnss["rows"]]
        assert xy[:, 1] == pytest.approx(np.log10(want), abs=1e-3)
    import matplotlib.image

    image = matplotlib.image.imread(png)
    assert image.shape[0] > 300 and image.shape[1] > 1000  # two panels side by side


@pytest.fixture(scope="module")
def real(tmp_path_factory: pytest.TempPathFactory):
    """The real recordings (tests/data/README.md) replayed as ``adaptnav replay`` does by default."""
    d = tmp_path_factory.mktemp("real")
    for name in ("ximu3", "ngimu"):
        replay(RECORDINGS / f"{name}.mcap", d / f"{name}.mcap", with_adaptive_roles())
    return d


def test_the_x_imu3_accelerometers_on_a_moving_board(real, capsys):
    assert run_evaluate(_args(str(RECORDINGS / "ximu3.mcap"), str(real / "ximu3.mcap"), "--allan")) == 0
    out = capsys.readouterr().out
    assert "has no truth channel: the truth scoring was skipped" in out
    t = tables(out)
    assert set(t) == {"accel", "highg"}
    for name, n in (("accel", 500), ("highg", 480)):
        table = t[name]
        assert table["kind"] == "acceleration" and table["n"] == n and len(table["rows"]) == 7
        assert "+-" in table["model"] and "interval means" in table["model"]  # learned, with its SE
        assert all(r["resid"] is None for r in table["rows"])
        # The board moves: its samples vary more than the learned noise alone, more so at longer tau.
        ratios = [r["raw"]["ratio"] for r in table["rows"]]
        assert ratios[0] > 1.0 and ratios[-1] > 5 * ratios[0]


def test_the_ngimu_barometer_residuals_start_where_the_estimate_has_settled(real, capsys):
    assert run_evaluate(_args(str(RECORDINGS / "ngimu.mcap"), str(real / "ngimu.mcap"), "--allan")) == 0
    baro = tables(capsys.readouterr().out)["baro"]
    assert baro["kind"] == "position" and "point samples" in baro["model"]
    note = next(n for n in baro["notes"] if "residuals from t = " in n)
    assert 0.5 < float(note.split("residuals from t = ")[1].split()[0]) < 5.0  # the prior's variance is 1e6
    first = baro["rows"][0]["resid"]
    assert first is not None and abs(_z(first)) < 3.0  # the learned white level holds at tau = dt
    assert baro["rows"][-1]["resid"]["lo"] > 2.0  # beyond, a slow error the learned model (B2 = 0) lacks


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("extra, code, reason", [
    (("--allan-png", "curves.jpg"), 2, "give a .png file"),
    (("--config", "c.toml"), 2, "--config is read with --allan only"),
    (("--allan", "--config", "missing.toml"), 2, "cannot read configuration missing.toml"),
    (("--allan-png", "no/such/dir/a.png"), 1, "cannot write no/such/dir/a.png: no such directory"),
])
def test_bad_arguments_say_why_in_one_line(bench, capsys, monkeypatch, extra, code, reason):
    d = bench
    monkeypatch.chdir(d)
    assert run_evaluate(_args("in.mcap", "out.mcap", *extra)) == code
    assert reason in _one_line(capsys.readouterr().err)


def test_an_input_without_sensors_or_without_matplotlib(bench, capsys, monkeypatch):
    d = bench
    assert run_evaluate(_args(str(d / "out.mcap"), str(d / "out.mcap"), "--allan")) == 1
    assert "no sensor channel" in _one_line(capsys.readouterr().err)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert run_evaluate(_args(str(d / "in.mcap"), str(d / "out.mcap"), "--allan-png", str(d / "x.png"))) == 1
    assert "matplotlib is not installed" in _one_line(capsys.readouterr().err)
    assert not Path(d / "x.png").exists()
