"""Yardsticks of docs/design.md, "How we measure": calibration of the predicted variance and efficiency.

* calibration = mean of err^2 / predicted variance (1.0 is honest) and the share of errors inside the
  predicted 2-sigma band (about 95.4 % for Gaussian errors);
* efficiency = MSE of the ideal filter / MSE of the filter under test, on the same run (<= 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TWO_SIGMA_COVERAGE = 0.9544997361036416
"""P(|N(0,1)| < 2)."""


@dataclass(frozen=True)
class Calibration:
    """Calibration of predicted variances against actual errors."""

    n: int
    nees: float
    """mean(err^2 / var): 1 when the predicted variance is honest."""
    inside_2sigma: float
    """share of |err| < 2 sqrt(var)."""
    rmse: float
    predicted_rms: float
    """sqrt(mean(var))."""


def calibration(errors: np.ndarray, variances: np.ndarray) -> Calibration:
    """Calibration of errors (any shape) against their predicted variances (same shape, > 0)."""
    e = np.asarray(errors, dtype=float).ravel()
    v = np.asarray(variances, dtype=float).ravel()
    if e.shape != v.shape or e.size == 0:
        raise ValueError("errors and variances must be non-empty and of the same shape")
    if not np.all(v > 0.0):
        raise ValueError("predicted variances must be positive")
    ratio = e * e / v
    return Calibration(
        n=e.size,
        nees=float(ratio.mean()),
        inside_2sigma=float((ratio < 4.0).mean()),
        rmse=float(np.sqrt(np.mean(e * e))),
        predicted_rms=float(np.sqrt(v.mean())),
    )


def efficiency(mse_ideal: float, mse: float) -> float:
    """MSE of the ideal filter over the MSE of the filter under test (1.0 is the limit)."""
    if mse <= 0.0:
        raise ValueError("MSE must be positive")
    return mse_ideal / mse
