"""How one sample enters the filter: the measurement row, the measured value and its noise variance.

A point sensor (position, velocity meter) measures z = h x + v with Var v = sigma2 / interval: its
white intensity averaged over the sample interval (docs/design.md, principle 5). An inertial accelerometer's
output is its mean over the interval since its previous sample (2.72): the model's integrator state
``zeta`` accumulates it, so z = value * interval observes zeta with no extra noise, and zeta starts
again from zero after every sample (:func:`restart_integrator`).
"""

from __future__ import annotations

import numpy as np

from adaptnav.filters.kalman import ContinuousDiscreteKF, Innovation
from adaptnav.models.statespace import Measurement


def innovate(f: ContinuousDiscreteKF, m: Measurement, value: np.ndarray, interval: float) -> Innovation:
    """The innovation of a sample of ``m`` with per-signal ``value`` over ``interval`` seconds."""
    if m.integrator is not None:
        return f.innovate(m.h, value * interval, 0.0)
    return f.innovate(m.h, value, m.sigma2 / interval)


def restart_integrator(f: ContinuousDiscreteKF, m: Measurement) -> None:
    """After a sample of an integrating sensor: its interval integrator starts again from zero."""
    if m.integrator is not None:
        f.reset_state(m.integrator)
