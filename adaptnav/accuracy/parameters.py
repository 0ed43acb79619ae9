"""The parameters a filter's error covariance depends on, and the derivatives of its model in each.

The error covariance P of a filter is a function of the spectral parameters of its model. Two kinds
matter for the accuracy indication:

* *intensities* (C^2, A^2, the sensors' sigma^2 and B^2, the gyro drift variances, the finite prior
  variances of the constants): Q, R and P0 are linear in them, so P is homogeneous of degree one in
  all of them together (scale them all by k and every gain stays, P scales by k). By Euler's theorem
  P = sum_j theta_j dP/dtheta_j: the terms are the error budget, one part per noise source, exactly
  (the fluctuation part and the "systematic" part of (12.20)-(12.23));
* *rates* (beta, alpha, gamma): they shape the correlation functions; only their standard errors
  enter, through dP/dtheta.

:func:`parameters` lists them for one axis's model with the derivatives of (F, Qc, P0, sigma2), by
central differences of :func:`~adaptnav.models.assembly.assemble` (exact for the intensities, which
enter linearly). :class:`StepDerivatives` gives the exact (Van Loan) discretisation of a step and its
derivatives, each step length computed once.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from adaptnav.filters.discretize import SharedTables, StepTable, model_key, read_only, van_loan
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import MOTION
from adaptnav.models.statespace import StateSpaceModel

FLUCTUATION = "fluctuation"
"""Budget part of the white noises and of the motion's own random part (first term of (12.20))."""
SYSTEMATIC = "systematic"
"""Budget part of the sensors' slow errors B^2 (second term of (12.20), B^2 t^2 of (12.22))."""
INITIAL = "initial"
"""Budget part of the finite prior variances of the constants (C0^2 of (12.22))."""
RATE = "rate"
"""A rate parameter: no budget part, only its standard error counts."""

_RELATIVE_STEP = 1e-4


@dataclass(frozen=True, eq=False)
class Parameter:
    """One parameter of one axis's model and the derivatives of the model in it."""

    owner: str
    """``motion`` or a sensor name (the ParamState key owner)."""
    name: str
    """The parameter's name (``sigma2``, ``B2``, ``gamma``, ``C2``, ``beta``, ``var_c0``, ``gyro.B2``...)."""
    value: float
    part: str
    """:data:`FLUCTUATION`, :data:`SYSTEMATIC`, :data:`INITIAL` or :data:`RATE`."""
    dF: np.ndarray
    dQc: np.ndarray
    dP0: np.ndarray
    dsigma2: Mapping[str, float]
    """d sigma2 / d theta of each point sensor's sampled noise (per-sample variance sigma2/interval)."""

    @property
    def key(self) -> tuple[str, str]:
        return self.owner, self.name

    @property
    def intensity(self) -> bool:
        return self.part != RATE


def _with(motion: MotionParams, sensors: Mapping[str, SensorParams], owner: str, name: str,
          value: float) -> tuple[MotionParams, dict[str, SensorParams]]:
    sensors = dict(sensors)
    if owner == MOTION:
        return motion.replace(**{name: value}), sensors  # type: ignore[return-value]
    p = sensors[owner]
    if name.startswith("gyro."):
        assert p.gyro is not None
        sensors[owner] = p.replace(gyro=p.gyro.replace(**{name[5:]: value}))  # type: ignore[assignment]
    else:
        sensors[owner] = p.replace(**{name: value})  # type: ignore[assignment]
    return motion, sensors


def _candidates(motion: MotionParams, sensors: Mapping[str, SensorParams]) -> list[tuple[str, str, float, str]]:
    """(owner, name, value, part) of every parameter the model of this axis has."""
    out: list[tuple[str, str, float, str]] = []
    if motion.has_velocity_ou:
        out += [(MOTION, "C2", motion.C2, FLUCTUATION), (MOTION, "beta", motion.beta, RATE)]
    if motion.has_acceleration and motion.A2 > 0.0:
        out += [(MOTION, "A2", motion.A2, FLUCTUATION), (MOTION, "alpha", motion.alpha, RATE)]
    for name in ("var_c0", "var_c1") + (("var_c2",) if motion.has_acceleration else ()):
        v = getattr(motion, name)
        if v is not None and v > 0.0:
            out.append((MOTION, name, v, INITIAL))
    for sensor in sorted(sensors):
        p = sensors[sensor]
        out.append((sensor, "sigma2", p.sigma2, FLUCTUATION))
        if p.B2 > 0.0:
            out += [(sensor, "B2", p.B2, SYSTEMATIC), (sensor, "gamma", p.gamma, RATE)]
        g = p.gyro
        if g is not None:
            for name in ("B0_2", "B1_2", "B2"):
                if getattr(g, name) > 0.0:
                    out.append((sensor, f"gyro.{name}", getattr(g, name), SYSTEMATIC))
            if g.B2 > 0.0:
                out.append((sensor, "gyro.gamma", g.gamma, RATE))
    return out


