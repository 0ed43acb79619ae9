"""The conductor of one vehicle: it calls the roles in a fixed order and holds no numerics of its own.

For every sample the engine accepted:

1. presence: a sensor seen for the first time joins (its error blocks enter the model);
2. history: a late sample makes the vehicle go back (:mod:`adaptnav.rewinding`, over the states
   :mod:`adaptnav.filters.history` keeps), else the state before the sample is kept;
3. filters: predict every axis to the sample time (:class:`~adaptnav.filters.bank.FilterBank`);
4. structure policy: judge the sample's innovation (use, leave out, isolate, restore);
5. filters: update with it, or not;
6. accuracy indicator: the published variance; the estimate goes out;
7. tuner and accuracy self-check: the samples that became final, once each, in time order; a
   parameter proposal is applied bumplessly (:meth:`Vehicle.apply_proposal`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from adaptnav.accuracy import INDICATORS, AccuracyIndicator, Indication
from adaptnav.config import EngineConfig
from adaptnav.filters.bank import FilterBank
from adaptnav.filters.history import Entry, ReorderHistory
from adaptnav.filters.kalman import UpdateResult, normalized
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import DELAY, ParamState
from adaptnav.rewinding import Rewinder
from adaptnav.structure import POLICIES, Decision, StructurePolicy
from adaptnav.structure.mode import steady_mode
from adaptnav.structure.presence import Presence, SensorTrack
from adaptnav.tuning import TUNERS, Observation, ParamProposal, Tuner
from adaptnav.types import Code, Estimate, Event, EventType, Mode, Output, ParamReport, SensorSample

_INNOVATION_FIELDS = ("innovation", "innovation_sensor", "innovation_used")


def _with_delays_of(older: ParamProposal, newer: ParamProposal) -> ParamProposal:
    """``newer``, which replaces ``older`` before either was applied, with the time offsets of ``older``
    it does not set itself (an offset is learned apart from the other values: it is not superseded)."""
    kept = {s: d for s, d in (older.delays or {}).items() if s not in (newer.delays or {})}
    if not kept:
        return newer
    se = {k: v for k, v in (older.se or {}).items() if k[0] in kept and k[1] == DELAY}
    n = {k: v for k, v in (older.n or {}).items() if k[0] in kept and k[1] == DELAY}
    return newer._replace(delays={**kept, **(newer.delays or {})}, se={**se, **(newer.se or {})},
                          n={**n, **(newer.n or {})})


class Vehicle:
    """One vehicle's estimator: its sensors, parameters, filters and the roles that decide."""

    def __init__(self, name: str, config: EngineConfig, n_axes: int) -> None:
        self.name = name
        self.config = config
        self.axis_names = config.axes_for(name)
        self.n_axes = n_axes
        self.presence = Presence()
        self.params = ParamState.uniform(config.motion_for(name), n_axes, config.motion_source(name))
        self.bank: FilterBank | None = None
        self.policy: StructurePolicy = POLICIES[config.structure].from_config(name, config)
        self.history = ReorderHistory(config.reorder_window, self.policy.lookback)
        self.rewinder = Rewinder(self)
        self.tuner: Tuner = TUNERS[config.tuning].from_config(name, config)
        self.indicator: AccuracyIndicator = INDICATORS[config.accuracy].from_config(name, config)
        self.seq = 0
        self.last_estimate: Estimate | None = None
        self._next_params_t: float | None = None
        self._proposal: ParamProposal | None = None
        """A proposal made while samples were finalised by a change of the model, applied next."""
        self.defer_proposals = False
        """While set (a late sample taken in its time order), a proposal waits for the next sample."""
        self._observing = self.tuner.observes or self.indicator.observes
        """Whether a role looks at final samples (else they are not handed out at all)."""
        self._mode_key: tuple[str, ...] | None = None
        self._mode = Mode.MEMORY
        self._isolating: tuple[str, float] | None = None
        """(sensor, fault onset) of an isolation whose samples since the onset are to be taken out."""

    # -- structure ---------------------------------------------------------------------------------
    def _rebuild(self) -> list[Output]:
        """Hand the filters the model of the current sensors and parameters, bumplessly; no going back
        across it. Returns what finalising the history said."""
        if self.bank is None:
            self.bank = FilterBank(self.params)
            final: list[Entry] = []
        else:
            self.bank.rebuild(self.params)
            final = self.history.clear(self.bank.t)
        self.structure_changed()
        return self.finalize(final, apply=False)

    def structure_changed(self) -> None:
        """Call after a sensor joins, is switched, or its liveliness changes."""
        self.presence.update()

    def track(self, sensor: str) -> SensorTrack | None:
        """The presence and timing of ``sensor``, if it has joined."""
        return self.presence.tracks.get(sensor)

    @property
    def sensor_count(self) -> int:
        """How many sensors have joined."""
        return len(self.presence.tracks)

    def uses(self) -> str:
        """The sensors in use, as event text."""
        return ", ".join(self.presence.in_use) or "nothing"

    def announce(self, sensor: str, on: bool | None = None, alive: bool | None = None) -> bool:
        """A command or liveliness change of a sensor that has not joined yet, kept for when it joins;
        False if it changes nothing."""
        return self.presence.announce(sensor, on, alive)

    def inherit_announcements(self, previous: Vehicle) -> None:
        """What was commanded and announced of ``previous``'s sensors, joined or not, kept for when they
        join this vehicle (a vehicle started afresh in ``previous``'s place)."""
        mine, theirs = self.presence, previous.presence
        mine.announced.update(theirs.announced)
        mine.announced_alive.update(theirs.announced_alive)
        for name, track in theirs.tracks.items():
            mine.announced[name] = track.commanded_on
            if track.alive is not None:
                mine.announced_alive[name] = track.alive

    def switch(self, sensor: str, on: bool | None = None, alive: bool | None = None) -> bool:
        """A command (``on``: ``sensor_on`` / ``sensor_off``) or a liveliness change (``alive``) of a
        sensor that has joined; False if it changes nothing."""
        track = self.presence.tracks[sensor]
        before = track.commanded_on, track.alive
        if on is not None:
            track.commanded_on = on
        if alive is not None:
            track.alive = alive
        if (track.commanded_on, track.alive) == before:
            return False
        self.structure_changed()
        return True

    def join(self, sensor: str, kind: str, t: float) -> list[Output]:
        """A sensor seen for the first time: add its error blocks to the model (its configured kind
        wins over the sample's)."""
        params, source = self.config.sensor_source(self.name, sensor, kind)
        announced_alive = sensor in self.presence.announced_alive
        self.presence.join(sensor, params.kind, params.period)
        self.params = self.params.with_sensor(sensor, params, source)
        outputs: list[Output] = []
        if not announced_alive:
            outputs.append(Event(self.name, t, EventType.SENSOR_JOINED, sensor,
                                 f"{params.kind} sensor, sigma2={params.sigma2:g}", Code.FIRST_SAMPLE))
        outputs += self._rebuild()
        outputs.append(Event(self.name, t, EventType.STRUCTURE, sensor, f"filter uses {self.uses()}",
                             Code.FIRST_SAMPLE))
        return outputs

    def remove(self, sensor: str, t: float) -> list[Output]:
        """Take a sensor's blocks out of the model (its error states are marginalised out); it joins
        again, from its priors, with its next sample."""
        self.presence.remove(sensor)
        self.params = self.params.without_sensor(sensor)
        outputs = self._rebuild()
        outputs.append(Event(self.name, t, EventType.STRUCTURE, sensor,
                             f"removed from the model; filter uses {self.uses()}", Code.REMOVED))
        return outputs

    def set_params(self, motion: MotionParams | tuple[MotionParams, ...] | None = None,
                   sensors: dict[str, SensorParams | tuple[SensorParams, ...]] | None = None,
                   t: float | None = None, reason: str = "new parameters", source: str = "config",
                   se: dict[tuple[str, str], tuple[float, ...]] | None = None,
                   n: dict[tuple[str, str], int] | None = None, evidence: dict[str, Any] | None = None,
                   code: Code = Code.PARAMS) -> list[Output]:
        """Retune: new parameter values (one for every axis, or a tuple per axis) take effect from the
        next sample, without a jump of the state (the standard errors ``se`` and sample counts ``n`` of
        the owners given replace theirs, :meth:`ParamState.with_values`)."""
        return self._retune(self.params.with_values(motion, sensors, source, se, n), t, reason, code, evidence)

    def apply_proposal(self, proposal: ParamProposal, t: float | None) -> list[Output]:
        """Retune with a tuner's proposal (learned values, with their standard errors and evidence); its
        time offsets go into the sensors' error models as they are now. A sensor's offset changes only
        through the proposal's ``delays`` (error models proposed from older values keep the one in use)."""
        p = proposal
        sensors, se, n = dict(p.sensors or {}), dict(p.se or {}), dict(p.n or {})
        delays = {name: self.params.delay(name) for name in sensors if name in self.params.sensors}
        delays.update({name: d for name, d in (p.delays or {}).items() if name in self.params.sensors})
        for name, delay in delays.items():
            if name not in sensors:  # only the offset is new: the sensor's other values stay as they are
                se.update({k: v for k, v in self.params.se.items() if k[0] == name and k not in se})
                n.update({k: v for k, v in self.params.n.items() if k[0] == name and k not in n})
            base = sensors.get(name, self.params.sensors[name])
            per_axis = base if isinstance(base, tuple) else (base,) * self.params.axes
            if any(q.delay != delay for q in per_axis):
                sensors[name] = tuple(q.replace(delay=delay) for q in per_axis)  # type: ignore[misc]
            else:
                sensors[name] = per_axis
        return self._retune(self.params.with_values(p.motion, sensors or None, "learned", se, n), t,
                            p.reason or "learned parameters", Code.LEARNED, p.evidence)

    def _retune(self, params: ParamState, t: float | None, reason: str, code: Code,
                evidence: Mapping[str, Any] | None) -> list[Output]:
        """Hand the filters and the structure policy new parameters, bumplessly; the retune event and
        the parameter report."""
        self.params = params
        outputs: list[Output] = []
        if self.bank is not None:
            outputs += self._rebuild()
            # the kept covariance was computed with the old values: at least the new ones' steady state
            self.bank.make_consistent(self._intervals())
        self.policy.retuned(self.params)
        stamp = t if t is not None else (self.bank.t if self.bank is not None and self.bank.t else 0.0)
        outputs += [Event(self.name, stamp, EventType.RETUNE, None, reason, code, evidence),
                    self.param_report(stamp)]
        return outputs

    def _intervals(self) -> dict[str, float]:
        """The sample interval of every sensor in use (its period, or its typical interval)."""
        intervals = {}
        for name in self.presence.in_use:
            track = self.presence.tracks[name]
            interval = track.period or track.typical_interval
            if interval:
                intervals[name] = interval
        return intervals

    def mode(self) -> Mode:
        """``initializing`` while a coordinate in use is still diffuse; else the structure policy's
        override, if it has one (e.g. ``degraded`` during an unresolved conflict), or the mode of the
        sensors in use."""
        in_use = self.presence.in_use
        if in_use and self.bank is not None and self.bank.position_diffuse():
            return Mode.INITIALIZING
        override = self.policy.mode_override
        if override is not None:
            return override
        if in_use is not self._mode_key:  # (a new tuple whenever the sensors in use change)
            self._mode_key, self._mode = in_use, steady_mode(self.presence.kinds_in_use())
        return self._mode

    # -- data --------------------------------------------------------------------------------------
    def take(self, sensor: str, sample: SensorSample) -> list[Output]:
        """One accepted sample: the estimate right after it, and what happened on the way."""
        outputs: list[Output] = []
        if sensor not in self.presence.tracks:
            outputs += self.join(sensor, sample.kind, sample.t)
        track = self.presence.tracks[sensor]
        delay = self.params.delay(sensor)
        t = sample.t - delay  # the time the sample measured, in the vehicle's time reference
        if track.kind != sample.kind:
            return outputs + self._take_unusable(track, sample, t, f"kind {sample.kind!r}, sensor is {track.kind!r}")
        bank = self.bank
        assert bank is not None
        newest = bank.t
        events: list[Output] = []
        entry = Entry(t, sensor, sample, None)
        final_now = True
        if newest is not None and t < newest:
            if self.history.can_reorder(t):
                return outputs + self.rewinder.reorder(sensor, sample, t)
            # Too late to go back: taken at the current time (the prediction does nothing); said only
            # when more than the sensor's time offset explains
            if newest - t > abs(delay):
                events.append(Event(self.name, sample.t, EventType.ALARM, sensor,
                                    f"{newest - t:.3g} s older than the newest sample: taken at the current time",
                                    Code.LATE))
            if self.params.has_delays:  # at the current time for every role (a retune may lie between)
                entry = Entry(newest, sensor, sample, None)
            final = self.history.clear(newest)
        elif newest is not None and t - newest > self.config.max_gap:
            events.append(self.restart(t, f"a gap of {t - newest:.3g} s in the data"))
            final = self.history.clear(t)
        elif self.history.enabled:
            self.rewinder.keep_state(entry)
            final = self.history.record(entry)
            final_now = False
        else:
            final = []
        estimate, judged = self.step(track, sample, entry)
        outputs.append(estimate)
        outputs += events
        outputs += judged
        if self._next_params_t is None or sample.t >= self._next_params_t:
            outputs.append(self.param_report(sample.t))
        if final_now:
            final.append(entry)
        if self._isolating is not None:
            isolated, since = self._isolating
            self._isolating = None
            self.rewinder.without(isolated, since)
        if final:
            outputs += self.finalize(final)
        return outputs

    def step(self, track: SensorTrack, sample: SensorSample, entry: Entry) -> tuple[Estimate, list[Output]]:
        """Predict, judge, update; the estimate (at the sample's stamp) and the policy's events. The
        filters work at the entry's time: the stamp less the sensor's time offset."""
        bank = self.bank
        assert bank is not None
        t = entry.t
        sample = entry.measured()
        stamp = entry.sample.t
        sensor = track.name
        bank.predict(t)
        events: list[Output] = []
        results: tuple[UpdateResult, ...] = ()
        used = False
        if track.present:
            interval = track.interval(t)
            if interval is not None and interval > 0.0:
                innovations = bank.innovate(sensor, sample.value, interval)
                verdict = self.policy.judge(sensor, sample, innovations, self.presence)
                decision = verdict.decision
                if decision is Decision.RESTORE or (decision is Decision.USE and not track.isolated):
                    results = bank.apply(innovations)
                    used = True
                else:
                    results = bank.skip(innovations)
                if decision is Decision.ISOLATE or decision is Decision.RESTORE:
                    track.isolated = decision is Decision.ISOLATE
                    self.structure_changed()
                    if decision is Decision.ISOLATE and verdict.since is not None:
                        self._isolating = (sensor, verdict.since)
                events += verdict.events
            if bank.integrated(sensor):
                bank.restart_integrator(sensor)
        track.accept(t)
        entry.result = (results, used)
        fields = self._innovation_fields(sensor, results, used) if self.config.innovations else None
        ahead = stamp - bank.t if self.params.has_delays and bank.t is not None else 0.0
        return self.estimate(stamp, fields, ahead), events

    def _innovation_fields(self, sensor: str, results: tuple[UpdateResult, ...], used: bool) -> dict | None:
        """With ``config.innovations``: the optional Estimate fields of the sample just taken, its
        innovation per axis in units of its predicted standard deviation, its sensor and whether it
        was used (none for a sample that was not compared, or observed a direction for the first time)."""
        per_group = normalized(results) if results and self.config.innovations else None
        if per_group is None:
            return None
        assert self.bank is not None
        per_axis = [0.0] * self.n_axes
        for group, values in zip(self.bank.groups, per_group, strict=True):
            for a, value in zip(group, values, strict=True):
                per_axis[a] = value
        return dict(zip(_INNOVATION_FIELDS, (per_axis, sensor, used), strict=True))

    def restart(self, t: float, why: str) -> Event:
        """Start the filters again from the priors (the sensors and their bookkeeping stay)."""
        assert self.bank is not None
        self.bank.restart()
        for track in self.presence.tracks.values():
            track.last_t = None
        return Event(self.name, t, EventType.STRUCTURE, None, f"{why}: estimator restarted from its priors", Code.GAP)

    def _take_unusable(self, track: SensorTrack, sample: SensorSample, t: float, why: str) -> list[Output]:
        """A well-formed sample the filter must not use (measured at ``t``): predict only, estimate, and
        an alarm the first time it happens to this sensor."""
        assert self.bank is not None
        final = self.history.clear(self.bank.t)
        self.bank.predict(t)
        track.accept(t)
        outputs: list[Output] = [self.estimate(sample.t)]
        if not track.unusable_reported:
            track.unusable_reported = True
            outputs.append(Event(self.name, sample.t, EventType.ALARM, track.name, f"{why}: its samples are not used",
                                 Code.KIND_MISMATCH))
        return outputs + self.finalize(final)

    # -- final samples: the tuner and the accuracy self-check --------------------------------------
    def finalize(self, entries: list[Entry], apply: bool = True) -> list[Output]:
        """Hand the final samples to the tuner and the accuracy indicator, once each, in time order;
        apply the tuner's last proposal (or keep it for the next sample when ``apply`` is False)."""
        outputs: list[Output] = []
        if not self._observing or (not entries and (self._proposal is None or not apply)):
            return outputs
        assert self.bank is not None
        groups = tuple(self.bank.groups)
        for e in entries:
            results, used = e.result if e.result is not None else ((), False)
            track = self.presence.tracks.get(e.sensor)
            kind = track.kind if track is not None else e.sample.kind
            observation = Observation(e.sensor, kind, e.measured(), results, groups, used, e.sample.t)
            proposal = self.tuner.observe(observation, self.params)
            if proposal is not None:
                self._proposal = proposal if self._proposal is None else _with_delays_of(self._proposal, proposal)
            outputs += self.indicator.observe(observation, self.params)
        if apply and self._proposal is not None and not self.defer_proposals:
            p, self._proposal = self._proposal, None
            t = entries[-1].t if entries else self.bank.t
            again = self.rewinder.back_to(p.since) if p.since is not None else []
            outputs += self.apply_proposal(p, t)
            outputs += self.rewinder.retake_all(again)
        return outputs

    @property
    def published(self) -> tuple[int, Estimate | None, float | None]:
        """What the published estimates have counted: the last sequence number, the last estimate and
        the time the next parameter report is due (kept as they were while samples are taken again)."""
        return self.seq, self.last_estimate, self._next_params_t

    @published.setter
    def published(self, value: tuple[int, Estimate | None, float | None]) -> None:
        self.seq, self.last_estimate, self._next_params_t = value

    # -- outputs -----------------------------------------------------------------------------------
    def estimate(self, t: float, fields: dict | None = None, ahead: float = 0.0) -> Estimate:
        """The estimate at ``t``, ``ahead`` seconds after the filters' time, with the accuracy indicator's
        variances and optional fields (and ``fields``)."""
        self.seq += 1
        est = self._estimate(t, self.seq, fields, ahead)
        self.last_estimate = est
        return est

    def _estimate(self, t: float, seq: int, fields: dict | None, ahead: float) -> Estimate:
        assert self.bank is not None
        pos, vel, var_pos, var_vel = self.bank.estimate(ahead)
        mode = self.mode()
        extras = None
        if not self.indicator.passthrough:
            indication = self.indicator.indicate(self.bank, self.params, mode, Indication(var_pos, var_vel))
            var_pos, var_vel, extras = indication
        if fields:
            extras = {**extras, **fields} if extras else fields
        return Estimate(self.name, t, seq, pos, vel, var_pos, var_vel, self.presence.in_use, mode, extras)

    def estimated_again(self, outputs: list[Output]) -> list[Output]:
        """``outputs`` with their estimates made anew from the filters as they are now, at the same
        times and numbers: a sample whose stamps are late is published with the samples of the other
        sensors stamped before it but measured after it, taken again after it."""
        assert self.bank is not None
        now = self.bank.t if self.bank.t is not None else 0.0
        again: list[Output] = []
        for o in outputs:
            if type(o) is Estimate:
                fields = {k: v for k, v in (o.extras or {}).items() if k in _INNOVATION_FIELDS} or None
                new = self._estimate(o.t, o.seq, fields, o.t - now)
                if self.last_estimate is o:
                    self.last_estimate = new
                o = new
            again.append(o)
        return again

    def param_report(self, t: float) -> ParamReport:
        """The parameters in use, with their standard errors (0: not estimated)."""
        self._next_params_t = t + self.config.params_interval
        report = self.params.report(self.name, t)
        extra = self.tuner.reported()
        if not extra:
            return report
        sensors = {s: {**v, **extra[s]} if s in extra else v for s, v in report.sensors.items()}
        return report._replace(sensors=sensors)

    # -- introspection -----------------------------------------------------------------------------
    def state(self) -> dict:
        est = self.last_estimate
        return {
            "vehicle": self.name,
            "axes": list(self.axis_names) if self.axis_names else self.n_axes,
            "estimate": None if est is None else {
                "t": est.t, "seq": est.seq, "position": list(est.position), "velocity": list(est.velocity),
                "var_position": list(est.var_position), "var_velocity": list(est.var_velocity),
                "sensors": list(est.sensors), "mode": est.mode,
            },
            "motion": [m.model_dump() for m in self.params.motion],
            "sensors": {
                name: {"params": [p.model_dump() for p in self.params.sensors[name]], "in_use": tr.in_use,
                       "commanded_on": tr.commanded_on, "alive": tr.alive, "isolated": tr.isolated,
                       "samples": tr.samples, "last_t": tr.last_t}
                for name, tr in self.presence.tracks.items()
            },
            "states": list(self.bank.states) if self.bank else [],
            "mode": self.mode(),
        }

