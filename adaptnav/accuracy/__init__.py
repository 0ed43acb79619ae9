"""Automatic accuracy indication (book section 12.6): how honest the published variances are."""

from adaptnav.accuracy.metrics import Calibration, calibration

__all__ = ["Calibration", "calibration"]
