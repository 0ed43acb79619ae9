"""The honest accuracy indicator (book section 12.6): a predicted variance to trust on every estimate.

Registered as ``accuracy = "honest"``. Per axis it publishes V = P (f + s + i + u + w) for the position
and likewise for the velocity (:mod:`.factors`), where P is the filter's own variance and

* u folds in the standard errors of the learned parameters, propagated to first order through the
  filter's error equations (:mod:`.shadow`, kept in step with the filters by :mod:`.tracker`);
* s takes the systematic variance B^2 of each sensor from its configured source, section 12.6 (a), (b),
  (c), or from fixes (12.24) (:mod:`.systematic`);
* w widens the indication when the self-check finds the innovations larger than predicted
  (:mod:`.selfcheck`), with an ``alarm`` event (code ``self_check``) that says so: by the part of the
  error due to the samples whose white noise was larger than modelled, and the mean error that a
  sensor's persistent offset (a bias step, a stuck output) caused, both carried by the filter's own
  gains until it forgets them (:mod:`.shadow`);

and as optional Estimate fields (``accuracy_settings.extras``):

* ``cov_position_velocity``: per axis, the position-velocity covariance, so that with
  ``var_position`` and ``var_velocity`` the full 2x2 covariance of each axis is published;
* ``budget`` and ``budget_velocity``: per part (fluctuation, systematic, initial, parameters,
  self_check), the share of the published variance per axis: the book's (12.20)-(12.23) split;
* ``self_check``: per axis, the factor by which the self-check widened the position variance (1: none);
* ``time_to_tolerance``: per axis, seconds until the predicted RMS error reaches the configured tolerance
  in the current mode (null: not within the forecast horizon) (:mod:`.tolerance`);
* ``systematic_rms``: per sensor with a configured source, the B per axis its source gives.

While the coordinate is still diffuse (mode ``initializing``) the filter's placeholder variance is
published as it is. Cost: the tangent recursion and the factors are updated once per final sample in
:meth:`HonestIndicator.observe`; :meth:`HonestIndicator.indicate` multiplies the filter's variances by
the factors of the latest final sample. In a steady state the recursion rests (:mod:`.tracker`): it
wakes for a structure change, a retune, a sample left out or while an excess or an offset the
self-check found is still material (they are dropped once they fade below 0.1 % of the variance).

Only the standard errors of *learned* values enter u (:mod:`.factors`): a held value (a default, a
configured value, a motion level the tuner keeps because one channel cannot separate it from its own
errors) is not an estimate whose error the gains follow from run to run; its SE is the spread of the
truth about it, over which the expected error is the filter's own. The self-check watches it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from adaptnav.accuracy.factors import PARTS, AxisFactors, Plan, group_factors, make_plan
from adaptnav.accuracy.seam import AccuracyIndicator, Indication
from adaptnav.accuracy.selfcheck import SelfCheck
from adaptnav.accuracy.systematic import B2Value, SystematicSources
from adaptnav.accuracy.tolerance import ToleranceMonitor
from adaptnav.accuracy.tracker import FilterShadows
from adaptnav.filters.bank import FilterBank
from adaptnav.models.state import ParamState
from adaptnav.settings.accuracy import AccuracySettings
from adaptnav.tuning.seam import Observation
from adaptnav.types import Event, Mode

if TYPE_CHECKING:
    from adaptnav.config import EngineConfig

FACTORS_EVERY = 16
"""Final samples between two computations of the factors (they are ratios, which change slowly; the
published variance follows the filter's at every sample); a change of the self-check's verdict, of the
systematic sources or of the structure makes them at once."""
EXTRAS_EVERY = 32
"""Final samples between two rebuilds of the budget fields (the same rules)."""


def _clean(values: list[float]) -> list[float]:
    return [v if math.isfinite(v) else 0.0 for v in values]


class HonestIndicator(AccuracyIndicator):
    """Predicted variance with the parameters' uncertainty, error budget, tolerance forecast and
    self-check (see the module docstring)."""

    def __init__(self, vehicle: str, settings: AccuracySettings, axis_names: tuple[str, ...] | None = None) -> None:
        self.vehicle = vehicle
        self.settings = settings
        self.wanted = frozenset(settings.extras)
        self.shadows = FilterShadows(rates=settings.parameter_uncertainty)
        self.check = SelfCheck(vehicle, settings.self_check_window, settings.self_check_alpha)
        self.systematic = SystematicSources(settings.systematic)
        self.tolerance = ToleranceMonitor(vehicle, settings, axis_names)
        self.position: list[float] = []
        """V/P of the position per axis at the latest final sample."""
        self.velocity: list[float] = []
        self.widening: list[float] = []
        self._plans: dict[tuple, Plan] = {}
        self._plans_for: ParamState | None = None
        self._static: dict[str, Any] = {}
        self._since_extras = EXTRAS_EVERY
        self._since_factors = FACTORS_EVERY
        self._rested = False
        """Whether the factors were made while the recursion rests (they hold until it wakes)."""
        self._adopt_params = False
        self._layout: tuple = ()
        self._mode: str = Mode.INITIALIZING
        """The mode of the latest final sample."""

    @classmethod
    def from_config(cls, vehicle: str, config: EngineConfig) -> HonestIndicator:
        return cls(vehicle, config.accuracy_settings, config.axes_for(vehicle))

    # -- every estimate --------------------------------------------------------------------------------
    def indicate(self, bank: FilterBank, params: ParamState, mode: str, filtered: Indication) -> Indication:
        self.shadows.record(bank, params, mode)
        fp, fv = self.position, self.velocity
        if mode == Mode.INITIALIZING or len(fp) != len(filtered.var_position):
            return filtered
        var_p = tuple([v * f for v, f in zip(filtered.var_position, fp, strict=True)])
        var_v = tuple([v * f for v, f in zip(filtered.var_velocity, fv, strict=True)])
        extras = dict(self._static)
        if "covariance" in self.wanted:
            extras["cov_position_velocity"] = self._covariance(bank, fp, fv)
        crossing = self.tolerance.crossing
        if "tolerance" in self.wanted and crossing and len(crossing) == len(fp) and \
                self.tolerance.tolerance is not None:
            t = bank.t or 0.0
            extras["time_to_tolerance"] = [None if c is None else max(c - t, 0.0) for c in crossing]
        return Indication(var_p, var_v, extras or None)

    @staticmethod
    def _covariance(bank: FilterBank, fp: list[float], fv: list[float]) -> list[float]:
        cov = [0.0] * len(fp)
        for group, f in zip(bank.groups, bank.filters, strict=True):
            c = float(f.P[0] @ f.model.velocity)
            if f.Pinf is not None or not math.isfinite(c):
                c = 0.0
            for a in group:
                if a < len(cov):
                    cov[a] = c * math.sqrt(fp[a] * fv[a])
        return cov

    # -- every final sample ----------------------------------------------------------------------------
    def observe(self, observation: Observation, params: ParamState) -> list[Event]:
        st = self.settings
        excess = self.check.excess(observation.sensor) if st.self_check else 0.0
        offset = self.check.offset(observation.sensor) if st.self_check else None
        steps = self.shadows.observe(observation, excess, None if offset is None else np.array(offset))
        if steps is None:
            return []
        events: list[Event] = []
        if st.self_check:
            events += self.check.observe(observation, steps)
            events += self.check.observe_pair(observation, steps)
        if self.systematic:
            self.systematic.observe(observation.sensor, observation.sample.t, observation.sample.value,
                                    observation.used, params, self._bias)
        if self._adopt_params:  # restored: the snapshot's factors were made with these parameters
            self._plans_for, self._adopt_params = params, False
        self._since_factors += 1
        due = self._since_factors >= FACTORS_EVERY and not (self.shadows.asleep and self._rested)
        new_params = params is not self._plans_for and params != self._plans_for
        if due or self.check.changed or new_params or len(self.position) != self.shadows.axes \
                or self.shadows.changed:
            self._rested = self.shadows.asleep
            self._since_factors = 0
            self._factors(params)
        if self.shadows.current is not None and self.shadows.current.mode:
            self._mode = self.shadows.current.mode
        self.tolerance.track_use(observation, params)
        events += self.tolerance.check(observation.sample.t, self._mode, self.shadows.groups, self.shadows.shadows,
                                       self.position, params)
        return events

    def _factors(self, params: ParamState) -> None:
        """V/P per axis and the budget from the shadows at the latest final sample."""
        sh = self.shadows
        axes = sh.axes
        if params is not self._plans_for:
            self._plans, self._plans_for = ({}, params) if params != self._plans_for else (self._plans, params)
        overrides: dict[str, B2Value] = self.systematic.values(params, self._estimated_position()) \
            if self.systematic else {}
        fp, fv, widen = [1.0] * axes, [1.0] * axes, [1.0] * axes
        parts = [[0.0] * axes for _ in PARTS]
        parts_v = [[0.0] * axes for _ in PARTS]
        for group, shadow in zip(sh.groups, sh.shadows, strict=True):
            key = (group, id(shadow.params))
            plan = self._plans.get(key)
            if plan is None:
                plan = self._plans[key] = make_plan(shadow.params, group, params, self.settings.parameter_uncertainty)
            f: AxisFactors = group_factors(shadow.sensitivities(), plan, group, overrides)
            for i, a in enumerate(group):
                fp[a], fv[a], widen[a] = f.position[i], f.velocity[i], f.widening[i]
                for k in range(len(PARTS)):
                    parts[k][a], parts_v[k][a] = f.parts[k][i], f.parts_velocity[k][i]
        self.position, self.velocity, self.widening = fp, fv, widen
        if not self.shadows.asleep:
            self.shadows.steady.settle(fp + fv + [x for part in parts for x in part])
        layout = (tuple(tuple(g) for g in sh.groups), tuple(sorted(overrides)))
        self._since_extras += FACTORS_EVERY
        if self._since_extras >= EXTRAS_EVERY or layout != self._layout or self.check.changed:
            self._since_extras, self._layout = 0, layout
            self._static = self._static_extras(parts, parts_v, widen, overrides)

    def _static_extras(self, parts: list[list[float]], parts_v: list[list[float]], widen: list[float],
                       overrides: dict[str, B2Value]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if "budget" in self.wanted and all(sum(p[a] for p in parts) > 0.0 for a in range(len(widen))):
            out["budget"] = {name: _clean(parts[k]) for k, name in enumerate(PARTS)}
            out["budget_velocity"] = {name: _clean(parts_v[k]) for k, name in enumerate(PARTS)}
        if "self_check" in self.wanted:
            out["self_check"] = _clean(widen)
        if "systematic" in self.wanted and overrides:
            out["systematic_rms"] = {s: [math.sqrt(max(b, 0.0)) if math.isfinite(b) else 0.0 for b in v.B2]
                                     for s, v in overrides.items()}
        return out

    def _estimated_position(self) -> tuple[float, ...]:
        rec = self.shadows.current
        if rec is None:
            return ()
        pos = [0.0] * sum(len(g) for g in rec.groups)
        for group, x in zip(rec.groups, rec.x, strict=True):
            for k, a in enumerate(group):
                pos[a] = float(x[0, k])
        return tuple(pos)

    def _bias(self, sensor: str) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
        """The filter's estimate of ``sensor``'s bias per axis and its variance, at the latest record."""
        rec = self.shadows.current
        if rec is None:
            return None
        axes = sum(len(g) for g in rec.groups)
        b, var = [0.0] * axes, [0.0] * axes
        name = f"{sensor}.b"
        for group, states, x, P in zip(rec.groups, rec.states, rec.x, rec.P, strict=True):
            if name not in states:
                return None
            i = states.index(name)
            for k, a in enumerate(group):
                b[a], var[a] = float(x[i, k]), float(P[i, i])
        return tuple(b), tuple(var)

    # -- persistence ----------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        return {
            "shadows": self.shadows.snapshot(),
            "check": self.check.snapshot(),
            "systematic": self.systematic.snapshot(),
            "tolerance": self.tolerance.snapshot(),
            "factors": [self.position, self.velocity, self.widening],
            "static": self._static,
            "since_extras": self._since_extras,
            "since_factors": self._since_factors,
            "rested": self._rested,
            "layout": [[list(g) for g in self._layout[0]], list(self._layout[1])] if self._layout else None,
            "mode": str(self._mode),
        }

    def restore(self, snap: dict) -> None:
        """Load a :meth:`snapshot`."""
        if not snap:
            return
        self.shadows.restore(snap["shadows"])
        self.systematic.restore(snap["systematic"])
        self.check.restore(snap["check"])
        self.tolerance.restore(snap["tolerance"], self.shadows.shadows)
        self.position, self.velocity, self.widening = ([float(x) for x in v] for v in snap["factors"])
        self._static = snap["static"]
        self._since_extras = int(snap["since_extras"])
        self._since_factors = int(snap["since_factors"])
        self._adopt_params = True
        self._rested = bool(snap["rested"])
        layout = snap["layout"]
        self._layout = () if layout is None else (tuple(tuple(g) for g in layout[0]), tuple(layout[1]))
        self._mode = snap["mode"]
