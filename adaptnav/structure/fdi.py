"""Fault detection and isolation, quarantine and re-admission: automatic structure change (book 12.5).

The policy registered as ``"fdi"``. It learns of changes in the book's three ways: a schedule known
in advance (``structure_settings.schedule``, variant 1), announcements (``sensor_on``/``sensor_off``
commands and liveliness, which :class:`~adaptnav.structure.presence.Presence` keeps, variant 2), and
the signals themselves (variant 3), with per-sensor timeouts from each sensor's own rate (a late
sensor is not a failed one: it is not counted in use while silent and is used again with its next
sample). For every sample of a present sensor it runs, in this order:

1. its own tests on its innovation in the vehicle's filter, measured against the sensor's usual level
   (:mod:`.detectors.scale`): a stuck value (:mod:`.detectors.stuck`), a noise burst or large jump
   (sliding-window NIS, :mod:`.detectors.window`), a spike (one sample left out), a clock jump
   (:mod:`.detectors.timing`): the book's "meter-specific symptoms";
2. the pairwise consistency of the sensor with every other sensor in use (:mod:`.pairs`, (12.19));
3. the vote over the inconsistent pairs (:mod:`.vote`): the sensor they point at is isolated; a
   conflict no third sensor resolves leaves both out, and the vehicle runs in the most reliable mode
   the rest allows (memory, dead reckoning; the book's trick 2), published as ``degraded`` until one of
   them is re-admitted.

An isolated sensor leaves the structure bumplessly (its error states stay in the model, unobserved:
an exact marginalisation, so its learned bias is kept and it has no switch-on error when it returns),
and the samples it gave since the onset of its fault are taken out of the estimate (``Verdict.since``).
It stays in *quarantine*: its samples are compared with the estimate of the sensors in use (a CUSUM,
the NIS window and the stuck test on its innovations), and once they agree for ``readmit_after``
seconds it is used again. Every decision is an event with its evidence (test, statistic, threshold,
voters). A sensor that nothing can be compared with is never isolated for its innovations alone
(there is no telling its fault from a parameter change); it gets an alarm, and stuck values and
spikes are still left out.

Thresholds come from the stated false-alarm rate (:mod:`.thresholds`, :func:`.watch.derive`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from adaptnav.filters.kalman import Innovation, normalized
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.settings.structure import ScheduledSwitch, StructureSettings
from adaptnav.structure import plain
from adaptnav.structure.detectors import cusum, scale, stuck, timing, window
from adaptnav.structure.pairs import PairAlarm, PairMonitor, pair_key
from adaptnav.structure.policy import USE, Decision, StructurePolicy, Verdict
from adaptnav.structure.presence import Presence, SensorTrack
from adaptnav.structure.vote import Conflict, Isolation, vote
from adaptnav.structure.watch import SensorWatch, Signal, Thresholds, conflict_margin, fresh_signal
from adaptnav.types import Code, Event, EventType, Mode, SensorSample, key_from_text, key_text

if TYPE_CHECKING:
    from adaptnav.config import EngineConfig
    from adaptnav.models.state import ParamState

DEFAULT_RATE = 1.0
"""Sample rate (Hz) assumed for a sensor until its interval is known."""


def normalised(innovations: Sequence[Innovation]) -> tuple[float, ...] | None:
    """The innovations in units of their predicted standard deviation, one per axis (groups in order);
    None while some group is diffuse (nothing to compare with yet)."""
    groups = normalized(innovations)
    return None if groups is None else tuple(v for group in groups for v in group)


class FdiPolicy(StructurePolicy):
    """Fault detection, isolation, quarantine and re-admission for one vehicle (see the module)."""

    def __init__(self, vehicle: str, settings: StructureSettings, config: EngineConfig | None = None,
                 reorder_window: float = 0.0) -> None:
        from adaptnav.config import EngineConfig

        self.vehicle = vehicle
        self.settings = settings
        self.config = config or EngineConfig()
        self.lookback = settings.lookback
        self._keep = max(settings.lookback, reorder_window) + 1.0
        self.watches: dict[str, SensorWatch] = {}
        self.pairs: dict[tuple[str, str], PairMonitor] = {}
        self._pair_index: dict[str, tuple[tuple[str, str], ...]] = {}
        self.shadows: dict[str, PairMonitor] = {}
        """Per sensor of an unresolved conflict: its pair's filter as it was, updated by it alone."""
        self._schedule: tuple[ScheduledSwitch, ...] = tuple(sorted(
            (s for s in settings.schedule if s.vehicle in (None, vehicle)), key=lambda s: s.t))
        self._schedule_done = 0
        self._saved: dict[int, tuple[float, str, Any]] = {}
        self._learned: dict[str, SensorParams] = {}
        """The parameters in use of sensors the vehicle retuned (first axis), for the pairs' models."""
        self._learned_motion: MotionParams | None = None
        self._next_token = 0
        self._clock = -math.inf

    @classmethod
    def from_config(cls, vehicle: str, config: EngineConfig) -> FdiPolicy:
        return cls(vehicle, config.structure_settings, config, config.reorder_window)

    # -- the mode the vehicle publishes --------------------------------------------------------------
    @property
    def mode_override(self) -> Mode | None:
        """``degraded`` while a conflict is unresolved (all its sensors still in quarantine), else None."""
        for w in self.watches.values():
            if w.conflict and all(self.watches[s].isolated for s in w.conflict if s in self.watches):
                return Mode.DEGRADED
        return None

    # -- judging ---------------------------------------------------------------------------------------
    def judge(self, sensor: str, sample: SensorSample, innovations: Sequence[Innovation],
              presence: Presence) -> Verdict:
        t = sample.t
        track = presence.tracks[sensor]
        watch = self._watch(sensor, track, len(sample.value))
        # A sample judged for the first time may decide; one judged again in a rewind only updates the
        # tests (what it decided stays decided, and the events of a rewind are not published).
        fresh = watch.last_t is None or t > watch.last_t
        events: list[Event] = []
        if fresh:
            watch.last_t = t
            if t > self._clock:
                self._clock = t
            self._apply_schedule(t, presence, events)
            self._check_timeouts(t, sensor, presence, events)
        partners = [s for s in presence.in_use if s != sensor and s in self.watches]
        thr = watch.thresholds_for(self.settings, self._rate(track, t), max(len(partners), 1))
        y = normalised(innovations)
        z = None if y is None else scale.normalise(watch.signal.scale, y)
        spike = z is not None and max(abs(v) for v in z) > thr.spike
        stuck_state = stuck.step(watch.signal.stuck, sample.value, t)
        if watch.isolated:
            verdict = self._quarantine(watch, track, sample, z, spike, stuck_state, thr, fresh, presence)
        else:
            verdict = self._in_use(watch, track, sample, y, z, spike, stuck_state, thr, partners, fresh, presence)
        if events:
            verdict = Verdict(verdict.decision, (*events, *verdict.events), verdict.since)
        return verdict

    def _in_use(self, watch: SensorWatch, track: SensorTrack, sample: SensorSample, y: tuple[float, ...] | None,
                z: tuple[float, ...] | None, spike: bool, stuck_state: stuck.Stuck, thr: Thresholds,
                partners: list[str], fresh: bool, presence: Presence) -> Verdict:
        t = sample.t
        s = self.settings
        sig = watch.signal
        interval = track.interval(t)
        if interval is not None and interval > 0.0:
            # pairs with the sensors in use (they vote) and with those in quarantine (compared with it;
            # a fault must not become their usual level)
            for other in partners:
                self._pair(watch.name, other).observe(watch.name, t, sample.value, interval, track.last_t,
                                                      thr.k, thr.pair_h, s.scale_memory, spike)
            for other in self._quarantined(presence, watch.name):
                self._pair(watch.name, other).observe(watch.name, t, sample.value, interval, track.last_t,
                                                      thr.k, thr.pair_h, s.scale_memory, spike, learn=False)
        win, win_alarm = sig.window, None
        own, own_alarm = sig.cusum, None
        level = sig.scale
        if z is not None and y is not None and not spike:
            win, win_alarm = window.step(sig.window, z, t, s.nis_window, thr.window)
            own, own_alarm = cusum.step(sig.cusum, z, t, thr.k, thr.own_h)
            level = scale.step(sig.scale, y, s.scale_memory)
        previous = track.last_t
        jump = previous is not None and sig.period > 0.0 and timing.is_jump(t - previous, sig.period)
        period = sig.period if previous is None else timing.learn(sig.period, t - previous)
        watch.signal = Signal(level, win, stuck_state, own, period)
        if fresh:
            decided = self._decide(watch, t, stuck_state, win_alarm, own_alarm, thr, not partners, presence)
            if decided is not None:
                return decided
        if spike:
            worst = max(z or (0.0,), key=abs)
            detail = f"innovation {worst:+.3g} sigma beyond {thr.spike:.3g}: an outlier, sample not used"
            return Verdict(Decision.LEAVE_OUT, (self._event(
                EventType.ALARM, watch.name, t, detail, Code.SPIKE,
                {"test": "spike", "statistic": abs(worst), "threshold": thr.spike}),))
        if jump and previous is not None:
            detail = (f"{t - previous:.6g} s since its previous sample, every {sig.period:.6g} s before: "
                      "its clock jumped, sample not used")
            return Verdict(Decision.LEAVE_OUT, (self._event(
                EventType.ALARM, watch.name, t, detail, Code.TIME_JUMP,
                {"test": "timing", "statistic": t - previous, "threshold": sig.period,
                 "tolerance": timing.TOLERANCE}),))
        return USE

    def _decide(self, watch: SensorWatch, t: float, stuck_state: stuck.Stuck, win_alarm: window.WindowAlarm | None,
                own_alarm: cusum.CusumAlarm | None, thr: Thresholds, lone: bool, presence: Presence
                ) -> Verdict | None:
        """What a sensor in use's own tests and the vote decide at a sample judged for the first time."""
        s = self.settings
        if watch.pending is not None and t > watch.pending[2]:
            since, events, _ = watch.pending
            return self._isolate(watch, t, since, events, presence)
        if stuck_state.run >= s.stuck_samples:
            detail = (f"{stuck_state.run} identical values in a row since t={stuck_state.since:.6g}: "
                      "the sensor is stuck")
            event = self._event(EventType.FAULT, watch.name, t, detail, Code.STUCK,
                                {"test": "stuck", "statistic": stuck_state.run, "threshold": s.stuck_samples,
                                 "onset": stuck_state.since})
            return self._isolate(watch, t, stuck_state.since, (event,), presence)
        if win_alarm is not None:
            burst = abs(win_alarm.mean) < win_alarm.mean_square**0.5 / 3.0
            code = Code.BURST if burst else Code.NIS
            what = "a burst of noise" if burst else "a jump"
            detail = (f"NIS {win_alarm.statistic:.3g} over its last {s.nis_window} samples, threshold "
                      f"{thr.window:.3g} (mean z {win_alarm.mean:+.3g}, mean z^2 {win_alarm.mean_square:.3g}): {what}")
            evidence = {"test": "nis_window", "statistic": win_alarm.statistic, "threshold": thr.window,
                        "window": s.nis_window, "mean_square": win_alarm.mean_square, "mean": win_alarm.mean,
                        "onset": win_alarm.onset}
            if not lone:
                event = self._event(EventType.FAULT, watch.name, t, detail, code, evidence)
                return self._isolate(watch, t, win_alarm.onset, (event,), presence)
            alarm = self._lone_alarm(watch, t, detail + "; no other sensor to compare it with: still used", code,
                                     evidence)
            if alarm is not None:
                return Verdict(Decision.USE, (alarm,))
        if lone and own_alarm is not None:
            detail = (f"innovation CUSUM {own_alarm.statistic:.3g} > {thr.own_h:.3g} since "
                      f"t={own_alarm.onset:.6g}, and no other sensor to compare it with: still used")
            alarm = self._lone_alarm(watch, t, detail, Code.CUSUM,
                                     {"test": "cusum", "statistic": own_alarm.statistic, "threshold": thr.own_h,
                                      "onset": own_alarm.onset})
            if alarm is not None:
                return Verdict(Decision.USE, (alarm,))
        return self._vote(watch, t, presence)

    def _lone_alarm(self, watch: SensorWatch, t: float, detail: str, code: Code, evidence: dict) -> Event | None:
        """An alarm about a sensor nothing can be compared with, at most once per ``readmit_after``."""
        last = watch.lone_alarm_t
        watch.lone_alarm_t = t
        if last is not None and t - last < self.settings.readmit_after:
            return None
        return self._event(EventType.ALARM, watch.name, t, detail, code, evidence)

    def _vote(self, watch: SensorWatch, t: float, presence: Presence) -> Verdict | None:
        alarms = {key: pair.alarm for key, pair in self.pairs.items() if pair.alarm is not None}
        if not alarms:
            return None
        decision = vote(alarms, presence.in_use, t, self.settings.vote_wait)
        if isinstance(decision, Isolation):
            return self._isolate_by_vote(watch, t, decision, presence)
        if isinstance(decision, Conflict):
            return self._conflict(watch, t, decision, presence)
        return None

    def _isolate_by_vote(self, watch: SensorWatch, t: float, d: Isolation, presence: Presence) -> Verdict | None:
        culprit = self.watches[d.sensor]
        if culprit.pending is not None:
            return None
        strongest = max(d.alarms, key=lambda a: a.statistic / a.threshold)
        agreeing = f"; {', '.join(d.agreeing)} agree{'s' if len(d.agreeing) == 1 else ''}" if d.agreeing else ""
        detail = (f"inconsistent with {', '.join(d.voters)}{agreeing} (pairwise CUSUM "
                  f"{strongest.statistic:.3g} > {strongest.threshold:.3g}): isolated, its samples since "
                  f"t={d.onset:.6g} taken out")
        event = self._event(EventType.FAULT, d.sensor, t, detail, Code.VOTE, {
            "test": "pairwise_cusum", "statistic": strongest.statistic, "threshold": strongest.threshold,
            "voters": list(d.voters), "agreeing": list(d.agreeing), "onset": d.onset,
            "pairs": [_alarm_evidence(a) for a in d.alarms]})
        for key in [k for k in self.pairs if d.sensor in k]:
            self.pairs[key].reset_tests()
        if culprit is watch:
            return self._isolate(watch, t, d.onset, (event,), presence)
        culprit.pending = (d.onset, (event,), t)
        return None

    def _conflict(self, watch: SensorWatch, t: float, c: Conflict, presence: Presence) -> Verdict | None:
        a, b = c.sensors
        if self.watches[a].pending is not None or self.watches[b].pending is not None:
            return None
        self.pairs[pair_key(a, b)].reset_tests()
        why = (f"no third sensor takes sides ({', '.join(c.third)} cannot tell)" if c.third
               else "no third sensor to take sides")
        verdict = None
        for name in (a, b):
            other = b if name == a else a
            detail = (f"inconsistent with {other} (pairwise CUSUM {c.alarm.statistic:.3g} > "
                      f"{c.alarm.threshold:.3g}), {why}: both left out, mode degraded until one agrees "
                      "with the estimate again")
            event = self._event(EventType.FAULT, name, t, detail, Code.CONFLICT, {
                "test": "pairwise_cusum", "statistic": c.alarm.statistic, "threshold": c.alarm.threshold,
                "voters": [other], "undecided": list(c.third), "onset": c.onset,
                "pairs": [_alarm_evidence(c.alarm)]})
            w = self.watches[name]
            w.conflict = (a, b)
            w.conflict_nis = (0.0, 0)
            w.pair_since = t
            if w is watch:
                verdict = self._isolate(watch, t, c.onset, (event,), presence)
            else:
                w.pending = (c.onset, (event,), t)
        return verdict

    def _isolate(self, watch: SensorWatch, t: float, since: float, events: Sequence[Event],
                 presence: Presence) -> Verdict:
        """Take ``watch``'s sensor out of the structure, into quarantine."""
        watch.isolated = True
        watch.pending = None
        watch.isolated_at = t
        watch.isolation_onset = since
        watch.agree_since = t
        watch.cause = events[-1].code if events else ""
        watch.signal = fresh_signal(watch.axes, watch.signal.scale, watch.signal.period)._replace(
            stuck=watch.signal.stuck)
        rest = ", ".join(s for s in presence.in_use if s != watch.name) or "nothing"
        detail = (f"in quarantine: used again once it agrees with the estimate for "
                  f"{self.settings.readmit_after:g} s; filter uses {rest}")
        structure = self._event(EventType.STRUCTURE, watch.name, t, detail, Code.QUARANTINE,
                                {"test": "quarantine", "onset": since})
        return Verdict(Decision.ISOLATE, (*events, structure), since)

    def _quarantine(self, watch: SensorWatch, track: SensorTrack, sample: SensorSample, z: tuple[float, ...] | None,
                    spike: bool, stuck_state: stuck.Stuck, thr: Thresholds, fresh: bool, presence: Presence
                    ) -> Verdict:
        """An isolated sensor's sample: does it agree with the sensors in use?

        Its pairs with them (:mod:`.pairs`, which use both sensors, so that their innovations stay
        white whatever the accuracy of the rest) must stay consistent, and its own NIS window and stuck
        test quiet. In an unresolved conflict with nothing else in use, each of its two sensors is
        compared with what the pair knew before the conflict (a *shadow* of the pair's filter that only
        that sensor updates: the book's memory block, trick 2 of section 12.5)."""
        s = self.settings
        t = sample.t
        sig = watch.signal
        disagree = z is None or spike or stuck_state.run >= s.stuck_samples
        win = sig.window
        if z is not None:
            win, _ = window.step(sig.window, z, t, s.nis_window, thr.window)
            disagree = disagree or win.above
        previous = track.last_t
        period = sig.period if previous is None else timing.learn(sig.period, t - previous)
        watch.signal = sig._replace(window=win, stuck=stuck_state, period=period)
        interval = track.interval(t)
        statistic = 0.0
        partner = self._conflict_partner(watch)
        shadowed = False
        if interval is not None and interval > 0.0:
            monitors = [self._pair(watch.name, other) for other in presence.in_use if other in self.watches]
            shadowed = partner is not None and not monitors
            if shadowed:
                monitors.append(self._shadow(watch, partner))
                self._recheck_conflict(watch, partner, track, sample, interval, thr, spike)
            for pair in monitors:
                if shadowed:
                    # A shadow only tests (updated by a faulty sensor it would follow it), and its
                    # innovations share the memory's own error, slow and growing: they are compared
                    # with the other sensor's, not with a threshold.
                    pair.observe(watch.name, t, sample.value, interval, track.last_t, thr.k, thr.pair_h,
                                 s.scale_memory, True, learn=False)
                    pair.reset_tests()
                    if fresh and pair.last_nis is not None:
                        total, n = watch.conflict_nis
                        watch.conflict_nis = (total + pair.last_nis, n + 1)
                    continue
                pair.observe(watch.name, t, sample.value, interval, track.last_t, thr.k, thr.pair_h,
                             s.scale_memory, spike, learn=False)
                if pair.alarm is not None:  # raised by either sensor's samples
                    pair.reset_tests()
                    disagree = True
                statistic = max(statistic, cusum.largest(pair.streams[pair.names.index(watch.name)].cusum))
        if disagree or watch.agree_since is None:
            watch.agree_since = t if watch.agree_since is None else max(watch.agree_since, t)
        if not fresh:
            return USE
        agreed = t - watch.agree_since
        if agreed < s.readmit_after:
            return USE
        if shadowed and partner is not None:
            # Resolved in this sensor's favour when its innovations against the memory of the pair are
            # clearly smaller than the other's (both share the memory's own error, only the faulty one
            # has the fault's), or when the two agree with each other again (the fault is over).
            mine, n = watch.conflict_nis
            theirs, m = partner.conflict_nis
            count = min(n, m)
            clear = count > 0 and theirs / m - mine / n > conflict_margin(count, watch.axes) / count
            consistent = t - (watch.pair_since if watch.pair_since is not None else t) >= s.readmit_after
            if not (clear or consistent):
                return USE
        return self._readmit(watch, t, agreed, statistic, thr, presence)

    def _quarantined(self, presence: Presence, but: str) -> list[str]:
        """The watched sensors in quarantine (present but isolated), other than ``but``."""
        return [name for name, w in self.watches.items()
                if w.isolated and name != but and name in presence.tracks and presence.tracks[name].present]

    def _conflict_partner(self, watch: SensorWatch) -> SensorWatch | None:
        """The other sensor of ``watch``'s unresolved conflict, if it is still in quarantine too."""
        for name in watch.conflict:
            other = self.watches.get(name)
            if name != watch.name and other is not None and other.isolated:
                return other
        return None

    def _recheck_conflict(self, watch: SensorWatch, partner: SensorWatch, track: SensorTrack,
                          sample: SensorSample, interval: float, thr: Thresholds, spike: bool) -> None:
        """Keep comparing the two sensors of a conflict with each other (their pair, updated by both);
        an inconsistency starts their clock again."""
        pair = self._pair(watch.name, partner.name)
        pair.observe(watch.name, sample.t, sample.value, interval, track.last_t, thr.k, thr.pair_h,
                     self.settings.scale_memory, spike, learn=False)
        if pair.alarm is not None:
            pair.reset_tests()
            for w in (watch, partner):
                w.pair_since = sample.t if w.pair_since is None else max(w.pair_since, sample.t)

    def _shadow(self, watch: SensorWatch, partner: SensorWatch) -> PairMonitor:
        """The shadow of the conflict pair against which ``watch``'s sensor is tested from now on."""
        shadow = self.shadows.get(watch.name)
        if shadow is None:
            key = pair_key(watch.name, partner.name)
            shadow = self.shadows[watch.name] = self._pair(*key).copy()
            before = self._pair_state_at(key, watch.isolation_onset)
            if before is not None:
                shadow.load(before)
                shadow.reset_tests()
        return shadow

    def _pair_state_at(self, key: tuple[str, str], t: float | None):
        """The state a pair had before its first sample at or after ``t``, if still kept."""
        if t is None:
            return None
        for clock, _, (_, pairs, _) in self._saved.values():
            if clock >= t and key in pairs:
                return pairs[key]
        return None

    def _readmit(self, watch: SensorWatch, t: float, agreed: float, statistic: float, thr: Thresholds,
                 presence: Presence) -> Verdict:
        watch.isolated = False
        watch.agree_since = None
        watch.signal = fresh_signal(watch.axes, watch.signal.scale, watch.signal.period)
        for key in [k for k in self.pairs if watch.name in k]:
            self.pairs[key].restart()  # compared afresh: what the pairs absorbed of the fault is gone
        events: list[Event] = []
        detail = (f"agreed with the sensors in use for {agreed:.4g} s (pairwise CUSUM {statistic:.3g} < "
                  f"{thr.pair_h:.3g}, NIS window and stuck test quiet): used again")
        events.append(self._event(EventType.RECOVERED, watch.name, t, detail, Code.READMITTED, {
            "test": "quarantine", "statistic": statistic, "threshold": thr.pair_h, "agreed_for": agreed}))
        self.shadows.pop(watch.name, None)
        if watch.conflict:
            members = watch.conflict
            for name in members:
                if name in self.watches:
                    self.watches[name].conflict = ()
                    self.watches[name].conflict_nis = (0.0, 0)
                    self.watches[name].pair_since = None
                self.shadows.pop(name, None)
            others = [m for m in members if m != watch.name]
            events.append(self._event(EventType.STRUCTURE, watch.name, t,
                                      f"conflict with {', '.join(others)} resolved: {watch.name} agrees with "
                                      "the estimate", Code.CONFLICT, {"test": "quarantine", "voters": others}))
        for other in self.watches.values():
            if other.isolated and other is not watch:
                other.agree_since = t  # the structure it is compared with has changed
        return Verdict(Decision.RESTORE, tuple(events))

    # -- helpers ---------------------------------------------------------------------------------------
    def _event(self, kind: EventType, sensor: str | None, t: float, detail: str, code: Code,
               evidence: dict | None = None) -> Event:
        return Event(self.vehicle, t, kind, sensor, detail, code, evidence)

    def _watch(self, sensor: str, track: SensorTrack, axes: int) -> SensorWatch:
        watch = self.watches.get(sensor)
        if watch is None:
            watch = self.watches[sensor] = SensorWatch(sensor, track.kind, axes, fresh_signal(axes))
        return watch

    def _pair(self, a: str, b: str) -> PairMonitor:
        key = pair_key(a, b)
        pair = self.pairs.get(key)
        if pair is None:
            params = {name: self._params(name) for name in key}
            pair = self.pairs[key] = PairMonitor(key, self._motion(), params, self.watches[a].axes)
            self._pair_index.clear()
        return pair

    def _pairs_of(self, sensor: str) -> tuple[tuple[str, str], ...]:
        """The keys of the pairs ``sensor`` belongs to."""
        keys = self._pair_index.get(sensor)
        if keys is None:
            keys = self._pair_index[sensor] = tuple(key for key in self.pairs if sensor in key)
        return keys

    def _params(self, sensor: str) -> SensorParams:
        learned = self._learned.get(sensor)
        return learned if learned is not None else self.config.sensor_for(self.vehicle, sensor,
                                                                          self.watches[sensor].kind)

    def _motion(self) -> MotionParams:
        return self._learned_motion or self.config.motion_for(self.vehicle)

    # -- retuning ----------------------------------------------------------------------------------------
    def retuned(self, params: ParamState) -> None:
        """The pairs' models take the parameters in use (those of the first axis: a pair's filter
        serves all axes), so that the pairwise tests judge against what was learned; the states kept
        to go back to belong to the old models and are dropped (the vehicle does not go back across a
        retune either)."""
        self._learned_motion = params.motion[0]
        self._learned = {name: per_axis[0] for name, per_axis in params.sensors.items()}
        for key, pair in self.pairs.items():
            pair.retune(self._motion(), {name: self._params(name) for name in key})
        self._saved.clear()

    @staticmethod
    def _rate(track: SensorTrack, t: float) -> float:
        if track.typical_interval:
            return 1.0 / track.typical_interval
        if track.last_t is not None and t > track.last_t:
            return 1.0 / (t - track.last_t)
        return DEFAULT_RATE

    def _check_timeouts(self, t: float, sensor: str, presence: Presence, events: list[Event]) -> None:
        """Silent sensors leave the sensors in use until their next sample; this one is back."""
        changed = []
        for name, track in presence.tracks.items():
            if name == sensor:
                if track.silent:
                    track.silent = False
                    changed.append((name, f"back after {t - (track.last_t or t):.4g} s of silence"))
                continue
            if track.silent or not track.present or track.isolated:
                continue
            quiet = track.overdue(t, self.settings.timeout_intervals)
            if quiet is not None:
                track.silent = True
                changed.append((name, f"no sample for {quiet:.4g} s, typically every {track.typical_interval:.4g} s: "
                                      "not counted in use until its next sample"))
        if changed:
            presence.update()
            uses = ", ".join(presence.in_use) or "nothing"
            for name, why in changed:
                events.append(self._event(EventType.STRUCTURE, name, t, f"{why}; filter uses {uses}", Code.TIMEOUT,
                                          {"test": "timeout", "threshold": self.settings.timeout_intervals}))

    def _apply_schedule(self, t: float, presence: Presence, events: list[Event]) -> None:
        """Switches known in advance whose time has come (book 12.5, variant 1)."""
        while self._schedule_done < len(self._schedule) and self._schedule[self._schedule_done].t <= t:
            switch = self._schedule[self._schedule_done]
            self._schedule_done += 1
            track = presence.tracks.get(switch.sensor)
            if track is None:
                presence.announced[switch.sensor] = switch.on
            elif track.commanded_on == switch.on:
                continue
            else:
                track.commanded_on = switch.on
            presence.update()
            word = "sensor_on" if switch.on else "sensor_off"
            uses = ", ".join(presence.in_use) or "nothing"
            events.append(self._event(EventType.STRUCTURE, switch.sensor, switch.t,
                                      f"{word} by schedule at t={switch.t:.6g}; filter uses {uses}", Code.ANNOUNCED))

    # -- going back ------------------------------------------------------------------------------------
    def mark(self, sensor: str) -> int:
        """A token for the state that judging a sample of ``sensor`` changes (its own tests and its
        pairs), kept for the reorder history's span."""
        token = self._next_token
        self._next_token += 1
        watch = self.watches.get(sensor)
        pairs = {key: self.pairs[key].save() for key in self._pairs_of(sensor)}
        shadow = self.shadows.get(sensor)
        self._saved[token] = (self._clock, sensor, (None if watch is None else watch.signal, pairs,
                                                    None if shadow is None else shadow.save()))
        if token % 64 == 0:
            horizon = self._clock - self._keep
            old = [k for k, v in self._saved.items() if v[0] < horizon]
            for k in old:
                del self._saved[k]
        return token

    def rewind(self, sensor: str, mark: int) -> None:
        saved = self._saved.get(mark)
        if saved is None:
            return
        signal, pairs, shadow = saved[2]
        watch = self.watches.get(sensor)
        if watch is not None and signal is not None:
            watch.signal = signal
        for key in self._pairs_of(sensor):
            if key in pairs:
                self.pairs[key].load(pairs[key])
            else:
                self.pairs[key].restart()
        if shadow is None:
            self.shadows.pop(sensor, None)
        elif sensor in self.shadows:
            self.shadows[sensor].load(shadow)

    # -- persistence -------------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        return {
            "watches": {name: plain.watch_to_data(w) for name, w in self.watches.items()},
            "pairs": {key_text(key): pair.snapshot() for key, pair in self.pairs.items()},
            "shadows": {name: shadow.snapshot() for name, shadow in self.shadows.items()},
            "saved": [[token, t, sensor, plain.saved_to_data(state)] for token, (t, sensor, state) in
                      self._saved.items()],
            "next_token": self._next_token,
            "clock": None if self._clock == -math.inf else self._clock,
            "schedule_done": self._schedule_done,
            "learned": {"motion": None if self._learned_motion is None else self._learned_motion.model_dump(),
                        "sensors": {name: p.model_dump() for name, p in self._learned.items()}},
        }

    def restore(self, snap: dict) -> None:
        learned = snap["learned"]
        self._learned_motion = None if learned["motion"] is None else MotionParams(**learned["motion"])
        self._learned = {name: SensorParams(**p) for name, p in learned["sensors"].items()}
        self.watches = {name: plain.watch_from_data(d) for name, d in snap["watches"].items()}
        self.pairs = {}
        self._pair_index = {}
        for text, psnap in snap["pairs"].items():
            pair = self._pair(*key_from_text(text))
            pair.restore(psnap)
        self.shadows = {}
        for name, ssnap in snap["shadows"].items():
            a, b = ssnap["names"]
            shadow = self.shadows[name] = self._pair(a, b).copy()
            shadow.restore(ssnap)
        self._saved = {}
        for token, t, sensor, state in snap["saved"]:
            restored = plain.saved_from_data(state, self.pairs, self.shadows.get(sensor))
            self._saved[int(token)] = (float(t), sensor, restored)
        self._next_token = int(snap["next_token"])
        self._clock = -math.inf if snap["clock"] is None else float(snap["clock"])
        self._schedule_done = int(snap["schedule_done"])


def _alarm_evidence(a: PairAlarm) -> dict:
    return {"sensor": a.sensor, "t": a.t, "onset": a.onset, "statistic": a.statistic, "threshold": a.threshold,
            "axis": a.axis, "direction": a.direction}
