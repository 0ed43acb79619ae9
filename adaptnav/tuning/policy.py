"""The retuning policy (§12.1 operations 2-3): when learned values are worth handing to the filter, and
the proposal that does it.

* Pooling: where a vehicle's axes agree on a parameter (homogeneity chi^2 within its 99 % point) they
  get one value, the inverse-variance mean (and so keep sharing one filter); where they do not, each
  axis gets its own.
* Significance: a parameter changes when its new value differs from the one in use by more than
  ``z_retune`` standard errors and by more than ``min_change``: optimal filters are insensitive to
  their parameters (criticality (kappa^-3 + 3 kappa) / 4, §6.5), so small changes are not worth a retune.
  A value that is only its kind's default (source "prior": nobody configured or learned it) gives way
  sooner (:data:`DEFAULT_Z`): a white level's default at one SE, the motion's level at two; so does a
  white level estimated with four times the information behind the value in use (the first guesses
  as the data grow; :data:`INFORMATION_RATIO`).
* Rate: at most one retune per ``min_interval_cells`` base cells and per filter time constant 1/rho
  (:func:`~adaptnav.tuning.auto.filter_time_constant`), unless a change of a channel's noise level was
  detected (then at once).
* Floors: a quantised sensor's white level never goes below its quantisation floor q^2 dt / 12
  (3.165, :mod:`.quanta`): an estimate below it is raised to it, and a value in use below it gives
  way to it whatever its significance.
* Values the data did not determine keep the value in use; their standard error says so, capped at a
  factor e (:data:`NOT_LEARNED_SE`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import MOTION, ParamState
from adaptnav.settings.tuning import TuningSettings
from adaptnav.tuning.estimates import Estimates, Key, Learned, pooled
from adaptnav.tuning.quanta import Floors, floored
from adaptnav.tuning.seam import ParamProposal

DEFAULT_Z = {"sigma2": 1.0, "q": 2.0}
"""The significance (in SE) that replaces a kind's default value (source "prior", nobody configured or
learned it): a white level's default is no information at all (one SE); the motion's default level is
a typical vehicle's, and the motion's estimate the least precise of the fit's (two SE)."""
PRUDENT_FACTOR = 2.0
"""A prudent (not learned) value replaces the one in use when they differ by more than this factor."""
POOL_CHI2 = 6.63
"""chi^2(1) 99 % point: axes whose estimates differ more than this (per degree of freedom) keep their own."""


def pool_axes(estimates: Estimates) -> Estimates:
    """Estimates with agreeing axes replaced by their pooled value."""
    out: Estimates = {}
    for key, per_axis in estimates.items():
        values = [v for v in per_axis if v is not None]
        p = pooled(values, POOL_CHI2) if len(values) == len(per_axis) else None
        out[key] = [p] * len(per_axis) if p is not None else list(per_axis)
    return out


NOT_LEARNED_SE = 1.0
"""The SE (of the log) reported at most for a value the data do not determine: "not known to better than
a factor e". Its posterior SD is about its prior's (up to 7 for a default), but a parameter the data
cannot tell is one the innovations, and so the filter's errors over the observed band, hardly depend on;
an SE of a factor e^7 would only inflate a published variance that folds it in, for nothing."""


INFORMATION_RATIO = 0.5
"""A white level estimated with an SE (of its log) below this share of the SE of the value in use (four
times the information: the first guesses as the data grow) replaces it when they differ by one SE."""


def _significance(key: Key, a: int, used: float, v: Learned, params: ParamState, z_retune: float) -> float:
    """How many SE a learned value must differ from the one in use to replace it: ``z_retune`` against
    a learned or configured value; less against a kind's default (:data:`DEFAULT_Z`), and for a white
    level estimated far more precisely than the value in use (:data:`INFORMATION_RATIO`)."""
    if params.sources.get(key[0], "prior") == "prior":
        return DEFAULT_Z.get(key[1], z_retune)
    if key[1] == "sigma2" and used > 0.0:
        se_used = params.se.get(key)
        if se_used is not None and a < len(se_used) and v.se_log < INFORMATION_RATIO * se_used[a] / used:
            return 1.0
    return z_retune


def _reported_se_log(v: Learned) -> float:
    return v.se_log if v.learned else min(v.se_log, NOT_LEARNED_SE)


def _changed(new: float, used: float, se_log: float, z: float, min_change: float) -> bool:
    if used <= 0.0:
        return new > 0.0
    d = abs(math.log(new / used))
    return d > max(z * se_log, math.log1p(min_change))


