"""Automatic accuracy indication (book section 12.6): the predicted error variance published with
every estimate, behind the accuracy seam (:mod:`.seam`)."""

from adaptnav.accuracy.covariance import CovarianceIndicator
from adaptnav.accuracy.seam import AccuracyIndicator, Indication

INDICATORS = {"covariance": CovarianceIndicator}
"""Accuracy indicators by the name the configuration gives (``accuracy = "covariance"``)."""

__all__ = ["INDICATORS", "AccuracyIndicator", "CovarianceIndicator", "Indication"]
