"""With learned parameters the filter's own covariance is too optimistic; the honest indication is not.

Monte Carlo over parameter estimates with known truth: each draw is a filter tuned to learned values
theta^ = theta (1 + 0.4 z), z ~ N(0, 1) per parameter (sigma^2 and B^2 of a position and a velocity
meter, C^2 and beta of the motion), that reports them with the standard errors a learned estimate
would have, SE = 0.4 theta^. The oracle is the error covariance A that such a filter really has on
data from the truth, from the joint covariance of state and estimate (tests/accuracy_oracles.py, no
derivatives). Each draw gives A / P, A / V exactly (no sampling noise of the errors), so the mean over
the draws is known to its SE from their spread; the band, mean within 3 SE of 1 with an SE below 0.03,
fails a variance 20 % too large or too small (a mean of 0.83 or 1.25 lies more than 5 SE away).
"""

from __future__ import annotations

import math

import numpy as np
from accuracy_oracles import actual_errors, periodic
from accuracy_runs import shadow_after_schedule
from scipy.stats import norm

from adaptnav.accuracy.factors import group_factors, make_plan
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import MOTION, ParamState

DRAWS = 200
RELATIVE_SE = 0.4
PERIODS = {"radio": 1.0, "doppler": 1.0}
SCHEDULE = periodic(PERIODS, 400.0)
TRUE_MOTION = MotionParams(C2=100.0, beta=1e-3, var_c0=1e4, var_c1=100.0)
TRUE_SENSORS = {"radio": SensorParams(kind="position", sigma2=1e6, B2=2500.0, gamma=1e-3, period=1.0),
                "doppler": SensorParams(kind="velocity", sigma2=1.0, B2=0.01, gamma=1e-3, period=1.0)}


def _published(motion: MotionParams, sensors: dict[str, SensorParams], se: dict) -> tuple[float, float]:
    """The filter's own position variance P and the honest V after the schedule, from the indicator's
    tangent recursion and factors."""
    uncertain = [k for k, v in se.items() if v[0] > 0.0]
    f, shadow = shadow_after_schedule(motion, sensors, uncertain, SCHEDULE, PERIODS)
    state = ParamState((motion,), {k: (v,) for k, v in sensors.items()}, se,
                       sources={MOTION: "learned", **{k: "learned" for k in sensors}})
    plan = make_plan(shadow.params, (0,), state, True)
    factor = group_factors(shadow.sensitivities(), plan, (0,), {}).position[0]
    return float(f.P[0, 0]), float(f.P[0, 0] * factor)


def _draws() -> tuple[np.ndarray, np.ndarray]:
    truth = assemble(TRUE_MOTION, TRUE_SENSORS)
    rng = np.random.default_rng(20260)

    def learned(value: float) -> float:
        return max(value * (1.0 + RELATIVE_SE * rng.standard_normal()), 0.1 * value)

    published, models = [], []
    for _ in range(DRAWS):
        motion = TRUE_MOTION.replace(C2=learned(TRUE_MOTION.C2), beta=learned(TRUE_MOTION.beta))
        sensors = {n: p.replace(sigma2=learned(p.sigma2), B2=learned(p.B2)) for n, p in TRUE_SENSORS.items()}
        se = {(MOTION, "C2"): (RELATIVE_SE * motion.C2,), (MOTION, "beta"): (RELATIVE_SE * motion.beta,)}
        for n, p in sensors.items():
            se[n, "sigma2"] = (RELATIVE_SE * p.sigma2,)
            se[n, "B2"] = (RELATIVE_SE * p.B2,)
        published.append(_published(motion, sensors, se))
        models.append(assemble(motion, sensors))
    A = actual_errors([truth] * DRAWS, models, PERIODS, SCHEDULE)[:, 0, 0]  # the oracle, all draws at once
    P, V = np.array(published).T
    return A / P, A / V


def _coverage(ratio: np.ndarray) -> float:
    """Mean probability that a Gaussian error of variance A lies within 2 sqrt(V), V = A / ratio."""
    return float(np.mean(2.0 * norm.cdf(2.0 / np.sqrt(ratio)) - 1.0))


def test_learned_parameters_make_the_covariance_optimistic_and_the_honest_variance_calibrated():
    P_ratio, V_ratio = _draws()
    se_P = P_ratio.std(ddof=1) / math.sqrt(DRAWS)
    se_V = V_ratio.std(ddof=1) / math.sqrt(DRAWS)
    # the plain covariance: the actual error is larger than it says, beyond doubt
    assert P_ratio.mean() - 3.0 * se_P > 1.0, (P_ratio.mean(), se_P)
    # the honest variance: unbiased, to a precision that would expose a 20 % error
    assert se_V < 0.03
    assert abs(V_ratio.mean() - 1.0) < 3.0 * se_V, (V_ratio.mean(), se_V)
    assert V_ratio.mean() < P_ratio.mean()
    # 2-sigma coverage of the scale mixture: the target band, and better than the plain covariance's
    assert 0.945 < _coverage(V_ratio) < 0.965
    assert _coverage(P_ratio) < _coverage(V_ratio)
