"""``adaptnav sensor nmea|gpsd|csv|xio``: a real sensor onto Zenoh (as a live sensor) or into MCAP.

    adaptnav sensor nmea /dev/ttyUSB0 --baud 9600 --vehicle boat --sensor gnss --velocity-sensor sog
    adaptnav sensor nmea track.nmea --vehicle boat --sensor gnss --output track.mcap
    adaptnav sensor gpsd 127.0.0.1:2947 --vehicle car --sensor gnss
    adaptnav sensor csv imu.csv --vehicle car --sensor imu --kind acceleration --time t_ns \\
        --time-scale 1e-9 --columns ax,ay
    adaptnav sensor xio EXPORT_DIR --vehicle board --axes z --output board.mcap

Positions are east/north (``--up``: and up) metres in a local tangent frame at ``--origin`` or at
the first fix. An x-io export (x-IMU3, NGIMU: :mod:`adaptnav.io.sensors.xio`) gives one sensor per
stream (``accel``, ``highg``, ``baro``), each on its own time stamps. Files are paced by their
sample times (``--speed``; 0: as fast as possible); live sources (serial devices, gpsd) are sent as
they come. The adapter path is described in
:mod:`adaptnav.io.sensors`. Exit code 0 when the source ended (or Ctrl-C), 1 when it cannot be
opened or the daemon reached, 2 for bad options.
"""

from __future__ import annotations

import argparse
import os
import stat
import sys
from collections import Counter
from collections.abc import Iterator
from datetime import date

from adaptnav.apps.client_options import add_client_arguments, cannot_connect, client_settings
from adaptnav.types import SensorSample, is_name


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="adapter", required=True, metavar="ADAPTER")
    from adaptnav.apps.cli import DefaultsFormatter

    nmea = sub.add_parser("nmea", help="NMEA 0183 GGA/RMC from a file, - (stdin) or a serial device",
                          formatter_class=DefaultsFormatter)
    nmea.add_argument("source", help="file, '-' or serial device (e.g. /dev/ttyUSB0)")
    nmea.add_argument("--baud", type=int, default=9600, help="serial speed")
    nmea.add_argument("--date", help="UTC date YYYY-MM-DD of GGA fixes before the first RMC (default: wait for RMC)")
    gpsd = sub.add_parser("gpsd", help="gpsd's JSON reports (TPV) over TCP", formatter_class=DefaultsFormatter)
    gpsd.add_argument("address", nargs="?", default="127.0.0.1:2947", help="gpsd HOST:PORT")
    for q in (nmea, gpsd):
        q.add_argument("--velocity-sensor", help="also publish speed/course over ground as this velocity sensor "
                                                 "(default: no)")
        q.add_argument("--origin", metavar="LAT,LON[,H]", help="origin of the local frame, degrees and metres "
                                                               "(default: the first fix)")
        q.add_argument("--up", action="store_true", help="three axes east, north, up (default: east, north)")
        q.add_argument("--uere", type=float, help="m; publish HDOP x UERE as the std hint (default: no hint)")
    csv = sub.add_parser("csv", help="timestamped CSV rows as samples of one kind", formatter_class=DefaultsFormatter)
    csv.add_argument("source", help="CSV file with a header row, or '-'")
    csv.add_argument("--kind", required=True, choices=("position", "velocity", "acceleration"))
    csv.add_argument("--time", default="t", help="the time column")
    csv.add_argument("--columns", required=True, help="value columns, comma-separated, one per axis")
    csv.add_argument("--std-columns", help="std hint columns, one per value column (default: none)")
    csv.add_argument("--time-scale", type=float, default=1.0, help="seconds per time unit (1e-9 for ns)")
    csv.add_argument("--time-offset", type=float, default=0.0, help="seconds added to every time")
    csv.add_argument("--value-scale", type=float, default=1.0, help="SI units per value unit (9.80665 for g)")
    csv.add_argument("--delimiter", default=",", help="cell separator")
    xio = sub.add_parser("xio", help="an x-io IMU export (x-IMU3, NGIMU): accelerometers and barometer",
                         formatter_class=DefaultsFormatter)
    xio.add_argument("source", help="the export's directory (x-IMU3: Inertial.csv ...; NGIMU: sensors.csv)")
    xio.add_argument("--axes", default="z", help="device axes, comma-separated (x, y, z; the barometer: z only)")
    xio.add_argument("--streams", help="sensors to take, comma-separated: accel, highg (x-IMU3), baro (NGIMU) "
                                       "(default: every one that measures the axes)")
    xio.add_argument("--gravity-axis", default="z", choices=("x", "y", "z", "none"),
                     help="axis vertical at rest, from whose accelerations 9.80665 m/s^2 is subtracted")
    for q in (nmea, gpsd, csv, xio):
        q.add_argument("--vehicle", required=True, help="vehicle name")
        if q is not xio:
            q.add_argument("--sensor", required=True, help="sensor name (the position sensor for nmea/gpsd)")
        add_client_arguments(q)
        q.add_argument("--output", "-o", metavar="FILE.mcap", help="write a recording instead of publishing "
                                                                   "(default: publish on Zenoh)")
        q.add_argument("--speed", type=float, default=1.0, help="pacing of file sources by sample time; 0: as "
                                                                "fast as possible (live sources: not paced)")


