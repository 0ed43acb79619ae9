"""Values the tuner did not learn, and retunes, in the honest indication.

A held value (a default, a configured value, a motion level one channel cannot separate from its own
errors) does not follow the data: its standard error is the spread of the truth about it. At the gains
of a filter tuned to the held values the actual error covariance A is linear in every true intensity,
so over that spread E[A] = P itself: the honest variance must add nothing for it, while the same SEs
on *learned* values (whose error from run to run the gains follow) must widen it.

Monte Carlo with known truth: each draw is a truth theta = theta^ (1 + 0.4 z), z ~ N(0, 1) per
intensity (sigma^2 and B^2 of a position and a velocity meter, C^2 of the motion), against one filter
tuned to theta^ that reports SE = 0.4 theta^ with source ``prior``. The oracle is the error covariance
that filter really has on data from each truth (tests/accuracy_oracles.py, no derivatives), exact per
draw, so the mean of A / V over the draws is known to its SE from their spread; the band (within 3 SE
of 1, SE below 0.03) fails a variance 20 % too large or too small, and the learned-value widening
applied to these held values fails it.
"""

from __future__ import annotations

import math

import numpy as np
from accuracy_oracles import actual_errors, periodic
from accuracy_runs import shadow_after_schedule

from adaptnav.accuracy.factors import group_factors, make_plan
from adaptnav.accuracy.parameters import parameters
from adaptnav.accuracy.shadow import GroupShadow
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import MOTION, ParamState

DRAWS = 200
RELATIVE_SE = 0.4
PERIODS = {"radio": 1.0, "doppler": 1.0}
SCHEDULE = periodic(PERIODS, 400.0)
HELD_MOTION = MotionParams(C2=100.0, beta=1e-3, var_c0=1e4, var_c1=100.0)
HELD_SENSORS = {"radio": SensorParams(kind="position", sigma2=1e6, B2=2500.0, gamma=1e-3, period=1.0),
                "doppler": SensorParams(kind="velocity", sigma2=1.0, B2=0.01, gamma=1e-3, period=1.0)}
SE = {(MOTION, "C2"): (RELATIVE_SE * HELD_MOTION.C2,),
      **{(n, "sigma2"): (RELATIVE_SE * p.sigma2,) for n, p in HELD_SENSORS.items()},
      **{(n, "B2"): (RELATIVE_SE * p.B2,) for n, p in HELD_SENSORS.items()}}


def _factor(shadow: GroupShadow, source: str) -> float:
    """V / P of the position with the SEs of :data:`SE` on values of ``source``."""
    state = ParamState((HELD_MOTION,), {k: (v,) for k, v in HELD_SENSORS.items()}, SE,
                       sources={MOTION: source, **{k: source for k in HELD_SENSORS}})
    plan = make_plan(shadow.params, (0,), state, True)
    return group_factors(shadow.sensitivities(), plan, (0,), {}).position[0]


def _truth_ratios() -> np.ndarray:
    """A / P over truths drawn about the held values."""
    rng = np.random.default_rng(31337)
    model = assemble(HELD_MOTION, HELD_SENSORS)
    f, _ = shadow_after_schedule(HELD_MOTION, HELD_SENSORS, list(SE), SCHEDULE, PERIODS)
    P = float(f.P[0, 0])

    def drawn(value: float) -> float:
        return max(value * (1.0 + RELATIVE_SE * rng.standard_normal()), 1e-3 * value)  # the same states

    truths = []
    for _ in range(DRAWS):
        motion = HELD_MOTION.replace(C2=drawn(HELD_MOTION.C2))
        sensors = {n: p.replace(sigma2=drawn(p.sigma2), B2=drawn(p.B2)) for n, p in HELD_SENSORS.items()}
        truths.append(assemble(motion, sensors))
    return actual_errors(truths, [model] * DRAWS, PERIODS, SCHEDULE)[:, 0, 0] / P


def test_held_values_add_nothing_and_the_filters_variance_is_calibrated_over_their_spread():
    _, shadow = shadow_after_schedule(HELD_MOTION, HELD_SENSORS, list(SE), SCHEDULE, PERIODS)
    held, learned = _factor(shadow, "prior"), _factor(shadow, "learned")
    assert held == 1.0
    assert learned > 1.03  # the same SEs on learned values widen it (by their gains' spread)
    ratio = _truth_ratios()
    se = ratio.std(ddof=1) / math.sqrt(DRAWS)
    assert se < 0.03
    assert abs(ratio.mean() / held - 1.0) < 3.0 * se, (ratio.mean(), se)
    # the learned-value widening applied to these held values would be off the band
    assert abs(ratio.mean() / learned - 1.0) > 3.0 * se, (ratio.mean() / learned, se)


def test_an_undetermined_value_counts_as_held():
    _, shadow = shadow_after_schedule(HELD_MOTION, HELD_SENSORS, list(SE), SCHEDULE, PERIODS)
    wide = {k: (v[0] / RELATIVE_SE,) for k, v in SE.items()}  # SE = the value itself: a flat posterior
    state = ParamState((HELD_MOTION,), {k: (v,) for k, v in HELD_SENSORS.items()}, wide,
                       sources={MOTION: "learned", **{k: "learned" for k in HELD_SENSORS}})
    plan = make_plan(shadow.params, (0,), state, True)
    assert all(s == 0.0 for s in plan.se[0])
    assert group_factors(shadow.sensitivities(), plan, (0,), {}).position[0] == 1.0


def test_a_retune_keeps_the_parts_of_the_variance_so_their_euler_sum_stays_the_variance():
    # P is homogeneous of degree one in the intensities: sum_j theta_j dP/dtheta_j = P (parameters.py).
    # After a retune the kept P is the same error; the tangent recursion must keep each source's part
    # theta_j D_j, not D_j (which would mix the new values with derivatives taken at the old ones).
    uncertain = list(SE)
    f, shadow = shadow_after_schedule(HELD_MOTION, HELD_SENSORS, uncertain, SCHEDULE, PERIODS)

    def euler(sh: GroupShadow) -> float:
        return sum(p.value * float(sh.D[j][0, 0]) for j, p in enumerate(sh.params) if p.intensity)

    P = float(f.P[0, 0])
    assert abs(euler(shadow) / P - 1.0) < 1e-6
    sensors = {"radio": HELD_SENSORS["radio"].replace(sigma2=16e6), "doppler": HELD_SENSORS["doppler"]}
    motion = HELD_MOTION.replace(C2=400.0)
    model = assemble(motion, sensors)
    moved = shadow.remodel(model, parameters(model, motion, sensors, uncertain),
                           [j for j, p in enumerate(shadow.params) if p.key in uncertain])
    assert abs(euler(moved) / P - 1.0) < 1e-6
    # and it differs from carrying D as it was, by far
    assert abs(sum(p.value * float(shadow.D[j][0, 0]) for j, p in enumerate(moved.params) if p.intensity) / P
               - 1.0) > 0.5
