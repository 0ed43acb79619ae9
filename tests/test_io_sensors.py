"""Sensor adapters on recorded data: NMEA 0183 GGA/RMC sentences and gpsd JSON reports to position and
velocity samples in a local tangent frame, timestamped CSV rows to samples of a chosen kind."""

from __future__ import annotations

import itertools
import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from datetime import UTC, date, datetime
from pathlib import Path

import pytest

from adaptnav.io.mcap.recording import read_recording, recording_axes
from adaptnav.io.sensors.csv_samples import CsvSamples
from adaptnav.io.sensors.fixes import FixSamples
from adaptnav.io.sensors.geodesy import E2, A, LocalTangentFrame
from adaptnav.io.sensors.nmea import KNOT, NmeaReader, checksum_ok, gpsd_fix
from adaptnav.io.sensors.sources import gpsd_lines, lines_from

DATA = Path(__file__).parent / "data" / "sensors"
REPO = Path(__file__).resolve().parents[1]

# The NMEA 0183 reference examples (with their published checksums).
GGA = "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47"
RMC = "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A"


def _radii(lat_deg: float) -> tuple[float, float]:
    """Meridian and prime-vertical radii of curvature of WGS-84 at a latitude."""
    s2 = math.sin(math.radians(lat_deg)) ** 2
    return A * (1 - E2) / (1 - E2 * s2) ** 1.5, A / math.sqrt(1 - E2 * s2)


def test_reference_sentences() -> None:
    assert checksum_ok(GGA) and checksum_ok(RMC)
    assert not checksum_ok(GGA[:-2] + "48") and not checksum_ok(GGA[:-3]) and not checksum_ok("GPGGA,1*00")
    reader = NmeaReader()
    assert reader.read(GGA) is None and reader.counts["undated"] == 1  # no date before an RMC
    rmc = reader.read(RMC)
    assert rmc is not None
    assert rmc.t == datetime(1994, 3, 23, 12, 35, 19, tzinfo=UTC).timestamp()
    assert rmc.lat == pytest.approx(48 + 7.038 / 60, abs=1e-12) and rmc.lon == pytest.approx(11 + 31 / 60, abs=1e-12)
    assert rmc.speed == pytest.approx(22.4 * 1852 / 3600) and rmc.course == 84.4
    gga = reader.read(GGA)
    assert gga is not None and gga.t == rmc.t and gga.height == pytest.approx(545.4 + 46.9) and gga.hdop == 0.9


def test_southern_and_western_hemispheres_and_midnight() -> None:
    reader = NmeaReader(day=date(2024, 12, 31))
    fix = reader.read(_sentence("GPGGA,235959.50,3352.0000,S,15112.0000,W,1,08,1.2,10.0,M,20.0,M,,"))
    assert fix is not None and fix.lat == pytest.approx(-(33 + 52 / 60)) and fix.lon == pytest.approx(-(151.2))
    after = reader.read(_sentence("GPGGA,000000.50,3352.0000,S,15112.0000,W,1,08,1.2,10.0,M,20.0,M,,"))
    assert after is not None and after.t - fix.t == pytest.approx(1.0)  # into 2025-01-01


def _sentence(body: str) -> str:
    checksum = 0
    for ch in body:
        checksum ^= ord(ch)
    return f"${body}*{checksum:02X}"


