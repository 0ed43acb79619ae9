"""Closed forms for one sensor (ch. 3, 6, 7, 8), corrected where the print is wrong.

Parameters are the project's variances and rates: ``C2`` = C^2 and ``beta`` of the stationary-
velocity motion (2.35)-(2.39), ``A2``/``alpha`` of the stationary-acceleration motion, ``sigma2``
the sensor's white intensity, ``B2``/``gamma`` its slow error, ``Omega`` the Schuler frequency.
"""

from __future__ import annotations

import math

from adaptnav.models.params import SCHULER_OMEGA
from adaptnav.synthesis.closed_forms.result import (
    ClosedForm,
    require_nonnegative,
    require_positive,
    slow_bias,
)


def butterworth_coefficients(n: int) -> tuple[float, ...]:
    """a_1..a_n of the Butterworth polynomial s^n + a_1 s^(n-1) + ... + a_n of unit radius
    (1.414; 2, 2; 2.613, 3.414, 2.613; ...), the book's (3.105), (3.106), (6.76), (7.20)."""
    if n < 1:
        raise ValueError("n must be >= 1")
    poly = [1.0 + 0j]
    for k in range(1, n + 1):
        angle = math.pi * (2 * k + n - 1) / (2 * n)
        p = complex(math.cos(angle), math.sin(angle))
        poly = [a - p * b for a, b in zip([*poly, 0j], [0j, *poly], strict=True)]
    return tuple(c.real for c in poly[1:])


def integrator_chain(n: int, A2: float, sigma2: float) -> ClosedForm:
    """Signal with conditional spectrum A^2/omega^(2n) (n-fold integrated white noise of intensity
    A2) in white noise sigma2: the optimal filter is the Butterworth filter of radius
    omega_0 = (A/sigma)^(1/n) and D = sigma^2 omega_0 / sin(pi/2n) (3.104)-(3.106), the Butterworth
    lemma behind (6.72), (6.76), (7.17), (7.19), (7.20). The gains are k_i = a_i omega_0^i."""
    require_positive(A2=A2, sigma2=sigma2)
    w0 = (math.sqrt(A2) / math.sqrt(sigma2)) ** (1.0 / n)
    a = butterworth_coefficients(n)
    gains = {f"k{i + 1}": c * w0 ** (i + 1) for i, c in enumerate(a)}
    return ClosedForm(
        name=f"{n}-fold integrator in white noise (Butterworth lemma)", equations="(3.104)-(3.106)",
        D_s=sigma2 * w0 / math.sin(math.pi / (2 * n)), T=1.0 / (w0 * math.sin(math.pi / (2 * n))),
        condition="the signal spectrum is A^2/omega^2n at the crossing (straightened, §3.5)",
        corrected="(6.73), (7.18): 2/3 -> 2; (6.76), (7.19): 2.67 -> 2.613, 3.42 -> 3.414; "
                  "(6.77), (7.21): 0.64 -> 2.613",
        uses=("meter",), invariant=False, values={"omega0": w0, **gains},
    )


