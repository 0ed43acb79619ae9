"""Test session settings: one BLAS thread, as the command line sets it (the estimator's matrices are
small; BLAS threads only contend)."""

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")
