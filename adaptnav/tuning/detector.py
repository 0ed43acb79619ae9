"""The book's sensing chain for a position meter's noise level (§12.4, figs. 12.4-12.6): a wide-band
filter, a detector, a smoothing filter, and the conversion to the filter parameter.

* The wide-band filter Z(jw) = (jw)^2 / (jw + alpha0)^3 (12.7), discretised bilinearly (Tustin) at the
  sample period. For an input spectrum S(w) = 2 beta C^2 / w^4 + sigma^2 (the signal's conditional
  spectrum (6.58) plus the white noise) its output variance is
  D_y = 3 sigma^2 / (16 alpha0) (1 + 2 beta C^2 / (alpha0^4 sigma^2))   (12.9),
  so detuned upwards (12.10) the output is nearly pure noise.
* The detector: the square law gives the modern estimate sigma^2 = 16 alpha0 / 3 * mean(y^2)
  - 2 beta C^2 / alpha0^4, whatever the distribution; the book's law v = |y|^(1/2) (12.11) has, for a
  Gaussian y, the mean kappa D_y^(1/4) with kappa = 2^(1/4) Gamma(3/4) / sqrt(pi) = 0.8222, so that the
  smoothed output is directly the filter's time constant T = 1/rho (12.12, corrected):
  v = 0.55 kappa alpha0^(-1/4) beta^(1/4) C^(1/2) T, 0.55 = (3/32)^(1/4). Sampled, the bilinear map
  lowers the white gain 3 / (16 alpha0) (by 27 % at alpha0 T = 0.25): the chain uses its exact gain.
* The smoothing filter: an exponential average with a time constant much longer than 1/alpha0 and much
  shorter than the drift of sigma.

Per sample this is a third-order recursion and two averages (O(1), a few microseconds): the low-cost
estimator of the book's two-level switch (:mod:`.two_level`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import bilinear, lfilter

KAPPA_GAUSS = 2.0**0.25 * math.gamma(0.75) / math.sqrt(math.pi)
"""E|xi|^(1/2) of a standard normal xi: 0.8222 (§12.4)."""
CHAIN_CONSTANT = (3.0 / 32.0) ** 0.25
"""The 0.55 of (12.12)."""


def white_gain(alpha0: float) -> float:
    """D_y per unit sigma^2 of the continuous filter (12.7): 3 / (16 alpha0) (the first term of 12.9)."""
    return 3.0 / (16.0 * alpha0)


def output_variance(sigma2: float, alpha0: float, beta: float = 0.0, C2: float = 0.0,
                    gain: float | None = None) -> float:
    """D_y of (12.9) for the input spectrum 2 beta C^2 / w^4 + sigma^2; ``gain`` replaces 3 / (16 alpha0)
    (a sampled filter's exact white gain, :attr:`DetectorChain.gain`)."""
    g = white_gain(alpha0) if gain is None else gain
    return g * sigma2 + 3.0 * 2.0 * beta * C2 / (16.0 * alpha0**5)


def sigma2_from_variance(D_y: float, alpha0: float, beta: float = 0.0, C2: float = 0.0,
                         gain: float | None = None) -> float:
    """(12.9) solved for sigma^2."""
    g = white_gain(alpha0) if gain is None else gain
    return (D_y - 3.0 * 2.0 * beta * C2 / (16.0 * alpha0**5)) / g


def time_constant(mean_root: float, alpha0: float, beta: float, C2: float, kappa: float = KAPPA_GAUSS,
                  gain: float | None = None) -> float:
    """T = 1/rho from the smoothed |y|^(1/2) detector output (12.12, corrected: with alpha0^(-1/4)).

    mean_root = kappa (g sigma^2)^(1/4) with g = 3 / (16 alpha0), and T = sigma^(1/2) (beta/2)^(-1/4)
    C^(-1/2) (6.59), so T = mean_root / (0.55 kappa alpha0^(-1/4) beta^(1/4) C^(1/2)); a sampled
    filter's exact ``gain`` replaces g."""
    g = white_gain(alpha0) if gain is None else gain
    C_half = C2**0.25
    return mean_root / (kappa * g**0.25 * (beta / 2.0) ** 0.25 * C_half)


def wideband_coefficients(alpha0: float, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of Z(s) = s^2 / (s + alpha0)^3 (12.7) discretised by the bilinear transform."""
    a = np.poly([-alpha0, -alpha0, -alpha0])
    b = np.array([1.0, 0.0, 0.0])
    return bilinear(b, a, fs=1.0 / period)


def _sampled_gain(b: np.ndarray, a: np.ndarray, period: float) -> float:
    h = lfilter(b, a, np.r_[1.0, np.zeros(IMPULSE_SAMPLES - 1)])
    return float((h * h).sum() / period)


IMPULSE_SAMPLES = 1 << 16


class DetectorChain:
    """Wide-band filter (12.7), square-law and |y|^(1/2) detectors, exponential smoothing; one chain per
    axis of one position meter sampled every ``period`` seconds."""

    def __init__(self, alpha0: float, period: float, smoothing: float, axes: int = 1) -> None:
        self.alpha0 = alpha0
        self.period = period
        self.b, self.a = wideband_coefficients(alpha0, period)
        self.gain = _sampled_gain(self.b, self.a, period)
        """D_y per unit sigma^2 of the sampled filter: sum h_k^2 / period (the bilinear map compresses
        the high frequencies: 27 % below 3 / (16 alpha0) at alpha0 T = 0.25, 3 % at 0.02)."""
        self.forget = math.exp(-period / smoothing)
        self.settle = math.ceil(10.0 / (alpha0 * period))
        """Samples before the detector outputs count (the wide-band filter's transient)."""
        order = len(self.a) - 1
        self._x = [[0.0] * order for _ in range(axes)]
        self._y = [[0.0] * order for _ in range(axes)]
        self.seen = 0
        self.weight = 0.0
        self.weight2 = 0.0
        self.square = [0.0] * axes
        self.root = [0.0] * axes

    def step(self, value: tuple[float, ...] | list[float]) -> None:
        """One position sample (one value per axis); the input's white part must have variance
        sigma2 / period per sample."""
        b, a = self.b, self.a
        self.seen += 1
        counting = self.seen > self.settle
        f = self.forget
        if counting:
            self.weight = f * self.weight + 1.0
            self.weight2 = f * f * self.weight2 + 1.0
        for k, x in enumerate(value):
            xs, ys = self._x[k], self._y[k]
            y = (b[0] * x + b[1] * xs[0] + b[2] * xs[1] + b[3] * xs[2]
                 - a[1] * ys[0] - a[2] * ys[1] - a[3] * ys[2]) / a[0]
            xs[2], xs[1], xs[0] = xs[1], xs[0], x
            ys[2], ys[1], ys[0] = ys[1], ys[0], y
            if counting:
                self.square[k] = f * self.square[k] + y * y
                self.root[k] = f * self.root[k] + math.sqrt(abs(y))

    def variance(self, axis: int = 0) -> float | None:
        """The smoothed mean of y^2 (an estimate of D_y), None while settling."""
        return self.square[axis] / self.weight if self.weight > 0.0 else None

    def mean_root(self, axis: int = 0) -> float | None:
        """The smoothed mean of |y|^(1/2), None while settling."""
        return self.root[axis] / self.weight if self.weight > 0.0 else None

    def sigma2(self, axis: int = 0, beta: float = 0.0, C2: float = 0.0) -> float | None:
        """The white intensity from the square-law detector and (12.9)."""
        D = self.variance(axis)
        return None if D is None else sigma2_from_variance(D, self.alpha0, beta, C2, self.gain)

    def sigma2_se(self, axis: int = 0) -> float | None:
        """Standard error of :meth:`sigma2` (Gaussian output: Var y^2 = 2 D_y^2, over the effective
        number of independent squared outputs)."""
        D = self.variance(axis)
        n = self.effective_samples()
        if D is None or n <= 0.0:
            return None
        return D / self.gain * math.sqrt(2.0 / n)

    def effective_samples(self) -> float:
        """Effectively independent squared outputs behind the average (:data:`CORRELATION_SAMPLES`;
        the forgetting leaves (sum w)^2 / sum w^2 samples)."""
        if self.weight2 <= 0.0:
            return 0.0
        n = self.weight * self.weight / self.weight2
        return n / max(1.0, CORRELATION_SAMPLES / (self.alpha0 * self.period))

    def snapshot(self) -> dict:
        return {"x": self._x, "y": self._y, "seen": self.seen, "weight": self.weight, "weight2": self.weight2,
                "square": self.square, "root": self.root}

    def restore(self, snap: dict) -> None:
        self._x = [list(v) for v in snap["x"]]
        self._y = [list(v) for v in snap["y"]]
        self.seen = int(snap["seen"])
        self.weight, self.weight2 = float(snap["weight"]), float(snap["weight2"])
        self.square, self.root = list(snap["square"]), list(snap["root"])


CORRELATION_SAMPLES = 0.389
"""The integrated autocorrelation time of y^2, in units of 1/alpha0, for white input through Z (12.7):
int rho_y(tau)^2 dtau = 0.389 / alpha0 (two-sided; numerically from the impulse response). The mean of
y^2 over a record of length L then has variance 2 D_y^2 x 0.389 / (alpha0 L)."""
