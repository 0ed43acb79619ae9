"""Static pressure to height: the barometric formula of the ICAO standard atmosphere's troposphere.

A barometer becomes a position meter on the vertical axis (a coordinate measurement x = s + n, the
book's (2.68)): the height above the level of a reference pressure ``p0``,

    h = (T0 / L) (1 - (p / p0)^(R L / (g0 M))),

with T0 = 288.15 K, L = 0.0065 K/m, R L / (g0 M) = 0.190263 (the standard atmosphere's constants).
Near the ground 1 hPa is about 8.4 m; the errors of the model (a real temperature profile, weather)
are slow, and so belong to the sensor's slow error component (2.61).
"""

from __future__ import annotations

import math

ISA_T0 = 288.15
"""Sea-level temperature of the standard atmosphere, K."""
ISA_LAPSE = 0.0065
"""Temperature lapse rate of the troposphere, K/m."""
ISA_EXPONENT = 0.190263
"""R L / (g0 M) of the standard atmosphere (dimensionless)."""


def pressure_height(p: float, p0: float) -> float:
    """Height in metres of pressure ``p`` above the level of pressure ``p0`` (same units, both > 0)."""
    if not (p > 0 and p0 > 0 and math.isfinite(p) and math.isfinite(p0)):
        raise ValueError(f"pressures must be finite and positive: {p!r}, {p0!r}")
    return ISA_T0 / ISA_LAPSE * (1.0 - (p / p0) ** ISA_EXPONENT)
