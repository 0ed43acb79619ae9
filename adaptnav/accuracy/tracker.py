"""Keeps the tangent recursion of every filter (:mod:`.shadow`) in step with the vehicle's filters.

The recursion must see exactly what each filter did, sample by sample, in time order, never twice:
the final samples (:meth:`~adaptnav.accuracy.seam.AccuracyIndicator.observe`) give the gains of the
updates; the estimates (:meth:`~adaptnav.accuracy.seam.AccuracyIndicator.indicate`, called right
after every step) give the filters as they were then: their grouping, models, parameters and
covariance. :class:`FilterShadows` keeps a :class:`Record` of each step until its sample becomes
final, then takes the sample into the recursion, with the filter's own covariance after the step as
the nominal one; a new grouping of the axes, a new model (bumpless retuning, a sensor joining or
leaving) or a restart of the filters is followed as the filters themselves do it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from adaptnav.accuracy.parameters import Parameter, parameters
from adaptnav.accuracy.shadow import GroupShadow
from adaptnav.filters.bank import FilterBank
from adaptnav.filters.kalman import UpdateResult
from adaptnav.filters.recursion import predicted
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import ParamState
from adaptnav.models.statespace import Measurement, StateSpaceModel
from adaptnav.tuning.seam import Observation

_MAX_RECORDS = 100_000
"""Records kept at most (a reorder history that never lets samples go would otherwise grow them)."""


class Record(NamedTuple):
    """The filters right after one step."""

    t: float
    groups: tuple[tuple[int, ...], ...]
    filters: tuple[Any, ...]
    models: tuple[StateSpaceModel | None, ...]
    states: tuple[tuple[str, ...], ...]
    P: tuple[np.ndarray, ...]
    x: tuple[np.ndarray, ...]
    params: ParamState | None
    mode: str = ""


class GroupStep(NamedTuple):
    """What one sample did in one group: its update, the covariance before it (for the pairwise
    self-check) and h' X h of the excess covariance before it (for the self-check's factor)."""

    result: UpdateResult
    measurement: Measurement
    prior: np.ndarray | None
    """None when no other sensor of its kind can be compared with it."""
    excess_prior: float = 0.0
    mean_prior: np.ndarray | None = None
    """h' M before the update, per axis (the part of the innovation the offsets already explain)."""


def same_model(a: StateSpaceModel, b: StateSpaceModel) -> bool:
    """Whether two models are the same numbers (a restored filter has an equal, new model object)."""
    if a is b:
        return True
    if a.states != b.states or set(a.measurements) != set(b.measurements):
        return False
    if not (np.array_equal(a.F, b.F) and np.array_equal(a.Qc, b.Qc) and np.array_equal(a.P0, b.P0)):
        return False
    return all(np.array_equal(m.h, b.measurements[k].h) and m.sigma2 == b.measurements[k].sigma2
               for k, m in a.measurements.items())


