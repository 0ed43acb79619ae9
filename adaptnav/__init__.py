"""adaptnav: a self-tuning navigation estimator after I. B. Chelpanov (1967).

The package is layered as the book is: signal and sensor-error models (ch. 2) in
:mod:`adaptnav.models`, optimal design (ch. 3-11) in :mod:`adaptnav.synthesis`, running
estimators in :mod:`adaptnav.filters`, the I/O-free estimator in :mod:`adaptnav.engine`, the
simulator in :mod:`adaptnav.sim` and the wire, recording and live transports in :mod:`adaptnav.io`.
"""

__version__ = "0.1.0"
