"""Automatic accuracy indication (book section 12.6): the predicted error variance published with
every estimate, behind the accuracy seam (:mod:`.seam`)."""

from adaptnav.accuracy.covariance import CovarianceIndicator
from adaptnav.accuracy.honest import HonestIndicator
from adaptnav.accuracy.seam import AccuracyIndicator, Indication

INDICATORS = {"covariance": CovarianceIndicator, "honest": HonestIndicator}
"""Accuracy indicators by the name the configuration gives (``accuracy = "covariance"``): ``covariance``
publishes the filters' own variances, ``honest`` folds in the parameters' uncertainty and the
self-check and adds the error budget and the tolerance forecast (:mod:`.honest`)."""

__all__ = ["INDICATORS", "AccuracyIndicator", "CovarianceIndicator", "HonestIndicator", "Indication"]