class Steadiness:
    """Whether the tangent recursion may rest: what it says (the factors and the budget, relative
    quantities) has stopped changing, to ``tol``, over ``calm`` consecutive computations of them. At
    rest, a sample is taken as it comes only while the filter's position variance after it stays
    within the bounds it kept over the last two windows of ``window`` samples of its sensor, widened
    by ``margin``; any other sample (a structure change, a sample left out, a diffuse update, an excess
    to carry) ends the rest. The derivatives it stops updating are used only relative to their own
    Euler sum (:mod:`.factors`), and change slower than P itself."""

    def __init__(self, window: int = 64, tol: float = 1e-3, calm: int = 4, margin: float = 0.03) -> None:
        self.window = window
        self.tol = tol
        self.calm = calm
        self.margin = margin
        self.asleep = False
        self._current: dict[str, list[float]] = {}
        self._previous: dict[str, list[float]] = {}
        self._bounds: dict[str, tuple[float, float]] = {}
        self._count = 0
        self._last: list[float] | None = None
        self._quiet = 0

    @staticmethod
    def _value(P: tuple[np.ndarray, ...]) -> float:
        return sum(float(p[0, 0]) for p in P)

    def watch(self, sensor: str, P: tuple[np.ndarray, ...]) -> None:
        """The filter's variance after a regular sample (awake)."""
        v = self._value(P)
        b = self._current.get(sensor)
        if b is None:
            self._current[sensor] = [v, v]
        else:
            b[0], b[1] = min(b[0], v), max(b[1], v)
        self._count += 1
        if self._count >= self.window:
            self._previous, self._current, self._count = self._current, {}, 0

    def settle(self, signature: list[float]) -> None:
        """What the recursion says now; rest once it has been calm for long enough."""
        last, self._last = self._last, signature
        if last is None or len(last) != len(signature) or not self._previous:
            self._quiet = 0
            return
        calm = all(abs(a - b) <= self.tol * max(1.0, abs(b)) for a, b in zip(signature, last, strict=True))
        self._quiet = self._quiet + 1 if calm else 0
        if self._quiet >= self.calm:
            envelope = {k: [min(v[0], self._current.get(k, v)[0]), max(v[1], self._current.get(k, v)[1])]
                        for k, v in self._previous.items()}
            self._bounds = {k: (v[0] * (1.0 - self.margin), v[1] * (1.0 + self.margin)) for k, v in envelope.items()}
            self.asleep = True

    def fits(self, sensor: str, P: tuple[np.ndarray, ...]) -> bool:
        b = self._bounds.get(sensor)
        if b is None:
            return False
        v = self._value(P)
        return b[0] <= v <= b[1]

    def reset(self) -> None:
        self.asleep = False
        self._current, self._previous, self._count = {}, {}, 0
        self._last, self._quiet = None, 0

    def snapshot(self) -> dict:
        return {"asleep": self.asleep, "current": self._current, "previous": self._previous,
                "bounds": {k: list(v) for k, v in self._bounds.items()}, "count": self._count,
                "last": self._last, "quiet": self._quiet}

    def restore(self, snap: dict) -> None:
        self.asleep = bool(snap["asleep"])
        self._current = {k: [float(x) for x in v] for k, v in snap["current"].items()}
        self._previous = {k: [float(x) for x in v] for k, v in snap["previous"].items()}
        self._bounds = {k: (float(v[0]), float(v[1])) for k, v in snap["bounds"].items()}
        self._count = int(snap["count"])
        self._last = None if snap["last"] is None else [float(x) for x in snap["last"]]
        self._quiet = int(snap["quiet"])


