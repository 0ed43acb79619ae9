"""Colours and names of every series the dashboards draw, in one place.

Every series gets an explicit colour and name, so a legend's swatch is the colour of its line. A
sensor has one colour on every plot of its vehicle (its measurements, its innovations, its lane in
the structure timeline); the estimate is a thick blue line, its ±2σ band two thin pale-yellow lines
(another hue and another width, so the band never blends into the estimate), the truth a bright
green line drawn over them. Each axis has its own colours on the variance plot.
"""

from __future__ import annotations

from adaptnav.types import Mode

ESTIMATE = [30, 110, 255]
ESTIMATE_WIDTH = 2.5
BAND = [235, 215, 120]
BAND_WIDTH = 1.0
TRUTH = [40, 220, 40]
TRUTH_WIDTH = 1.5
GUIDE = [150, 150, 150]
VARIANCE = {
    "position": ([30, 110, 255], [0, 200, 220], [150, 110, 255], [120, 200, 255]),
    "velocity": ([240, 130, 0], [230, 40, 40], [200, 170, 0], [255, 120, 170]),
}
"""Predicted-variance lines by quantity, one colour per axis (blues for position, reds for velocity)."""
SENSORS = ([255, 110, 0], [200, 0, 160], [140, 90, 0], [0, 150, 160], [230, 30, 30], [90, 60, 200],
           [0, 120, 60], [120, 120, 0])
"""Sensor colours, by the order in which a vehicle's sensors first appear."""
VEHICLES = ([0, 90, 255], [230, 120, 0], [0, 160, 60], [200, 0, 160], [140, 90, 0], [0, 150, 160],
            [230, 30, 30], [90, 60, 200])

MODE_COLOURS = {
    Mode.INITIALIZING: 0x9E9E9EFF,
    Mode.NORMAL: 0x43A047FF,
    Mode.MEMORY: 0xFBC02DFF,
    Mode.DEAD_RECKONING: 0xFB8C00FF,
    Mode.DEGRADED: 0xE53935FF,
}
STRUCTURE_STATES = ("in use", "not used", "isolated", "gone")
STRUCTURE_COLOURS = (0x43A047FF, 0xBDBDBDFF, 0xE53935FF, 0x616161FF)


def colour(palette: tuple[list[int], ...], index: int) -> list[int]:
    return list(palette[index % len(palette)])


def light(rgb: list[int]) -> list[int]:
    """The lighter shade of a colour, for the ±2 SE lines around a parameter's value."""
    return [min(255, c + 110) for c in rgb]
