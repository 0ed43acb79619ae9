"""NMEA 0183 ``GGA`` and ``RMC`` sentences, and gpsd's JSON ``TPV`` reports, to GNSS fixes.

A sentence is ``$<talker><type>,<fields>*<checksum>``; the checksum is the XOR of every character
between ``$`` and ``*``, in two hex digits. Sentences with a wrong or missing checksum, of another
type, or reporting no fix (GGA quality 0, RMC status ``V``) are skipped and counted, never raised.

* ``GGA``: UTC time of day, latitude ``ddmm.mmmm,N|S``, longitude ``dddmm.mmmm,E|W``, fix quality,
  satellites, HDOP, altitude above mean sea level, geoid separation. The ellipsoidal height is
  altitude + separation.
* ``RMC``: UTC time of day, status, latitude, longitude, speed over ground (knots), course over
  ground (degrees from true north), date ``ddmmyy``.

GGA carries no date: :class:`NmeaReader` takes it from the latest RMC (or a given date), so every
fix has a time on one UTC time base (seconds since 1970), rolling over at midnight. Fixes before
any date is known are skipped (counted as ``undated``).
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, date, datetime, timedelta
from typing import NamedTuple

KNOT = 1852.0 / 3600.0
"""One knot in m/s."""


class Fix(NamedTuple):
    """One GNSS fix: time (UTC, s since 1970), position, and what the receiver says of it."""

    t: float
    lat: float
    lon: float
    height: float | None
    """Ellipsoidal height (m), when known."""
    hdop: float | None = None
    speed: float | None = None
    """Speed over ground, m/s."""
    course: float | None = None
    """Course over ground, degrees clockwise from true north."""
    source: str = ""


def checksum_ok(sentence: str) -> bool:
    """Whether ``$...*hh`` carries the XOR checksum of its body."""
    if not sentence.startswith(("$", "!")) or len(sentence) < 4 or sentence[-3] != "*":
        return False
    value = 0
    for ch in sentence[1:-3]:
        value ^= ord(ch)
    try:
        return value == int(sentence[-2:], 16)
    except ValueError:
        return False


def _angle(value: str, hemisphere: str, degree_digits: int) -> float | None:
    """``ddmm.mmmm`` (or ``dddmm.mmmm``) and ``N/S/E/W`` to signed degrees."""
    if len(value) < degree_digits + 2 or hemisphere not in "NSEW" or not hemisphere:
        return None
    try:
        degrees = int(value[:degree_digits])
        minutes = float(value[degree_digits:])
    except ValueError:
        return None
    if not 0.0 <= minutes < 60.0 or not math.isfinite(minutes):
        return None
    angle = degrees + minutes / 60.0
    return -angle if hemisphere in "SW" else angle


def _time_of_day(value: str) -> float | None:
    """``hhmmss(.ss)`` to seconds after midnight."""
    if len(value) < 6:
        return None
    try:
        h, m, s = int(value[0:2]), int(value[2:4]), float(value[4:])
    except ValueError:
        return None
    if not (0 <= h < 24 and 0 <= m < 60 and 0.0 <= s < 61.0):
        return None
    return h * 3600 + m * 60 + s


def _float(value: str) -> float | None:
    try:
        x = float(value)
    except ValueError:
        return None
    return x if math.isfinite(x) else None


def _midnight(day: date) -> float:
    return datetime(day.year, day.month, day.day, tzinfo=UTC).timestamp()


@dataclass
class NmeaReader:
    """Turns NMEA lines into :class:`Fix` es (see the module docstring); ``counts`` says what was skipped."""

    day: date | None = None
    """The UTC date of the fixes until an RMC sentence gives one."""
    counts: Counter[str] = field(default_factory=Counter)
    _last_tod: float | None = None

    def fixes(self, lines: Iterable[str]) -> Iterator[Fix]:
        for line in lines:
            fix = self.read(line)
            if fix is not None:
                yield fix

    def read(self, line: str) -> Fix | None:
        """The fix of one sentence, or None (counted by reason)."""
        sentence = line.strip()
        if not sentence:
            return None
        if not checksum_ok(sentence):
            self.counts["bad_checksum"] += 1
            return None
        fields = sentence[1:-3].split(",")
        kind = fields[0][2:] if len(fields[0]) == 5 else ""
        if kind == "GGA":
            return self._gga(fields)
        if kind == "RMC":
            return self._rmc(fields)
        self.counts["other_sentence"] += 1
        return None

    def _time(self, tod: float) -> float | None:
        if self.day is None:
            self.counts["undated"] += 1
            return None
        if self._last_tod is not None and tod < self._last_tod - 43_200.0:  # past midnight
            self.day += timedelta(days=1)
        self._last_tod = tod
        return _midnight(self.day) + tod

    def _gga(self, f: list[str]) -> Fix | None:
        if len(f) < 12:
            self.counts["short"] += 1
            return None
        tod, lat, lon = _time_of_day(f[1]), _angle(f[2], f[3], 2), _angle(f[4], f[5], 3)
        if f[6] in ("", "0"):
            self.counts["no_fix"] += 1
            return None
        if tod is None or lat is None or lon is None or abs(lat) > 90 or abs(lon) > 180:
            self.counts["malformed"] += 1
            return None
        t = self._time(tod)
        if t is None:
            return None
        altitude, separation = _float(f[9]), _float(f[11]) or 0.0
        height = None if altitude is None else altitude + separation
        self.counts["gga"] += 1
        return Fix(t, lat, lon, height, hdop=_float(f[8]), source="GGA")

    def _rmc(self, f: list[str]) -> Fix | None:
        if len(f) < 10:
            self.counts["short"] += 1
            return None
        if f[2] != "A":
            self.counts["no_fix"] += 1
            return None
        tod, lat, lon = _time_of_day(f[1]), _angle(f[3], f[4], 2), _angle(f[5], f[6], 3)
        day = _date(f[9])
        if tod is None or lat is None or lon is None or day is None or abs(lat) > 90 or abs(lon) > 180:
            self.counts["malformed"] += 1
            return None
        self.day, self._last_tod = day, tod
        knots, course = _float(f[7]), _float(f[8])
        self.counts["rmc"] += 1
        return Fix(_midnight(day) + tod, lat, lon, None, speed=None if knots is None else knots * KNOT,
                   course=course, source="RMC")


def _date(value: str) -> date | None:
    """``ddmmyy`` (years 1980-2079, as GNSS receivers report them)."""
    if len(value) != 6 or not value.isdigit():
        return None
    d, m, y = int(value[:2]), int(value[2:4]), int(value[4:])
    try:
        return date(2000 + y if y < 80 else 1900 + y, m, d)
    except ValueError:
        return None


def gpsd_fix(line: str, counts: Counter[str] | None = None) -> Fix | None:
    """The fix of one gpsd JSON report (``class`` ``TPV`` with ``mode`` 2 or 3), or None."""
    counts = counts if counts is not None else Counter()
    try:
        report = json.loads(line)
    except ValueError:
        counts["not_json"] += 1
        return None
    if not isinstance(report, dict) or report.get("class") != "TPV":
        counts["other_report"] += 1
        return None
    lat, lon, when = report.get("lat"), report.get("lon"), report.get("time")
    if report.get("mode") not in (2, 3) or not all(isinstance(x, int | float) for x in (lat, lon)):
        counts["no_fix"] += 1
        return None
    try:
        t = datetime.fromisoformat(str(when).replace("Z", "+00:00")).timestamp()
    except ValueError:
        counts["malformed"] += 1
        return None
    height = report.get("altHAE", report.get("alt")) if report.get("mode") == 3 else None
    if not (math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90 and abs(lon) <= 180):
        counts["malformed"] += 1
        return None
    speed, track = report.get("speed"), report.get("track")
    counts["tpv"] += 1
    return Fix(t, float(lat), float(lon), float(height) if isinstance(height, int | float) else None,
               speed=float(speed) if isinstance(speed, int | float) else None,
               course=float(track) if isinstance(track, int | float) else None, source="TPV")
