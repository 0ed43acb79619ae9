"""``tuning = "auto"``: the book's analytic self-tuning (§12.1 variant 3, "current tuning"), every
spectral parameter learned online from the auto- and cross-spectra of the channels, per axis, with
standard errors, and handed to the filter bumplessly.

The four operations of §12.1, as the vehicle drives them:

1. *estimate the correlations*: each final, used sample goes to the cell grid (:mod:`.grid`); the cells
   of each channel set feed the Welch pyramid of cross-spectral matrices and the residual statistics
   (:mod:`.channels`), with O(1) work per sample and bounded memory;
2. *derive the characteristics*: now and then (after 65 cells, then whenever the data behind the
   statistics have grown by half, or by ``max_fit_interval`` cells) the spectral fit (:mod:`.whittle`,
   :mod:`.fitting`) gives every parameter of every axis with its standard error, the axes pooled while
   they agree; before it, and again right after a change of a channel's noise level is detected, the
   fast cross-correlation guess (:mod:`.start`); a sensor too sparse for the grid gets innovation
   covariance matching (:mod:`.matching`); a noise level that jumps far up is seen within a few
   samples by the jump watch on the innovations (:mod:`.jump`), and its new level applied at once;
3. *retune*: the policy (:mod:`.policy`) turns significant changes into a ParamProposal, which the
   vehicle applies bumplessly (``set_params``);
4. *filter*: the vehicle's Kalman filters run with the values in use.

The scale-free start: no parameter needs configuring. Cell length and time scales come from the
sample periods, the first white levels from the data within a few cells, and the defaults (or the
configuration, or a sensor's ``std`` claim) are only the centres of weak priors. A detected change
of a channel's noise level clears the statistics that predate it; what was learned of the other
parameters is carried into the new fits as their prior.
"""

from __future__ import annotations

import math
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np

from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import MOTION, ParamState
from adaptnav.settings.tuning import TuningSettings
from adaptnav.tuning.channels import ChannelSet
from adaptnav.tuning.choice import choose_level
from adaptnav.tuning.delay_learner import DelayLearner
from adaptnav.tuning.estimates import Estimates, Key, Learned, pooled
from adaptnav.tuning.fitting import (
    Prior,
    axis_data,
    estimates_from_fit,
    fit_structure,
    motion_supported,
    observed_band,
    pooled_data,
    select_structure,
    slow_profiles,
)
from adaptnav.tuning.grid import CellGrid, Plan
from adaptnav.tuning.jump import JumpWatch
from adaptnav.tuning.matching import InnovationMatching
from adaptnav.tuning.policy import RetunePolicy
from adaptnav.tuning.quanta import Floors, Quanta
from adaptnav.tuning.seam import Observation, ParamProposal, Tuner
from adaptnav.tuning.spectra import Channel
from adaptnav.tuning.start import MIN_RESIDUALS, Guess, OwnRateResiduals, first_guess
from adaptnav.tuning.whittle import FitResult
from adaptnav.types import ParamValue

if TYPE_CHECKING:
    from adaptnav.config import EngineConfig

MAX_CHANGES = 64
"""Detected changes remembered (for the two-pass replay)."""
MAX_SETS = 8
"""Channel sets whose statistics are kept (the ones with the fewest cells are dropped first)."""
OWN_RATE_RESIDUALS = 256
"""Own-rate residuals kept per sensor for the first guess (it is only needed at the start)."""
SELECT_GROWTH = 2.0
"""The slow components are chosen again when the data behind the statistics have grown by this factor."""
UNDETECTED_SE = 1.0
"""SE (of the log) reported for an undetected slow component at half its upper limit (a flat posterior
on [0, upper limit] has a log-SD of about 1)."""
CARRIED_SD_FLOOR = 0.3
"""After a change, what was learned of the other parameters becomes their prior, its SD at least this."""


APART_CELLS = 260
"""Axes are told apart only with this many cells behind the statistics (earlier estimates are too
rough for a decision that is not undone)."""
APART_CHI2 = 10.83
"""chi^2(1) 99.9 % point per degree of freedom: learned estimates of the axes that differ more than this
make the axes fitted apart."""


