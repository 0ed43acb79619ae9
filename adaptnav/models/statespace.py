"""The assembled continuous-time model of one axis, as plain arrays.

dx = F x dt + dW with E[dW dW^T] = Qc dt (continuous intensities, docs/design.md, principle 5). Each sensor
contributes a :class:`Measurement`. Point sensors (position, velocity meters) are sampled as
z_k = h x(t_k) + v_k with Var v_k = sigma2/dt (white intensity sigma2 averaged over the sample period).
An inertial accelerometer measures x = s'' + Omega^2 s + n (2.72), whose s'' contains the motion's own
process noise: its output is modelled exactly as the average over the sample interval of
h_c x + g^T w + n, through an integrator state zeta that is reset at every sample
(``integrator`` is then its index). ``h_c``, ``R_c`` and ``S_c`` give the classical continuous-time
form y = h_c x + v, E[v v] = R_c, E[w v] = S_c, with correlated process/measurement noise, used by
the steady-state synthesis (theory ch05-08 section 4.2 note).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class Measurement:
    """How one sensor sees the state of one axis.

    ``sigma2`` is the white intensity of the sampled measurement noise (per-sample variance
    sigma2/dt): the sensor's own for a point sensor, 0 for an integrated one (its noise lives in the
    integrator state), and R_c in the continuous view of :meth:`StateSpaceModel.without_integrators`.
    """

    sensor: str
    kind: str
    h: np.ndarray
    sigma2: float
    h_c: np.ndarray
    R_c: float
    S_c: np.ndarray
    integrator: int | None = None
    period: float | None = None

    @property
    def integrated(self) -> bool:
        return self.integrator is not None


@dataclass(frozen=True, eq=False)
class StateSpaceModel:
    """One axis: states, dynamics, noise intensities, priors and the sensors' measurement rows."""

    states: tuple[str, ...]
    F: np.ndarray
    Qc: np.ndarray
    P0: np.ndarray
    diffuse: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    measurements: Mapping[str, Measurement] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.states)

    def index(self, name: str) -> int:
        return self.states.index(name)

    def without_integrators(self) -> StateSpaceModel:
        """The same model with the accelerometer integrator states removed (for steady-state synthesis)."""
        keep = [i for i, name in enumerate(self.states) if not name.endswith(".zeta")]
        ix = np.ix_(keep, keep)
        measurements = {
            name: Measurement(m.sensor, m.kind, m.h_c[keep], m.R_c, m.h_c[keep], m.R_c, m.S_c[keep], None, m.period)
            for name, m in self.measurements.items()
        }
        return StateSpaceModel(
            states=tuple(self.states[i] for i in keep),
            F=self.F[ix], Qc=self.Qc[ix], P0=self.P0[ix], diffuse=self.diffuse[keep],
            position=self.position[keep], velocity=self.velocity[keep], measurements=measurements,
        )
