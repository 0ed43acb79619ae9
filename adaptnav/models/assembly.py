"""Assemble the book's blocks into one state-space model per axis (docs/design.md, principle 2).

States of the motion block (2.35)-(2.44), theory ch05-08 section 0.3:

* ``s``   coordinate; its prior is c0 (variance ``var_c0``, diffuse when None);
* ``c1``  constant part of the velocity (``var_c1``, diffuse when None);
* ``u``   OU velocity, du = -beta u dt + dw, intensity 2 beta C2, stationary prior C2 (2.26)-(2.27);
* ``va``  velocity accumulated from acceleration (0 at the start), d va = (c2 + a) dt;
* ``c2``  constant acceleration (``var_c2``; absent when 0); ``a``  OU acceleration (A2, alpha) (2.28).

so that ds/dt = c1 + u + va and the velocity is c1 + u + va. Each sensor adds its error states:
``<sensor>.b`` the slow component (2.61) (a random constant when gamma = 0, (2.60)); for a gyro-inertial
accelerometer ``<sensor>.n4`` = g phi with d n4 = (d + eta) dt, ``<sensor>.d`` the constant drift rate
and ``<sensor>.eta`` its OU part (2.64)-(2.66), (2.75); and for every accelerometer the integrator
``<sensor>.zeta`` of its output over the current sample interval (see :mod:`.statespace`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.statespace import Measurement, StateSpaceModel


@dataclass
class _Builder:
    names: list[str] = field(default_factory=list)
    dyn: dict[tuple[str, str], float] = field(default_factory=dict)
    noise: dict[tuple[str, str], float] = field(default_factory=dict)
    prior: dict[str, float] = field(default_factory=dict)
    diffuse: set[str] = field(default_factory=set)

    def state(self, name: str, prior: float | None, rate: float = 0.0, intensity: float = 0.0) -> None:
        """Add a state with d name = -rate name dt + dw, E dw^2 = intensity dt; prior None is diffuse."""
        self.names.append(name)
        if rate:
            self.dyn[name, name] = -rate
        if intensity:
            self.noise[name, name] = intensity
        if prior is None:
            self.diffuse.add(name)
        else:
            self.prior[name] = prior

    def couple(self, dst: str, src: str, gain: float = 1.0) -> None:
        """d dst/dt gains ``gain * src``."""
        self.dyn[dst, src] = self.dyn.get((dst, src), 0.0) + gain

    def vector(self, coeffs: Mapping[str, float]) -> np.ndarray:
        v = np.zeros(len(self.names))
        for name, c in coeffs.items():
            v[self.names.index(name)] += c
        return v

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n = len(self.names)
        ix = {name: i for i, name in enumerate(self.names)}
        F = np.zeros((n, n))
        Qc = np.zeros((n, n))
        for (a, b), v in self.dyn.items():
            F[ix[a], ix[b]] = v
        for (a, b), v in self.noise.items():
            Qc[ix[a], ix[b]] = v
            Qc[ix[b], ix[a]] = v
        P0 = np.diag([self.prior.get(name, 0.0) for name in self.names])
        diffuse = np.array([name in self.diffuse for name in self.names], dtype=bool)
        return F, Qc, P0, diffuse


def _motion(b: _Builder, m: MotionParams) -> tuple[dict[str, float], dict[str, float], str | None]:
    """Motion states; returns the velocity row, the signal-acceleration row and the state whose
    process noise appears in s'' (the OU velocity's, theory ch05-08 section 4.2 note)."""
    b.state("s", m.var_c0)
    b.state("c1", m.var_c1)
    b.couple("s", "c1")
    velocity = {"c1": 1.0}
    accel: dict[str, float] = {}
    noisy = None
    if m.has_velocity_ou:
        b.state("u", m.C2, rate=m.beta, intensity=2.0 * m.beta * m.C2)
        b.couple("s", "u")
        velocity["u"] = 1.0
        accel["u"] = -m.beta
        noisy = "u"
    if m.has_acceleration:
        b.state("va", 0.0)
        b.couple("s", "va")
        velocity["va"] = 1.0
        if m.var_c2 != 0.0:
            b.state("c2", m.var_c2)
            b.couple("va", "c2")
            accel["c2"] = 1.0
        if m.A2 > 0.0:
            b.state("a", m.A2, rate=m.alpha, intensity=2.0 * m.alpha * m.A2)
            b.couple("va", "a")
            accel["a"] = 1.0
    return velocity, accel, noisy


def _error_states(b: _Builder, name: str, p: SensorParams) -> dict[str, float]:
    """Error states of one sensor; returns their contribution to the measurement row."""
    row: dict[str, float] = {}
    if p.B2 > 0.0:
        b.state(f"{name}.b", p.B2, rate=p.gamma, intensity=2.0 * p.gamma * p.B2)
        row[f"{name}.b"] = 1.0
    g = p.gyro
    if g is not None and (g.B0_2 > 0.0 or g.B1_2 > 0.0 or g.B2 > 0.0):
        n4 = f"{name}.n4"
        b.state(n4, g.B0_2)
        row[n4] = 1.0
        if g.B1_2 > 0.0:
            b.state(f"{name}.d", g.B1_2)
            b.couple(n4, f"{name}.d")
        if g.B2 > 0.0:
            b.state(f"{name}.eta", g.B2, rate=g.gamma, intensity=2.0 * g.gamma * g.B2)
            b.couple(n4, f"{name}.eta")
    return row


def assemble(motion: MotionParams, sensors: Mapping[str, SensorParams]) -> StateSpaceModel:
    """The state-space model of one axis observed by ``sensors`` (name -> error model), in name order."""
    b = _Builder()
    velocity, accel, noisy = _motion(b, motion)
    rows: dict[str, dict[str, float]] = {}
    for name in sorted(sensors):
        p = sensors[name]
        row = _error_states(b, name, p)
        if p.kind == "position":
            row["s"] = row.get("s", 0.0) + 1.0
        elif p.kind == "velocity":
            for k, v in velocity.items():
                row[k] = row.get(k, 0.0) + v
        else:
            for k, v in accel.items():
                row[k] = row.get(k, 0.0) + v
            if p.Omega:
                row["s"] = row.get("s", 0.0) + p.Omega**2
            b.state(f"{name}.zeta", 0.0)
            for k, v in row.items():
                b.couple(f"{name}.zeta", k, v)
        rows[name] = row
    # Integrator noise: d zeta = h_c x dt + g^T dW + dN, so it shares the OU velocity's noise, with
    # the motion and with every other accelerometer's integrator (they all sense the same dW).
    shared = b.noise.get((noisy, noisy), 0.0) if noisy else 0.0
    integrators = [f"{name}.zeta" for name in sorted(sensors) if sensors[name].kind == "acceleration"]
    for i, zeta in enumerate(integrators):
        b.noise[zeta, zeta] = shared + sensors[zeta[:-len(".zeta")]].sigma2
        if noisy and shared:
            b.noise[zeta, noisy] = shared
            for other in integrators[:i]:
                b.noise[zeta, other] = shared
    F, Qc, P0, diffuse = b.matrices()
    n = len(b.names)
    measurements: dict[str, Measurement] = {}
    for name in sorted(sensors):
        p = sensors[name]
        h_c = b.vector(rows[name])
        g = b.vector({noisy: 1.0}) if (p.kind == "acceleration" and noisy) else np.zeros(n)
        S_c = Qc @ g
        R_c = float(g @ Qc @ g) + p.sigma2
        if p.kind == "acceleration":
            zi = b.names.index(f"{name}.zeta")
            h = np.zeros(n)
            h[zi] = 1.0
            measurements[name] = Measurement(name, p.kind, h, 0.0, h_c, R_c, S_c, zi, p.period)
        else:
            measurements[name] = Measurement(name, p.kind, h_c, p.sigma2, h_c, R_c, S_c, None, p.period)
    return StateSpaceModel(
        states=tuple(b.names), F=F, Qc=Qc, P0=P0, diffuse=diffuse,
        position=b.vector({"s": 1.0}), velocity=b.vector(velocity), measurements=measurements,
    )
