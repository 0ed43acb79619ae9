"""A filter and the honest indicator's tangent recursion run side by side over a sampling schedule
(shared by the accuracy tests that check the recursion against :mod:`accuracy_oracles`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from adaptnav.accuracy.parameters import parameters
from adaptnav.accuracy.shadow import GroupShadow
from adaptnav.filters.kalman import ContinuousDiscreteKF
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams


def shadow_after_schedule(motion: MotionParams, sensors: dict[str, SensorParams], uncertain: list,
                          schedule: Sequence[tuple[float, str]], periods: dict[str, float]
                          ) -> tuple[ContinuousDiscreteKF, GroupShadow]:
    """The filter of (motion, sensors) and its shadow over the ``uncertain`` parameters, after every
    sample of ``schedule`` (zero measurements: only the covariances matter)."""
    model = assemble(motion, sensors)
    f = ContinuousDiscreteKF(model, t=0.0)
    plist = parameters(model, motion, sensors, uncertain)
    shadow = GroupShadow(model, plist, t=0.0, second=[j for j, p in enumerate(plist) if p.key in uncertain])
    for t, name in schedule:
        m = model.measurements[name]
        f.predict(t)
        shadow.predict(t)
        result = f.update(m.h, np.zeros(1), m.sigma2 / periods[name])
        shadow.update(name, result, nominal=False)
        shadow.anchor(f.P)
    return f, shadow