def _origin(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    parts = text.split(",")
    if len(parts) not in (2, 3):
        raise ValueError(f"--origin {text!r}: LAT,LON or LAT,LON,H")
    lat, lon, *h = (float(p) for p in parts)
    return lat, lon, h[0] if h else 0.0


def _is_live(source: str) -> bool:
    try:
        return source != "-" and stat.S_ISCHR(os.stat(source).st_mode)
    except OSError:
        return False


_Pairs = Iterator[tuple[str, SensorSample]]


def _samples(args: argparse.Namespace) -> tuple[_Pairs, tuple[str, ...], bool, Counter[str]]:
    """(sensor, sample) pairs, the axes, whether the source is live, and the reader's counts (what it
    read and skipped, filled in as the pairs are taken)."""
    from adaptnav.io.sensors.csv_samples import CsvSamples
    from adaptnav.io.sensors.fixes import FixSamples
    from adaptnav.io.sensors.nmea import NmeaReader, gpsd_fix
    from adaptnav.io.sensors.sources import gpsd_lines, lines_from

    if args.adapter == "xio":
        return _xio_samples(args)
    if args.adapter == "csv":
        columns = [c.strip() for c in args.columns.split(",") if c.strip()]
        stds = [c.strip() for c in args.std_columns.split(",")] if args.std_columns else []
        reader = CsvSamples(args.kind, args.time, columns, stds, args.time_scale, args.time_offset,
                            args.value_scale, args.delimiter)
        samples = ((args.sensor, s) for s in reader.samples(lines_from(args.source)))
        return samples, tuple(columns), False, reader.counts
    for name in (args.sensor, args.velocity_sensor):
        if name is not None and not is_name(name):
            raise ValueError(f"bad sensor name {name!r}")
    converter = FixSamples(args.sensor, args.velocity_sensor, _origin(args.origin), args.up, args.uere)
    if args.adapter == "nmea":
        nmea = NmeaReader(day=date.fromisoformat(args.date) if args.date else None)
        fixes = nmea.fixes(lines_from(args.source, args.baud))
        counts, live = nmea.counts, _is_live(args.source)
    else:
        counts = Counter()
        fixes = (f for f in (gpsd_fix(line, counts) for line in gpsd_lines(args.address)) if f is not None)
        live = True
    pairs = (tuple(s) for s in converter.samples(fixes))
    return pairs, converter.axes, live, counts  # type: ignore[return-value]


def _xio_samples(args: argparse.Namespace) -> tuple[_Pairs, tuple[str, ...], bool, Counter[str]]:
    from pathlib import Path

    from adaptnav.io.sensors.xio import XioExport

    if not os.path.isdir(args.source):
        raise ValueError(f"{args.source} is not a directory")
    axes = tuple(a.strip() for a in args.axes.split(",") if a.strip())
    streams = [s.strip() for s in args.streams.split(",") if s.strip()] if args.streams else None
    export = XioExport(Path(args.source), axes, streams, None if args.gravity_axis == "none" else args.gravity_axis)
    if export.left_out:
        print(f"adaptnav sensor: left out {', '.join(export.left_out)} (not measuring axes {args.axes})",
              file=sys.stderr)
    return export.samples(), export.axes, False, export.counts  # type: ignore[return-value]


def run_sensor(args: argparse.Namespace) -> int:
    import zenoh

    from adaptnav.io.sensors.sink import McapSink, ZenohSink

    try:
        security = client_settings(args)
        sensor = getattr(args, "sensor", "xio")
        if not is_name(args.vehicle) or not is_name(sensor):
            raise ValueError(f"bad vehicle or sensor name: {args.vehicle!r}, {sensor!r}")
        if args.speed < 0:
            raise ValueError("--speed must be >= 0")
        samples, axes, live, counts = _samples(args)
    except (ValueError, OSError) as exc:
        print(f"adaptnav sensor: {getattr(exc, 'strerror', None) or exc}", file=sys.stderr)
        return 2 if isinstance(exc, ValueError) else 1
    try:
        if args.output:
            sink = McapSink(args.output, args.vehicle, axes, args.prefix)
        else:
            sink = ZenohSink(args.connect, args.vehicle, args.prefix, 0.0 if live else args.speed, security)
    except OSError as exc:
        print(f"adaptnav sensor: cannot write {args.output}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    except zenoh.ZError as exc:
        print(cannot_connect("sensor", args.connect, exc), file=sys.stderr)
        return 1
    skipped = 0
    try:
        for sensor, sample in samples:
            try:
                sink.send(sensor, sample)
            except ValueError:
                skipped += 1
    except KeyboardInterrupt:
        pass
    except (OSError, ValueError) as exc:
        print(f"adaptnav sensor: {getattr(exc, 'strerror', None) or exc}", file=sys.stderr)
        sink.close()
        return 1
    sink.close()
    summary = ", ".join(f"{k} {n}" for k, n in sorted(dict(counts).items())) or "nothing read"
    where = args.output or f"{args.prefix}/{args.vehicle} on {args.connect}"
    print(f"adaptnav sensor: sent {sink.sent} samples ({', '.join(axes)}) to {where}; read: {summary}"
          + (f"; {skipped} not writable" if skipped else ""), file=sys.stderr)
    return 0
