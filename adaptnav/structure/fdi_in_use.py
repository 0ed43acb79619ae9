"""The judge of a sensor in use (book 12.5): its own tests, then the vote over the pairs.

For every sample of a sensor in use, :class:`InUseJudge` updates the sensor's pairs with the other
sensors in use (they vote) and with those in quarantine (compared with it, so that a fault does not
become their usual level), then its own tests on the innovation (a sliding-window NIS,
:mod:`.detectors.window`; a CUSUM, :mod:`.detectors.cusum`; the stuck test, :mod:`.detectors.stuck`;
its usual level, :mod:`.detectors.scale`; its clock, :mod:`.detectors.timing`). At a sample judged for
the first time it decides: a stuck sensor or a jump or burst of noise is isolated (for a sensor that
nothing can be compared with, an alarm instead), then the vote (:mod:`.vote`) over the inconsistent
pairs isolates the sensor they point at, or leaves both sensors of a conflict that no third resolves
out. A spike or a jump of the sensor's clock leaves the sample out.
"""

from __future__ import annotations

from collections.abc import Sequence

from adaptnav.structure.detectors import cusum, scale, timing, window
from adaptnav.structure.fdi_state import FdiState, SampleContext, alarm_evidence
from adaptnav.structure.pairs import pair_key
from adaptnav.structure.policy import USE, Decision, Verdict
from adaptnav.structure.presence import Presence
from adaptnav.structure.vote import Conflict, Isolation, vote
from adaptnav.structure.watch import SensorWatch, Signal, fresh_signal
from adaptnav.types import Code, Event, EventType


