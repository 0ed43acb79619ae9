"""The sliding-window NIS: the sum of the last ``W`` samples' squared normalised innovations (over
all axes), evaluated at every sample; an alarm when it crosses the threshold upwards (the threshold
accounts for the overlap of consecutive windows, :func:`~adaptnav.structure.thresholds.window_threshold`).

Under the model the sum is chi-square with W x axes degrees of freedom. A burst of noise (jamming, the
book's meter-specific symptom "a jump in the level of the tracking error", section 12.5) or a large
jump of the mean raises it within a few samples; a slow drift of the noise level does not, because
the innovations are measured against their own recent level (:mod:`.scale`). The window also keeps
the sum of the innovations, to tell the two apart in the evidence.
"""

from __future__ import annotations

from typing import NamedTuple


class Window(NamedTuple):
    squares: tuple[float, ...]
    """Per sample, oldest first: the sum over axes of z^2."""
    sums: tuple[float, ...]
    """Per sample: the sum over axes of z."""
    times: tuple[float, ...]
    above: bool
    """Whether the sum was above the threshold at the previous sample."""


class WindowAlarm(NamedTuple):
    statistic: float
    onset: float
    """The time of the oldest sample in the window."""
    mean_square: float
    """The window's mean z^2 per axis and sample (1 under the model)."""
    mean: float
    """The window's mean z per axis and sample (0 under the model)."""

    @property
    def is_burst(self) -> bool:
        """Whether the spread, rather than the mean, made the window large."""
        return self.mean_square - self.mean * self.mean > self.mean * self.mean


EMPTY = Window((), (), (), False)


def step(state: Window, z: tuple[float, ...], t: float, window: int, c: float
         ) -> tuple[Window, WindowAlarm | None]:
    squares = (*state.squares, sum(v * v for v in z))[-window:]
    sums = (*state.sums, sum(z))[-window:]
    times = (*state.times, t)[-window:]
    total = sum(squares)
    above = len(squares) == window and total > c
    alarm = None
    if above and not state.above:
        n = window * len(z)
        alarm = WindowAlarm(total, times[0], total / n, sum(sums) / n)
    return Window(squares, sums, times, above), alarm
