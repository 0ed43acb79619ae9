"""Self-tuning (book sections 12.1-12.4): online estimation of the spectral parameters of the signal
and of every sensor's errors, and the retuning policy, behind the tuner seam (:mod:`.seam`)."""

from adaptnav.tuning.fixed import FixedParams
from adaptnav.tuning.seam import Observation, ParamProposal, Tuner

TUNERS = {"fixed": FixedParams}
"""Tuners by the name the configuration gives (``tuning = "fixed"``)."""

__all__ = ["TUNERS", "FixedParams", "Observation", "ParamProposal", "Tuner"]
