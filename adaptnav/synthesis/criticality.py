"""Criticality: how much a steady-state filter loses when it is designed with wrong parameters (§3.9, §6.5).

The filter is designed (:func:`~adaptnav.synthesis.riccati.steady_state`) for the mistuned model
and run against the true one. Its error e = x - x^ obeys

    de = A_d e dt + (F - F_d - K_d (H - H_d)) x dt + dw - K_d dv,    A_d = F_d - K_d H_d,

so the true steady error covariance is the Lyapunov solution of the joint system of e and of the part
of x that the mismatch M = F - F_d - K_d (H - H_d) sees (the observable part of (F, M), which must be
stationary), with the true noise intensities (Q, R, S) (§3.9: D* of the design filter under actual
conditions). Directions the design cannot observe (dead-reckoning position) stay unbounded; the
variance of constants not learned is taken from the true model, as in the optimum.

For the single position meter the book's closed form (kappa^-3 + 3 kappa)/4 (§6.5) is attached.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.statespace import StateSpaceModel
from adaptnav.synthesis.closed_forms import kappa_squared, mistuning_ratio
from adaptnav.synthesis.reduction import Reduction, reduce_constants
from adaptnav.synthesis.riccati import SteadyState, steady_state
from adaptnav.synthesis.subspace import complement, touches, unobservable_subspace
from adaptnav.synthesis.system import continuous_system

DEFAULT_FACTORS: tuple[float, ...] = (0.1, 0.3, 3.0, 10.0)
"""Mistuning factors (design value / true value) of the criticality table."""


def mistuned_variances(true_model: StateSpaceModel, design_model: StateSpaceModel,
                       sensors: Sequence[str] | None = None) -> tuple[float, float]:
    """True steady (position, velocity) error variances of the filter designed on ``design_model``
    when the data follow ``true_model`` (the same states, other parameter values)."""
    true = reduce_constants(continuous_system(true_model, sensors))
    return mistuned_steady(steady_state(design_model, sensors), true)


def mistuned_steady(design: SteadyState, red: Reduction) -> tuple[float, float]:
    """:func:`mistuned_variances` of the design filter's steady state ``design`` against the reduced
    true system ``red`` (each can then be computed once for many pairs)."""
    true = red.core
    if true.states != design.states:
        raise ValueError(f"true and design models differ in structure: {true.states} vs {design.states}")
    Kd = design.K
    M = (true.F - design.system.F) - Kd @ (true.H - design.system.H)
    # quotient by the directions the design cannot observe (A_d-invariant), where the error is unbounded
    Wd = complement(design.unbounded, true.n)
    Ad = Wd.T @ design.A @ Wd
    Nm = unobservable_subspace(true.F, M)
    Wm = complement(Nm, true.n)
    Fq = Wm.T @ true.F @ Wm
    nq, ne = Wm.shape[1], Wd.shape[1]
    A = np.zeros((nq + ne, nq + ne))
    A[:nq, :nq] = Fq
    A[nq:, :nq] = Wd.T @ M @ Wm
    A[nq:, nq:] = Ad
    if nq and (np.linalg.eigvals(Fq).real >= 0.0).any():
        return math.inf, math.inf  # the mismatch feeds a non-stationary part of the motion into the error
    if (np.linalg.eigvals(Ad).real >= 0.0).any():
        return math.inf, math.inf
    Q, R, S = true.Q, true.R, true.S
    G = np.vstack([Wm.T @ np.hstack([np.eye(true.n), np.zeros_like(S)]),
                   Wd.T @ np.hstack([np.eye(true.n), -Kd])])
    noise = np.block([[Q, S], [S.T, R]])
    Sigma = solve_continuous_lyapunov(A, -(G @ noise @ G.T))
    Pe = Wd @ Sigma[nq:, nq:] @ Wd.T
    out = []
    for row, const in ((true.position, red.constant_s), (true.velocity, red.constant_v)):
        if touches(row, design.unbounded):
            out.append(math.inf)
        else:
            out.append(max(float(row @ Pe @ row), 0.0) + const)
    return out[0], out[1]


@dataclass(frozen=True)
class Mistuning:
    """One entry of the criticality table: ``parameter`` designed at ``factor`` times its true value."""

    parameter: str
    factor: float
    D_s: float
    D_s_opt: float
    D_v: float
    D_v_opt: float
    closed_form: float | None
    """The book's D/D_opt (kappa^-3 + 3 kappa)/4 where it applies (single position meter)."""

    @property
    def ratio(self) -> float:
        """D/D_opt of the position error (of the velocity error when the position is unbounded)."""
        if math.isinf(self.D_s_opt):
            return self.D_v / self.D_v_opt
        return self.D_s / self.D_s_opt

    @property
    def rms_growth(self) -> float:
        """Relative growth of the rms error, sqrt(D/D_opt) - 1."""
        return math.sqrt(self.ratio) - 1.0


