"""Criticality of the position-meter filter (6.59) to its design parameters (§6.5, §12.4), corrected.

In the flattened model the filter designed at rho_0 against the true rho has
D = q/(8 rho_0^3) + (3/2) sigma^2 rho_0, so with kappa = rho_0/rho

    D/D_opt = (kappa^-3 + 3 kappa)/4,    kappa^2 = (sigma/sigma_des)(C_des/C)(beta_des/beta)^(1/2).

Mistuning factors here are design value / true value of the variances and rates (f_sigma2 =
sigma2_des/sigma2, ...), as in the criticality table of ``adaptnav design``.
"""

from __future__ import annotations

import math

from scipy.optimize import brentq

from adaptnav.synthesis.closed_forms.result import ClosedForm, require_positive


def kappa_squared(f_sigma2: float = 1.0, f_C2: float = 1.0, f_beta: float = 1.0) -> float:
    """kappa^2 = (rho_des/rho)^2 for design/true factors of sigma^2, C^2 and beta (§6.5)."""
    require_positive(f_sigma2=f_sigma2, f_C2=f_C2, f_beta=f_beta)
    return math.sqrt(f_C2 * f_beta / f_sigma2)


def mistuning_ratio(kappa2: float) -> float:
    """D/D_opt = (kappa^-3 + 3 kappa)/4 of the mistuned (6.59)."""
    require_positive(kappa2=kappa2)
    k = math.sqrt(kappa2)
    return (k**-3 + 3.0 * k) / 4.0


def mistuning_band(rms_loss: float = 0.4) -> tuple[float, float]:
    """The kappa^2 interval (= sigma/sigma_0 when only sigma is off) where the rms error grows by at
    most ``rms_loss``: [0.29606, 6.73009] for 40%, [0.40744, 3.49293] for 20% (§6.5, §12.4)."""
    require_positive(rms_loss=rms_loss)
    target = (1.0 + rms_loss) ** 2

    def excess(logk2: float) -> float:
        return mistuning_ratio(math.exp(logk2)) - target

    return math.exp(brentq(excess, -60.0, 0.0, xtol=1e-14)), math.exp(brentq(excess, 0.0, 60.0, xtol=1e-14))


def fixed_tuned_variance(C2: float, beta: float, sigma2: float, sigma2_design: float) -> ClosedForm:
    """D_r of the filter (6.59) tuned for sigma_0 when the noise is sigma (12.21, corrected):
    (1/2)(beta/2)^(1/4) C^(1/2) sigma_0^(3/2) (1 + 3 sigma^2/sigma_0^2)."""
    require_positive(C2=C2, beta=beta, sigma2=sigma2, sigma2_design=sigma2_design)
    D = 0.5 * (beta / 2.0) ** 0.25 * C2**0.25 * sigma2_design**0.75 * (1.0 + 3.0 * sigma2 / sigma2_design)
    return ClosedForm(
        name="position filter tuned for another sigma", equations="(12.20)-(12.21)", D_s=D,
        condition="flattened model, rho >> beta", valid=sigma2 < 8.0 * C2 / beta**3,
        corrected="(12.21): (1 + sigma^2/sigma_0^2) -> (1/2)(1 + 3 sigma^2/sigma_0^2)", uses=("position",),
        invariant=False,
    )


def damping_ratio(delta: float) -> float:
    """D/D_opt of (6.59) with the right omega_0 and damping delta instead of 1/sqrt 2 (6.82):
    (delta + 1/(2 delta))/sqrt 2."""
    require_positive(delta=delta)
    return (delta + 0.5 / delta) / math.sqrt(2.0)


def damping_band(rms_loss: float = 0.4) -> tuple[float, float]:
    """Damping interval with at most ``rms_loss`` rms growth: [0.1940, 2.5779] for 40% (§6.5 c)."""
    require_positive(rms_loss=rms_loss)
    target = (1.0 + rms_loss) ** 2 * math.sqrt(2.0)
    disc = math.sqrt(target * target - 2.0)  # delta^2 - target delta + 1/2 = 0
    return (target - disc) / 2.0, (target + disc) / 2.0


def two_setting_coverage(rho_ratio: float, rms_loss: float = 0.4) -> tuple[float, float, float]:
    """Two settings rho_2 = rho_ratio * rho_1 switched at equal variances (12.13)-(12.14): returns
    (range of sigma covered from the low edge of the sharp filter to the high edge of the other at
    ``rms_loss``, the worst rms loss inside it, the switch point sigma*/sigma_(1)). For rho_ratio = 5:
    568x, 42.3%, 0.2875; the best ratio sqrt(22.73) gives 516.7x at exactly 40% (§12.4)."""
    require_positive(rho_ratio=rho_ratio, rms_loss=rms_loss)
    if rho_ratio <= 1.0:
        raise ValueError("rho_ratio must be > 1")
    r = rho_ratio
    x_switch = math.sqrt((1.0 - r**-3) / (3.0 * (r - 1.0)))
    lo, hi = mistuning_band(rms_loss)
    worst = max(rms_loss, math.sqrt(mistuning_ratio(x_switch)) - 1.0)
    return r * r * hi / lo, worst, x_switch
