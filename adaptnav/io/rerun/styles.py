"""Colours and names of every series the dashboards draw, in one place.

Every series gets an explicit colour and name, so a legend's swatch is the colour of its line. A
sensor has one colour on every plot of its vehicle (its measurements, its innovations, its lane in
the structure timeline); the estimate is blue with a light-blue ±2σ band, the truth green.
"""

from __future__ import annotations

from adaptnav.types import Mode

ESTIMATE = [0, 90, 255]
BAND = [120, 170, 255]
TRUTH = [0, 170, 0]
GUIDE = [150, 150, 150]
VARIANCE = {"position": [0, 90, 255], "velocity": [230, 120, 0]}
"""Predicted-variance lines by quantity (axes are told apart by their names)."""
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
