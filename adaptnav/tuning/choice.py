"""Model choice where the data cannot decide: the level that minimises the expected position error.

A slow error component (2.61) that the likelihood neither shows nor excludes (:func:`~adaptnav.tuning.
fitting.slow_profile`) leaves two risks: modelled when absent, the filter distrusts the sensor at low
frequencies (a velocity meter that should carry a dead reckoning is written off); left out when present,
an integrated error makes the position drift. Neither "always put it in" nor "leave it out until it is
detected" is safe: which costs more depends on the rest of the model (a precise position meter makes
over-modelling cheap, a poor one makes it dear).

So the choice is a Bayes decision (book §3.9: the loss of a filter designed for other parameters than
the true ones, :func:`~adaptnav.synthesis.criticality.mistuned_variances`; each design's steady state
and each truth's reduced system computed once):

* the posterior of the component's level q_b = 2 gamma B2 on a grid: a prior mass :data:`PRIOR_NONE` on
  "no component" and the rest log-uniform over the grid, times the profile likelihood of the spectra;
* for each candidate design level (none, or a grid point), the expected steady position error variance
  over that posterior, every other parameter at its value in use;
* the design of least expected loss. "None" wins ties, and wins whenever the loss cannot be computed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.synthesis.criticality import mistuned_steady
from adaptnav.synthesis.reduction import reduce_constants
from adaptnav.synthesis.riccati import steady_state
from adaptnav.synthesis.system import continuous_system

PRIOR_NONE = 0.5
"""Prior probability that a sensor has no slow component at all (the family's share; chosen on its
training seeds)."""
TRUTH_STEPS = tuple(range(-8, 3))
"""Truth grid: the upper limit times 2^k."""
DESIGN_STEPS = tuple(range(-6, 1))
"""Candidate design levels: the upper limit times 2^k (and none)."""
NONE_FACTOR = 1e-9
"""'None' is represented as this share of the upper limit (the same state structure, no power)."""
GAIN_NEEDED = 0.02
"""A component enters only when it lowers the expected position error variance by this share."""


def _with_slow(sensors: Mapping[str, SensorParams], name: str, level: float, gamma: float
               ) -> dict[str, SensorParams]:
    out = dict(sensors)
    out[name] = sensors[name].replace(B2=level / (2.0 * gamma), gamma=gamma)
    return out


def posterior(rise: Callable[[float], float], upper: float) -> tuple[np.ndarray, np.ndarray]:
    """(levels, weights) of q_b: 'none' first (at :data:`NONE_FACTOR` of ``upper``), then the grid;
    ``rise(log_level)`` is the data NLL against no component."""
    levels = [upper * NONE_FACTOR] + [upper * 2.0**k for k in TRUTH_STEPS]
    nll = np.array([0.0] + [rise(math.log(v)) for v in levels[1:]])
    prior = np.array([PRIOR_NONE] + [(1.0 - PRIOR_NONE) / len(TRUTH_STEPS)] * len(TRUTH_STEPS))
    w = prior * np.exp(-(nll - nll.min()))
    return np.array(levels), w / w.sum()


def choose_level(motion: MotionParams, sensors: Mapping[str, SensorParams], name: str, gamma: float,
                 upper: float, rise: Callable[[float], float]) -> float:
    """The design level of ``name``'s slow component (0: leave it out) of least expected position
    error variance (see the module docstring)."""
    try:
        levels, weights = posterior(rise, upper)
        keep = weights > 1e-4
        levels, weights = levels[keep], weights[keep]
        truths = [reduce_constants(continuous_system(assemble(motion, _with_slow(sensors, name, v, gamma))))
                  for v in levels]
        designs = [upper * NONE_FACTOR] + [upper * 2.0**k for k in DESIGN_STEPS]
        losses = []
        for d in designs:
            design = steady_state(assemble(motion, _with_slow(sensors, name, d, gamma)))
            loss = 0.0
            for w, truth in zip(weights, truths, strict=True):
                loss += w * mistuned_steady(design, truth)[0]
            losses.append(loss if math.isfinite(loss) else math.inf)
    except (np.linalg.LinAlgError, ValueError, FloatingPointError, OverflowError, ZeroDivisionError):
        return 0.0
    best = int(np.argmin(losses))
    if best == 0 or not math.isfinite(losses[best]) or losses[best] > (1.0 - GAIN_NEEDED) * losses[0]:
        return 0.0
    return designs[best]
