"""Memory (extrapolation) mode, stationary-velocity motion (ch. 5), corrected.

The data that existed are error-free, so these variances bound from below any real system in
memory mode. ``var_c1`` is C1^2 (scatter of the mean velocity), ``C2`` = C^2 of the OU velocity.
"""

from __future__ import annotations

import math

from adaptnav.synthesis.closed_forms.result import ClosedForm, require_nonnegative, require_positive


def _ou_position(C2: float, beta: float, t: float) -> float:
    """(C^2/beta^2)(2 beta t - 3 + 4 e^{-beta t} - e^{-2 beta t}): position variance of the OU part
    extrapolated from exactly known s and u (5.14), (5.38)."""
    E = math.exp(-beta * t)
    return C2 / beta**2 * (2.0 * beta * t - 3.0 + 4.0 * E - E * E)


def memory_a_priori(C2: float, beta: float, t: float, var_c0: float = 0.0, var_c1: float = 0.0) -> ClosedForm:
    """Only a-priori data (5.3): D_s = C0^2 + C1^2 t^2 + (2 C^2/beta)[t - (1 - e^{-beta t})/beta],
    D_v = C1^2 + C^2."""
    require_positive(C2=C2, beta=beta)
    require_nonnegative(t=t, var_c0=var_c0, var_c1=var_c1)
    Ds = var_c0 + var_c1 * t * t + 2.0 * C2 / beta * (t + math.expm1(-beta * t) / beta)
    return ClosedForm(name="memory mode, a-priori data", equations="(5.3)-(5.5)", D_s=Ds, D_v=var_c1 + C2,
                      condition="no data", uses=(), invariant=True)


def memory_known_initial(C2: float, beta: float, t: float, var_c1: float) -> ClosedForm:
    """Exactly known s(0) and ds/dt(0) (5.10)-(5.14), with C1bar^2 = C1^2 + C^2:
    D_s = C1^2 C^2/C1bar^2 t^2
          + C^2/(beta^2 C1bar^2){2 C1^2[e^{-bt}(bt + 1) - 1] + C^2(2bt - 3 + 4e^{-bt} - e^{-2bt})},
    D_v = C^2/C1bar^2 [2 C1^2 (1 - e^{-bt}) + C^2 (1 - e^{-2bt})]; the weights (5.12) forget ds/dt(0)."""
    require_positive(C2=C2, beta=beta)
    require_nonnegative(t=t, var_c1=var_c1)
    Cb2 = var_c1 + C2
    E = math.exp(-beta * t)
    Ds = (var_c1 * C2 / Cb2 * t * t + 2.0 * var_c1 * C2 / (beta**2 * Cb2) * (E * (beta * t + 1.0) - 1.0)
          + C2 / Cb2 * _ou_position(C2, beta, t))
    Dv = C2 / Cb2 * (2.0 * var_c1 * (1.0 - E) + C2 * (1.0 - E * E))
    return ClosedForm(
        name="memory mode, exact s(0) and v(0)", equations="(5.10)-(5.20)", D_s=Ds, D_v=Dv,
        condition="exact initial conditions", corrected="(5.16): second-order terms", uses=(), invariant=True,
        values={"a_s": (var_c1 * beta * t - C2 * math.expm1(-beta * t)) / (beta * Cb2),
                "a_v": (var_c1 + C2 * E) / Cb2},
    )


def memory_known_history(C2: float, beta: float, dt: float, T: float = math.inf,
                         var_c1: float = 0.0) -> ClosedForm:
    """Path known exactly on (0, T), extrapolated by dt = t - T (5.35), corrected (5.37):
    P_c1 = 2 C1^2 C^2 / (C1^2 (2 + beta T) + 2 C^2) is the posterior variance of the mean velocity,
    D_s = P_c1 [dt - (1 - E)/beta]^2 + (C^2/beta^2)(2 beta dt - 3 + 4E - E^2),
    D_v = P_c1 (1 - E)^2 + C^2 (1 - E^2), E = e^{-beta dt}. T = inf gives (5.38) (corrected
    C^2/beta -> C^2/beta^2); for small dt, D_s ~ (2/3) C^2 beta dt^3 (5.39)."""
    require_positive(C2=C2, beta=beta)
    require_nonnegative(dt=dt, var_c1=var_c1)
    if not T >= 0.0:
        raise ValueError(f"T must be >= 0, got {T!r}")
    Pc1 = 0.0 if math.isinf(T) else 2.0 * var_c1 * C2 / (var_c1 * (2.0 + beta * T) + 2.0 * C2)
    E = math.exp(-beta * dt)
    Ds = Pc1 * (dt + math.expm1(-beta * dt) / beta) ** 2 + _ou_position(C2, beta, dt)
    Dv = Pc1 * (1.0 - E) ** 2 + C2 * (1.0 - E * E)
    return ClosedForm(
        name="memory mode, exact history", equations="(5.38)" if math.isinf(T) else "(5.35)-(5.37)",
        D_s=Ds, D_v=Dv, condition="path known exactly on (0, T)",
        corrected="(5.37): the P_c1 form (the print lacks beta T); (5.38): C^2/beta -> C^2/beta^2",
        uses=(), invariant=True, values={"P_c1": Pc1, "D_s_small_dt": 2.0 / 3.0 * C2 * beta * dt**3},
    )
