"""The level of a stream's squared normalised innovations, followed slowly.

A Kalman filter's normalised innovations y = nu / sqrt(S) have E y^2 = 1 when its parameters are right
(they are only as honest as the parameters: docs/design.md, the road of a learned parameter). The tests
compare a stream with its own recent level lambda instead (z = y / sqrt(lambda)), so that a parameter
that is off by a constant factor, or drifts slowly, is not a fault, while a sudden change of mean or
spread still is. lambda is an exponentially weighted mean of y^2 over ``memory`` samples that starts at
1 (the model's own level, worth ``memory`` samples); each term is capped at ``cap`` times the level, so
one outlier moves it by at most cap / memory.
"""

from __future__ import annotations

from collections.abc import Sequence

Scale = tuple[float, ...]
"""lambda per axis."""

CAP = 16.0
"""Largest y^2 / lambda a single sample adds (a 4-sigma innovation)."""


def initial(axes: int) -> Scale:
    return (1.0,) * axes


def step(state: Scale, y: Sequence[float], memory: int) -> Scale:
    """The level after one more sample of the stream."""
    w = 1.0 / memory
    if len(state) == 1:
        lam, v = state[0], y[0]
        return (lam + w * (min(v * v, CAP * lam) - lam),)
    return tuple(lam + w * (min(v * v, CAP * lam) - lam) for lam, v in zip(state, y, strict=True))


def normalise(state: Scale, y: Sequence[float]) -> tuple[float, ...]:
    """y / sqrt(lambda) per axis."""
    if len(state) == 1:
        return (y[0] / state[0] ** 0.5,)
    return tuple(v / lam**0.5 for lam, v in zip(state, y, strict=True))