class RetunePolicy:
    """Decides whether learned values become a :class:`ParamProposal`."""

    def __init__(self, settings: TuningSettings) -> None:
        self.settings = settings
        self.last_t: float | None = None
        self.retunes = 0

    def propose(self, estimates: Estimates, params: ParamState, t: float, min_interval: float,
                evidence: Mapping[str, Any], urgent: bool = False,
                floors: Floors | None = None) -> ParamProposal | None:
        """A proposal if some learned value differs significantly from the one in use, else None.

        Only the values that changed significantly take their new value (a dead band: the others keep
        theirs exactly, so that estimation noise does not wander into the filter); every learned value
        reports its standard error. ``floors``: the quantisation floors of the white levels."""
        st = self.settings
        if not urgent and self.last_t is not None and t - self.last_t < min_interval:
            return None
        est = pool_axes(estimates) if st.pool_axes else estimates
        if floors:
            est = floored(est, floors, params)
        axes = params.axes
        changes: list[str] = []
        se: dict[Key, tuple[float, ...]] = {}
        n: dict[Key, int] = {}

        def get(key: Key, a: int) -> Learned | None:
            v = est.get(key, [None] * axes)[a]
            return v if v is not None and v.learned else None

        def moved(key: Key, a: int, used: float) -> Learned | None:
            """The estimate of ``key`` on axis ``a`` if it is learned and differs significantly, or a
            prudent value that differs from the one in use by more than :data:`PRUDENT_FACTOR`."""
            v = est.get(key, [None] * axes)[a]
            if v is None:
                return None
            if v.learned:
                # a value nobody configured or learned (a kind's default) gives way sooner
                z = _significance(key, a, used, v, params, st.z_retune)
                if not _changed(v.value, used, v.se_log, z, st.min_change):
                    return None
            elif not (v.prudent and (used <= 0.0 or abs(math.log(v.value / used)) > math.log(PRUDENT_FACTOR))):
                return None
            changes.append(f"{key[0]}.{key[1]} {used:.4g} -> {v.value:.4g} (+-{100 * v.se_log:.0f} %)"
                           + (f" axis {a}" if axes > 1 else ""))
            return v

        def record(key: Key, values: list[float], report: Key | None = None) -> None:
            per = est.get(report or key, [None] * axes)
            if all(p is None for p in per):
                return
            se[key] = tuple(values[a] * _reported_se_log(per[a]) if per[a] is not None else 0.0 for a in range(axes))
            n[key] = min(int(p.n) for p in per if p is not None)

        # motion: the OU velocity (2.26)-(2.27); its level q = 2 beta C2 and its rate beta
        motion: tuple[MotionParams, ...] | None = None
        if all(m.kind == "stationary_velocity" for m in params.motion):
            new_m = []
            for a, m in enumerate(params.motion):
                q_used = 2.0 * m.beta * m.C2
                q = moved((MOTION, "q"), a, q_used)
                b = moved((MOTION, "beta"), a, m.beta)
                beta = b.value if b is not None else m.beta
                unseen = est.get((MOTION, "beta"), [None] * axes)[a]
                if q is not None and b is None and unseen is not None and unseen.value < beta:
                    # the data do not show the knee: keep it below the observed band (C2 = q / (2 beta))
                    beta = unseen.value
                qv = q.value if q is not None else q_used
                new_m.append(m.replace(C2=qv / (2.0 * beta), beta=beta) if (q or b) else m)
            if tuple(new_m) != tuple(params.motion):
                motion = tuple(new_m)
            shown = motion or params.motion
            record((MOTION, "C2"), [m.C2 for m in shown])
            record((MOTION, "beta"), [m.beta for m in shown])
        sensors: dict[str, tuple[SensorParams, ...]] = {}
        for name, per_axis in params.sensors.items():
            new_s = []
            for a, p in enumerate(per_axis):
                s2 = moved((name, "sigma2"), a, p.sigma2)
                qb = moved((name, "q_b"), a, 2.0 * p.gamma * p.B2 if p.gamma > 0.0 else 0.0)
                if qb is None and p.B2 > 0.0 and get((name, "q_b"), a) is not None:
                    qb = moved((name, "gamma"), a, p.gamma)
                B2, gamma = p.B2, p.gamma
                if qb is not None:
                    b, g = est.get((name, "B2"), [None] * axes)[a], est.get((name, "gamma"), [None] * axes)[a]
                    if b is not None and g is not None:
                        B2, gamma = b.value, g.value
                sigma2 = s2.value if s2 is not None else p.sigma2
                floor = (floors or {}).get(name, (None,) * axes)[a]
                if floor is not None and sigma2 < floor.value:
                    changes.append(f"{name}.sigma2 {sigma2:.4g} -> {floor.value:.4g} (quantisation floor)"
                                   + (f" axis {a}" if axes > 1 else ""))
                    sigma2 = floor.value
                new_s.append(p.replace(sigma2=sigma2, B2=B2, gamma=gamma))
            shown = tuple(new_s)
            if shown != tuple(per_axis):
                sensors[name] = shown
            record((name, "sigma2"), [p.sigma2 for p in shown])
            if any(est.get((name, "q_b"), [None] * axes)[a] is not None for a in range(axes)):
                record((name, "B2"), [p.B2 for p in shown], (name, "B2"))
                record((name, "gamma"), [p.gamma for p in shown], (name, "gamma"))
        if not changes:
            return None
        self.last_t = t
        self.retunes += 1
        method = evidence.get("method", "")
        reason = f"learned ({method}): " + "; ".join(changes)
        return ParamProposal(motion=motion, sensors=sensors or None, se=se, n=n, reason=reason,
                             evidence={**evidence, "changed": changes})

    def snapshot(self) -> dict:
        return {"last_t": self.last_t, "retunes": self.retunes}

    def restore(self, snap: dict) -> None:
        self.last_t = snap["last_t"]
        self.retunes = int(snap["retunes"])