def position_meter(C2: float, beta: float, sigma2: float, B2: float = 0.0, gamma: float = 0.0,
                   var_c0: float | None = None) -> ClosedForm:
    """Position meter, stationary-velocity motion, steady state with the flattened spectrum
    2 beta C^2/omega^4 (6.58): K_s (6.59), K_v (6.60), rho = (beta/2)^(1/4) C^(1/2) sigma^(-1/2),
    D_s0 = 2 rho sigma^2 + B^2 (6.63) and, corrected, D_v0 = 4 rho^3 sigma^2 + gamma rho B^2.

    A constant bias (gamma = 0) adds min(C0^2, B^2) instead of B^2 (6.49)-(6.50), (6.62)."""
    require_positive(C2=C2, beta=beta, sigma2=sigma2)
    require_nonnegative(B2=B2, gamma=gamma)
    rho = (beta * C2 / (2.0 * sigma2)) ** 0.25
    Dv = 4.0 * rho**3 * sigma2 + (gamma * rho * B2 if gamma > 0.0 else 0.0)
    return ClosedForm(
        name="position meter (flattened spectrum)", equations="(6.59)-(6.64)",
        D_s=2.0 * rho * sigma2 + slow_bias(B2, gamma, var_c0), D_v=Dv, T=1.0 / rho,
        condition="sigma^2 < 8 C^2/beta^3 (6.20): complex roots, rho >> beta for accuracy",
        valid=sigma2 < 8.0 * C2 / beta**3,
        corrected="(6.62): D_v0 factor 2 -> sqrt(2); (6.64): bias term gamma B^2/(2 rho) -> gamma rho B^2",
        uses=("position",), invariant=False,
        values={"rho": rho, "omega0": math.sqrt(2.0) * rho, "T0": 1.0 / (math.sqrt(2.0) * rho),
                "t2": 2.0 / rho, "D_v_printed": math.sqrt(2.0) * 4.0 * rho**3 * sigma2},
    )


def position_meter_exact(C2: float, beta: float, sigma2: float) -> ClosedForm:
    """Position meter with the exact OU velocity spectrum (6.51)-(6.57): the Wiener/Kalman optimum
    has characteristic polynomial s^2 + sqrt(4 rho^2 + beta^2) s + 2 rho^2, gains
    k1 = sqrt(4 rho^2 + beta^2) - beta, k2 = 2 rho^2 - beta k1, D_s0 = sigma^2 k1 and
    D_v0 = sigma^2/(2 beta) (4 rho^4 - k2^2). The book's b1, b2 (6.55)-(6.56) equal k1, k2 up to
    O(beta^3/rho^2); its D_r, corrected (6.57), is sigma^2/(2 beta)(4 rho^2 - b1^2) ~ sigma^2 b1."""
    require_positive(C2=C2, beta=beta, sigma2=sigma2)
    rho = (beta * C2 / (2.0 * sigma2)) ** 0.25
    root = math.sqrt(4.0 * rho**2 + beta**2)
    k1 = root - beta
    k2 = 2.0 * rho**2 - beta * k1
    den = 2.0 * rho**2 + 2.0 * rho * beta + beta**2
    b1 = 2.0 * rho**2 * (2.0 * rho + beta) / den
    b2 = 4.0 * rho**4 / den
    return ClosedForm(
        name="position meter (exact OU velocity)", equations="(6.51)-(6.57)",
        D_s=sigma2 * k1, D_v=sigma2 / (2.0 * beta) * (4.0 * rho**4 - k2**2),
        T=2.0 / (root - math.sqrt(max(beta**2 - 4.0 * rho**2, 0.0))),
        condition="none (exact steady state of the stationary-velocity model)",
        corrected="(6.57): D_r = sigma^2 b1^2/(2 beta) -> sigma^2/(2 beta)(4 rho^2 - b1^2)",
        uses=("position",), invariant=False,
        values={"rho": rho, "k1": k1, "k2": k2, "b1": b1, "b2": b2,
                "D_s_book": sigma2 / (2.0 * beta) * (4.0 * rho**2 - b1**2),
                "D_v_book": sigma2 / (2.0 * beta) * (4.0 * rho**4 - b2**2)},
    )


