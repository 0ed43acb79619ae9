"""Initial-segment (finite-time) solutions under the constant-velocity approximation (6.23), (9.11).

On the first stretch of data the motion is s = c0 + v t (R_ss ~ C0^2 + C1bar^2 tau_1 tau_2), so the
optimal kernels are linear in tau and the problem is a Bayesian line fit (a Kalman filter with no
process noise). ``var_v0`` is C1bar^2 = C1^2 + C^2, the total initial-velocity variance.
"""

from __future__ import annotations

import math

from adaptnav.synthesis.closed_forms.result import ClosedForm, require_nonnegative, require_positive


def position_initial_segment(sigma2: float, t: float, var_c0: float | None = None,
                             var_v0: float | None = None, B2: float = 0.0) -> ClosedForm:
    """Position meter on (0, t), case (a) B^2 < C0^2 (6.29)-(6.35) (corrected: C0 -> C0^2 in D_s):
    Delta = sigma^2 + C0^2 t + C1bar^2 t^3/3 + C0^2 C1bar^2 t^4/(12 sigma^2),
    D_s = (sigma^2/Delta)(C0^2 + C1bar^2 t^2 + C0^2 C1bar^2 t^3/(3 sigma^2)) + B^2,
    D_v = C1bar^2 (sigma^2 + C0^2 t)/Delta, kernels W = W0 + W1 tau. With both priors diffuse
    (None) the unbiased line fit (6.66): W_s = (2/t)(3 tau/t - 1), D_s = 4 sigma^2/t + B^2 (6.32),
    D_v = 12 sigma^2/t^3 (6.35)."""
    require_positive(sigma2=sigma2, t=t)
    require_nonnegative(B2=B2)
    if (var_c0 is None) != (var_v0 is None):
        raise ValueError("give both priors C0^2 and C1bar^2, or neither (the unbiased fit)")
    if var_c0 is None or var_v0 is None:
        return ClosedForm(
            name="position meter initial segment, unbiased line fit", equations="(6.66), (6.32), (6.35)",
            D_s=4.0 * sigma2 / t + B2, D_v=12.0 * sigma2 / t**3, condition="t < T = 1/rho (6.22)",
            uses=("position",), invariant=True,
            values={"Ws0": -2.0 / t, "Ws1": 6.0 / t**2, "Wv0": -6.0 / t**2, "Wv1": 12.0 / t**3},
        )
    require_nonnegative(var_c0=var_c0, var_v0=var_v0)
    C0, V = var_c0, var_v0
    delta = sigma2 + C0 * t + V * t**3 / 3.0 + C0 * V * t**4 / (12.0 * sigma2)
    return ClosedForm(
        name="position meter initial segment", equations="(6.29)-(6.35)",
        D_s=sigma2 / delta * (C0 + V * t * t + C0 * V * t**3 / (3.0 * sigma2)) + B2,
        D_v=V * (sigma2 + C0 * t) / delta, condition="t < T = 1/rho (6.22), B^2 < C0^2",
        corrected="(6.31): C0 C1bar^2 -> C0^2 C1bar^2", uses=("position",), invariant=False,
        values={"Ws0": C0 * (sigma2 - V * t**3 / 6.0) / (sigma2 * delta),
                "Ws1": V * t * (sigma2 + C0 * t / 2.0) / (sigma2 * delta),
                "Wv0": -0.5 * C0 * V * t * t / (sigma2 * delta),
                "Wv1": V * (sigma2 + C0 * t) / (sigma2 * delta)},
    )


def position_velocity_initial_segment(sigma2_1: float, sigma2_2: float, t: float, B2_1: float = 0.0,
                                      B2_2: float = 0.0, start_known: bool = False) -> ClosedForm:
    """Position + velocity meters on (0, t) with constant biases, W_1 = mu1 + mu2 tau, W_2 = mu3
    (9.12)-(9.13), X = sigma_2^2 + B_2^2 t.

    * ``start_known=False`` (C0, C1 -> inf, case 1): (9.14), D = sigma_1^2 (12 sigma_1^2 + 4 t^2 X) /
      (t (12 sigma_1^2 + t^2 X)) + B_1^2 (9.15).
    * ``start_known=True`` (C0 = 0, C1 -> inf, case 2): (9.19), and corrected (9.20)
      D = 12 sigma_1^2 t (sigma_1^2 + B_1^2 t) X
          / (t^2 X (4 sigma_1^2 + B_1^2 t) + 12 sigma_1^2 (sigma_1^2 + B_1^2 t));
      ``B2_1=inf`` gives (9.21) D = 12 sigma_1^2 t X / (t^2 X + 12 sigma_1^2)."""
    require_positive(sigma2_1=sigma2_1, sigma2_2=sigma2_2, t=t)
    require_nonnegative(B2_2=B2_2)
    if not B2_1 >= 0.0:
        raise ValueError(f"B2_1 must be >= 0, got {B2_1!r}")
    s1 = sigma2_1
    X = sigma2_2 + B2_2 * t
    if not start_known:
        if math.isinf(B2_1):
            raise ValueError("an infinite position bias needs a known start (case 2)")
        den = 12.0 * s1 + t * t * X
        return ClosedForm(
            name="position + velocity initial segment, unknown start", equations="(9.14)-(9.18)",
            D_s=s1 * (12.0 * s1 + 4.0 * t * t * X) / (t * den) + B2_1,
            condition="t small against 1/rho, 1/beta", uses=("position", "velocity"), invariant=True,
            values={"mu1": (12.0 * s1 - 2.0 * t * t * X) / (t * den), "mu2": 6.0 * X / den,
                    "mu3": 6.0 * s1 / den},
        )
    if math.isinf(B2_1):
        den = t * t * X + 12.0 * s1
        return ClosedForm(
            name="position + velocity initial segment, known start, unknown position bias",
            equations="(9.21)-(9.23)", D_s=12.0 * s1 * t * X / den, condition="t small against 1/rho, 1/beta",
            corrected="(9.21)-(9.23): 6 -> 12, 1/2 -> 1", uses=("position", "velocity"), invariant=True,
            values={"mu1": -6.0 * t * X / den, "mu2": 12.0 * X / den, "mu3": 12.0 * s1 / den},
        )
    a = s1 + B2_1 * t
    den = t * t * X * (4.0 * s1 + B2_1 * t) + 12.0 * s1 * a
    mu2 = 12.0 * a * X / den
    return ClosedForm(
        name="position + velocity initial segment, known start", equations="(9.19)-(9.20)",
        D_s=12.0 * s1 * t * a * X / den, condition="t small against 1/rho, 1/beta",
        corrected="(9.20): 6 sigma_1^2 t (2 sigma_1^2 + B_1^2 t) -> 12 sigma_1^2 t (sigma_1^2 + B_1^2 t)",
        uses=("position", "velocity"), invariant=True,
        values={"mu1": -0.5 * B2_1 * t * t / a * mu2, "mu2": mu2, "mu3": s1 / X * mu2},
    )