def _disagree(alone: Estimates, axes: int) -> bool:
    """Whether some learned level (sigma2, q, q_b) differs between the axes beyond :data:`APART_CHI2`."""
    for (_, name), per in alone.items():
        if name not in ("sigma2", "q", "q_b") or len(per) != axes:
            continue
        if not all(v is not None and v.learned and v.se_log > 0.0 for v in per):
            continue
        if pooled(list(per), APART_CHI2) is None:
            return True
    return False


def filter_time_constant(params: ParamState) -> float:
    """The time constant 1/rho of the fastest steady-state filter the parameters in use make, per axis
    and sensor: a position meter alone, rho = (q / (4 sigma2))^(1/4) with q = 2 beta C2 (6.59); a
    velocity meter, the crossing of q / w^2 with sigma2, rho = (q / sigma2)^(1/2). Retunes come no
    faster than the filter can settle."""
    best = 0.0
    for a, m in enumerate(params.motion):
        q = 2.0 * m.beta * m.C2
        if not q > 0.0:
            continue
        for per_axis in params.sensors.values():
            p = per_axis[a]
            if p.kind == "position":
                best = max(best, (q / (4.0 * p.sigma2)) ** 0.25)
            elif p.kind == "velocity":
                best = max(best, math.sqrt(q / p.sigma2))
    return 1.0 / best if best > 0.0 else 0.0


def _theta(fit: FitResult) -> dict[Key, float]:
    return {k: float(fit.theta[i]) for i, k in enumerate(fit.layout.names)}