def position_meter_acceleration(A2: float, alpha: float, sigma2: float, B2: float = 0.0) -> ClosedForm:
    """Position meter, stationary-acceleration motion (flattened 2 alpha A^2/omega^6, (7.16)):
    third-order Butterworth (7.17), rho = (2 alpha)^(1/6) A^(1/3) sigma^(-1/3),
    D_s0 = 2 rho sigma^2 + B^2 (7.18 corrected), D_v0 = 3 rho^3 sigma^2 (7.24)."""
    require_positive(A2=A2, alpha=alpha, sigma2=sigma2)
    require_nonnegative(B2=B2)
    rho = (2.0 * alpha * A2 / sigma2) ** (1.0 / 6.0)
    return ClosedForm(
        name="position meter (stationary acceleration)", equations="(7.16)-(7.24)",
        D_s=2.0 * rho * sigma2 + B2, D_v=3.0 * rho**3 * sigma2, T=2.0 / rho,
        condition="sigma^2 << 2 A^2/alpha^5 (7.9): rho >> alpha", valid=sigma2 < 2.0 * A2 / alpha**5,
        corrected="(7.18): 2/3 -> 2", uses=("position",), invariant=False, values={"rho": rho},
    )


def velocity_meter(C2: float, beta: float, sigma2: float, B2: float = 0.0) -> ClosedForm:
    """Velocity meter, steady state (8.21)-(8.24): rho = sqrt(beta^2 + 2 beta C^2/sigma^2),
    D_v0 = sigma^2 (rho - beta) + B^2 (exact; ~ (2 beta)^(1/2) C sigma + B^2); the position is
    dead reckoning, D_s(t) = sigma^2 (rho^2 - beta^2)/rho^2 t + C0^2 + B^2 t^2 grows without bound
    (``slope`` is the first coefficient, see :func:`dead_reckoning`)."""
    require_positive(C2=C2, beta=beta, sigma2=sigma2)
    require_nonnegative(B2=B2)
    rho = math.sqrt(beta**2 + 2.0 * beta * C2 / sigma2)
    return ClosedForm(
        name="velocity meter", equations="(8.13)-(8.24)",
        D_s=math.inf, D_v=sigma2 * (rho - beta) + B2, T=1.0 / rho,
        condition="sigma^2 << 2 C^2/beta (8.13): integration beats memory extrapolation",
        valid=sigma2 < 2.0 * C2 / beta, uses=("velocity",), invariant=True,
        values={"rho": rho, "k_v": rho - beta, "k_s": (rho - beta) / rho,
                "slope": sigma2 * (rho**2 - beta**2) / rho**2,
                "D_v_approx": math.sqrt(2.0 * beta * C2 * sigma2) + B2},
    )


def dead_reckoning(sigma2: float, t: float, B2: float = 0.0, gamma: float = 0.0,
                   var_c0: float = 0.0) -> ClosedForm:
    """Plain integration of a velocity meter: D_s(t) = sigma^2 t + C0^2 + B^2 t^2 (8.23), or with an
    OU bias sigma^2 t + C0^2 + (2 B^2/gamma)[t - (1 - e^{-gamma t})/gamma] (8.25, sign corrected)."""
    require_positive(sigma2=sigma2)
    require_nonnegative(t=t, B2=B2, gamma=gamma, var_c0=var_c0)
    if gamma > 0.0:
        bias = 2.0 * B2 / gamma * (t - (-math.expm1(-gamma * t)) / gamma)
        eq, corr = "(8.25)", "(8.25): +(1 - e^{-gamma t})/gamma -> -(1 - e^{-gamma t})/gamma"
    else:
        bias, eq, corr = B2 * t * t, "(8.23)", ""
    return ClosedForm(
        name="dead reckoning", equations=eq, D_s=sigma2 * t + var_c0 + bias,
        condition="plain integration (near-optimal since rho >> beta)", corrected=corr,
        uses=("velocity",), invariant=True,
    )


