"""The classical continuous-time form of an assembled model, for a chosen set of sensors.

    dx = F x dt + dw,   y = H x + v,   E dw dw^T = Q dt,  E dv dv^T = R dt,  E dw dv^T = S dt,

the form of the Wiener-Kalman steady-state synthesis. It comes from
:meth:`StateSpaceModel.without_integrators`: each sensor's continuous row ``h_c``, noise intensity
``R_c`` and process/measurement cross-intensity ``S_c`` (an inertial accelerometer sees the motion's
own process noise in s'', theory ch05-08 section 4.2 note). Two accelerometers share that noise, so
R has off-diagonal terms g_i^T Q g_j, recovered exactly from S_i = Q g_i as S_i^T Q^+ S_j.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from adaptnav.models.statespace import StateSpaceModel


@dataclass(frozen=True, eq=False)
class ContinuousSystem:
    """One axis seen by ``sensors``: arrays over ``states`` (rows of H and columns of S per sensor)."""

    states: tuple[str, ...]
    sensors: tuple[str, ...]
    kinds: tuple[str, ...]
    F: np.ndarray
    Q: np.ndarray
    H: np.ndarray
    R: np.ndarray
    S: np.ndarray
    P0: np.ndarray
    """Prior variances of the states (diagonal of the assembled P0)."""
    diffuse: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    signal_paths: tuple[tuple[float, ...], ...]
    """Polynomial H_i(s) (highest power first) from the coordinate to sensor i's output (4.28):
    1 for a position meter, s for a velocity meter, s^2 + Omega^2 for an accelerometer (2.72)."""

    @property
    def n(self) -> int:
        return len(self.states)

    def without(self, states: Iterable[str]) -> ContinuousSystem:
        """The same system with some states deleted (their couplings and rows go with them)."""
        drop = set(states)
        keep = [i for i, name in enumerate(self.states) if name not in drop]
        ix = np.ix_(keep, keep)
        return ContinuousSystem(
            states=tuple(self.states[i] for i in keep), sensors=self.sensors, kinds=self.kinds,
            F=self.F[ix], Q=self.Q[ix], H=self.H[:, keep], R=self.R, S=self.S[keep],
            P0=self.P0[keep], diffuse=self.diffuse[keep], position=self.position[keep],
            velocity=self.velocity[keep], signal_paths=self.signal_paths,
        )

    def constant_states(self) -> tuple[str, ...]:
        """Random constants: no dynamics and no noise (c1, c2, constant biases (2.60), a constant drift)."""
        return tuple(
            name for i, name in enumerate(self.states)
            if not self.F[i].any() and not self.Q[i].any() and not self.S[i].any()
        )


def continuous_system(model: StateSpaceModel, sensors: Sequence[str] | None = None) -> ContinuousSystem:
    """The continuous form of ``model`` seen by ``sensors`` (default: all of its sensors).

    States that belong to sensors left out (``<name>.*``) are deleted, so a subset design is the
    design of the smaller sensor set itself."""
    m = model.without_integrators()
    names = tuple(sorted(m.measurements)) if sensors is None else tuple(sensors)
    if not names:
        raise ValueError("no sensors to design for")
    unknown = [s for s in names if s not in m.measurements]
    if unknown:
        raise ValueError(f"unknown sensors {unknown}; the model has {sorted(m.measurements)}")
    if len(set(names)) != len(names):
        raise ValueError(f"sensor listed twice in {list(names)}")
    others = [s for s in m.measurements if s not in names]
    keep = [i for i, st in enumerate(m.states) if not any(st.startswith(o + ".") for o in others)]
    meas = [m.measurements[s] for s in names]
    S = np.column_stack([ms.S_c[keep] for ms in meas])
    Qk = m.Qc[np.ix_(keep, keep)]
    Qpinv = np.linalg.pinv(Qk) if Qk.any() else np.zeros_like(Qk)
    R = S.T @ Qpinv @ S
    for i, ms in enumerate(meas):
        R[i, i] = ms.R_c
    s_index = m.states.index("s")
    paths = tuple(_signal_path(ms.kind, float(ms.h_c[s_index])) for ms in meas)
    return ContinuousSystem(
        states=tuple(m.states[i] for i in keep), sensors=names, kinds=tuple(ms.kind for ms in meas),
        F=m.F[np.ix_(keep, keep)], Q=Qk, H=np.vstack([ms.h_c[keep] for ms in meas]), R=R, S=S,
        P0=np.diag(m.P0)[keep].copy(), diffuse=m.diffuse[keep].copy(), position=m.position[keep],
        velocity=m.velocity[keep], signal_paths=paths,
    )


def _signal_path(kind: str, omega2: float) -> tuple[float, ...]:
    if kind == "position":
        return (1.0,)
    if kind == "velocity":
        return (1.0, 0.0)
    return (1.0, 0.0, omega2)
