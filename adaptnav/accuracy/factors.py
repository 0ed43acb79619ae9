"""From the sensitivities of a filter's covariance to the published variance and its error budget.

For the position (and likewise the velocity) of one axis, with P the filter's variance and g_j = dP/dtheta_j
(:mod:`.shadow`), the published variance is V = P (f + s + i + u + w):

* f, s, i: the fluctuation, systematic and initial parts of P, sum_j theta_j g_j / P over the
  intensities of each kind; f + s + i = 1 by Euler's theorem (:mod:`.parameters`), the parts of
  (12.20) and (12.22) (the derivative terms are normalised by their own Euler sum, so that this
  holds exactly whatever the rounding, and V = P when nothing is uncertain);
* s with a B^2 from a configured source instead of the filter's (:mod:`.systematic`):
  + (B^2_source - B^2) g_B2 / P, exact at the filter's gains;
* u = sum_j SE_j^2 (g_j^2 / P^2 - H_j / P) (+ the same for a configured B^2 source's SE): the
  parameters' uncertainty, with H_j = d2P/dtheta_j2 (<= 0 for an intensity, :mod:`.shadow`). For a
  learned estimate theta^ ~ N(theta, SE^2) the actual error variance of the filter tuned to theta^ is
  linear in every true intensity at its gains: A = P(theta^) + (theta - theta^) g(theta^), exactly, and
  expanding g/P about theta^ gives E[A / P(theta^)] = 1 + u + O(SE^4) (errors of different parameters
  independent). So V = P (1 + u) makes err^2/V unbiased to second order (docs/design.md, "How we measure"); for
  a rate parameter only the first term is kept (its fixed-gain curvature is not carried; its effect
  is small). This holds for *learned* values (source ``learned``): the gains follow the estimate, and
  its error from run to run is what costs. A value the tuner holds (a default, a configured value, a
  motion level that one channel cannot separate from its own errors, section 12.2) does not follow the
  data: its SE is the spread of the truth about it, A = P + (theta - theta^) g is linear in the truth at
  the fixed gains, and its expectation is P itself. Such a value adds nothing to u (to second order in
  a rate's spread, whose fixed-gain curvature is not carried); whether the innovations agree with it
  is the self-check's to watch (w);
* w = (X + m^2) / P: the self-check's widening, the excess covariance X of the samples whose white
  noise the self-check found lambda times larger than modelled, and the square of the mean error m the
  persistent offsets it found caused (:mod:`.shadow`, :mod:`.selfcheck`).

The budget published with the estimate is (f, s, i, u, w) / (f + s + i + u + w): the shares of V.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import NamedTuple

from adaptnav.accuracy.parameters import FLUCTUATION, INITIAL, SYSTEMATIC, Parameter
from adaptnav.accuracy.shadow import Sensitivities
from adaptnav.accuracy.systematic import B2Value
from adaptnav.models.state import MOTION, ParamState

PARTS = ("fluctuation", "systematic", "initial", "parameters", "self_check")
"""The parts of the error budget, in the order of :attr:`AxisFactors.parts`."""

_FLOOR = 1e-12
LEARNED = "learned"
UNDETERMINED = 1.0
"""A value whose SE is at least this times the value itself was not determined by the data (the
tuner's flat posterior of an undetected component has a log-SD of 1): it counts as held, and the
expansion behind u, valid for a spread small against the value, is not applied to it."""


class Plan(NamedTuple):
    """What the factors of one group need besides the sensitivities (computed when the parameters
    or their standard errors change); plain lists: a handful of numbers, cheaper in Python than in
    numpy."""

    values: list[float]
    parts: list[int]
    """Per parameter: 0 fluctuation, 1 systematic, 2 initial, -1 a rate."""
    se: list[list[float]]
    """Per axis of the group, per parameter: the standard error (0: none)."""
    b2: Mapping[str, int]
    """Sensor -> index of its B2."""
    sigma2: Mapping[str, int]
    """Sensor -> index of its sigma2."""


_PART_INDEX = {FLUCTUATION: 0, SYSTEMATIC: 1, INITIAL: 2}


def _current(params: ParamState, owner: str, name: str, axis: int) -> float | None:
    """The value of (owner, name) on ``axis`` in ``params`` (None: not a plain field)."""
    if owner == MOTION:
        source: object = params.motion[axis] if axis < params.axes else None
    else:
        per_axis = params.sensors.get(owner)
        source = per_axis[axis] if per_axis is not None and axis < len(per_axis) else None
    value = getattr(source, name, None) if source is not None else None
    return float(value) if isinstance(value, int | float) else None


def make_plan(plist: Sequence[Parameter], group: Sequence[int], params: ParamState, with_se: bool) -> Plan:
    """The plan of one group: the SEs of the *learned* values only, those the data determined (a held
    or undetermined value's SE is the spread of
    the truth about it, whose mean error it is: zero, at gains that do not follow the data; see the
    module docstring), relative to the value in use and applied to the value the derivatives were taken
    at (the tangent recursion may still carry the previous values for a moment after a retune)."""
    se = [[0.0] * len(plist) for _ in group]
    if with_se:
        for j, p in enumerate(plist):
            per_axis = params.se.get(p.key)
            if per_axis is None or params.sources.get(p.owner) != LEARNED:
                continue
            for k, a in enumerate(group):
                if a < len(per_axis):
                    v = float(per_axis[a])
                    now = _current(params, p.owner, p.name, a)
                    if now is not None and now > 0.0 and p.value > 0.0:
                        if v >= UNDETERMINED * now:
                            continue
                        v *= p.value / now
                    se[k][j] = v if math.isfinite(v) and v > 0.0 else 0.0
    return Plan([float(p.value) for p in plist], [_PART_INDEX.get(p.part, -1) for p in plist], se,
                {p.owner: j for j, p in enumerate(plist) if p.name == "B2"},
                {p.owner: j for j, p in enumerate(plist) if p.name == "sigma2"})


class AxisFactors(NamedTuple):
    """Per axis of one group: V/P of the position and velocity, the widening alone (V / V without
    the self-check part, position) and the budget shares of V (per part, per axis)."""

    position: list[float]
    velocity: list[float]
    widening: list[float]
    parts: list[list[float]]
    parts_velocity: list[list[float]]


def _one(base: float, g: list[float], g2: list[float], plan: Plan, group: Sequence[int],
         overrides: Mapping[str, B2Value], excess: list[float]) -> tuple[list[float], list[list[float]], list[float]]:
    """(V/P per axis, budget shares per part per axis, V / V-without-widening per axis) of one variance;
    ``excess``: the self-check's excess second moment per axis."""
    k = len(group)
    if not (base > 0.0 and math.isfinite(base)) or not plan.values:
        return [1.0] * k, [[0.0] * k for _ in PARTS], [1.0] * k
    w = [max(x, 0.0) / base for x in excess]
    # The derivative terms are taken relative to their own Euler sum, sum_j theta_j g_j (= P when the
    # recursion is in step; it rests in steady state, :mod:`.tracker`): f + s + i = 1 exactly, and
    # with nothing uncertain, no source and no widening V is P itself.
    contributions = [v * gj for v, gj in zip(plan.values, g, strict=True)]
    kinds = [0.0, 0.0, 0.0]
    for cj, part in zip(contributions, plan.parts, strict=True):
        if part >= 0:
            kinds[part] += cj
    euler = kinds[0] + kinds[1] + kinds[2]
    if euler > 0.0 and math.isfinite(euler):
        base = euler
    fl, sy0, ini = (x / base for x in kinds)
    base2 = base * base
    spread = [gj * gj / base2 - min(hj, 0.0) / base for gj, hj in zip(g, g2, strict=True)]
    u = [sum(sj * sj * wj for sj, wj in zip(row, spread, strict=True)) for row in plan.se]
    sy = [sy0] * k
    for sensor, value in overrides.items():
        j = plan.b2.get(sensor)
        if j is None:
            continue
        gj, vj = g[j], plan.values[j]
        for i, a in enumerate(group):
            sy[i] += (value.B2[a] - vj) * gj / base
            u[i] += value.se[a] ** 2 * spread[j]
    total, widen = [1.0] * k, [1.0] * k
    parts = [[0.0] * k for _ in PARTS]
    for i in range(k):
        without = max(1.0 + (sy[i] - sy0) + u[i], _FLOOR)
        tot = without + w[i]
        if not math.isfinite(tot):
            continue
        total[i], widen[i] = tot, tot / without
        for name_index, value in enumerate((fl, sy[i], ini, u[i], w[i])):
            parts[name_index][i] = value / tot
    return total, parts, widen


def group_factors(s: Sensitivities, plan: Plan, group: Sequence[int], overrides: Mapping[str, B2Value]
                  ) -> AxisFactors:
    """The factors of one group from :meth:`~adaptnav.accuracy.shadow.GroupShadow.sensitivities`."""
    k = len(group)
    xp = [s.excess_position] * k if s.mean_position is None else \
        [s.excess_position + float(m) ** 2 for m in s.mean_position]
    xv = [s.excess_velocity] * k if s.mean_velocity is None else \
        [s.excess_velocity + float(m) ** 2 for m in s.mean_velocity]
    fp, parts, widen = _one(s.position, s.d_position.tolist(), s.d2_position.tolist(), plan, group, overrides, xp)
    fv, parts_v, _ = _one(s.velocity, s.d_velocity.tolist(), s.d2_velocity.tolist(), plan, group, overrides, xv)
    return AxisFactors(fp, fv, widen, parts, parts_v)
