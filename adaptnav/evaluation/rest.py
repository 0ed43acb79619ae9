"""Where a device rests, the variance its sensors show there, and the quantisation step of a channel.

Rest, from the data alone. The vehicle's time is cut into windows of :data:`REST_WINDOW_S` from its
first sample. In a window, the variance s^2 of a channel's samples about their mean is what its noise
and any change of its low-passed signal add up to; half the mean square of successive differences,
d^2 = mean((v_{i+1} - v_i)^2) / 2 (von Neumann), is the white noise alone (a slow change hardly
moves it). An accelerometer's window is *flat* when

* its low-passed signal adds nothing visible: s^2 <= :data:`WHITE_RATIO` d^2 (for white noise the
  ratio is 1 within about 1 / sqrt(n); a motion much slower than the sampling makes s^2 >> d^2), and
* it is as quiet as the channel's quietest such window: s^2 <= :data:`REST_RATIO` times its s^2 (for
  white noise and 20 samples or more, one window's variance exceeds another's four times with
  probability below 0.2 %).

A window with fewer than :data:`MIN_WINDOW_SAMPLES` samples is not judged flat. The device rests in a
window where every accelerometer is flat (the position sensors do not vote, unless the vehicle has no
accelerometer); a rest segment is a run of at least :data:`MIN_REST_WINDOWS` consecutive resting
windows. A quantised channel's s^2 and d^2 are taken as at least its floor step^2/12, so a window
that sits on one level does not make every other one look like motion.

Rest variance of a sensor: the pooled variance of its samples in the rest segments about each
segment's own mean (n - segments degrees of freedom), its SE var sqrt(2 / dof).

Quantisation (the book's level quantisation, (3.165)): a channel whose values all
lie on a lattice v0 + k step carries a discrete white noise of variance step^2 / 12 per sample.
:func:`lattice_step` finds the step from the values; the channel counts as quantised when it shows
few levels (at most :data:`QUANTISED_LEVELS` of its samples are distinct levels).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

REST_WINDOW_S = 0.5
REST_RATIO = 4.0
WHITE_RATIO = 2.5
MIN_WINDOW_SAMPLES = 8
MIN_REST_WINDOWS = 2
LATTICE_TOLERANCE = 0.01
"""How far (in steps) a value may lie off its lattice point (the file's rounding, unit conversions)."""
QUANTISED_LEVELS = 0.25
"""A channel with lattice values is quantised when its distinct levels are at most this share of its
samples (a fine lattice, e.g. the file's last printed digit, has about as many levels as samples)."""


def lattice_step(values: np.ndarray, tolerance: float = LATTICE_TOLERANCE) -> float | None:
    """The step of the lattice v0 + k step that all ``values`` lie on (within ``tolerance`` steps), or
    None if they lie on none (at least 3 distinct levels are needed)."""
    levels = np.unique(np.asarray(values, dtype=float))
    if levels.size < 3:
        return None
    gaps = np.diff(levels)
    scale = max(float(np.abs(levels).max()), 1e-300)
    gaps = gaps[gaps > 1e-9 * scale]
    if gaps.size == 0:
        return None
    step = float(gaps.min())
    k = (levels - levels[0]) / step
    off = np.abs(k - np.round(k))
    if not float(off.max()) <= tolerance:
        return None
    # the least-squares step through the lattice points, k = 0, 1, ...
    kk = np.round(k)
    if kk[-1] > 0:
        step = float(np.polyfit(kk, levels, 1)[0])
    return step


def quantisation_floor(step: float | None) -> float:
    """Per-sample variance step^2 / 12 of level quantisation (3.165); 0 without a lattice."""
    return 0.0 if step is None else step * step / 12.0


def is_quantised(values: np.ndarray, step: float | None) -> bool:
    """Whether a channel with lattice ``step`` shows few levels (see :data:`QUANTISED_LEVELS`)."""
    values = np.asarray(values, dtype=float)
    return step is not None and np.unique(values).size <= QUANTISED_LEVELS * values.size


def window_variances(t: np.ndarray, v: np.ndarray, t0: float, windows: int,
                     width: float = REST_WINDOW_S) -> tuple[np.ndarray, np.ndarray]:
    """Per window of ``width`` from ``t0``: the samples' variance s^2 about their mean and half their mean
    square successive difference d^2 (both NaN with fewer than :data:`MIN_WINDOW_SAMPLES` samples)."""
    index = np.floor((np.asarray(t, dtype=float) - t0) / width).astype(int)
    v = np.asarray(v, dtype=float)
    keep = (index >= 0) & (index < windows)
    index, v = index[keep], v[keep]
    count = np.bincount(index, minlength=windows).astype(float)
    total = np.bincount(index, v, minlength=windows)
    square = np.bincount(index, v * v, minlength=windows)
    same = index[1:] == index[:-1]
    d = (v[1:] - v[:-1])[same]
    pairs = np.bincount(index[1:][same], minlength=windows).astype(float)
    successive = np.bincount(index[1:][same], d * d, minlength=windows)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / count
        var = (square - count * mean * mean) / (count - 1.0)
        half_msd = successive / (2.0 * pairs)
    judged = count >= MIN_WINDOW_SAMPLES
    return np.where(judged, np.maximum(var, 0.0), np.nan), np.where(judged, half_msd, np.nan)


def flat_windows(var: np.ndarray, half_msd: np.ndarray, floor: float = 0.0, ratio: float = REST_RATIO,
                 white_ratio: float = WHITE_RATIO) -> np.ndarray:
    """Windows whose variance s^2 (at least ``floor``) is at most ``white_ratio`` times their d^2 (at
    least ``floor``) and at most ``ratio`` times the quietest such window's s^2."""
    var = np.maximum(var, floor)
    white = np.isfinite(var) & (var <= white_ratio * np.maximum(half_msd, floor))
    if not white.any():
        return white
    quietest = float(var[white].min())
    return white & (var <= ratio * quietest)


@dataclass(frozen=True)
class Channel:
    """One sensor's samples, as the rest detector sees them."""

    t: np.ndarray
    v: np.ndarray
    votes: bool
    """Whether the channel says where the device moves (an accelerometer)."""


def rest_segments(channels: Mapping[str, Channel], width: float = REST_WINDOW_S,
                  ratio: float = REST_RATIO) -> list[tuple[float, float]]:
    """The device's rest segments [start, end) in seconds (see the module docstring)."""
    voters = [c for c in channels.values() if c.votes and c.t.size] or [c for c in channels.values() if c.t.size]
    if not voters:
        return []
    t0 = min(float(c.t[0]) for c in voters)
    t1 = max(float(c.t[-1]) for c in voters)
    windows = math.floor((t1 - t0) / width) + 1
    rest = np.ones(windows, dtype=bool)
    for c in voters:
        var, half_msd = window_variances(c.t, c.v, t0, windows, width)
        step = lattice_step(c.v)
        rest &= flat_windows(var, half_msd, quantisation_floor(step) if is_quantised(c.v, step) else 0.0, ratio)
    segments = []
    edges = np.diff(np.concatenate(([0], rest.astype(np.int8), [0])))
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if b - a >= MIN_REST_WINDOWS:
            segments.append((t0 + a * width, t0 + b * width))
    return segments


@dataclass(frozen=True)
class RestVariance:
    """A sensor's variance where the device rests."""

    variance: float
    se: float
    samples: int
    segments: int


def rest_variance(t: np.ndarray, v: np.ndarray, segments: list[tuple[float, float]]) -> RestVariance | None:
    """The pooled variance of the samples inside ``segments`` about each segment's mean; None with
    fewer than 2 degrees of freedom."""
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    squares, n, used = 0.0, 0, 0
    for a, b in segments:
        x = v[(t >= a) & (t < b)]
        if x.size >= 2:
            squares += float(((x - x.mean()) ** 2).sum())
            n += x.size
            used += 1
    dof = n - used
    if dof < 2:
        return None
    var = squares / dof
    return RestVariance(var, var * math.sqrt(2.0 / dof), n, used)
