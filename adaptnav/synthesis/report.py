"""The steady-state synthesis report for a sensor set (``adaptnav design``).

The report prints the
parameters, the optimal steady-state filter (gains, variances, poles, time constant), its
transfer-function summary, the book's closed form for the set with its condition and its distance
from the Riccati value, the optimal structure and the loss of every alternative, and a criticality
table.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TextIO

import numpy as np

from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.synthesis.criticality import Mistuning
from adaptnav.synthesis.regions import INVARIANT_RESIDUAL, USED_LOSS, StructureAnalysis
from adaptnav.synthesis.riccati import SteadyState
from adaptnav.synthesis.transfer import summarize, transfer_functions


def write_report(out: TextIO, motion: MotionParams, sensors: Mapping[str, SensorParams], source: str,
                 analysis: StructureAnalysis, table: Sequence[Mistuning], factors: Sequence[float]) -> None:
    """The whole report, section by section."""
    sections = [
        _header(motion, sensors, source),
        _steady_state(analysis.optimum),
        _transfer(analysis.optimum),
        _book(analysis),
        _structure(analysis),
        _criticality(table, factors),
    ]
    out.write("\n\n".join(sections) + "\n")


def _g(x: float) -> str:
    return "unbounded" if math.isinf(x) else f"{x:.6g}"


_SQUARED = {"m": "m²", "m/s": "m²/s²"}
"""A variance's unit from its quantity's."""


def _var(label: str, D: float, unit: str, extra: str = "") -> str:
    if math.isinf(D):
        return f"  {label} = unbounded{extra}"
    return f"  {label} = {D:.6g} {_SQUARED[unit]}  (rms {math.sqrt(D):.6g} {unit}){extra}"


def _prior(v: float | None) -> str:
    return "diffuse" if v is None else f"{v:g}"


def _header(motion: MotionParams, sensors: Mapping[str, SensorParams], source: str) -> str:
    m = motion
    lines = [
        "adaptnav design: steady-state optimal filter (Chelpanov 1967)",
        f"source: {source}",
        "",
        f"motion: {m.kind}  C2={m.C2:g} (C={math.sqrt(m.C2):.4g} m/s)  beta={m.beta:g} 1/s"
        + (f"  A2={m.A2:g}  alpha={m.alpha:g} 1/s" if m.has_acceleration else "")
        + f"  var_c0={_prior(m.var_c0)}  var_c1={_prior(m.var_c1)}",
        "sensors:",
    ]
    for name, p in sorted(sensors.items()):
        extra = f"  Omega={p.Omega:.6g}" if p.kind == "acceleration" else ""
        if p.gyro is not None:
            g = p.gyro
            extra += f"  gyro: B0_2={g.B0_2:g} B1_2={g.B1_2:g} B2={g.B2:g} gamma={g.gamma:g}"
        lines.append(f"  {name:<14} {p.kind:<13} sigma2={p.sigma2:g}  B2={p.B2:g}  gamma={p.gamma:g}{extra}")
    return "\n".join(lines)


def _steady_state(ss: SteadyState) -> str:
    c = ss.constants
    lines = ["steady state (Riccati, all sensors)", f"  filter states: {', '.join(ss.states)}"]
    if c.learned:
        lines.append(f"  constants learned and removed: {', '.join(c.learned)}")
    if c.unlearned:
        lines.append(f"  constants not learned: {', '.join(c.unlearned)} (add {_g(c.constant_s)} m² to the "
                     f"position, {_g(c.constant_v)} to the velocity variance, (6.49)-(6.50))")
    lines.append("  gains K (state x sensor):")
    lines.append("    " + f"{'':<12}" + "".join(f"{s:>14}" for s in ss.sensors))
    for i, st in enumerate(ss.states):
        lines.append("    " + f"{st:<12}" + "".join(f"{ss.K[i, j]:>14.6g}" for j in range(len(ss.sensors))))
    growth = ss.growth_s
    extra = f" (grows by {growth:.6g} m²/s, dead reckoning (8.22))" if growth is not None else ""
    lines.append(_var("position variance D_s", ss.D_s, "m", extra))
    lines.append(_var("velocity variance D_v", ss.D_v, "m/s"))
    poles = sorted(ss.poles, key=lambda z: (abs(z.real), z.imag))
    lines.append("  poles: " + ", ".join(_complex(p) for p in poles))
    lines.append(f"  time constant T = 1/min|Re pole| = {_g(ss.time_constant)} s (3.139)")
    return "\n".join(lines)


def _complex(z: complex) -> str:
    if abs(z.imag) <= 1e-12 * max(abs(z), 1e-300):
        return f"{z.real:.6g}"
    return f"{z.real:.6g}{z.imag:+.6g}j"


def _poly(c: np.ndarray) -> str:
    n = len(c) - 1
    terms = []
    for k, a in enumerate(c):
        p = n - k
        s = "" if p == 0 else ("s" if p == 1 else f"s^{p}")
        terms.append(f"{a:.6g}" + (f" {s}" if s else ""))
    return " + ".join(terms).replace("+ -", "- ")


def _transfer(ss: SteadyState) -> str:
    lines = ["transfer functions to the position estimate, K_i(s) = num/den"]
    for name, tf in transfer_functions(ss).items():
        lines.append(f"  {name}: ({_poly(tf.num)}) / ({_poly(tf.den)})")
    summ = summarize(ss)
    cut = "none (the signal path does not roll off)" if summ.cutoff is None else f"{summ.cutoff:.6g} rad/s"
    lines += [
        f"  dominant signal path: {summ.dominant}; cut-off (-3 dB) {cut}; "
        f"omega_0 {summ.natural_frequency:.6g} rad/s",
        f"  time constant T = {_g(summ.time_constant)} s",
        f"  invariance residual sup|1 - sum H_i K_i| = {summ.invariance_residual:.4g} (4.28): "
        + ("invariant to the motion" if summ.invariance_residual < INVARIANT_RESIDUAL else "not invariant"),
    ]
    return "\n".join(lines)


def _book(a: StructureAnalysis) -> str:
    b = a.book
    if b is None:
        return "book closed form: none for this sensor set and motion model"
    lines = [f"book closed form: {b.name} {b.equations}",
             f"  condition: {b.condition} [{'holds' if b.valid else 'does NOT hold'}]"]
    if b.corrected:
        lines.append(f"  corrected from the print: {b.corrected}")
    lines.append(_var("D_s", b.D_s, "m"))
    if b.D_v is not None:
        lines.append(_var("D_v", b.D_v, "m/s"))
    if b.T is not None:
        lines.append(f"  T = {_g(b.T)} s")
    gap = a.book_gap
    if gap is not None:
        lines.append(f"  book / Riccati: D ratio {gap:.4f} (rms {100.0 * (math.sqrt(gap) - 1.0):+.2f}%)")
    return "\n".join(lines)


def _structure(a: StructureAnalysis) -> str:
    lines = ["optimal structure"]
    if a.book is not None:
        inv = "invariant" if a.book.invariant else "not invariant"
        lines.append(f"  book region: uses {' + '.join(a.book_uses) or 'none'}, {inv} to the signal")
    inv = "invariant" if a.invariant else "not invariant"
    lines.append(f"  Riccati: uses {' + '.join(a.used) or 'none'} (dropping a sensor costs > "
                 f"{100 * USED_LOSS:g}% rms); {inv} (residual {a.invariance_residual:.4g}, "
                 f"threshold {INVARIANT_RESIDUAL:g})")
    best = a.best_single
    lines.append(f"  best single sensor: {best.sensors[0]} (D_s {_g(best.D_s)} m², "
                 f"rms loss x{_g(best.loss)})")
    if a.alternatives:
        lines.append("  alternatives (rms loss alpha = sqrt(D_s / D_s,opt), (9.43)):")
        for alt in a.alternatives:
            name = " + ".join(alt.sensors)
            lines.append(f"    {name:<32} D_s {_g(alt.D_s):>12} m²   alpha {_g(alt.loss)}")
    return "\n".join(lines)


def _criticality(table: Sequence[Mistuning], factors: Sequence[float]) -> str:
    lines = ["criticality: rms growth of the position error when one parameter is designed at",
             "factor x its true value (velocity error when the position is unbounded)"]
    if any(m.closed_form is not None for m in table):
        lines[-1] += ";"
        lines.append("in brackets the book's sqrt((kappa^-3 + 3 kappa)/4) - 1 (§6.5)")
    header = f"  {'parameter':<18}" + "".join(f"{'x' + format(f, 'g'):>18}" for f in factors)
    lines.append(header)
    params = list(dict.fromkeys(m.parameter for m in table))
    for p in params:
        row = f"  {p:<18}"
        for f in factors:
            m = next(x for x in table if x.parameter == p and x.factor == f)
            cell = "unbounded" if math.isinf(m.ratio) else f"{100.0 * m.rms_growth:+.1f}%"
            if m.closed_form is not None:
                cell += f" [{100.0 * (math.sqrt(m.closed_form) - 1.0):+.1f}%]"
            row += f"{cell:>18}"
        lines.append(row)
    return "\n".join(lines)
