"""Two accelerometers on one vehicle sense the same motion: their integrators (2.72) share its driving
noise, so the process noise is positive semi-definite and the exact filter stays so."""

import numpy as np

from adaptnav.models import MotionParams, SensorParams
from adaptnav.models.assembly import assemble


def test_two_accelerometers_integrators_share_the_motions_white_noise():
    C2, beta = 3.3, 0.6
    q = 2.0 * beta * C2  # the OU velocity's driving intensity (2.26)-(2.27)
    sensors = {"a": SensorParams(kind="acceleration", sigma2=5.7e-4, Omega=0.0),
               "b": SensorParams(kind="acceleration", sigma2=4.6e-5, Omega=0.0)}
    model = assemble(MotionParams(C2=C2, beta=beta), sensors)
    i, j = model.states.index("a.zeta"), model.states.index("b.zeta")
    assert np.isclose(model.Qc[i, j], q) and np.isclose(model.Qc[i, i], q + 5.7e-4)
    assert np.linalg.eigvalsh(model.Qc).min() > -1e-12 * q
    # the difference of the two integrators carries only the two sensors' own noises
    d = np.zeros(len(model.states))
    d[i], d[j] = 1.0, -1.0
    assert np.isclose(d @ model.Qc @ d, 5.7e-4 + 4.6e-5)
