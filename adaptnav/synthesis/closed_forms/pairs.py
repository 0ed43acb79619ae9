"""Closed forms for pairs of sensors in steady state (ch. 9, 10), by region, corrected.

Each function classifies the parameters into the book's regions (its inequalities, evaluated
strictly) and returns the region's structure: which channels it uses (``uses``, in the roles of the
arguments), whether it is invariant to the signal, D and T. White intensities are variances
(``sigma2_1`` = sigma_1^2, ...); the book's inequalities are in sigma_i = sqrt(sigma2_i).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adaptnav.models.params import SCHULER_OMEGA
from adaptnav.synthesis.closed_forms.result import (
    ClosedForm,
    require_nonnegative,
    require_positive,
    slow_bias,
)
from adaptnav.synthesis.closed_forms.single import astro_inertial, position_meter
from adaptnav.synthesis.transfer import TransferFunction


def position_velocity(C2: float, beta: float, sigma2_1: float, sigma2_2: float, B2_1: float = 0.0,
                      gamma_1: float = 0.0, B2_2: float = 0.0, gamma_2: float = 0.0,
                      var_c0: float | None = None) -> ClosedForm:
    """Position + velocity meter, steady state (9.24)-(9.43).

    * Region 1, sigma_2^2 < (2 beta)^(1/2) C sigma_1 (9.32) and sigma_2 < (beta/2)^(-1/2) C (8.13):
      both meters, invariant complementary filter (9.34), rho = sigma_2/sigma_1, T = 1/rho (9.38),
      D = sigma_1 sigma_2 + B_1^2 + B_2^2/rho^2 (9.39); a constant velocity bias is removed by the
      slow pole of (9.40), so the B_2 term is kept only for an OU bias.
    * Region 2 (9.41) and region 3 ((8.13) fails): the velocity meter is not used, (6.59)/(6.63).

    ``alpha1`` (9.43) is the rms loss of forcing invariance in region 2, exactly
    sqrt(sigma_1 sigma_2 / D_pos); ``alpha2 = 1/alpha1`` the loss of dropping the velocity meter."""
    require_positive(C2=C2, beta=beta, sigma2_1=sigma2_1, sigma2_2=sigma2_2)
    require_nonnegative(B2_1=B2_1, gamma_1=gamma_1, B2_2=B2_2, gamma_2=gamma_2)
    C, s1, s2 = math.sqrt(C2), math.sqrt(sigma2_1), math.sqrt(sigma2_2)
    pos = position_meter(C2, beta, sigma2_1, B2_1, gamma_1, var_c0)
    alpha1 = math.sqrt(s1 * s2 / (pos.D_s - slow_bias(B2_1, gamma_1, var_c0)))
    a = math.sqrt(2.0 * beta) * C * s1 / (sigma2_2 + math.sqrt(2.0 * beta) * C * s1)
    vals = {"alpha1": alpha1, "alpha2": 1.0 / alpha1, "a": a}
    if sigma2_2 < math.sqrt(2.0 * beta) * C * s1 and s2 < C / math.sqrt(beta / 2.0):
        rho = s2 / s1
        bias = slow_bias(B2_1, gamma_1, var_c0) + (B2_2 / rho**2 if gamma_2 > 0.0 else 0.0)
        return ClosedForm(
            name="position + velocity, region 1", equations="(9.32)-(9.40)", D_s=s1 * s2 + bias,
            T=1.0 / rho,
            condition="sigma_2^2 < (2 beta)^1/2 C sigma_1 (9.32), sigma_2 < (beta/2)^-1/2 C (8.13)",
            corrected="(9.10)/(9.28): constant term 2 beta C^2/sigma_1^2; (4.49): K_1 sign",
            uses=("position", "velocity"), invariant=True, values={"rho": rho, **vals},
        )
    region = 2 if s2 < C / math.sqrt(beta / 2.0) else 3
    return ClosedForm(
        name=f"position + velocity, region {region}", equations="(9.41)-(9.43)" if region == 2 else "(8.13)",
        D_s=pos.D_s, D_v=pos.D_v, T=pos.T,
        condition=("sigma_2^2 > (2 beta)^1/2 C sigma_1 (9.41)" if region == 2
                   else "sigma_2 > (beta/2)^-1/2 C: (8.13) fails, the velocity meter is worse than memory"),
        corrected=pos.corrected, uses=("position",), invariant=False, values={**pos.values, **vals},
    )


def position_velocity_exponents(C2: float, beta: float, sigma2_1: float, sigma2_2: float) -> np.ndarray:
    """The four exponents of the finite-interval kernels W_i = sum A_k e^{xi_k tau} (9.9): roots of
    xi^4 - (beta^2 + 2 beta C^2/sigma_2^2) xi^2 + 2 beta C^2/sigma_1^2 = 0 (9.10, corrected)."""
    require_positive(C2=C2, beta=beta, sigma2_1=sigma2_1, sigma2_2=sigma2_2)
    q = 2.0 * beta * C2
    return np.roots([1.0, 0.0, -(beta**2 + q / sigma2_2), 0.0, q / sigma2_1])


@dataclass(frozen=True, eq=False)
class PositionVelocityOptimum:
    """The general two-channel optimum (9.27)-(9.31): poles, the weight a and K_1, K_2."""

    xi: tuple[complex, complex]
    a: float
    K1: TransferFunction
    K2: TransferFunction


def position_velocity_optimum(
    C2: float, beta: float, sigma2_1: float, sigma2_2: float
) -> PositionVelocityOptimum:
    """xi_1,2: left-half-plane roots of xi^4 - (2 beta C^2/sigma_2^2) xi^2 + 2 beta C^2/sigma_1^2 = 0
    (9.28, corrected);
    K_1 = [-(1 - a)(xi_1 + xi_2) s + xi_1 xi_2] / D, K_2 = a [s - (xi_1 + xi_2)] / D,
    D = s^2 - (xi_1 + xi_2) s + xi_1 xi_2,
    a = (2 beta)^(1/2) C sigma_1 / (sigma_2^2 + (2 beta)^(1/2) C sigma_1);
    the error transfer 1 - K_1 - s K_2 = (1 - a) s^2 / D (9.31). Valid for beta << rho."""
    require_positive(C2=C2, beta=beta, sigma2_1=sigma2_1, sigma2_2=sigma2_2)
    q = 2.0 * beta * C2
    roots = np.roots([1.0, 0.0, -q / sigma2_2, 0.0, q / sigma2_1])
    stable = sorted(roots[roots.real < 0.0], key=lambda z: (abs(z), z.imag))
    if len(stable) != 2:
        raise ValueError("the characteristic equation (9.28) has no pair of stable roots")
    x1, x2 = complex(stable[0]), complex(stable[1])
    ssum, prod = (x1 + x2).real, (x1 * x2).real
    c = math.sqrt(2.0 * beta * C2 * sigma2_1)
    a = c / (sigma2_2 + c)
    den = np.array([1.0, -ssum, prod])
    return PositionVelocityOptimum(
        (x1, x2), a, TransferFunction(np.array([-(1.0 - a) * ssum, prod]), den),
        TransferFunction(np.array([a, -a * ssum]), den),
    )


def position_accelerometer(C2: float, beta: float, sigma2_1: float, sigma2_3: float) -> ClosedForm:
    """Position meter + accelerometer on a level (Schuler-tuned, Omega = 0) platform, §4.3 case (b):
    the reduced accelerometer noise sigma_3^2/omega^4 lies below the signal 2 beta C^2/omega^4, so the
    system is invariant and uses both meters (4.44)-(4.45): K_1 = (2 rho s + 2 rho^2)/D,
    K_3 = 1/D (corrected), D = s^2 + 2 rho s + 2 rho^2, rho = (2 sigma_1)^(-1/2) sigma_3^(1/2),
    D_0 = sqrt(2) sigma_3^(1/2) sigma_1^(3/2)."""
    require_positive(C2=C2, beta=beta, sigma2_1=sigma2_1, sigma2_3=sigma2_3)
    s1, s3 = math.sqrt(sigma2_1), math.sqrt(sigma2_3)
    rho = math.sqrt(s3 / (2.0 * s1))
    return ClosedForm(
        name="position + level accelerometer", equations="(4.44)-(4.45)", D_s=math.sqrt(2.0 * s3) * s1**1.5,
        T=1.0 / rho, condition="sigma_3^2 < 2 beta C^2 (accelerometer noise below the signal's acceleration)",
        valid=sigma2_3 < 2.0 * beta * C2, corrected="(4.45): K_3 numerator i -> 1",
        uses=("position", "accelerometer"), invariant=True, values={"rho": rho},
    )


def position_astro(C2: float, beta: float, sigma2_1: float, sigma2_3: float,
                   Omega: float = SCHULER_OMEGA) -> ClosedForm:
    """Position meter + astro-inertial accelerometer (10.1)-(10.21), beta < Omega; boundaries
    Omega^2 sigma_1 = sigma_3, Omega^2 sigma_1 = (2 beta)^(1/2) C, sigma_3 = (2 beta)^(1/2) C."""
    require_positive(C2=C2, beta=beta, sigma2_1=sigma2_1, sigma2_3=sigma2_3, Omega=Omega)
    s1, s3 = math.sqrt(sigma2_1), math.sqrt(sigma2_3)
    c = math.sqrt(2.0 * beta * C2)
    a = Omega**2 * s1
    note = "(10.5): constant Omega^2(...) -> Omega^4(1 + sigma_3^2/(Omega^4 sigma_1^2))"
    if a < s3 < c:
        rho = math.sqrt(s3 / (2.0 * s1))
        return ClosedForm(
            name="position + astro-inertial, region 1", equations="(10.7)-(10.13)",
            D_s=s1**1.5 * math.sqrt(2.0 * s3), T=math.sqrt(2.0 * s1 / s3),
            condition="Omega^2 sigma_1 < sigma_3 < (2 beta)^1/2 C", valid=beta < Omega, corrected=note,
            uses=("position", "astro"), invariant=True, values={"rho": rho},
        )
    if s3 < a < c:
        v = s3 / (2.0 * Omega**2 * s1)
        return ClosedForm(
            name="position + astro-inertial, region 2", equations="(10.14)-(10.20)",
            D_s=s1 * s3 / Omega, T=2.0 * Omega * s1 / s3,
            condition="sigma_3 < Omega^2 sigma_1 < (2 beta)^1/2 C", valid=beta < Omega,
            corrected="(10.17): sigma_1 sigma_3/Omega^2 -> sigma_1 sigma_3/Omega; " + note,
            uses=("position", "astro"), invariant=True, values={"nu": v},
        )
    if a > c:
        ins = astro_inertial(C2, beta, sigma2_3, Omega)
        region = 3 if s3 < c else 4
        return ClosedForm(
            name=f"position + astro-inertial, region {region}", equations="(10.18)-(10.21), " + ins.equations,
            D_s=ins.D_s, T=ins.T,
            condition=("Omega^2 sigma_1 > (2 beta)^1/2 C, sigma_3 < (2 beta)^1/2 C" if region == 3
                       else "Omega^2 sigma_1 > sigma_3 > (2 beta)^1/2 C (unrealistic)"),
            valid=beta < Omega, corrected=ins.corrected, uses=("astro",), invariant=False, values=ins.values,
        )
    pos = position_meter(C2, beta, sigma2_1)
    return ClosedForm(
        name="position + astro-inertial, region 5", equations="(10.21), (6.59)-(6.63)", D_s=pos.D_s,
        D_v=pos.D_v, T=pos.T, condition="Omega^2 sigma_1 < sigma_3, sigma_3 > (2 beta)^1/2 C (unrealistic)",
        valid=beta < Omega, corrected=pos.corrected, uses=("position",), invariant=False, values=pos.values,
    )


def astro_velocity(C2: float, beta: float, sigma2_2: float, sigma2_3: float,
                   Omega: float = SCHULER_OMEGA) -> ClosedForm:
    """Astro-inertial accelerometer + velocity meter (10.47)-(10.60): Doppler damping of the INS.
    Regions 1-2: D = sigma_2 sigma_3/Omega^2 (10.52), |xi_1 xi_2| = Omega^2 (10.48); regions 3-5:
    the INS alone (8.55)-(8.73)."""
    require_positive(C2=C2, beta=beta, sigma2_2=sigma2_2, sigma2_3=sigma2_3, Omega=Omega)
    s2, s3, C = math.sqrt(sigma2_2), math.sqrt(sigma2_3), math.sqrt(C2)
    c = math.sqrt(2.0 * beta * C2)
    if Omega * s2 < s3 and s2 < 2.0 * C / math.sqrt(2.0 * beta) and Omega**2 * sigma2_2 < c * s3:
        v = Omega * s2 / s3
        return ClosedForm(
            name="astro-inertial + velocity, region 1", equations="(10.49)-(10.53)", D_s=s2 * s3 / Omega**2,
            T=s3 / (Omega**2 * s2), uses=("velocity", "astro"), invariant=True, values={"nu": v},
            condition="Omega sigma_2 < sigma_3, sigma_2 < 2 (2 beta)^-1/2 C, "
                      "Omega^2 sigma_2^2 < (2 beta)^1/2 C sigma_3",
        )
    if s3 < Omega * s2 < c:
        v = s3 / (2.0 * Omega * s2)
        return ClosedForm(
            name="astro-inertial + velocity, region 2", equations="(10.54)-(10.57)", D_s=s2 * s3 / Omega**2,
            T=2.0 * s2 / s3, condition="sigma_3 < Omega sigma_2 < (2 beta)^1/2 C",
            uses=("velocity", "astro"), invariant=True, values={"nu": v},
        )
    ins = astro_inertial(C2, beta, sigma2_3, Omega)
    return ClosedForm(
        name="astro-inertial + velocity, regions 3-5", equations="(10.58)-(10.60), " + ins.equations,
        D_s=ins.D_s, T=ins.T, condition="outside regions 1-2: the velocity meter is not used",
        corrected=ins.corrected, uses=("astro",), invariant=False, values=ins.values,
    )


def two_position_meters(C2: float, beta: float, a: tuple[float, float, float], b: tuple[float, float, float],
                        var_c0: float | None = None) -> ClosedForm:
    """Two position meters with white and slow errors (10.61)-(10.86); ``a`` and ``b`` are
    (sigma2, B2, gamma). The meter with the smaller white noise plays the book's meter 2;
    D_p = 2 (beta/2)^(1/4) C^(1/2) sigma_2^(3/2) (corrected, (10.72)). Never invariant.

    * both biases constant (gamma = 0): D = D_p + min(B_1^2, B_2^2) (10.81)-(10.85);
    * both OU: the four cases (10.68)-(10.80), case 3 with the corrected extra term
      sigma_1 B_2 (2 gamma_2)^(1/2); valid when 2 B_i^2/gamma_i >> sigma_i^2 (10.67).
    A mix of a constant and an OU bias is not treated by the book (ValueError)."""
    (sa, Ba, ga), (sb, Bb, gb) = a, b
    require_positive(C2=C2, beta=beta, sigma2_a=sa, sigma2_b=sb)
    require_nonnegative(B2_a=Ba, gamma_a=ga, B2_b=Bb, gamma_b=gb)
    swap = sa < sb  # meter 1 of the book is the noisier one
    (s1, B1s, g1), (s2, B2s, g2) = (b, a) if swap else (a, b)
    role1, role2 = ("b", "a") if swap else ("a", "b")
    Dp = 2.0 * (beta / 2.0) ** 0.25 * math.sqrt(math.sqrt(C2)) * s2**0.75
    corr = "(10.72), (10.76), (10.80): (2 beta)^1/4 -> 2 (beta/2)^1/4"
    sig1, B1, B2 = math.sqrt(s1), math.sqrt(B1s), math.sqrt(B2s)
    if g1 == 0.0 and g2 == 0.0:
        used = (role2,) if B1s > B2s else (role1, role2)
        return ClosedForm(
            name="two position meters, constant biases", equations="(10.81)-(10.86)",
            D_s=Dp + min(B1s, B2s), condition="strictly constant biases", corrected=corr,
            uses=tuple(sorted(used)), invariant=False, values={"D_p": Dp},
        )
    if g1 == 0.0 or g2 == 0.0:
        raise ValueError("one constant and one OU bias: a case the book does not treat (10.61)-(10.86)")
    valid = 2.0 * B1s / g1 > 10.0 * s1 and 2.0 * B2s / g2 > 10.0 * s2
    r1, r2 = g2 * B1s / (g1 * B2s), g1 * B1s / (g2 * B2s)
    if r1 > 1.0 and r2 > 1.0:
        case, D, used, vals = 1, Dp + B2s, (role2,), {}
    elif r1 < 1.0 and r2 > 1.0:
        tau = B2 / B1 * math.sqrt(g1 * g2)
        case, D, used, vals = 2, Dp + 2.0 * math.sqrt(g2 / g1) * B1 * B2, (role1, role2), {"tau": tau}
    elif r1 < 1.0 and r2 < 1.0:
        tau = B2 / sig1 * math.sqrt(2.0 * g2)
        case, D, used, vals = 3, Dp + B1s + sig1 * B2 * math.sqrt(2.0 * g2), (role1, role2), {"tau": tau}
        corr += "; (10.76): + sigma_1 B_2 (2 gamma_2)^1/2"
    else:
        tau1, tau2 = B1 / B2 * math.sqrt(g1 * g2), B2 / sig1 * math.sqrt(2.0 * g2)
        D = Dp + B2 * sig1 * math.sqrt(g2 / 2.0) + B1 * B2 * math.sqrt(g1 / g2)
        case, used, vals = 4, (role1, role2), {"tau1": tau1, "tau2": tau2}
    return ClosedForm(
        name=f"two position meters, case {case}", equations="(10.61)-(10.80)", D_s=D,
        condition="2 B_i^2/gamma_i >> sigma_i^2 (10.67); case by gamma_2 B_1^2 vs gamma_1 B_2^2 and "
                  "gamma_1 B_1^2 vs gamma_2 B_2^2", valid=valid, corrected=corr,
        uses=tuple(sorted(used)), invariant=False, values={"case": case, "D_p": Dp, **vals},
    )


def position_gyro(C2: float, beta: float, sigma2_1: float, B2_4: float, gamma: float,
                  Omega: float = SCHULER_OMEGA) -> ClosedForm:
    """Position meter + gyro-inertial accelerometer (10.22)-(10.46); ``B2_4`` = (g U)^2 and ``gamma``
    of the OU gyro drift rate (the GyroDriftParams ``B2``, ``gamma``). Assumes beta < Omega < gamma."""
    require_positive(C2=C2, beta=beta, sigma2_1=sigma2_1, B2_4=B2_4, gamma=gamma, Omega=Omega)
    C, s1, B4 = math.sqrt(C2), math.sqrt(sigma2_1), math.sqrt(B2_4)
    valid = beta < Omega < gamma and sigma2_1 < 2.0 * C2 / beta**3
    low = Omega**3 * math.sqrt(gamma / 2.0) * s1
    high = 8.0 * (gamma / 2.0) ** 3.5 * s1
    both, name = ("astro", "position"), "position + gyro-inertial, region"
    if high < B4 and s1 * B4 < beta * (gamma / 2.0) ** -0.5 * C2:
        rho = (2.0 * gamma) ** 0.125 * B4**0.25 * s1**-0.25
        return ClosedForm(
            name=f"{name} 1", equations="(10.23)-(10.28)",
            D_s=2.613 * (2.0 * gamma) ** 0.125 * B4**0.25 * s1**1.75,
            T=2.61 / rho, condition="B_4 > 8 (gamma/2)^7/2 sigma_1, sigma_1 B_4 < beta (gamma/2)^-1/2 C^2",
            valid=valid, corrected="(10.25)-(10.28): roots 0.383/0.924, coefficients 2.613, 3.414, "
                                   "D = 2.613 (2 gamma)^1/8 B_4^1/4 sigma_1^7/4",
            uses=both, invariant=True, values={"rho": rho},
        )
    if low < B4 < high and s1 * B2_4 < 0.5 * (2.0 * beta) ** 1.5 * gamma * C**3:
        rho = (gamma / 2.0) ** (-1.0 / 6.0) * B4 ** (1.0 / 3.0) * s1 ** (-1.0 / 3.0)
        return ClosedForm(
            name=f"{name} 2", equations="(10.29)-(10.34)",
            D_s=2.0 * (gamma / 2.0) ** (-1.0 / 6.0) * B4 ** (1.0 / 3.0) * s1 ** (5.0 / 3.0),
            T=2.0 / rho, condition="Omega^3 (gamma/2)^1/2 sigma_1 < B_4 < 8 (gamma/2)^7/2 sigma_1, "
                                   "sigma_1 B_4^2 < (2 beta)^3/2 gamma C^3 / 2",
            valid=valid, corrected="(10.33): 2/3 -> 2", uses=both, invariant=True, values={"rho": rho},
        )
    if low > B4:
        v = B4 / (2.0 * Omega**3 * math.sqrt(gamma / 2.0) * s1)
        if Omega**2 * s1 < math.sqrt(2.0 * beta) * C:
            return ClosedForm(
                name=f"{name} 3", equations="(10.35)-(10.39)",
                D_s=4.0 / Omega**2 / math.sqrt(2.0 * gamma) * B4 * s1,
                T=2.0 * Omega**2 * math.sqrt(gamma / 2.0) * s1 / B4,
                condition="B_4 < Omega^3 (gamma/2)^1/2 sigma_1, Omega^2 sigma_1 < (2 beta)^1/2 C",
                valid=valid, uses=both, invariant=True, values={"nu": v},
            )
        D = 3.0 / Omega**2 / math.sqrt(2.0 * gamma) * B4 * s1 + math.sqrt(beta / gamma) * B4 * C / Omega**4
        return ClosedForm(
            name=f"{name} 4", equations="(10.40)-(10.44)", D_s=D,
            T=Omega**2 * math.sqrt(gamma / 2.0) * s1 / B4,
            condition="B_4 < Omega^3 (gamma/2)^1/2 sigma_1, Omega^2 sigma_1 > (2 beta)^1/2 C",
            valid=valid, uses=both, invariant=False,
            values={"nu": v, "mu": B4 / (2.0 * Omega * C * math.sqrt(beta * gamma))},
        )
    pos = position_meter(C2, beta, sigma2_1)
    return ClosedForm(
        name=f"{name} 5", equations="(10.45), (6.59)-(6.63)", D_s=pos.D_s, D_v=pos.D_v, T=pos.T,
        condition="large sigma_1 and large B_4: the gyro-INS is not used", valid=valid,
        corrected=pos.corrected, uses=("position",), invariant=False, values=pos.values,
    )
