"""Learned values in the form the retune policy and the ParamReport use: per (owner, name) and axis,
the value, the standard error of its logarithm, whether the data (not the prior) determined it, and
how much data is behind it."""

from __future__ import annotations

import math
from typing import NamedTuple

Key = tuple[str, str]
"""(owner, name): owner ``motion`` or a sensor name; name a wire-v1 parameter (C2, beta, sigma2, B2, gamma)."""


class Learned(NamedTuple):
    """One parameter of one axis as an estimator sees it."""

    value: float
    se_log: float
    learned: bool
    n: float
    method: str
    prudent: bool = False
    """Not learned, yet to be used: the expected value of a component the data neither show nor
    exclude (an undetected slow component at half its upper limit)."""

    @property
    def se(self) -> float:
        """Standard error in the parameter's own units (delta method: value x SE of the log)."""
        return self.value * self.se_log

    def interval(self, z: float = 2.0) -> tuple[float, float]:
        """value -/+ z SE, the interval the ParamReport's (value, se) describes."""
        return self.value - z * self.se, self.value + z * self.se


PerAxis = list["Learned | None"]
Estimates = dict[Key, PerAxis]


COMPARABLE_SE = 2.0
"""Axes are pooled only when their SEs are within this factor of each other."""


def pooled(values: list[Learned], z2_limit: float) -> Learned | None:
    """The inverse-variance mean of one parameter's axis estimates (in logs) when they agree (the
    homogeneity chi^2 is below ``z2_limit`` per degree of freedom), one of them at least is learned and
    their SEs are comparable (:data:`COMPARABLE_SE`), else None. Prudent values (not learned) are pooled
    by their geometric mean."""
    if len(values) < 2:
        return None
    if all(v.prudent and not v.learned for v in values):
        g = math.exp(sum(math.log(v.value) for v in values) / len(values))
        return values[0]._replace(value=g, n=sum(v.n for v in values))
    if not any(v.learned for v in values) or not all(v.se_log > 0.0 and math.isfinite(v.se_log) for v in values):
        return None
    best = min(v.se_log for v in values)
    if max(v.se_log for v in values) > COMPARABLE_SE * best:
        return None  # one axis knows far less: the pooled value would be the others' alone
    w = [1.0 / (v.se_log * v.se_log) for v in values]
    logs = [math.log(v.value) for v in values]
    mean = sum(wi * x for wi, x in zip(w, logs, strict=True)) / sum(w)
    chi2 = sum(wi * (x - mean) ** 2 for wi, x in zip(w, logs, strict=True))
    if chi2 > z2_limit * (len(values) - 1):
        return None
    se = 1.0 / math.sqrt(sum(w))
    return Learned(math.exp(mean), se, se < 1.0, sum(v.n for v in values), values[0].method)