def test_a_recorded_track_becomes_east_north_samples() -> None:
    reader = NmeaReader()
    converter = FixSamples("gnss", "sog", uere=3.0)
    samples = list(converter.samples(reader.fixes(lines_from(str(DATA / "track.nmea")))))
    positions = [s.sample for s in samples if s.sensor == "gnss"]
    velocities = [s.sample for s in samples if s.sensor == "sog"]
    assert reader.counts == Counter({"gga": 9, "rmc": 10, "undated": 1, "other_sentence": 1, "no_fix": 2,
                                     "bad_checksum": 3})
    assert len(positions) == 10 and len(velocities) == 10  # one per epoch: an RMC and a GGA of one epoch = one
    assert [s.seq for s in positions] == list(range(10))
    t0 = datetime(1994, 3, 23, 12, 35, 19, tzinfo=UTC).timestamp()
    assert [s.t for s in positions] == [t0 + k for k in range(10)]
    m, n = _radii(48 + 7.038 / 60)
    lat0 = math.radians(48 + 7.038 / 60)
    for k, s in enumerate(positions):
        d_lat = math.radians((round(7.038 + 0.0054 * k, 4) - 7.038) / 60)
        d_lon = math.radians((round(31.0 + 0.00808 * k, 4) - 31.0) / 60)
        # small displacements from the first fix: north = M dphi, east = N cos(phi) dlambda (to a few mm)
        assert s.value[0] == pytest.approx(n * math.cos(lat0) * d_lon, abs=0.01)
        assert s.value[1] == pytest.approx(m * d_lat, abs=0.01)
    steps = [math.dist(a.value, b.value) for a, b in itertools.pairwise(positions)]
    assert all(13.5 < d < 15.0 for d in steps)  # about 14 m a second to the north-east
    assert positions[1].std == (0.9 * 3.0, 0.9 * 3.0) and positions[0].std is None  # HDOP from GGA only
    v = velocities[0].value
    assert v == pytest.approx((27.49 * KNOT * math.sin(math.radians(45)), 27.49 * KNOT * math.cos(math.radians(45))))


def test_the_up_axis_and_a_given_origin() -> None:
    frame = LocalTangentFrame(48.0, 11.0, 500.0)
    up = frame.enu(48.0, 11.0, 600.0)
    assert up == pytest.approx((0.0, 0.0, 100.0), abs=1e-6)
    far = frame.enu(48.0 + 1.0 / 60, 11.0, 500.0)  # one arc-minute north, 500 m above the ellipsoid
    m, _ = _radii(48.0 + 0.5 / 60)
    assert far.north == pytest.approx((m + 500.0) * math.radians(1 / 60), rel=1e-6)
    assert far.up == pytest.approx(-far.north**2 / (2 * A), rel=0.01)  # the tangent plane leaves the ellipsoid
    converter = FixSamples("gnss", origin=(48.0, 11.0, 500.0), up=True)
    reader = NmeaReader(day=date(2020, 1, 1))
    (sample,) = converter.convert(reader.read(_sentence("GPGGA,000001,4800.000,N,01100.000,E,1,8,1.0,500,M,0,M,,")))
    assert sample.sample.value == pytest.approx((0.0, 0.0, 0.0), abs=1e-6) and converter.axes == ("east", "north",
                                                                                                 "up")


def test_a_serial_device_is_read_raw() -> None:
    """A pseudo-terminal stands for the receiver's serial port."""
    master, slave = os.openpty()
    device = f"/proc/self/fd/{slave}"  # the terminal itself (its /dev/pts name may not be mounted)
    sentences = (DATA / "track.nmea").read_bytes()
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(lines_from(device, baud=38400)))
    reader.start()
    time.sleep(0.2)
    os.write(master, sentences)
    time.sleep(0.3)
    os.close(master)  # the receiver is unplugged: the reading ends
    reader.join(timeout=5)
    os.close(slave)
    assert not reader.is_alive()
    assert [line for line in lines if line.startswith("$GPRMC")] == [
        line for line in sentences.decode("latin-1").splitlines() if line.startswith("$GPRMC")]
    with pytest.raises(ValueError, match="baud"):
        next(lines_from(device, baud=1234))


def test_gpsd_reports() -> None:
    counts: Counter[str] = Counter()
    tpv = {"class": "TPV", "device": "/dev/ttyUSB0", "mode": 3, "time": "2005-06-08T10:34:48.283Z",
           "lat": 46.498293369, "lon": 7.567411672, "altHAE": 1343.127, "speed": 0.091, "track": 10.3788}
    fix = gpsd_fix(json.dumps(tpv), counts)
    assert fix is not None and fix.t == pytest.approx(datetime(2005, 6, 8, 10, 34, 48, 283000, UTC).timestamp())
    assert (fix.lat, fix.lon, fix.height, fix.speed, fix.course) == (46.498293369, 7.567411672, 1343.127, 0.091,
                                                                     10.3788)
    assert gpsd_fix(json.dumps({**tpv, "mode": 2}), counts).height is None
    for junk in ('{"class":"SKY"}', json.dumps({**tpv, "mode": 1}), "not json", json.dumps({**tpv, "lat": "x"}),
                 json.dumps({**tpv, "time": "yesterday"})):
        assert gpsd_fix(junk, counts) is None
    assert counts == Counter({"tpv": 2, "other_report": 1, "no_fix": 2, "not_json": 1, "malformed": 1})


