"""Transfer functions of a steady-state filter, its cut-off and the invariance check (4.28).

The steady-state filter dx^/dt = A x^ + K y, A = F - K H, maps sensor i to an output row h through
K_i(s) = h (sI - A)^-1 K e_i, the book's parallel filters of Fig. 2.16 / 4.1. Polynomials come
from a minimal realisation (the controllable part of (A, K e_i), then its observable part from h),
so modes a path does not see cancel.

* Signal path of sensor i: H_i(s) K_i(s), with H_i the sensor's transfer from the coordinate
  (1, s, s^2 + Omega^2, (2.68)-(2.72)). The dominant path is the one that passes the signal at low
  frequency (largest |H_i K_i(0)|); its -3 dB frequency is the filter's cut-off and its natural
  frequency (geometric mean of the pole moduli) is the book's omega_0, e.g. sqrt(2) rho for (6.59),
  (6.69), and the Butterworth radius for the integrator chains (3.95).
* Invariance (4.28): the error transfer from the signal is E(s) = 1 - sum_i H_i(s) K_i(s); a filter
  invariant to the motion has E == 0 (the complementary structures (9.34), (10.10), (10.16), (10.51)).
  The residual reported is sup_omega |E(j omega)|: 1 - a for (9.29)-(9.31), so below 1/2 exactly in
  region 1 of §9.3 (9.32).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.optimize import brentq

from adaptnav.synthesis.riccati import SteadyState
from adaptnav.synthesis.subspace import complement, controllable_subspace, unobservable_subspace

Output = Literal["position", "velocity"]

_TRIM = 1e-10
"""Leading polynomial coefficients below this fraction of the largest are rounding noise."""


@dataclass(frozen=True, eq=False)
class TransferFunction:
    """num(s) / den(s), coefficients highest power first, den monic."""

    num: np.ndarray
    den: np.ndarray

    def __call__(self, s: complex | np.ndarray) -> complex | np.ndarray:
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def response(self, omega: float | np.ndarray) -> complex | np.ndarray:
        """Value at s = j omega."""
        return self(1j * np.asarray(omega))

    @property
    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    @property
    def dc_gain(self) -> float:
        """lim_{s -> 0} (inf when the path integrates, i.e. has a pole at 0)."""
        if _zero_roots(self.den):
            return math.inf
        return float(self.num[-1] / self.den[-1])

    def times(self, poly: tuple[float, ...] | np.ndarray) -> TransferFunction:
        """poly(s) * self, cancelling the factors s that poly shares with a pole at 0 (s * 1/s)."""
        p = np.asarray(poly, dtype=float)
        k = min(len(p) - len(np.trim_zeros(p, "b")), _zero_roots(self.den))
        return TransferFunction(np.polymul(p[: len(p) - k], self.num), self.den[: len(self.den) - k])

    @property
    def natural_frequency(self) -> float:
        """(prod |p_i|)^(1/n): the book's omega_0 of a Butterworth-type filter ((6.69), (3.95))."""
        p = self.poles
        if p.size == 0:
            return math.inf
        mod = np.abs(p)
        if (mod == 0.0).any():
            return 0.0
        return float(np.exp(np.log(mod).mean()))


def path(ss: SteadyState, sensor: str, output: Output = "position") -> TransferFunction:
    """K_i(s): from sensor ``sensor``'s signal to the position (or velocity) estimate."""
    i = ss.sensors.index(sensor)
    row = ss.system.position if output == "position" else ss.system.velocity
    return _minimal_tf(ss.A, ss.K[:, i], row)


def transfer_functions(ss: SteadyState, output: Output = "position") -> dict[str, TransferFunction]:
    """K_i(s) of every sensor to the chosen output."""
    return {name: path(ss, name, output) for name in ss.sensors}


def signal_path(ss: SteadyState, sensor: str) -> TransferFunction:
    """H_i(s) K_i(s): how the coordinate reaches the position estimate through sensor i."""
    return path(ss, sensor).times(ss.system.signal_paths[ss.sensors.index(sensor)])


def frequency_grid(ss: SteadyState, points: int = 2000) -> np.ndarray:
    """Log-spaced frequencies (rad/s) two decades beyond the filter's slowest and fastest poles."""
    mod = np.abs(ss.poles)
    mod = mod[mod > 0.0]
    lo, hi = (float(mod.min()), float(mod.max())) if mod.size else (1e-3, 1.0)
    return np.logspace(math.log10(lo) - 2.0, math.log10(hi) + 2.0, points)


