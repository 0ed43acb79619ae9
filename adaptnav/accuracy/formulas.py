"""The book's accuracy-indicator formulas (section 12.6), for cheap answers and as test oracles.

* steady position meter (12.20): D = 2 (beta/2)^(1/4) C^(1/2) sigma^(3/2) + B^2, the fluctuation part
  and the systematic part;
* a filter tuned for sigma0 that meets sigma (12.21), corrected:
  D = 1/2 (beta/2)^(1/4) C^(1/2) sigma0^(3/2) (1 + 3 sigma^2/sigma0^2);
* dead reckoning (12.22): D = sigma^2 t + B^2 t^2 + C0^2, and with slowly varying parameters (12.23)
  D(t) = int_0^t sigma^2(tau) dtau + B_av^2 t^2 + C0^2: :class:`DeadReckoningClock` integrates a
  piecewise-constant sigma^2(t) exactly and solves D(t*) = sigma0^2 for the alarm time;
* memory mode after filtering (6.89), corrected and completed with the stored-velocity terms:
  D(dt) = P11 + 2 P12 dt + P22 dt^2 + 2/3 beta C^2 dt^3 + B^2, whose last motion term is (5.39).
"""

from __future__ import annotations

import math


def steady_position_variance(C2: float, beta: float, sigma2: float, B2: float = 0.0) -> tuple[float, float]:
    """(12.20): the fluctuation part 2 (beta/2)^(1/4) C^(1/2) sigma^(3/2) and the systematic part B^2
    of a position meter's steady-state error variance."""
    fluctuation = 2.0 * (beta / 2.0) ** 0.25 * C2**0.25 * sigma2**0.75
    return fluctuation, B2


def fixed_tuned_variance(C2: float, beta: float, sigma2: float, sigma2_tuned: float) -> float:
    """(12.21), corrected: the error variance of the filter (6.59) tuned for sigma0^2 = ``sigma2_tuned``
    when the noise intensity is ``sigma2``."""
    return 0.5 * (beta / 2.0) ** 0.25 * C2**0.25 * sigma2_tuned**0.75 * (1.0 + 3.0 * sigma2 / sigma2_tuned)


def dead_reckoning_variance(t: float, sigma2: float, B2: float, C0_2: float) -> float:
    """(12.22): D = sigma^2 t + B^2 t^2 + C0^2 after ``t`` seconds of dead reckoning."""
    return sigma2 * t + B2 * t * t + C0_2


def memory_variance(dt: float, P11: float, P12: float, P22: float, C2: float, beta: float, B2: float = 0.0) -> float:
    """(6.89), corrected: the position error variance ``dt`` seconds into memory mode, from the filter's
    position and velocity (co)variances when the data stopped; 2/3 beta C^2 dt^3 is (5.39)."""
    return P11 + 2.0 * P12 * dt + P22 * dt * dt + 2.0 / 3.0 * beta * C2 * dt**3 + B2


def _first_root(a: float, b: float, c: float) -> float | None:
    """The smallest root >= 0 of a x^2 + b x + c = 0 with c <= 0 (None when there is none)."""
    if a == 0.0:
        return -c / b if b > 0.0 else None
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return None
    q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
    roots = [r for r in (q / a, c / q if q != 0.0 else math.nan) if r >= 0.0]
    return min(roots) if roots else None


class DeadReckoningClock:
    """The dead-reckoning accuracy indicator (12.23): a clock started on entering dead reckoning.

    D(t) = C0^2 + int_{t0}^t sigma^2(tau) dtau + B_av^2 (t - t0)^2, where sigma^2 is measured in flight
    (:meth:`set_sigma2`, piecewise constant from then on) and B_av comes from averaged tests. With B_av
    independent of conditions it is the book's clockwork timer."""

    def __init__(self, t0: float, C0_2: float, sigma2: float, B2_av: float) -> None:
        self.t0 = t0
        self.C0_2 = C0_2
        self.B2_av = B2_av
        self._t = t0
        self._integral = 0.0
        self._sigma2 = sigma2

    def set_sigma2(self, t: float, sigma2: float) -> None:
        """sigma^2 changes at ``t`` (not before the last change)."""
        if t < self._t:
            raise ValueError("sigma2 changes must come in time order")
        self._integral += self._sigma2 * (t - self._t)
        self._t, self._sigma2 = t, sigma2

    def variance(self, t: float) -> float:
        """D(t) for t at or after the last change of sigma^2."""
        dt = t - self.t0
        return self.C0_2 + self._integral + self._sigma2 * (t - self._t) + self.B2_av * dt * dt

    def alarm_time(self, sigma0_2: float) -> float | None:
        """The time t* >= the last change when D(t*) = sigma0^2 with the current sigma^2 (the current
        time if D is already there; None if it never gets there)."""
        if self.variance(self._t) >= sigma0_2:
            return self._t
        # D(t) = a (t - t0)^2 + s (t - tl) + const: in x = t - tl, with d = tl - t0,
        # a x^2 + (2 a d + s) x + (a d^2 + C0^2 + I - sigma0^2) = 0.
        a, s, d = self.B2_av, self._sigma2, self._t - self.t0
        x = _first_root(a, 2.0 * a * d + s, a * d * d + self.C0_2 + self._integral - sigma0_2)
        return None if x is None else self._t + x
