"""Allan variance of adaptnav's sensor error model, exact for the way the sensor's samples are taken.

The error of one sensor axis (:class:`adaptnav.models.params.SensorParams`, book section 2.6) is a sum of
independent parts, so their Allan variances add:

* the white part n' of intensity ``sigma2`` (2.62) (unit^2 s; per sample at period dt, sigma2 / dt);
* the slow part n'' with correlation B2 exp(-gamma |u|) (2.61), an Ornstein-Uhlenbeck process; gamma = 0 is
  a random constant of variance B2 (2.60), which cancels in the Allan differences (AVAR 0);
* for a gyro-inertial accelerometer, n4 = g phi (2.74)-(2.75) with phi from (2.66): a random constant
  ``B0_2`` (cancels), a random ramp of slope variance ``B1_2`` (the constant drift rate omega0) and the
  integral of the OU drift rate (``B2`` = (g U)^2, ``gamma``), which beyond 1/gamma is a random walk of
  diffusion q = 2 B2 / gamma.

**The random walk.** SensorParams has no random-walk parameter of its own. Its OU (2.61) is a random walk
of diffusion 2 gamma B2 over tau << 1/gamma (its AVAR rises as (2/3) B2 gamma tau there), bounded beyond;
an unbounded random walk is only the gyro-inertial error n4, whose parameters (GyroDriftParams) are
configured, never learned, and not in a ParamReport.

**Allan variance from the variogram.** AVAR(tau) = 1/2 E[(ybar_2 - ybar_1)^2] for the means ybar_1, ybar_2
of y over two adjacent intervals of length tau (IEEE Std 952, 1293). ybar_2 - ybar_1 is a combination of
y with weights w that sum to zero, so E[(sum w y)^2] = -1/2 sum_ij w_i w_j D(t_i - t_j) needs only the
variogram D(u) = E[(y(t + u) - y(t))^2]: it holds for a random walk or a ramp as for a stationary process
(where D(u) = 2 (R(0) - R(u))).

* Point samples (position and velocity meters: the value at the sample time), period dt, tau = m dt:

      AVAR(m) = -(1 / (2 m^2)) sum_{k=1}^{2m-1} c_k D(k dt),  c_k = 2m - 3k (k < m), -(2m - k) (m <= k < 2m).

* Interval means (accelerometers: the integrator's output over the interval since the previous sample,
  the estimator's measurement model): m adjacent samples average y over tau = m dt, and

      AVAR(tau) = (1 / tau^2) [1/2 int_0^{2 tau} (2 tau - u) D(u) du - 2 int_0^tau (tau - u) D(u) du].

  With x = gamma tau, the parts give white sigma2 / tau; OU (B2 / x^2)(2x - 3 + 4 e^{-x} - e^{-2x}), whose
  limits are (2/3) B2 gamma tau (x -> 0) and 2 B2 / (gamma tau) (x -> infinity, white of intensity
  2 B2 / gamma, the spectrum (2.63) at zero frequency); a random walk of diffusion q: q tau / 3; a ramp
  of slope variance A: A tau^2 / 2; the integrated OU, D = D_walk(2 B2 / gamma) - D_OU(B2 / gamma^2):
  (B2 / gamma^2) (2x/3 - (2x - 3 + 4 e^{-x} - e^{-2x}) / x^2), which is B2 tau^2 / 2 for x -> 0 (a ramp)
  and (2 B2 / gamma) tau / 3 for x -> infinity (the random walk).

At m = 1 the OU's point samples give B2 (1 - e^{-gamma dt}) against (2/3) B2 gamma dt for interval means:
the two differ by 3/2 at the first octave when gamma dt is small, and approach each other as m grows (to
within the factor h coth h, h = gamma dt / 2, of the sampled spectrum at zero frequency).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from adaptnav.models.params import SensorParams

_SERIES_BELOW = 0.1
"""Below this x = gamma tau the OU shapes are summed from their series (the closed forms cancel)."""
_SERIES_TERMS = 14


def _shape_series(x: np.ndarray, first: int) -> np.ndarray:
    """sum_{n >= first} (-1)^n (4 - 2^n) x^{n-2} / n!: from n = 3 the OU shape (2x - 3 + 4e^{-x} - e^{-2x}) / x^2,
    and minus it from n = 4 (its n = 3 term is 2x/3)."""
    total = np.zeros_like(x)
    for n in range(first, first + _SERIES_TERMS):
        total += (-1) ** n * (4.0 - 2.0 ** n) * x ** (n - 2) / math.factorial(n)
    return total


def ou_shape(x: np.ndarray | float) -> np.ndarray:
    """(2x - 3 + 4 e^{-x} - e^{-2x}) / x^2: the OU's interval-mean AVAR per unit B2 at x = gamma tau."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    out = np.empty_like(x)
    small = x < _SERIES_BELOW
    out[small] = _shape_series(x[small], 3)
    xl = x[~small]
    out[~small] = (2.0 * xl - 3.0 + 4.0 * np.exp(-xl) - np.exp(-2.0 * xl)) / xl ** 2
    return out


