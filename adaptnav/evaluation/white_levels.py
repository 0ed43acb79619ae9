"""A sensor's learned white level against what its data show where the device rests.

The filter's white level is an intensity sigma2 (unit^2 s); at sample interval dt it is the per-sample
variance sigma2 / dt (docs/wire.md, ParamReport). Where the device rests the signal is constant, so a
sensor's samples vary by its noise alone: over a few seconds, its white noise plus, for a quantised
channel, the level quantisation floor step^2 / 12 (the book's (3.165)). The score is

    learned / (floor + rest variance)

(target :data:`WHITE_BAND` for a quantised channel). For a coarse/fine pair of one quantity the data's
answer to "how much quieter is the fine one" is the ratio of their rest variances, which the learned
ratio is set against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adaptnav.evaluation.rest import RestVariance, is_quantised, lattice_step, quantisation_floor, rest_variance

WHITE_BAND = (0.8, 4.0)
FINE_COARSE_TARGET = 10.0
"""The fine channel of a coarse/fine pair learned at least this much quieter, where the rest data say so."""


@dataclass(frozen=True)
class WhiteLevel:
    """One sensor's learned white level and its rest-data yardstick, per sample."""

    sensor: str
    dt: float
    """Median sample interval, s."""
    learned: float
    """Learned sigma2 / dt."""
    learned_se: float
    step: float | None
    quantised: bool
    floor: float
    rest: RestVariance | None

    @property
    def ratio(self) -> float:
        """learned / (floor + rest variance); NaN without a rest variance."""
        if self.rest is None:
            return math.nan
        yardstick = self.floor + self.rest.variance
        return self.learned / yardstick if yardstick > 0.0 else math.inf


def per_sample(sigma2: float, dt: float) -> float:
    """The per-sample variance of a white level sigma2 at sample interval ``dt``."""
    return sigma2 / dt


def white_level(sensor: str, t: np.ndarray, v: np.ndarray, sigma2: float, sigma2_se: float,
                segments: list[tuple[float, float]]) -> WhiteLevel:
    """The learned level ``sigma2`` (with its SE) of a sensor with samples (t, v) of one axis against
    its rest variance in ``segments`` and its quantisation floor."""
    t = np.asarray(t, dtype=float)
    dt = float(np.median(np.diff(t))) if t.size > 1 else math.nan
    step = lattice_step(v)
    quantised = is_quantised(v, step)
    return WhiteLevel(sensor, dt, per_sample(sigma2, dt), per_sample(sigma2_se, dt), step, quantised,
                      quantisation_floor(step), rest_variance(t, v, segments))


def fine_coarse(fine: WhiteLevel, coarse: WhiteLevel) -> tuple[float, float]:
    """The learned per-sample variance of ``fine`` over that of ``coarse``, and the same ratio of
    their rest variances (NaN where one has none)."""
    learned = fine.learned / coarse.learned if coarse.learned > 0.0 else math.nan
    rest = (fine.rest.variance / coarse.rest.variance
            if fine.rest is not None and coarse.rest is not None and coarse.rest.variance > 0.0 else math.nan)
    return learned, rest
