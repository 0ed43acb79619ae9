"""Self-tuning (book sections 12.1-12.4): online estimation of the spectral parameters of the signal
and of every sensor's errors, and the retuning policy, behind the tuner seam (:mod:`.seam`).

Tuners by name (``tuning = "..."`` in the configuration):

* ``fixed``: the configured parameters (or the priors of the sensor kinds), never changed;
* ``auto``: every parameter learned online from the auto- and cross-spectra of the channels, per axis,
  with standard errors (:mod:`.auto`; which estimator serves which situation: ``README.md``);
* ``two_level``: the book's low-cost two-level switch of a position meter's filter (12.13)-(12.14)
  (:mod:`.two_level`).
"""

from adaptnav.tuning.auto import AutoTuner
from adaptnav.tuning.fixed import FixedParams
from adaptnav.tuning.seam import Observation, ParamProposal, Tuner
from adaptnav.tuning.two_level import TwoLevelTuner

TUNERS = {"fixed": FixedParams, "auto": AutoTuner, "two_level": TwoLevelTuner}
"""Tuners by the name the configuration gives (``tuning = "fixed"``)."""

__all__ = ["TUNERS", "AutoTuner", "FixedParams", "Observation", "ParamProposal", "Tuner", "TwoLevelTuner"]