def invariance_error(ss: SteadyState, omega: np.ndarray) -> np.ndarray:
    """E(j omega) = 1 - sum_i H_i(j omega) K_i(j omega) (4.28), evaluated on the state space."""
    A, K, h = ss.A, ss.K, ss.system.position
    n = A.shape[0]
    out = np.empty(len(omega), dtype=complex)
    for k, w in enumerate(omega):
        s = 1j * w
        Hs = np.array([np.polyval(p, s) for p in ss.system.signal_paths])
        out[k] = 1.0 - h @ np.linalg.solve(s * np.eye(n) - A, K @ Hs)
    return out


def invariance_residual(ss: SteadyState, omega: np.ndarray | None = None) -> float:
    """sup |1 - sum H_i K_i| over ``omega`` (default :func:`frequency_grid`): 0 for an invariant filter."""
    grid = frequency_grid(ss) if omega is None else omega
    return float(np.abs(invariance_error(ss, grid)).max())


def cutoff(tf: TransferFunction, omega: np.ndarray) -> float | None:
    """Lowest frequency where |tf| falls 3 dB below its DC gain (None if it never does on ``omega``)."""
    g0 = abs(tf.dc_gain)
    if g0 == 0.0 or math.isinf(g0):
        return None
    target = g0 / math.sqrt(2.0)
    mag = np.abs(tf.response(omega))
    below = np.nonzero(mag < target)[0]
    if below.size == 0 or below[0] == 0:
        return None
    j = int(below[0])

    def excess(logw: float) -> float:
        return float(abs(tf.response(10.0**logw))) - target

    return float(10.0 ** brentq(excess, math.log10(omega[j - 1]), math.log10(omega[j]), xtol=1e-12))


@dataclass(frozen=True)
class TransferSummary:
    """What the report prints about the filter's frequency response."""

    dominant: str
    """The sensor whose path carries the signal at low frequency."""
    cutoff: float | None
    """-3 dB frequency of the dominant signal path (rad/s)."""
    natural_frequency: float
    """The book's omega_0 of the dominant path (rad/s)."""
    time_constant: float
    """T = 1 / min |Re pole| (3.139) (s)."""
    invariance_residual: float
    """sup |1 - sum H_i K_i| (4.28)."""


def summarize(ss: SteadyState) -> TransferSummary:
    """Cut-off, omega_0, time constant and invariance residual of a steady-state filter."""
    grid = frequency_grid(ss)
    paths = {name: signal_path(ss, name) for name in ss.sensors}
    dominant = max(ss.sensors, key=lambda name: _finite_abs(paths[name].dc_gain))
    tf = paths[dominant]
    return TransferSummary(dominant, cutoff(tf, grid), tf.natural_frequency, ss.time_constant,
                           invariance_residual(ss, grid))


def _finite_abs(x: float) -> float:
    return abs(x) if math.isfinite(x) else -1.0


def _minimal_tf(A: np.ndarray, b: np.ndarray, h: np.ndarray) -> TransferFunction:
    """h (sI - A)^-1 b from the minimal realisation of (A, b, h)."""
    C = controllable_subspace(A, b[:, None])
    if C.shape[1] == 0:
        return TransferFunction(np.zeros(1), np.ones(1))
    Ac, bc, hc = C.T @ A @ C, C.T @ b, h @ C
    N = unobservable_subspace(Ac, hc[None, :])
    W = complement(N, Ac.shape[0])
    if W.shape[1] == 0:
        return TransferFunction(np.zeros(1), np.ones(1))
    Am, bm, hm = W.T @ Ac @ W, W.T @ bc, hc @ W
    # h (sI - A)^-1 b = [det(sI - A + b h) - det(sI - A)] / det(sI - A)
    den = np.real(np.poly(Am))
    num = np.real(np.poly(Am - np.outer(bm, hm))) - den
    return TransferFunction(_trim(num[1:]), den)


def _trim(c: np.ndarray) -> np.ndarray:
    big = np.abs(c).max(initial=0.0)
    if big == 0.0:
        return np.zeros(1)
    first = int(np.nonzero(np.abs(c) > _TRIM * big)[0][0])
    return c[first:].astype(float)


def _zero_roots(p: np.ndarray) -> int:
    """How many roots of p are at the origin (relative to its largest root)."""
    r = np.abs(np.roots(p))
    if r.size == 0:
        return 0
    big = float(r.max())
    return int(r.size if big == 0.0 else (r <= 1e-8 * big).sum())
