"""``adaptnav design``: run the command and check the numbers it prints."""

from __future__ import annotations

import re

import pytest

from adaptnav.apps.cli import main
from adaptnav.synthesis.spec import parse_motion, parse_sensor, parse_sensors


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(["design", *argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def number(pattern: str, text: str) -> float:
    m = re.search(pattern, text)
    assert m is not None, f"{pattern!r} not in report:\n{text}"
    return float(m.group(1))


def test_position_meter_report(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "--sensor", "position:sigma2=1e6,name=radio")
    assert code == 0 and err == ""
    assert number(r"position variance D_s = ([\d.e+]+) m²", out) == pytest.approx(28923.7, abs=0.05)
    assert number(r"velocity variance D_v = ([\d.e+]+)", out) == pytest.approx(12.5168, abs=1e-4)
    assert number(r"T = 1/min\|Re pole\| = ([\d.]+) s", out) == pytest.approx(66.8367, abs=1e-3)
    assert number(r"cut-off \(-3 dB\) ([\d.e-]+) rad/s", out) == pytest.approx(0.04224, abs=1e-5)
    assert "book closed form: position meter (flattened spectrum) (6.59)-(6.64)" in out
    assert number(r"\n  D_s = ([\d.]+) m²", out) == pytest.approx(29907.0, abs=0.5)
    assert number(r"D ratio ([\d.]+)", out) == pytest.approx(1.034, abs=1e-3)
    assert number(r"rms \+([\d.]+)%\)", out) == pytest.approx(1.69, abs=0.01)  # the book's "1.7%"
    row = next(line for line in out.splitlines() if line.strip().startswith("radio.sigma2"))
    cells = re.findall(r"([+-][\d.]+)% \[([+-][\d.]+)%\]", row)
    assert len(cells) == 4
    book = [float(b) for _, b in cells]
    assert book == pytest.approx([17.4, 5.6, 6.8, 35.2], abs=0.05)  # (kappa^-3 + 3 kappa)/4
    numeric = [float(n) for n, _ in cells]
    assert all(abs(n - b) < 1.1 for n, b in zip(numeric, book, strict=True))


def test_position_velocity_report(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "--sensor", "position:sigma2=1e6,B2=2500,name=radio",
                       "--sensor", "velocity:sigma2=1,B2=0.01,name=doppler", "--motion", "C2=100,beta=1e-3")
    assert code == 0
    assert number(r"position variance D_s = ([\d.]+) m²", out) == pytest.approx(3500.0, abs=0.05)
    assert "constants not learned: radio.b" in out and "learned and removed: c1, doppler.b" in out
    assert "book closed form: position + velocity, region 1" in out
    assert "book region: uses doppler + radio, invariant" in out
    assert "Riccati: uses doppler + radio" in out
    assert number(r"radio\s+D_s\s+[\d.]+ m²\s+alpha ([\d.]+)", out) == pytest.approx(2.99637, abs=1e-5)
    assert re.search(r"doppler\s+D_s\s+unbounded m²\s+alpha unbounded", out)
    assert number(r"poles: (-[\d.]+),", out) == pytest.approx(-0.001, rel=1e-4)


def test_velocity_only_report_says_unbounded(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "--sensor", "velocity:sigma2=1")
    assert code == 0
    assert number(r"D_s = unbounded \(grows by ([\d.]+) m²/s", out) == pytest.approx(0.999995, abs=1e-6)
    assert "(velocity error when the position is unbounded)" in out


def test_scenario_sensors_and_mistune_factors(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "aircraft_pos_vel", "--mistune", "2", "--mistune", "0.5")
    assert code == 0
    assert "source: scenario aircraft_pos_vel, vehicle aircraft" in out
    assert re.search(r"doppler\s+velocity\s+sigma2=1\s+B2=0.01", out)
    assert number(r"position variance D_s = ([\d.]+) m²", out) == pytest.approx(3500.0, abs=0.05)
    header = next(line for line in out.splitlines() if line.strip().startswith("parameter"))
    assert header.split()[1:] == ["x2", "x0.5"]
    code, out, _ = run(capsys, "aircraft_pos_vel", "--motion", "beta=1e-5")
    assert code == 0 and "C2=100 (C=10 m/s)  beta=1e-05 1/s" in out


@pytest.mark.parametrize("argv", [
    ["--sensor", "sonar:sigma2=1"],
    ["--sensor", "position:sigma2=-1"],
    ["--sensor", "position:sigma2=1e6", "--motion", "beta=0"],
    ["--sensor", "position:sigma2=abc"],
    ["--sensor", "position:sigma2=1e6,colour=red"],
    ["--sensor", "position:sigma2=1e6", "--sensor", "position:sigma2=1e4,name=position1"],
    ["--sensor", "position:sigma2=1e6", "--mistune", "0"],
    ["no_such_scenario"],
    ["aircraft_pos_vel", "--sensor", "position:sigma2=1e6"],
    [],
])
def test_invalid_input_gives_one_line_and_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.startswith("adaptnav design: error: ") and err.count("\n") == 1


def test_spec_parsing() -> None:
    name, p = parse_sensor("acceleration:sigma2=1e-6,gyro.B2=1e-10,gyro.gamma=0.01,name=ins")
    assert name == "ins" and p.gyro is not None and p.gyro.B2 == 1e-10 and p.gyro.gamma == 0.01
    m = parse_motion("C2=4, beta=1e-5, var_c0=none, var_c1=2")
    assert (m.C2, m.beta, m.var_c0, m.var_c1) == (4.0, 1e-5, None, 2.0)
    sensors = parse_sensors(["position:sigma2=1", "position:sigma2=2", "velocity:sigma2=3"])
    assert {k: v.sigma2 for k, v in sensors.items()} == {"position1": 1.0, "position2": 2.0, "velocity1": 3.0}
    with pytest.raises(ValueError, match="key=value"):
        parse_motion("C2")