def tunable_parameters(motion: MotionParams, sensors: Mapping[str, SensorParams]) -> tuple[str, ...]:
    """Parameters worth a criticality row: each sigma2, an OU bias's B2 and gamma, the motion's C2, beta
    (and A2, alpha for an acceleration model)."""
    names = []
    for name, p in sorted(sensors.items()):
        names.append(f"{name}.sigma2")
        if p.B2 > 0.0 and p.gamma > 0.0:
            names += [f"{name}.B2", f"{name}.gamma"]
    if motion.has_velocity_ou:
        names += ["C2", "beta"]
    if motion.has_acceleration and motion.A2 > 0.0:
        names += ["A2", "alpha"]
    return tuple(names)


def mistune(motion: MotionParams, sensors: Mapping[str, SensorParams], parameter: str,
            factor: float) -> tuple[MotionParams, dict[str, SensorParams]]:
    """The parameter sets with ``parameter`` ("C2", "beta", ... or "<sensor>.<field>") times ``factor``."""
    if not (math.isfinite(factor) and factor > 0.0):
        raise ValueError(f"mistuning factor must be a finite number > 0, got {factor!r}")
    out = dict(sensors)
    if "." in parameter:
        sensor, field = parameter.split(".", 1)
        if sensor not in sensors:
            raise ValueError(f"unknown sensor {sensor!r} in {parameter!r}")
        out[sensor] = sensors[sensor].replace(**{field: getattr(sensors[sensor], field) * factor})  # type: ignore[assignment]
        return motion, out
    return motion.replace(**{parameter: getattr(motion, parameter) * factor}), out  # type: ignore[return-value]


def criticality(motion: MotionParams, sensors: Mapping[str, SensorParams], parameter: str,
                factor: float) -> Mistuning:
    """The optimum for the true parameters against the filter designed with one parameter mistuned."""
    names = tuple(sorted(sensors))
    true_model = assemble(motion, sensors)
    opt = steady_state(true_model, names)
    dm, ds = mistune(motion, sensors, parameter, factor)
    D_s, D_v = mistuned_variances(true_model, assemble(dm, ds), names)
    book = _closed_form(motion, sensors, parameter, factor)
    return Mistuning(parameter, factor, D_s, opt.D_s, D_v, opt.D_v, book)


def criticality_table(motion: MotionParams, sensors: Mapping[str, SensorParams],
                      factors: Sequence[float] = DEFAULT_FACTORS) -> list[Mistuning]:
    """:func:`criticality` for every :func:`tunable_parameters` entry and every factor."""
    return [criticality(motion, sensors, p, f) for p in tunable_parameters(motion, sensors) for f in factors]


def _closed_form(
    motion: MotionParams, sensors: Mapping[str, SensorParams], parameter: str, factor: float
) -> float | None:
    if motion.kind != "stationary_velocity" or len(sensors) != 1:
        return None
    (name, p), = sensors.items()
    if p.kind != "position":
        return None
    f = {"C2": "f_C2", "beta": "f_beta", f"{name}.sigma2": "f_sigma2"}.get(parameter)
    return None if f is None else mistuning_ratio(kappa_squared(**{f: factor}))
