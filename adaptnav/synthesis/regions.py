"""Which structure is optimal for a sensor set: the book's regions and the numerical answer.

The lower-envelope rule (§4.3) says a steady-state optimum almost always is either one meter with
the signal model, or two meters combined invariantly to the signal; the region tables of ch. 9-10
say which, for each pair. Here both views are given side by side:

* the book's closed form for the sensor set (:func:`book_closed_form`), when the set is one the
  book treats (one position, velocity or astro-inertial meter; position + velocity; position +
  astro- or gyro-inertial; astro-inertial + velocity; two position meters), with the region, the
  sensors it uses and whether it is invariant;
* the Riccati optimum of every subset of the sensors: a sensor is *used* when dropping it costs
  more than :data:`USED_LOSS` in rms (the book's "practically optimal" structures differ by a few
  per cent), the loss of each alternative is the book's alpha coefficient (9.43), the rms ratio
  sqrt(D_alternative / D_opt), and the optimum is *invariant* when sup |1 - sum H_i K_i| < 1/2,
  which for position + velocity is exactly the book's boundary a > 1/2 of region 1 (9.31)-(9.32).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.synthesis import closed_forms as cf
from adaptnav.synthesis.riccati import SteadyState, steady_state
from adaptnav.synthesis.transfer import invariance_residual

USED_LOSS = 0.05
"""A sensor whose removal costs more than this rms fraction is part of the optimal structure."""

INVARIANT_RESIDUAL = 0.5
"""sup |1 - sum H_i K_i| below this counts as invariant to the signal (region 1 of §9.3: a > 1/2)."""

_MAX_SUBSETS = 5
"""Every subset is designed up to this many sensors; beyond, only single sensors and drop-one sets."""


@dataclass(frozen=True)
class Alternative:
    """A structure that uses only some sensors, and what it costs against the optimum."""

    sensors: tuple[str, ...]
    D_s: float
    D_v: float
    loss: float
    """rms ratio sqrt(D_s / D_s,opt) (the book's alpha, (9.43)); inf when its error is unbounded."""


@dataclass(frozen=True, eq=False)
class StructureAnalysis:
    """The optimal structure of a sensor set, by the book and by the Riccati equation."""

    optimum: SteadyState
    book: cf.ClosedForm | None
    book_uses: tuple[str, ...]
    """Sensor names the book's region uses (empty when the book has no closed form for the set)."""
    used: tuple[str, ...]
    invariant: bool
    invariance_residual: float
    alternatives: tuple[Alternative, ...]
    """Every proper subset (or the single and drop-one sets), best first."""

    @property
    def sensors(self) -> tuple[str, ...]:
        return self.optimum.sensors

    @property
    def best_single(self) -> Alternative:
        singles = [a for a in self.alternatives if len(a.sensors) == 1]
        if not singles:  # a single sensor: the optimum itself
            ss = self.optimum
            return Alternative(ss.sensors, ss.D_s, ss.D_v, 1.0)
        return min(singles, key=lambda a: (a.D_s, a.D_v))

    def drop_loss(self, sensor: str) -> Alternative | None:
        """The structure without ``sensor`` (None for a single sensor)."""
        return _without(self.alternatives, self.sensors, sensor)

    @property
    def book_gap(self) -> float | None:
        """D_book / D_Riccati (None without a book value or when either is unbounded)."""
        if self.book is None or not math.isfinite(self.book.D_s) or not math.isfinite(self.optimum.D_s):
            return None
        return self.book.D_s / self.optimum.D_s


def analyze(motion: MotionParams, sensors: Mapping[str, SensorParams]) -> StructureAnalysis:
    """Design the optimum for all ``sensors`` and every alternative; classify the structure."""
    if not sensors:
        raise ValueError("no sensors to design for")
    model = assemble(motion, sensors)
    names = tuple(sorted(sensors))
    opt = steady_state(model, names)
    alts = []
    for subset in _subsets(names):
        ss = steady_state(model, subset)
        alts.append(Alternative(subset, ss.D_s, ss.D_v, _loss(ss.D_s, opt.D_s)))
    alts.sort(key=lambda a: (a.loss, a.D_v, len(a.sensors)))
    used = tuple(s for s in names if len(names) == 1 or _without(alts, names, s).loss > 1.0 + USED_LOSS)
    residual = invariance_residual(opt)
    book, uses = book_closed_form(motion, sensors)
    return StructureAnalysis(opt, book, uses, used, residual < INVARIANT_RESIDUAL, residual, tuple(alts))


def _without(alts: Sequence[Alternative], names: tuple[str, ...], sensor: str) -> Alternative | None:
    rest = tuple(s for s in names if s != sensor)
    return next((a for a in alts if a.sensors == rest), None)


def _subsets(names: tuple[str, ...]) -> list[tuple[str, ...]]:
    n = len(names)
    if n == 1:
        return []
    if n <= _MAX_SUBSETS:
        return [c for k in range(1, n) for c in itertools.combinations(names, k)]
    return [(s,) for s in names] + [tuple(x for x in names if x != s) for s in names]


def _loss(D: float, D_opt: float) -> float:
    if math.isinf(D):
        return math.inf
    if math.isinf(D_opt) or D_opt <= 0.0:
        return 1.0
    return math.sqrt(D / D_opt)


def book_closed_form(
    motion: MotionParams, sensors: Mapping[str, SensorParams]
) -> tuple[cf.ClosedForm | None, tuple[str, ...]]:
    """The book's region result for this sensor set and the sensor names its structure uses."""
    if motion.kind == "stationary_acceleration" and len(sensors) == 1:
        (name, p), = sensors.items()
        if p.kind == "position":
            return cf.position_meter_acceleration(motion.A2, motion.alpha, p.sigma2, p.B2), (name,)
        return None, ()
    if motion.kind != "stationary_velocity":
        return None, ()
    by_kind: dict[str, list[tuple[str, SensorParams]]] = {}
    for name, p in sorted(sensors.items()):
        kind = p.kind
        if p.kind == "acceleration":  # the book's inertial channels need Omega > 0 (2.72)
            kind = "level" if p.Omega == 0.0 else "gyro" if p.gyro is not None else "astro"
        by_kind.setdefault(kind, []).append((name, p))
    kinds = tuple(sorted(k for k, v in by_kind.items() for _ in v))
    result = _dispatch(motion, kinds, by_kind)
    if result is None:
        return None, ()
    form, roles = result
    return form, tuple(sorted(roles[r] for r in form.uses))


def _dispatch(
    m: MotionParams, kinds: tuple[str, ...], by: dict[str, list[tuple[str, SensorParams]]]
) -> tuple[cf.ClosedForm, dict[str, str]] | None:
    C2, beta = m.C2, m.beta
    if kinds == ("position",):
        (n, p), = by["position"]
        return cf.position_meter(C2, beta, p.sigma2, p.B2, p.gamma, m.var_c0), {"position": n}
    if kinds == ("velocity",):
        (n, p), = by["velocity"]
        return cf.velocity_meter(C2, beta, p.sigma2, p.B2), {"velocity": n}
    if kinds == ("astro",):
        (n, p), = by["astro"]
        return cf.astro_inertial(C2, beta, p.sigma2, p.Omega), {"astro": n}
    if kinds == ("position", "velocity"):
        (n1, p1), (n2, p2) = by["position"][0], by["velocity"][0]
        form = cf.position_velocity(C2, beta, p1.sigma2, p2.sigma2, p1.B2, p1.gamma, p2.B2, p2.gamma,
                                    m.var_c0)
        return form, {"position": n1, "velocity": n2}
    if kinds == ("astro", "position"):
        (n1, p1), (n3, p3) = by["position"][0], by["astro"][0]
        return cf.position_astro(C2, beta, p1.sigma2, p3.sigma2, p3.Omega), {"position": n1, "astro": n3}
    if kinds == ("gyro", "position"):
        (n1, p1), (n4, p4) = by["position"][0], by["gyro"][0]
        g = p4.gyro
        if g is None or g.B2 <= 0.0:
            return None
        return cf.position_gyro(C2, beta, p1.sigma2, g.B2, g.gamma, p4.Omega), {"position": n1, "astro": n4}
    if kinds == ("level", "position"):
        (n1, p1), (n3, p3) = by["position"][0], by["level"][0]
        return cf.position_accelerometer(C2, beta, p1.sigma2, p3.sigma2), {"position": n1, "accelerometer": n3}
    if kinds == ("astro", "velocity"):
        (n2, p2), (n3, p3) = by["velocity"][0], by["astro"][0]
        return cf.astro_velocity(C2, beta, p2.sigma2, p3.sigma2, p3.Omega), {"velocity": n2, "astro": n3}
    if kinds == ("position", "position"):
        (na, pa), (nb, pb) = by["position"]
        if (pa.gamma == 0.0) != (pb.gamma == 0.0):
            return None
        form = cf.two_position_meters(C2, beta, (pa.sigma2, pa.B2, pa.gamma), (pb.sigma2, pb.B2, pb.gamma),
                                      m.var_c0)
        return form, {"a": na, "b": nb}
    return None