def integrated_ou_shape(x: np.ndarray | float) -> np.ndarray:
    """2x/3 - :func:`ou_shape`: the integrated OU's interval-mean AVAR per unit B2 / gamma^2 at x = gamma tau."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    out = np.empty_like(x)
    small = x < _SERIES_BELOW
    out[small] = -_shape_series(x[small], 4)
    out[~small] = 2.0 * x[~small] / 3.0 - ou_shape(x[~small])
    return out


def _ramp_like(x: np.ndarray) -> np.ndarray:
    """x - 1 + e^{-x} (the integrated OU's variogram per unit 2 B2 / gamma^2), from its series where x is small."""
    out = x + np.expm1(-x)
    small = x < 1e-2
    xs = x[small]
    out[small] = xs ** 2 / 2.0 * (1.0 - xs / 3.0 * (1.0 - xs / 4.0 * (1.0 - xs / 5.0 * (1.0 - xs / 6.0))))
    return out


def point_weights(m: int) -> np.ndarray:
    """c_1 ... c_{2m-1} of the point-sample AVAR (module docstring)."""
    k = np.arange(1, 2 * m, dtype=float)
    return np.where(k < m, 2.0 * m - 3.0 * k, -(2.0 * m - k))


@dataclass(frozen=True)
class NoiseModel:
    """The error model of one sensor axis (2.59)-(2.62), (2.74)-(2.75), with the standard errors of the
    learned parameters (0: not estimated), and how its samples are taken (``means``: interval means, else
    point samples)."""

    sigma2: float
    B2: float = 0.0
    gamma: float = 0.0
    ramp2: float = 0.0
    """Gyro-inertial: slope variance B4(1)^2 = (g omega0)^2 of the random ramp."""
    drift2: float = 0.0
    """Gyro-inertial: B4^2 = (g U)^2 of the OU drift rate whose integral the error carries."""
    drift_gamma: float = 0.0
    means: bool = False
    sigma2_se: float = 0.0
    B2_se: float = 0.0
    gamma_se: float = 0.0

    @classmethod
    def from_params(cls, p: SensorParams, sigma2_se: float = 0.0, B2_se: float = 0.0,
                    gamma_se: float = 0.0) -> NoiseModel:
        """The model of a SensorParams (an accelerometer's samples are interval means)."""
        g = p.gyro
        return cls(p.sigma2, p.B2, p.gamma, g.B1_2 if g else 0.0, g.B2 if g else 0.0, g.gamma if g else 0.0,
                   p.kind == "acceleration", sigma2_se, B2_se, gamma_se)

    @property
    def random_walk(self) -> float:
        """Diffusion q (unit^2 / s) of the random walk the model turns into at tau >> 1/gamma of the drift
        rate (AVAR -> q tau / 3); 0 without gyro drift."""
        if self.drift2 == 0.0:
            return 0.0
        return math.inf if self.drift_gamma == 0.0 else 2.0 * self.drift2 / self.drift_gamma

    def variogram(self, u: np.ndarray) -> np.ndarray:
        """D(u) = E[(n(t + u) - n(t))^2] of the correlated parts (lags u > 0; the white part is left out)."""
        d = -2.0 * self.B2 * np.expm1(-self.gamma * u) + self.ramp2 * u ** 2
        if self.drift2 > 0.0:
            g = self.drift_gamma
            d = d + (self.drift2 * u ** 2 if g == 0.0 else 2.0 * self.drift2 / g ** 2 * _ramp_like(g * u))
        return d

    def _interval_avar(self, tau: np.ndarray) -> np.ndarray:
        out = self.sigma2 / tau + self.ramp2 * tau ** 2 / 2.0
        if self.B2 > 0.0 and self.gamma > 0.0:
            out = out + self.B2 * ou_shape(self.gamma * tau)
        if self.drift2 > 0.0:
            g = self.drift_gamma
            out = out + (self.drift2 * tau ** 2 / 2.0 if g == 0.0
                         else self.drift2 / g ** 2 * integrated_ou_shape(g * tau))
        return out

    def _point_avar(self, m: int, dt: float) -> float:
        white = self.sigma2 / (m * dt)
        if self.B2 == 0.0 and self.ramp2 == 0.0 and self.drift2 == 0.0:
            return white
        k = np.arange(1, 2 * m, dtype=float)
        return white - float(np.dot(point_weights(m), self.variogram(k * dt))) / (2.0 * m * m)

    def avar(self, m: Sequence[int] | np.ndarray, dt: float) -> np.ndarray:
        """Allan variance of the samples at period ``dt`` at tau = m dt."""
        ms = np.atleast_1d(np.asarray(m, dtype=int))
        if np.any(ms < 1):
            raise ValueError("averaging factors must be >= 1")
        if self.means:
            return self._interval_avar(ms * dt)
        return np.array([self._point_avar(int(k), dt) for k in ms])

    def adev(self, m: Sequence[int] | np.ndarray, dt: float) -> np.ndarray:
        return np.sqrt(self.avar(m, dt))

    def adev_se(self, m: Sequence[int] | np.ndarray, dt: float) -> np.ndarray:
        """Standard error of :meth:`adev` from those of the learned parameters (delta method, independent
        errors): AVAR is linear in sigma2 and B2; its derivative in gamma is a central difference."""
        unit = NoiseModel(0.0, means=self.means)
        var = (self.sigma2_se * replace(unit, sigma2=1.0).avar(m, dt)) ** 2
        if self.B2_se > 0.0:
            var = var + (self.B2_se * replace(unit, B2=1.0, gamma=self.gamma).avar(m, dt)) ** 2
        if self.gamma_se > 0.0 and self.B2 > 0.0:
            h = max(self.gamma, self.gamma_se) * 1e-4
            lo = max(self.gamma - h, 0.0)
            ou = replace(unit, B2=self.B2)
            slope = (replace(ou, gamma=self.gamma + h).avar(m, dt) - replace(ou, gamma=lo).avar(m, dt)) \
                / (self.gamma + h - lo)
            var = var + (self.gamma_se * slope) ** 2
        return np.sqrt(var) / (2.0 * np.maximum(self.adev(m, dt), 1e-300))

    def describe(self) -> str:
        """The parameters in one line, with their standard errors where estimated."""

        def pm(v: float, se: float) -> str:
            return f"{v:.4g}" + (f" +-{se:.2g}" if se > 0.0 else "")

        text = (f"sigma2 {pm(self.sigma2, self.sigma2_se)}, B2 {pm(self.B2, self.B2_se)}, "
                f"gamma {pm(self.gamma, self.gamma_se)}")
        if self.ramp2 > 0.0 or self.drift2 > 0.0:
            text += (f"; drift B1_2 {self.ramp2:.4g}, B2 {self.drift2:.4g}, gamma {self.drift_gamma:.4g} "
                     f"(random walk q {self.random_walk:.4g})")
        return text + ("; interval means" if self.means else "; point samples")
