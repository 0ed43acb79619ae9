"""Scoring estimates against known truth: the yardsticks of docs/design.md, "How we measure" (calibration,
efficiency) and the pairing of a run's estimates with its truth."""

from adaptnav.evaluation.metrics import Calibration, calibration, efficiency

__all__ = ["Calibration", "calibration", "efficiency"]