class AutoTuner(Tuner):
    """Online spectral self-tuning of one vehicle (see the module docstring)."""

    def __init__(self, vehicle: str, settings: TuningSettings | None = None) -> None:
        self.vehicle = vehicle
        self.settings = settings or TuningSettings()
        self.policy = RetunePolicy(self.settings)
        self.axes = 0
        self.grid: CellGrid | None = None
        self.sets: dict[str, ChannelSet] = {}
        self.params: ParamState | None = None
        self.origin: dict[str, tuple[Any, str]] = {}
        """owner -> (per-axis parameters when first seen, their source): the centres of the priors."""
        self.hints: dict[str, list[float]] = {}
        """sensor -> sigma2 claims from its samples' ``std`` (std^2 x interval)."""
        self.carried: list[dict[Key, Prior]] = []
        """Per axis: priors carried over a detected change."""
        self.fits: list[FitResult | None] = []
        self.structure: list[list[str]] = []
        """Per axis: the sensors whose slow component is in the model."""
        self._selected_at = 0
        """Cells behind the statistics when the slow components were last chosen."""
        self.guesses: dict[str, tuple[float, float]] = {}
        """sensor -> (sigma2, SE of its log) of the latest first guess."""
        self.matching: dict[str, InnovationMatching] = {}
        self.own: dict[str, OwnRateResiduals] = {}
        """sensor -> residuals of its raw samples at its own rate (for the first guess)."""
        self._last_t: dict[str, float] = {}
        self._cells = 0
        """Base cells behind the statistics since they were last cleared (the largest channel set's)."""
        self._next_fit = self.settings.first_fit_cells
        self._early = 0
        """How many of the ``early_cells`` guesses have been made since the last clearing."""
        self._change: dict[str, Any] | None = None
        """A detected change waiting for its retune (the evidence)."""
        self._due = False
        self._apart = False
        """Whether the axes' parameters were found to differ (then each axis is fitted alone)."""
        self._keys: dict[tuple[int, tuple[str, ...]], str] = {}
        self._limits: dict[int, dict[Key, Learned]] = {}
        """Per axis: the prudent values of undetected slow components, from the last choice of them."""
        self._plans_seen = -1
        self._sparse: set[str] = set()
        """Sensors too sparse for the grid (innovation matching)."""
        self.jumps: dict[str, JumpWatch] = {}
        self._jump: tuple[str, list[float], int] | None = None
        """A jump seen and not yet acted on: (sensor, its new sigma2 per axis, samples behind them)."""
        self._seen_t: dict[str, float] = {}
        """sensor -> time of its latest observed sample, used or not (the jump watch's interval)."""
        self._last_value: dict[str, tuple[float, ...]] = {}
        """sensor -> its latest used value: a value repeated exactly on every axis is a frozen output,
        not a draw of its noise, and teaches nothing (learning from it would drive sigma2 to zero),
        unless the sensor is quantised coarsely (:meth:`.quanta.Quanta.repeats`)."""
        self.quanta = Quanta(0)
        """The lattice detectors of the sensors' values: quantisation steps and floors (:mod:`.quanta`)."""
        self._t_now = 0.0
        self.delays = DelayLearner(self.settings) if self.settings.learn_delays else None
        self._delay: ParamProposal | None = None
        """A time offset proposed and not yet handed out."""
        self._delays_seen: dict[str, float] = {}
        """sensor -> the time offset its channels' statistics were gathered with."""
        self._offsets_checked: ParamState | None = None
        """The parameters :meth:`_shifted` last compared them with."""
        self.changes: list[tuple[float, float, tuple[str, ...]]] = []
        """Detected changes of a channel's noise level: (time detected, estimated onset, sensors)."""

    @classmethod
    def from_config(cls, vehicle: str, config: EngineConfig) -> AutoTuner:
        return cls(vehicle, config.tuning_settings)

    # -- the seam ------------------------------------------------------------------------------------
    def observe(self, observation: Observation, params: ParamState) -> ParamProposal | None:
        proposal = self._observe(observation, params)
        if self.delays is None:
            return proposal
        # every sample, used or left out: before its offset is known a late sensor's samples are left
        # out (or the sensor isolated) for the misalignment itself, and the stamps' spacing must stay its own
        if len(observation.sample.value) == self.axes:
            sample = observation.sample
            stamp = observation.stamp if observation.stamp is not None else sample.t
            self._delay = self.delays.observe(observation.sensor, observation.kind, stamp, sample.value,
                                              params) or self._delay
        if proposal is not None or self._delay is None:
            return proposal
        delay, self._delay = self._delay, None  # (one proposal at a time: an offset waits for the next sample)
        return delay

    def _observe(self, observation: Observation, params: ParamState) -> ParamProposal | None:
        self.params = params
        if self.grid is not None and self.delays is not None and params is not self._offsets_checked:
            self._shifted(params)  # (parameters are values: new ones are a new object)
        sample = observation.sample
        sensor = observation.sensor
        if self.grid is None:
            self._start(len(sample.value))
        if sensor not in self.origin:
            self._note_origin(sensor, params)
        if len(sample.value) != self.axes:
            return None
        t = sample.t
        self._t_now = t
        seen = self._seen_t.get(sensor)
        self._seen_t[sensor] = t
        if observation.results and seen is not None and sensor in params.sensors:
            # the samples left out count too: a jump of the noise level is what makes the policy leave
            # them out (the watch only detects, it learns nothing from them)
            self._watch(sensor, observation, t - seen, params)
        if self.quanta.add(sensor, sample.value) and self._below_floor(sensor, params):
            self._due = True  # a lattice found: its floor lifts the white level in use
        if not observation.used:
            return self._due_proposal(t, params) if self._jump is not None else None
        if self._last_value.get(sensor) == sample.value and not self.quanta.repeats(sensor):
            if self.grid is not None:
                self.grid.tick(sensor, t)  # (its period is its sampling's, repeats or not)
            return None
        self._last_value[sensor] = sample.value
        previous = self._last_t.get(sensor)
        self._last_t[sensor] = t
        if sample.std is not None and previous is not None and len(self.hints.get(sensor, ())) < 32:
            self._hint(sensor, sample.std, t - previous)
        assert self.grid is not None
        own = self.own.get(sensor)
        if own is None and observation.kind in ("position", "velocity"):
            own = self.own[sensor] = OwnRateResiduals(observation.kind, self.axes)
        if own is not None and own.n < OWN_RATE_RESIDUALS:
            own.add(t, sample.value)
            if own.n == MIN_RESIDUALS:
                self._due = True  # the first guess from the sensor's own samples, before the grid has one
        grid = self.grid
        grid.add(sensor, t, sample.value)
        if grid.plans != self._plans_seen:
            self._plans_seen = grid.plans
            self._sparse = set(grid.sparse())
        if sensor in self._sparse or sensor in self.matching:
            self._match(sensor, observation, previous, params)
        return self._due_proposal(t, params)

    def _below_floor(self, sensor: str, params: ParamState) -> bool:
        """Whether the sensor's white level in use is below its quantisation floor on some axis."""
        floors = self._floors().get(sensor)
        used = params.sensors.get(sensor)
        if floors is None or used is None:
            return False
        return any(f is not None and p.sigma2 < f.value for f, p in zip(floors, used, strict=True))

    def _period(self, sensor: str) -> float | None:
        """The sensor's sample period as the grid knows it (None before it does)."""
        clock = self.grid.clocks.get(sensor) if self.grid is not None else None
        return clock.period if clock is not None else None

    def _floors(self) -> Floors:
        """The quantisation floors of the white levels (:mod:`.quanta`)."""
        return self.quanta.floors({s: self._period(s) for s in self.quanta.detectors})

    def reported(self) -> dict[str, dict[str, ParamValue]]:
        """The ParamReport's optional ``quantum`` of each quantised sensor (:meth:`.quanta.Quanta.reported`)."""
        return self.quanta.reported()

    def _shifted(self, params: ParamState) -> None:
        """A sensor's time offset changed: what its channels' statistics hold was measured on the old
        time axis (a misalignment looks like noise), so they are learned again."""
        self._offsets_checked = params
        moved = [s for s, per_axis in params.sensors.items() if self._delays_seen.get(s, 0.0) != per_axis[0].delay]
        for s in moved:
            self._delays_seen[s] = params.sensors[s][0].delay
        if moved:
            self._forget(moved, None, 0)

    def _watch(self, sensor: str, observation: Observation, interval: float, params: ParamState) -> None:
        """The jump watch of one sensor (:mod:`.jump`)."""
        watch = self.jumps.get(sensor)
        if watch is None:
            watch = self.jumps[sensor] = JumpWatch()
        if watch.add(observation.results, observation.groups, self.axes) and interval > 0.0:
            used = tuple(p.sigma2 for p in params.sensors[sensor])
            self._jump = (sensor, watch.estimate(interval, used), watch.count)
            self._due = True

    def _due_proposal(self, t: float, params: ParamState) -> ParamProposal | None:
        if not self._due:
            return None
        self._due = False
        with np.errstate(all="ignore"):
            return self._learn(t, params)

    def _start(self, axes: int) -> None:
        self.axes = axes
        self.grid = CellGrid(axes, self._on_cell)
        self.quanta = Quanta(axes)
        self.carried = [{} for _ in range(axes)]
        self.fits = [None] * axes
        self.structure = [[] for _ in range(axes)]

    def _note_origin(self, owner: str, params: ParamState) -> None:
        if MOTION not in self.origin:
            self.origin[MOTION] = (params.motion, params.sources.get(MOTION, "prior"))
        if owner in params.sensors:
            self.origin[owner] = (params.sensors[owner], params.sources.get(owner, "prior"))

    def _hint(self, sensor: str, std: tuple[float, ...], interval: float) -> None:
        finite = [s for s in std if math.isfinite(s) and s > 0.0]
        if finite and interval > 0.0:
            self.hints.setdefault(sensor, []).append(float(np.median(finite)) ** 2 * interval)

    # -- cells ---------------------------------------------------------------------------------------
    def _on_cell(self, k: int, sensors: tuple[str, ...], means: list[list[float]], plan: Plan) -> None:
        plans = self.grid.plans if self.grid else 0
        key = self._keys.get((plans, sensors))
        if key is None:
            key = self._keys[plans, sensors] = f"{plans}:{','.join(sensors)}"
        cs = self.sets.get(key)
        if cs is None:
            cs = self._new_set(key, sensors, plan.T)
            if cs is None:
                return
        alarm = cs.add(k, means)
        if alarm is not None:
            self._changed(cs, *alarm)
        cells = cs.cells
        if cells > self._cells:
            self._cells = cells
            early = self.settings.early_cells
            if self._early < len(early) and cells >= early[self._early]:
                self._due = True
            if cells >= self._next_fit:
                self._due = True

    def _new_set(self, key: str, sensors: tuple[str, ...], T: float) -> ChannelSet | None:
        params = self.params
        if params is None:
            return None
        channels = []
        for s in sensors:
            per_axis = params.sensors.get(s)
            if per_axis is None:
                return None
            p = per_axis[0]
            clock = self.grid.clocks.get(s) if self.grid is not None else None
            period = clock.period if clock is not None and clock.period else None
            rate = 1.0 / period if period else 0.0
            # an accelerometer's samples are means over the intervals that end at them
            offset = -0.5 * period if period and p.kind == "acceleration" else 0.0
            channels.append(Channel(s, p.kind, p.Omega if p.kind == "acceleration" else 0.0, rate, offset))
        st = self.settings
        if len(self.sets) >= MAX_SETS:
            del self.sets[min(self.sets, key=lambda k: self.sets[k].cells)]
        cs = ChannelSet(tuple(channels), T, self.axes, st.memory, st.change_ratio, st.change_threshold,
                        st.change_reference_cells)
        self.sets[key] = cs
        return cs

    def _changed(self, cs: ChannelSet, mask: np.ndarray, since: np.ndarray) -> None:
        """A channel's noise level changed: forget what predates it, carry the rest as priors."""
        hit = [c for c in range(len(cs.channels)) if mask[:, c].any()]
        names = [cs.channels[c].name for c in hit]
        cells_since = int(max(1, min(since[:, c][mask[:, c]].min() for c in hit)))
        self._forget(names, cs, cells_since)
        self._change = {"sensors": names, "cells_since": cells_since}
        t_now = self._t_now
        self.changes.append((t_now, t_now - cells_since * cs.T, tuple(names)))
        del self.changes[:-MAX_CHANGES]

    def _forget(self, names: list[str], cs: ChannelSet | None, cells_since: int) -> None:
        """Forget the statistics of the channels of ``names`` (those of ``cs`` but its last
        ``cells_since`` cells), carry the other values as priors, and learn them again."""
        for a in range(self.axes):
            fit = self.fits[a]
            carried: dict[Key, Prior] = {}
            if fit is not None:
                for i, key in enumerate(fit.layout.names):
                    if key[0] in names:
                        continue
                    base = self._base_prior(key, a)[1]
                    sd = min(max(2.0 * math.sqrt(max(fit.cov[i, i], 0.0)), CARRIED_SD_FLOOR), base)
                    carried[key] = (float(fit.theta[i]), sd)
            self.carried[a] = carried
        for other in self.sets.values():
            if any(n in other.names for n in names):
                other.clear(keep_recent=cells_since if other is cs else 0)
        self._cells = cs.cells if cs is not None else max((s.cells for s in self.sets.values()), default=0)
        self._next_fit = self.settings.first_fit_cells
        self._selected_at = 0
        self._early = 0
        self._due = True
        for n in names:
            self.guesses.pop(n, None)
            if n in self.own:
                self.own[n].reset()

    # -- learning ------------------------------------------------------------------------------------
    def _learn(self, t: float, params: ParamState) -> ParamProposal | None:
        if self._jump is not None:
            return self._jumped(t, params)
        for cs in self.sets.values():
            alarm = cs.flush()
            if alarm is not None:
                self._changed(cs, *alarm)
        estimates: Estimates = {}
        method = "first guess"
        if self._cells >= self._next_fit and self._fit(estimates):
            method = "spectral fit"
            st = self.settings
            self._next_fit = int(min(self._cells * st.fit_growth, self._cells + st.max_fit_interval))
            self._early = len(st.early_cells)
        else:
            # (also when no channel set has a complete segment yet: a fit without data does not
            # consume the schedule, the first guess serves until one has)
            self._guess(estimates)
            early = self.settings.early_cells
            while self._early < len(early) and self._cells >= early[self._early]:
                self._early += 1
        self._matched(estimates, params)
        if not estimates:
            return None
        change, self._change = self._change, None
        T = self._base_T()
        evidence: dict[str, Any] = {"method": method, "cells": self._cells, "cell_length": T}
        if change is not None:
            evidence["change_detected"] = change
        fit_info = [f for f in self.fits if f is not None]
        if method == "spectral fit" and fit_info:
            evidence["ordinates"] = round(min(f.ordinates for f in fit_info), 1)
            q = estimates.get((MOTION, "q"))
            if q is not None and q[0] is not None:
                evidence["motion_q"] = [None if v is None else [v.value, v.se] for v in q]
        # the first guesses (at the start and after a change) are worth having at once: they come on
        # their own schedule; the fits at most every min_interval_cells
        interval = self.settings.min_interval_cells * T if method == "spectral fit" else 0.0
        if self._cells >= 2 * self.settings.first_fit_cells:
            # settled statistics: no faster than the filter settles (at the start, and after a change,
            # the first estimates are worth having at once)
            interval = max(interval, filter_time_constant(params))
        proposal = self.policy.propose(estimates, params, t, interval, evidence, urgent=change is not None,
                                       floors=self._floors())
        if proposal is not None and method == "first guess":
            # (the samples still in the vehicle's history are taken again with it: a first guess is
            # worth the most at the very start)
            proposal = proposal._replace(since=t)
        return proposal

    def _jumped(self, t: float, params: ParamState) -> ParamProposal | None:
        """A sensor's innovations jumped (:class:`~adaptnav.tuning.jump.JumpWatch`): its new level at
        once, and its statistics start afresh as after a detected change."""
        sensor, sigma2, count = self._jump
        self._jump = None
        for cs in self.sets.values():
            if sensor in cs.names:
                self._changed(cs, np.array([[c.name == sensor for c in cs.channels]] * self.axes),
                              np.full((self.axes, len(cs.channels)), float(count)))
                break
        self._due = False
        se = math.sqrt(2.0 / count)
        estimates: Estimates = {(sensor, "sigma2"): [Learned(v, se, True, count, "innovation jump")
                                                     for v in sigma2]}
        change, self._change = self._change, None
        evidence: dict[str, Any] = {"method": "innovation jump", "sensor": sensor,
                                    "change_detected": change or {"sensors": [sensor], "cells_since": count}}
        proposal = self.policy.propose(estimates, params, t, 0.0, evidence, urgent=True, floors=self._floors())
        return proposal._replace(since=t) if proposal is not None else None

    def _base_T(self) -> float:
        plan = self.grid.plan if self.grid else None
        return plan.T if plan is not None else 1.0

    def _guess(self, estimates: Estimates) -> None:
        """The first guess of the white levels: from the residual cross-correlations on the grid and
        from each sensor's own-rate residuals, the lower of the two (both bound sigma2 from above)."""
        found: dict[tuple[str, int], Guess] = {}
        for cs in self._live_sets():
            cov = cs.residual_covariance()
            if cov is None:
                continue
            for a in range(self.axes):
                for name, g in first_guess(cs.channels, cs.T, cov[a], cs.n_moments).items():
                    found[name, a] = g
        for name, own in self.own.items():
            for a in range(self.axes):
                g = own.guess(a)
                if g is not None and ((name, a) not in found or g.sigma2 < found[name, a].sigma2):
                    found[name, a] = g
        params = self.params
        for (name, a), g in found.items():
            used = params.sensors[name][a].sigma2 if params is not None and name in params.sensors else None
            if g.method.endswith("residual variance") and used is not None and g.sigma2 > used:
                continue  # one channel's residual bounds its sigma2 from above: it can only lower it
            estimates.setdefault((name, "sigma2"), [None] * self.axes)[a] = Learned(
                g.sigma2, g.se_log, g.se_log < 1.0, self._cells, g.method)
            if a == 0:
                self.guesses[name] = (g.sigma2, g.se_log)

    def _live_sets(self) -> list[ChannelSet]:
        return [cs for cs in self.sets.values() if cs.cells > 0]

    def _fit(self, estimates: Estimates) -> bool:
        """The spectral fit (see :meth:`_fit_axis`). While the axes have the same parameters, their
        statistics are pooled and fitted once; whenever the slow components are chosen again, each axis
        is also fitted alone, and axes whose estimates disagree are fitted apart from then on. Returns
        whether some axis had spectra to fit."""
        sets = self._live_sets()
        if not any(axis_data(sets, 0)):
            return False
        select = self._cells >= SELECT_GROWTH * self._selected_at
        pooled = self.axes > 1 and self.settings.pool_axes and not self._apart and self._axes_equal()
        if pooled:
            self._fit_pooled(sets, select, estimates)
        else:
            for a in range(self.axes):
                self._fit_one(axis_data(sets, a), a, select, estimates)
        if select:
            self._selected_at = self._cells
        return True

    def _axes_equal(self) -> bool:
        p = self.params
        return p is None or len(p.groups()) == 1

    def _fit_pooled(self, sets: list[ChannelSet], select: bool, estimates: Estimates) -> None:
        together: Estimates = {}
        fit = self._fit_one(pooled_data(sets), 0, select, together)
        if fit is None:
            return
        if select and self._cells >= APART_CELLS:
            alone: Estimates = {}
            for a in range(self.axes):
                self._fit_one(axis_data(sets, a), a, False, alone, structure=self.structure[0], check=False)
            if _disagree(alone, self.axes):
                self._apart = True
                for a in range(1, self.axes):
                    self._limits[a] = dict(self._limits.get(0, {}))
                for key, per in together.items():
                    if key not in alone:
                        alone[key] = [per[0]] * self.axes
                estimates.update(alone)
                return
        for key, per in together.items():
            estimates[key] = [per[0]] * self.axes
        for a in range(1, self.axes):
            self.fits[a] = fit
            self.structure[a] = list(self.structure[0])
            self._limits[a] = dict(self._limits.get(0, {}))

    def _fit_one(self, data: list, a: int, select: bool, estimates: Estimates,
                 structure: list[str] | None = None, check: bool = True) -> FitResult | None:
        """One fit (of an axis, or of the pooled axes as axis 0); ``check`` False: a quick look, no
        search for undetected components."""
        if not data:
            return None
        if structure is not None:
            self.structure[a] = list(structure)
        try:
            with np.errstate(all="ignore"):
                fit, motion_free = self._fit_axis(data, a, select)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError, OverflowError, ZeroDivisionError):
            return None
        if not np.all(np.isfinite(fit.theta)) or not np.all(np.isfinite(fit.cov)):
            return None
        self.fits[a] = fit
        integrating = {c.name for d in data for c in d.channels if c.kind != "position"}
        estimates_from_fit(fit, a, self.axes, estimates, observed_band(data)[0], integrating)
        if check and select:
            self._limits[a] = self._undetected(data, fit, a)
        if check:
            for key, values in self._limits.get(a, {}).items():
                estimates.setdefault(key, [None] * self.axes)[a] = values
        if not motion_free:
            for name in ("q", "C2", "beta"):
                v = estimates.get((MOTION, name), [None] * self.axes)[a]
                if v is not None:
                    estimates[(MOTION, name)][a] = v._replace(learned=False)
        return fit

    def _fit_axis(self, data: list, a: int, select: bool) -> tuple[FitResult, bool]:
        """One axis; returns the fit and whether its motion is learned. Whenever the data behind the
        statistics have doubled, the slow components are chosen again (stepwise,
        :func:`~adaptnav.tuning.fitting.select_structure`), the motion held at the value in use (chosen
        jointly with the motion, the tide gauge of tests/test_tuning_auto.py lost 10 % against its fixed
        priors). The motion's level then stays at the value in use unless the likelihood ratio with every
        channel's slow component free demands a change (:func:`~adaptnav.tuning.fitting.motion_supported`):
        one channel cannot tell its slow error from the signal (§12.2)."""
        warm = self._start_point(a)
        prior = partial(self._prior, a=a)
        params = self.params
        m = params.motion[a] if params is not None else None
        used = 2.0 * m.beta * m.C2 if m is not None else 0.0
        if not used > 0.0:
            return fit_structure(data, self.structure[a], prior, warm), True
        key = (MOTION, "q")
        held = math.log(used)

        def pinned(k: Key) -> Prior:
            return (held, 1e-3) if k == key else prior(k)

        held_fit = None
        if select:
            start = {**warm, key: held}
            held_fit, slow = select_structure(data, self.structure[a], self._configured_slow(a), pinned, start)
            self.structure[a] = sorted(slow)
        free = fit_structure(data, self.structure[a], prior, _theta(held_fit) if held_fit is not None else warm)
        st = self.settings
        change = abs(float(free.theta[free.layout.index(*key)]) - held)
        if change <= max(st.z_retune * free.se(*key), math.log1p(st.min_change)):
            return free, True
        if motion_supported(data, prior, _theta(free), used):
            return free, True
        if held_fit is None:
            held_fit = fit_structure(data, self.structure[a], pinned, {**_theta(free), key: held})
        return held_fit, False

    def _undetected(self, data: list, fit: FitResult, a: int) -> dict[Key, Learned]:
        """Slow components of velocity meters and accelerometers that the data neither show nor exclude
        (:func:`~adaptnav.tuning.fitting.slow_profiles`) enter at the level of least expected position
        error over their posterior (:func:`~adaptnav.tuning.choice.choose_level`), or not at all when
        leaving them out costs no more, marked not learned: the data did not ask for them, the expected
        loss did."""
        integrating = {c.name for d in data for c in d.channels if c.kind != "position"}
        out: dict[Key, Learned] = {}
        params = self.params
        if params is None:
            return out
        try:
            limits = slow_profiles(data, fit, self.structure[a], partial(self._prior, a=a), integrating)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError, OverflowError, ZeroDivisionError):
            return out
        sensors = {name: per_axis[a] for name, per_axis in params.sensors.items()}
        for name, (upper, gamma, profile) in limits.items():
            if name not in sensors:
                continue
            qb = choose_level(params.motion[a], sensors, name, gamma, upper, profile)
            if not qb > 0.0:
                continue
            for key, value in (("q_b", qb), ("gamma", gamma), ("B2", qb / (2.0 * gamma))):
                out[(name, key)] = Learned(value, UNDETECTED_SE, False, fit.ordinates, "least expected loss",
                                           prudent=True)
        return out

    def _configured_slow(self, a: int) -> set[str]:
        """Sensors whose slow component was given (B2 > 0 with gamma > 0): always in the model."""
        out = set()
        for owner, (values, _) in self.origin.items():
            if owner != MOTION and values[a].B2 > 0.0 and values[a].gamma > 0.0:
                out.add(owner)
        return out

    def _start_point(self, a: int) -> dict[Key, float]:
        """The previous fit of the axis, completed with the first guesses of the white levels."""
        start: dict[Key, float] = {}
        fit = self.fits[a]
        if fit is not None:
            for i, key in enumerate(fit.layout.names):
                start[key] = float(fit.theta[i])
        for name, (s2, _) in self.guesses.items():
            start.setdefault((name, "sigma2"), math.log(s2))
        return start

    def _prior(self, key: Key, a: int = 0) -> Prior:
        """The prior (mean, sd) of a log-parameter: carried over a change, else centred on the values
        the owner had when it was first seen (a default, the configuration, or a std claim)."""
        carried = self.carried[a].get(key) if a < len(self.carried) else None
        if carried is not None:
            return carried
        return self._base_prior(key, a)

    def _base_prior(self, key: Key, a: int) -> Prior:
        st = self.settings
        owner, name = key
        T = self._base_T()
        origin = self.origin.get(owner)
        source = origin[1] if origin is not None else "prior"
        sd_level = st.config_sd if source == "config" else st.prior_sd
        sd_rate = st.config_sd if source == "config" else st.prior_sd_rate
        if owner == MOTION:
            m: MotionParams = origin[0][a] if origin is not None else MotionParams()
            beta = m.beta if 1e-6 < m.beta * T < 0.3 else 0.01 / T
            if name == "q":
                return math.log(max(2.0 * m.beta * m.C2, 1e-300)), sd_level
            return math.log(beta), sd_rate
        p: SensorParams | None = origin[0][a] if origin is not None else None
        sigma2 = p.sigma2 if p is not None else 1.0
        if name == "sigma2":
            hints = self.hints.get(owner)
            if hints:
                return math.log(float(np.median(hints))), st.hint_sd
            return math.log(sigma2), sd_level
        if name == "q_b":
            if p is not None and p.B2 > 0.0 and p.gamma > 0.0:
                return math.log(2.0 * p.gamma * p.B2), sd_level
            s2 = self.guesses.get(owner, (sigma2, 0.0))[0]
            return math.log(s2 * (0.01 / T) ** 2), st.prior_sd
        if p is not None and p.gamma > 0.0:
            return math.log(p.gamma), sd_rate
        return math.log(0.01 / T), st.prior_sd_rate

    # -- sparse sensors ------------------------------------------------------------------------------
    def _match(self, sensor: str, obs: Observation, previous: float | None, params: ParamState) -> None:
        if previous is None or not obs.results or sensor not in params.sensors:
            return
        m = self.matching.get(sensor)
        if m is None:
            m = self.matching[sensor] = InnovationMatching(self.axes)
            self._due = True
        m.add(obs.results, obs.groups, obs.sample.t - previous, tuple(p.sigma2 for p in params.sensors[sensor]))
        if m.n[0] in (8, 16, 32) or m.n[0] % 64 == 0:
            self._due = True

    def _matched(self, estimates: Estimates, params: ParamState) -> None:
        for sensor, m in self.matching.items():
            if sensor not in params.sensors:
                continue
            for a in range(self.axes):
                e = m.estimate(a)
                if e is None or e[2] < 8:
                    continue
                estimates.setdefault((sensor, "sigma2"), [None] * self.axes)[a] = Learned(
                    e[0], e[1], True, e[2], "innovation matching")

    # -- persistence ---------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        from adaptnav.tuning.persistence import snapshot_auto

        return snapshot_auto(self)

    def restore(self, snap: dict) -> None:
        from adaptnav.tuning.persistence import restore_auto

        restore_auto(self, snap)
