"""The value a closed form returns: the book's number, its equation, and whether it applies."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field


@dataclass(frozen=True)
class ClosedForm:
    """A closed-form result of the book, in its corrected version, with its validity condition.

    ``D_s`` and ``D_v`` are the position and velocity error variances (inf when the error grows
    without bound), ``T`` the time constant of the filter (3.139). ``uses`` names the channels the
    structure uses, in the roles of the function's arguments, and ``invariant`` tells whether it is
    invariant to the signal (4.28)."""

    name: str
    equations: str
    D_s: float
    D_v: float | None = None
    T: float | None = None
    condition: str = ""
    valid: bool = True
    corrected: str = ""
    """What differs from the printed formula (empty when the print is right)."""
    uses: tuple[str, ...] = ()
    invariant: bool | None = None
    values: Mapping[str, float] = field(default_factory=dict)
    """Auxiliary quantities (rho, nu, omega_0, kernel coefficients, ...)."""


def require_positive(**values: float) -> None:
    """Raise ValueError unless every value is a finite number > 0."""
    for name, v in values.items():
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")


def require_nonnegative(**values: float) -> None:
    """Raise ValueError unless every value is a finite number >= 0."""
    for name, v in values.items():
        if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")


def constant_bias(B2: float, var_c0: float | None) -> float:
    """The book's position term of a strictly constant bias: min(C0^2, B^2) (6.49)-(6.50), (6.62);
    B^2 when the start is unknown (diffuse c0)."""
    return B2 if var_c0 is None else min(B2, var_c0)


def slow_bias(B2: float, gamma: float, var_c0: float | None) -> float:
    """Position term of a slow bias: B^2 for an OU bias passed by K(0) = 1 (6.63), else (6.62)."""
    return B2 if gamma > 0.0 else constant_bias(B2, var_c0)