class FilterShadows:
    """One :class:`GroupShadow` per filter of a vehicle's bank, in step with its final samples."""

    def __init__(self, rates: bool = True) -> None:
        self.rates = rates
        """Whether rate parameters with a standard error get a derivative (else intensities only)."""
        self.records: deque[Record] = deque()
        self.current: Record | None = None
        self.shadows: list[GroupShadow] = []
        self.groups: tuple[tuple[int, ...], ...] = ()
        self.changed = False
        """Whether the last final sample found a new structure of the filters."""
        self._last: tuple | None = None
        self._previous: Record | None = None
        self._kinds: dict[int, tuple[StateSpaceModel, frozenset[str]]] = {}
        self.steady = Steadiness()
        self._filters: tuple[Any, ...] = ()
        self._param_lists: dict[int, tuple[StateSpaceModel, list[Parameter]]] = {}
        self._sources: dict[int, tuple[StateSpaceModel, MotionParams, dict[str, SensorParams], list]] = {}
        """What each model was assembled from (for snapshots)."""

    @property
    def axes(self) -> int:
        return sum(len(g) for g in self.groups)

    # -- the steps ------------------------------------------------------------------------------------
    def record(self, bank: FilterBank, params: ParamState, mode: str = "") -> None:
        """The filters right after a step (going back in time drops the records of later steps: the
        vehicle is taking them again)."""
        t = bank.t
        if t is None:
            return
        records = self.records
        while records and records[-1].t > t:
            records.pop()
        filters = bank.filters
        last = self._last
        if last is not None and last[0] is filters and last[1] is bank.groups:
            # the same lists: no rebuild or restart since (they make new lists), so the same models
            _, _, groups, ftuple, models, states = last
        else:
            groups, ftuple = tuple(bank.groups), tuple(filters)
            models = tuple(f.model for f in filters)
            states = tuple(m.states for m in models)
            self._last = (filters, bank.groups, groups, ftuple, models, states)
        if len(filters) == 1:
            f = filters[0]
            P, x = (f.P,), (f.x,)
        else:
            P, x = tuple(f.P for f in filters), tuple(f.x for f in filters)
        records.append(Record(t, groups, ftuple, models, states, P, x, params, mode))
        if len(records) > _MAX_RECORDS:
            records.popleft()

    @property
    def asleep(self) -> bool:
        """Whether the recursion rests in a steady state (its derivatives are those of the last cycle)."""
        return self.steady.asleep

    def observe(self, obs: Observation, excess: float = 0.0, offset: np.ndarray | None = None
                ) -> list[GroupStep] | None:
        """Take one final sample into the recursion (``excess``: lambda - 1 of its sensor's white noise,
        ``offset``: its persistent offset per axis, from the self-check); None when nothing is known of
        the filters yet."""
        t = obs.sample.t
        record = self._take_record(t)
        if self.current is None:
            return None
        self.changed = self._sync()
        results = obs.results if len(obs.results) == len(self.shadows) else ()
        regular = not self.changed and record is not None and excess == 0.0 and offset is None and \
            all(r.applied and not r.diffuse for r in results) and \
            all(sh.X is None and sh.M is None for sh in self.shadows)
        if self.steady.asleep:
            if regular and self.steady.fits(obs.sensor, record.P):  # type: ignore[union-attr]
                steps = self._resting_steps(obs, results, record)  # type: ignore[arg-type]
                self._previous = record
                return steps
            self._wake()
        steps = []
        for i, shadow in enumerate(self.shadows):
            shadow.predict(t)
            m = shadow.model.measurements.get(obs.sensor)
            if m is None:
                continue
            anchored = record is not None and record.states[i] == shadow.model.states
            if results:
                r = results[i]
                X, M = shadow.X, shadow.M
                prior = shadow.P if obs.kind in self._redundant(shadow.model) else None
                steps.append(GroupStep(r, m, prior, 0.0 if X is None else float(m.h @ X @ m.h),
                                       None if M is None else m.h @ M))
                if r.applied:
                    own = None if offset is None else offset[list(self.groups[i])]
                    shadow.update(obs.sensor, r, nominal=not anchored, excess=excess, offset=own)
            if m.integrator is not None and (results or obs.used):
                shadow.reset_state(m.integrator, nominal=not anchored)
            if anchored:
                shadow.anchor(record.P[i])  # type: ignore[union-attr]
        if regular and results:
            self.steady.watch(obs.sensor, record.P)  # type: ignore[union-attr]
        else:
            self.steady.reset()
        self._previous = record
        return steps

    def _resting_steps(self, obs: Observation, results: tuple[UpdateResult, ...], record: Record) -> list[GroupStep]:
        """The steps of a sample while the recursion rests (the covariance before the update, for the
        pairwise check, is the previous step's predicted)."""
        prev = self._previous
        steps = []
        for i, (shadow, r) in enumerate(zip(self.shadows, results, strict=False)):
            m = shadow.model.measurements.get(obs.sensor)
            if m is None:
                continue
            prior = None
            if prev is not None and len(prev.P) > i and obs.kind in self._redundant(shadow.model):
                dt = record.t - prev.t
                if dt > 0.0:
                    Phi, PhiT, Qd, *_ = shadow.steps.step(dt)
                    prior = predicted(prev.P[i], Phi, PhiT, Qd)
                else:
                    prior = prev.P[i]
            steps.append(GroupStep(r, m, prior))
        return steps

    def _redundant(self, model: StateSpaceModel) -> frozenset[str]:
        """Kinds of which the model has two point sensors or more."""
        hit = self._kinds.get(id(model))
        if hit is None or hit[0] is not model:
            if len(self._kinds) > 64:
                self._kinds.clear()
            kinds = [m.kind for m in model.measurements.values() if not m.integrated]
            hit = self._kinds[id(model)] = (model, frozenset(k for k in kinds if kinds.count(k) > 1))
        return hit[1]

    def _wake(self) -> None:
        """Leave the steady state: the recursion goes on from the previous final sample."""
        prev = self._previous
        for i, shadow in enumerate(self.shadows):
            if prev is not None and len(prev.P) > i and prev.states[i] == shadow.model.states:
                shadow.t = prev.t
                shadow.anchor(prev.P[i])
        self.steady.reset()

    def _take_record(self, t: float) -> Record | None:
        """The record of this final sample's step (None if it was not recorded); older records go, and
        the newest structure seen so far becomes the current one."""
        records = self.records
        while records and records[0].t < t:
            self.current = records.popleft()
        if records and records[0].t == t:
            self.current = records.popleft()
            return self.current
        return None

    # -- following the filters -----------------------------------------------------------------------
    def params_for(self, group: tuple[int, ...], model: StateSpaceModel, params: ParamState | None
                   ) -> list[Parameter]:
        """The parameters of ``model``, the model of ``group`` while ``params`` were in use."""
        hit = self._param_lists.get(id(model))
        if hit is not None and hit[0] is model:
            return hit[1]
        if params is None or params.axes <= group[0]:
            return []
        motion, sensors = params.axis(group[0])
        sensors = {k: v for k, v in sensors.items() if k in model.measurements}
        rates = [key for key, se in params.se.items() if any(s > 0.0 for s in se)] if self.rates else []
        return self._parameters(model, motion, sensors, rates)

    def second(self, model: StateSpaceModel, plist: Sequence[Parameter]) -> list[int]:
        """Indices of the parameters of ``model`` that have a standard error (their second derivatives
        are carried)."""
        src = self._sources.get(id(model))
        uncertain = set(src[3]) if src is not None and src[0] is model else set()
        return [j for j, p in enumerate(plist) if p.key in uncertain and p.intensity]

    def _shadow(self, model: StateSpaceModel, plist: list[Parameter]) -> GroupShadow:
        return GroupShadow(model, plist, second=self.second(model, plist))

    def _parameters(self, model: StateSpaceModel, motion: MotionParams, sensors: dict[str, SensorParams],
                    rates: list[tuple[str, str]]) -> list[Parameter]:
        plist = parameters(model, motion, sensors, rates)
        if len(self._param_lists) > 64:
            self._param_lists.clear()
            self._sources = {id(sh.model): self._sources[id(sh.model)] for sh in self.shadows
                             if id(sh.model) in self._sources}
        self._param_lists[id(model)] = (model, plist)
        self._sources[id(model)] = (model, motion, sensors, rates)
        return plist

    def _sync(self) -> bool:
        """Follow the filters of the current record; whether the structure changed."""
        rec = self.current
        assert rec is not None
        if not self.shadows or rec.groups != self.groups:
            self._follow(rec)
            return True
        if rec.filters != self._filters:
            if None in rec.filters or None in self._filters:
                self._filters = rec.filters  # a restored record, or the first live one after it
            else:
                # new filter objects in the same groups: the filters restarted from their priors
                self.shadows = [self._shadow(m, self.params_for(g, m, rec.params))
                                for g, m in zip(rec.groups, rec.models, strict=True) if m is not None]
                self._filters = rec.filters
                return True
        changed = False
        for i, (shadow, model) in enumerate(zip(self.shadows, rec.models, strict=True)):
            if model is None or model is shadow.model:
                continue
            if same_model(model, shadow.model):
                shadow.model = model
            else:
                plist = self.params_for(rec.groups[i], model, rec.params)
                self.shadows[i] = shadow.remodel(model, plist, self.second(model, plist))
                changed = True
        return changed

    def _follow(self, rec: Record) -> None:
        """A new grouping of the axes (or the first record, or the first after a restore): each new
        group takes over the shadow of the group its first axis was in."""
        old = {a: s for g, s in zip(self.groups, self.shadows, strict=False) for a in g}
        parent_groups = {id(s): tuple(g) for g, s in zip(self.groups, self.shadows, strict=False)}
        shadows = []
        for group, model, states in zip(rec.groups, rec.models, rec.states, strict=True):
            parent = old.get(group[0])
            if model is None:
                if parent is None or parent.model.states != states:
                    return
                model = parent.model
            plist = self.params_for(group, model, rec.params)
            second = self.second(model, plist)
            if parent is None:
                shadows.append(GroupShadow(model, plist, second=second))
            else:
                cols = [parent_groups[id(parent)].index(a) for a in group]
                M = None if parent.M is None else parent.M[:, cols]
                if same_model(model, parent.model) and [p.key for p in plist] == list(parent.keys) and \
                        second == parent.second.tolist():
                    shadows.append(GroupShadow(model, plist, parent.t, parent.P, parent.D, parent.X, second,
                                               parent.H, M=M))
                else:
                    moved = parent.remodel(model, plist, second)
                    moved.M = None if M is None else moved.M[:, cols]
                    shadows.append(moved)
        self.shadows, self.groups, self._filters = shadows, rec.groups, rec.filters

    # -- persistence ---------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        """The recursion's state with what its models were assembled from, and the records of the steps
        that are not final yet (their covariances and means)."""
        def rec_data(r: Record) -> dict:
            return {"t": r.t, "groups": [list(g) for g in r.groups], "states": [list(s) for s in r.states],
                    "P": [p.tolist() for p in r.P], "x": [x.tolist() for x in r.x], "mode": str(r.mode)}

        shadows = []
        for sh in self.shadows:
            src = self._sources.get(id(sh.model))
            if src is None or src[0] is not sh.model:
                return {"groups": [], "shadows": [], "records": [], "current": None, "previous": None,
                        "steady": Steadiness().snapshot()}
            _, motion, sensors, rates = src
            shadows.append({**sh.snapshot(), "motion": motion.model_dump(),
                            "sensors": {k: v.model_dump() for k, v in sensors.items()},
                            "rates": [list(k) for k in rates]})
        return {"groups": [list(g) for g in self.groups], "shadows": shadows,
                "records": [rec_data(r) for r in self.records],
                "current": None if self.current is None else rec_data(self.current),
                "previous": None if self._previous is None else rec_data(self._previous),
                "steady": self.steady.snapshot()}

    def restore(self, snap: dict) -> None:
        """Load a :meth:`snapshot` (the models are assembled again from the parameters it holds)."""
        def rec_from(d: dict) -> Record:
            groups = tuple(tuple(g) for g in d["groups"])
            return Record(float(d["t"]), groups, (None,) * len(groups), (None,) * len(groups),
                          tuple(tuple(s) for s in d["states"]), tuple(np.array(p, dtype=float) for p in d["P"]),
                          tuple(np.array(x, dtype=float) for x in d["x"]), None, d["mode"])

        self.groups, self.shadows = (), []
        shadows = []
        for s in snap["shadows"]:
            motion = MotionParams.model_validate(s["motion"])
            sensors = {k: SensorParams.model_validate(v) for k, v in s["sensors"].items()}
            model = assemble(motion, sensors)
            plist = self._parameters(model, motion, sensors, [tuple(k) for k in s["rates"]])
            if list(model.states) != list(s["states"]) or [list(p.key) for p in plist] != s["keys"]:
                shadows = []
                break
            second = [int(j) for j in s["second"]]
            shadows.append(GroupShadow(model, plist, s["t"], np.array(s["P"], dtype=float),
                                       np.array(s["D"], dtype=float).reshape(len(plist), model.n, model.n),
                                       None if s["X"] is None else np.array(s["X"], dtype=float), second,
                                       np.array(s["H"], dtype=float).reshape(len(second), model.n, model.n),
                                       int(s["predictions"]),
                                       None if s["M"] is None else np.array(s["M"], dtype=float)))
        if shadows:
            self.shadows, self.groups = shadows, tuple(tuple(g) for g in snap["groups"])
        self.records = deque(rec_from(d) for d in snap["records"])
        self.current = None if snap["current"] is None else rec_from(snap["current"])
        self._previous = None if snap["previous"] is None else rec_from(snap["previous"])
        self.steady.restore(snap["steady"])
        self._filters = (None,) * len(self.groups)