def astro_inertial(C2: float, beta: float, sigma2: float, Omega: float = SCHULER_OMEGA) -> ClosedForm:
    """Accelerometer of an astro-inertial system alone, steady state: the five regimes of
    (8.55)-(8.73), with the corrected D_r of the table in theory ch05-08 §4.2."""
    require_positive(C2=C2, beta=beta, sigma2=sigma2, Omega=Omega)
    C, s = math.sqrt(C2), math.sqrt(sigma2)
    N = 2.0 * beta * C2
    if beta < Omega and sigma2 < N:
        nu = 0.5 * s / (math.sqrt(2.0 * beta) * C)
        D, T, case = math.sqrt(2.0 * beta) * C * s / Omega**3, 1.0 / (nu * Omega), 1
        cond, corr, vals = "beta < Omega, sigma^2 < 2 beta C^2", "(8.58): factor 2 -> 1", {"nu": nu}
    elif beta < Omega:
        rho = Omega * (beta / 2.0) ** 0.25 * math.sqrt(C / s)
        D, T, case = 2.0 * (beta / 2.0) ** 0.25 * math.sqrt(C) * s**1.5 / Omega**3, 1.0 / rho, 4
        cond, vals = "beta < Omega, sigma^2 > 2 beta C^2", {"rho": rho}
        corr = "(8.71): factor 3 -> 2; (8.70) acts on x/Omega^2"
    elif sigma2 < N and beta * sigma2 < 2.0 * Omega**2 * C2:
        nu = math.sqrt(2.0 * beta) * s / (4.0 * Omega * C)
        D, T, case = 2.0 * C * s / (math.sqrt(2.0 * beta) * Omega**2), 1.0 / (nu * Omega), 2
        cond = "beta > Omega, sigma^2 < 2 beta C^2, beta sigma^2 < 2 Omega^2 C^2"
        corr, vals = "(8.62): factor 4 -> 2; the optimal numerator has a negligible s-term", {"nu": nu}
    else:
        rho = 2.0 * Omega**2 * C / (math.sqrt(2.0 * beta) * s)
        D, T = 2.0 * C * s / (math.sqrt(2.0 * beta) * Omega**2), 1.0 / rho
        case = 3 if sigma2 > N else 5
        cond = ("beta > Omega, sigma^2 > 2 beta C^2" if case == 3
                else "beta > Omega, sigma^2 < 2 beta C^2, beta sigma^2 > 2 Omega^2 C^2")
        corr, vals = "(8.65): acts on x/Omega^2", {"rho": rho}
    return ClosedForm(
        name=f"astro-inertial accelerometer, case {case}", equations="(8.55)-(8.73)", D_s=D, T=T,
        condition=cond, corrected=corr, uses=("astro",), invariant=False, values={"case": case, **vals},
    )


def undamped_schuler(sigma2: float, t: float, var_c0: float = 0.0, var_v0: float = 0.0, B2: float = 0.0,
                     Omega: float = SCHULER_OMEGA) -> ClosedForm:
    """Undamped Schuler loop K = 1/(s^2 + Omega^2) (8.74), invariant to the motion (8.75):
    D_s = C0^2 cos^2 + (C1bar^2/Omega^2) sin^2 + sigma^2/(4 Omega^2)(2t - sin(2 Omega t)/Omega)
    + (B^2/Omega^4)(1 - cos Omega t)^2; small t: sigma^2 t^3/3 (corrected (8.76)); large t:
    sigma^2 t/(2 Omega^2) (8.77)."""
    require_positive(sigma2=sigma2, Omega=Omega)
    require_nonnegative(t=t, var_c0=var_c0, var_v0=var_v0, B2=B2)
    w = Omega * t
    D = (var_c0 * math.cos(w) ** 2 + var_v0 / Omega**2 * math.sin(w) ** 2
         + sigma2 / (4.0 * Omega**2) * (2.0 * t - math.sin(2.0 * w) / Omega)
         + B2 / Omega**4 * (1.0 - math.cos(w)) ** 2)
    return ClosedForm(
        name="undamped Schuler loop", equations="(8.74)-(8.77)", D_s=D,
        condition="any t (exact for the astro-inertial accelerometer)",
        corrected="(8.76): sigma^2 t^3/24 -> sigma^2 t^3/3", uses=("astro",), invariant=True,
    )