def parameters(model: StateSpaceModel, motion: MotionParams, sensors: Mapping[str, SensorParams],
               rates: Sequence[tuple[str, str]] = ()) -> list[Parameter]:
    """Every intensity of the model of ``motion`` seen by ``sensors``, and the rate parameters listed
    in ``rates`` (those with a standard error), with the derivatives of ``model`` in each."""
    wanted = set(rates)
    out = []
    for owner, name, value, part in _candidates(motion, sensors):
        if part == RATE and (owner, name) not in wanted:
            continue
        h = abs(value) * _RELATIVE_STEP if value != 0.0 else _RELATIVE_STEP
        lo_value = value - h if value - h > 0.0 else value
        hi_value = value + h
        hi = assemble(*_with(motion, sensors, owner, name, hi_value))
        lo = model if lo_value == value else assemble(*_with(motion, sensors, owner, name, lo_value))
        if hi.states != model.states or lo.states != model.states:
            continue
        span = hi_value - lo_value
        dsigma2 = {s: (hi.measurements[s].sigma2 - lo.measurements[s].sigma2) / span for s in model.measurements}
        out.append(Parameter(owner, name, value, part, (hi.F - lo.F) / span, (hi.Qc - lo.Qc) / span,
                             (hi.P0 - lo.P0) / span, dsigma2))
    return out


DerivedStep = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""(Phi, Qd, dPhi of the rates (r, n, n), dQd of all parameters (p, n, n)) of one step."""

_DERIVED: SharedTables[StepTable] = SharedTables()
"""Tables of the steps and their derivatives, by the content of the model and of the parameters'
derivatives (a filter rebuilt after a retune that left F and Qc as they were finds its table)."""


class StepDerivatives:
    """Phi, Qd of a step and their derivatives in each parameter, per step length, through a
    :class:`~adaptnav.filters.discretize.StepTable` (each exponential computed once; a length not seen
    before is composed of tabulated ones by the product rule of the semigroup law).

    For an intensity, Phi does not depend on it and Qd is linear in Qc: dQd = Qd(F, dQc). For a rate,
    both follow from central differences of the exact step."""

    def __init__(self, model: StateSpaceModel, params: Sequence[Parameter], size: int = 256) -> None:
        self.F, self.Qc = model.F, model.Qc
        self.params = tuple(params)
        self.rates = np.array([i for i, p in enumerate(self.params) if not p.intensity], dtype=int)
        key = model_key(self.F, self.Qc, *(a for p in self.params for a in (p.dF, p.dQc, np.array(p.value))),
                        self.rates)
        self._table: StepTable[DerivedStep, tuple[np.ndarray, ...]] = _DERIVED.get(
            key, lambda: StepTable(self._exact, self._compose, self._finish, size))

    def step(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(Phi, Phi^T, Qd, dPhi of the rates (r, n, n), dQd of all parameters (p, n, n))."""
        return self._table.get(round(dt * 1e9))

    def _exact(self, key: int) -> DerivedStep:
        dt = key * 1e-9
        n = self.F.shape[0]
        Phi, Qd = van_loan(self.F, self.Qc, dt)
        dQd = np.zeros((len(self.params), n, n))
        dPhi = np.zeros((len(self.rates), n, n))
        k = 0
        for j, p in enumerate(self.params):
            if p.intensity:
                dQd[j] = van_loan(self.F, p.dQc, dt)[1]
                continue
            h = abs(p.value) * _RELATIVE_STEP if p.value != 0.0 else _RELATIVE_STEP
            Phi_hi, Qd_hi = van_loan(self.F + h * p.dF, self.Qc + h * p.dQc, dt)
            Phi_lo, Qd_lo = van_loan(self.F - h * p.dF, self.Qc - h * p.dQc, dt)
            dPhi[k] = (Phi_hi - Phi_lo) / (2.0 * h)
            dQd[j] = (Qd_hi - Qd_lo) / (2.0 * h)
            k += 1
        return Phi, Qd, dPhi, dQd

    def _compose(self, first: DerivedStep, second: DerivedStep) -> DerivedStep:
        """``first`` then ``second`` by the product rule: Phi = Phi2 Phi1, dPhi = dPhi2 Phi1 + Phi2 dPhi1,
        Qd = Phi2 Qd1 Phi2' + Qd2 and dQd = Phi2 dQd1 Phi2' + dQd2 (+ dPhi2 Qd1 Phi2' + its transpose
        for a rate)."""
        Phi1, Qd1, dPhi1, dQd1 = first
        Phi2, Qd2, dPhi2, dQd2 = second
        dQd = Phi2 @ dQd1 @ Phi2.T + dQd2
        Qd1_Phi2T = Qd1 @ Phi2.T
        if len(self.rates):
            cross = dPhi2 @ Qd1_Phi2T
            dQd[self.rates] += cross + cross.transpose(0, 2, 1)
        return Phi2 @ Phi1, Phi2 @ Qd1_Phi2T + Qd2, dPhi2 @ Phi1 + Phi2 @ dPhi1, dQd

    @staticmethod
    def _finish(step: DerivedStep) -> tuple[np.ndarray, ...]:
        Phi, Qd, dPhi, dQd = step
        return read_only(Phi.copy(), np.ascontiguousarray(Phi.T), 0.5 * (Qd + Qd.T), dPhi.copy(), dQd.copy())