def test_gpsd_over_tcp() -> None:
    reports = [{"class": "VERSION", "release": "3.22"},
               {"class": "TPV", "mode": 3, "time": "2024-05-01T00:00:00.000Z", "lat": 10.0, "lon": 20.0,
                "altHAE": 5.0},
               {"class": "TPV", "mode": 3, "time": "2024-05-01T00:00:01.000Z", "lat": 10.0001, "lon": 20.0,
                "altHAE": 5.0}]
    server = socket.create_server(("127.0.0.1", 0))
    asked: list[bytes] = []

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            asked.append(conn.recv(1024))
            for report in reports:  # split across writes, as TCP may deliver it
                line = (json.dumps(report) + "\r\n").encode()
                conn.sendall(line[:7])
                conn.sendall(line[7:])

    thread = threading.Thread(target=serve)
    thread.start()
    lines = list(gpsd_lines(f"127.0.0.1:{server.getsockname()[1]}"))
    thread.join()
    server.close()
    assert asked == [b'?WATCH={"enable":true,"json":true}\n']
    fixes = [f for f in (gpsd_fix(line) for line in lines) if f is not None]
    samples = [s.sample for s in FixSamples("gnss").samples(fixes)]
    m, _ = _radii(10.0)
    assert samples[0].value == (0.0, 0.0) and samples[1].value[1] == pytest.approx(m * math.radians(1e-4), abs=0.01)


def test_csv_rows_become_acceleration_samples() -> None:
    reader = CsvSamples("acceleration", "t_ns", ["ax_g", "ay_g"], time_scale=1e-9, value_scale=9.80665)
    samples = list(reader.samples(lines_from(str(DATA / "imu.csv"))))
    assert [round(s.t, 3) for s in samples] == [1.7e9 + k for k in (0.0, 0.01, 0.03, 0.04, 0.06)]
    assert samples[0].value == pytest.approx((0.010 * 9.80665, -0.020 * 9.80665))
    assert all(s.kind == "acceleration" and s.std is None for s in samples) and [s.seq for s in samples] == [
        0, 1, 2, 3, 4]
    assert reader.counts == Counter({"rows": 5, "non_finite": 1, "malformed": 2, "not_increasing": 1})
    with pytest.raises(ValueError, match="no column 'gyro'"):
        list(CsvSamples("acceleration", "t_ns", ["gyro"]).samples(lines_from(str(DATA / "imu.csv"))))
    with pytest.raises(ValueError, match="kind"):
        CsvSamples("angle", "t", ["x"])


def test_the_sensor_command_writes_a_recording_replay_reads(tmp_path: Path) -> None:
    out = tmp_path / "track.mcap"
    result = subprocess.run(
        [sys.executable, "-m", "adaptnav.apps.cli", "sensor", "nmea", str(DATA / "track.nmea"), "--vehicle", "boat",
         "--sensor", "gnss", "--velocity-sensor", "sog", "--output", str(out)],
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"}, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "sent 20 samples (east, north)" in result.stderr
    topics = Counter(m.topic for m in read_recording(out))
    assert topics == {"adaptnav/boat/sensor/gnss": 10, "adaptnav/boat/sensor/sog": 10}
    assert recording_axes(out) == {"boat": ["east", "north"]}
    replayed = subprocess.run([sys.executable, "-m", "adaptnav.apps.cli", "replay", str(out), "-o",
                               str(tmp_path / "est.mcap")], env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
                              capture_output=True, text=True, timeout=60)
    assert replayed.returncode == 0, replayed.stderr
    assert sum(1 for m in read_recording(tmp_path / "est.mcap") if m.topic.endswith("/estimate")) == 20