class InUseJudge:
    """Judges the samples of the sensors in use of one vehicle (see the module)."""

    def __init__(self, state: FdiState) -> None:
        self.state = state

    def judge(self, c: SampleContext) -> Verdict:
        """The verdict on one sample of a sensor in use."""
        st, s, watch, t = self.state, self.state.settings, c.watch, c.t
        sig = watch.signal
        if c.interval is not None and c.interval > 0.0:
            for other in c.partners:
                st.observe_pair(st.pair(watch.name, other), c, c.spike)
            for other in st.quarantined(c.presence, watch.name):
                st.observe_pair(st.pair(watch.name, other), c, c.spike, learn=False)
        win, win_alarm = sig.window, None
        own, own_alarm = sig.cusum, None
        level = sig.scale
        if c.z is not None and c.y is not None and not c.spike:
            win, win_alarm = window.step(sig.window, c.z, t, s.nis_window, c.thr.window)
            own, own_alarm = cusum.step(sig.cusum, c.z, t, c.thr.k, c.thr.own_h)
            level = scale.step(sig.scale, c.y, s.scale_memory)
        previous = c.track.last_t
        jump = previous is not None and sig.period > 0.0 and timing.is_jump(t - previous, sig.period)
        period = sig.period if previous is None else timing.learn(sig.period, t - previous)
        watch.signal = Signal(level, win, c.stuck, own, period)
        if c.fresh:
            decided = self._decide(c, win_alarm, own_alarm)
            if decided is not None:
                return decided
        if c.spike:
            worst = max(c.z or (0.0,), key=abs)
            detail = f"innovation {worst:+.3g} sigma beyond {c.thr.spike:.3g}: an outlier, sample not used"
            return Verdict(Decision.LEAVE_OUT, (st.event(
                EventType.ALARM, watch.name, t, detail, Code.SPIKE,
                {"test": "spike", "statistic": abs(worst), "threshold": c.thr.spike}),))
        if jump and previous is not None:
            detail = (f"{t - previous:.6g} s since its previous sample, every {sig.period:.6g} s before: "
                      "its clock jumped, sample not used")
            return Verdict(Decision.LEAVE_OUT, (st.event(
                EventType.ALARM, watch.name, t, detail, Code.TIME_JUMP,
                {"test": "timing", "statistic": t - previous, "threshold": sig.period,
                 "tolerance": timing.TOLERANCE}),))
        return USE

    def _decide(self, c: SampleContext, win_alarm: window.WindowAlarm | None,
                own_alarm: cusum.CusumAlarm | None) -> Verdict | None:
        """What a sensor in use's own tests and the vote decide at a sample judged for the first time."""
        st, s, watch, t, thr = self.state, self.state.settings, c.watch, c.t, c.thr
        lone = not c.partners
        if watch.pending is not None and t > watch.pending[2]:
            since, events, _ = watch.pending
            return self.isolate(watch, t, since, events, c.presence)
        if c.stuck.run >= s.stuck_samples:
            detail = (f"{c.stuck.run} identical values in a row since t={c.stuck.since:.6g}: "
                      "the sensor is stuck")
            event = st.event(EventType.FAULT, watch.name, t, detail, Code.STUCK,
                             {"test": "stuck", "statistic": c.stuck.run, "threshold": s.stuck_samples,
                              "onset": c.stuck.since})
            return self.isolate(watch, t, c.stuck.since, (event,), c.presence)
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
                event = st.event(EventType.FAULT, watch.name, t, detail, code, evidence)
                return self.isolate(watch, t, win_alarm.onset, (event,), c.presence)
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
        return self._vote(watch, t, c.presence)

    def _lone_alarm(self, watch: SensorWatch, t: float, detail: str, code: Code, evidence: dict) -> Event | None:
        """An alarm about a sensor nothing can be compared with, at most once per ``readmit_after``."""
        last = watch.lone_alarm_t
        watch.lone_alarm_t = t
        if last is not None and t - last < self.state.settings.readmit_after:
            return None
        return self.state.event(EventType.ALARM, watch.name, t, detail, code, evidence)

    def _vote(self, watch: SensorWatch, t: float, presence: Presence) -> Verdict | None:
        alarms = {key: pair.alarm for key, pair in self.state.pairs.items() if pair.alarm is not None}
        if not alarms:
            return None
        decision = vote(alarms, presence.in_use, t, self.state.settings.vote_wait)
        if isinstance(decision, Isolation):
            return self._isolate_by_vote(watch, t, decision, presence)
        if isinstance(decision, Conflict):
            return self._conflict(watch, t, decision, presence)
        return None

    def _isolate_by_vote(self, watch: SensorWatch, t: float, d: Isolation, presence: Presence) -> Verdict | None:
        st = self.state
        culprit = st.watches[d.sensor]
        if culprit.pending is not None:
            return None
        strongest = max(d.alarms, key=lambda a: a.statistic / a.threshold)
        agreeing = f"; {', '.join(d.agreeing)} agree{'s' if len(d.agreeing) == 1 else ''}" if d.agreeing else ""
        detail = (f"inconsistent with {', '.join(d.voters)}{agreeing} (pairwise CUSUM "
                  f"{strongest.statistic:.3g} > {strongest.threshold:.3g}): isolated, its samples since "
                  f"t={d.onset:.6g} taken out")
        event = st.event(EventType.FAULT, d.sensor, t, detail, Code.VOTE, {
            "test": "pairwise_cusum", "statistic": strongest.statistic, "threshold": strongest.threshold,
            "voters": list(d.voters), "agreeing": list(d.agreeing), "onset": d.onset,
            "pairs": [alarm_evidence(a) for a in d.alarms]})
        for key in [k for k in st.pairs if d.sensor in k]:
            st.pairs[key].reset_tests()
        if culprit is watch:
            return self.isolate(watch, t, d.onset, (event,), presence)
        culprit.pending = (d.onset, (event,), t)
        return None

    def _conflict(self, watch: SensorWatch, t: float, c: Conflict, presence: Presence) -> Verdict | None:
        st = self.state
        a, b = c.sensors
        if st.watches[a].pending is not None or st.watches[b].pending is not None:
            return None
        st.pairs[pair_key(a, b)].reset_tests()
        why = (f"no third sensor takes sides ({', '.join(c.third)} cannot tell)" if c.third
               else "no third sensor to take sides")
        verdict = None
        for name in (a, b):
            other = b if name == a else a
            detail = (f"inconsistent with {other} (pairwise CUSUM {c.alarm.statistic:.3g} > "
                      f"{c.alarm.threshold:.3g}), {why}: both left out, mode degraded until one agrees "
                      "with the estimate again")
            event = st.event(EventType.FAULT, name, t, detail, Code.CONFLICT, {
                "test": "pairwise_cusum", "statistic": c.alarm.statistic, "threshold": c.alarm.threshold,
                "voters": [other], "undecided": list(c.third), "onset": c.onset,
                "pairs": [alarm_evidence(c.alarm)]})
            w = st.watches[name]
            w.conflict = (a, b)
            w.conflict_nis = (0.0, 0)
            w.pair_since = t
            if w is watch:
                verdict = self.isolate(watch, t, c.onset, (event,), presence)
            else:
                w.pending = (c.onset, (event,), t)
        return verdict

    def isolate(self, watch: SensorWatch, t: float, since: float, events: Sequence[Event],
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
                  f"{self.state.settings.readmit_after:g} s; filter uses {rest}")
        structure = self.state.event(EventType.STRUCTURE, watch.name, t, detail, Code.QUARANTINE,
                                     {"test": "quarantine", "onset": since})
        return Verdict(Decision.ISOLATE, (*events, structure), since)
