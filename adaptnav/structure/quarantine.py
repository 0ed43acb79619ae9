"""The judge of a sensor in quarantine (book 12.5): does an isolated sensor agree with the estimate
again?

An isolated sensor's samples are still compared, never used: its pairs with the sensors in use
(:mod:`.pairs`, which use both sensors, so that their innovations stay white whatever the accuracy of
the rest) must stay consistent, and its own NIS window (:mod:`.detectors.window`) and stuck test
(:mod:`.detectors.stuck`) quiet. In an unresolved conflict with nothing else in use, each of its two
sensors is compared with what the pair knew before the conflict: a *shadow* of the pair's filter that
only that sensor updates (the book's memory block, trick 2 of section 12.5). Once a sensor has agreed
for ``readmit_after`` seconds, :class:`QuarantineJudge` re-admits it (``Decision.RESTORE``).
"""

from __future__ import annotations

from adaptnav.structure.detectors import cusum, timing, window
from adaptnav.structure.fdi_state import FdiState, SampleContext
from adaptnav.structure.pairs import PairMonitor, PairState, pair_key
from adaptnav.structure.policy import USE, Decision, Verdict
from adaptnav.structure.presence import Presence
from adaptnav.structure.watch import SensorWatch, Thresholds, conflict_margin, fresh_signal
from adaptnav.types import Code, Event, EventType


class QuarantineJudge:
    """Judges the samples of the isolated sensors of one vehicle (see the module)."""

    def __init__(self, state: FdiState) -> None:
        self.state = state

    def judge(self, c: SampleContext) -> Verdict:
        """An isolated sensor's sample: RESTORE once it has agreed with the estimate for long enough,
        else USE (which the vehicle does not apply to an isolated sensor)."""
        st, s, watch, t = self.state, self.state.settings, c.watch, c.t
        disagree = self._own_tests(c)
        statistic = 0.0
        partner = self._conflict_partner(watch)
        shadowed = False
        if c.interval is not None and c.interval > 0.0:
            monitors = [st.pair(watch.name, other) for other in c.presence.in_use if other in st.watches]
            shadowed = partner is not None and not monitors
            if shadowed and partner is not None:
                self._against_memory(c, partner)
            else:
                inconsistent, statistic = self._against_pairs(c, monitors)
                disagree = disagree or inconsistent
        if disagree or watch.agree_since is None:
            watch.agree_since = t if watch.agree_since is None else max(watch.agree_since, t)
        if not c.fresh:
            return USE
        agreed = t - watch.agree_since
        if agreed < s.readmit_after:
            return USE
        if shadowed and partner is not None and not self._conflict_resolved(watch, partner, t):
            return USE
        return self._readmit(watch, t, agreed, statistic, c.thr, c.presence)

    def _own_tests(self, c: SampleContext) -> bool:
        """Update the sensor's own NIS window, stuck test and period; whether they say it disagrees."""
        s, watch = self.state.settings, c.watch
        sig = watch.signal
        disagree = c.z is None or c.spike or c.stuck.run >= s.stuck_samples
        win = sig.window
        if c.z is not None:
            win, _ = window.step(sig.window, c.z, c.t, s.nis_window, c.thr.window)
            disagree = disagree or win.above
        previous = c.track.last_t
        period = sig.period if previous is None else timing.learn(sig.period, c.t - previous)
        watch.signal = sig._replace(window=win, stuck=c.stuck, period=period)
        return disagree

    def _against_pairs(self, c: SampleContext, monitors: list[PairMonitor]) -> tuple[bool, float]:
        """Compare the sample with the sensors in use through its pairs: whether one of them alarmed
        (by either sensor's samples), and the largest CUSUM statistic of this sensor's streams."""
        disagree, statistic = False, 0.0
        for pair in monitors:
            self.state.observe_pair(pair, c, c.spike, learn=False)
            if pair.alarm is not None:
                pair.reset_tests()
                disagree = True
            statistic = max(statistic, cusum.largest(pair.streams[pair.names.index(c.name)].cusum))
        return disagree, statistic

    def _against_memory(self, c: SampleContext, partner: SensorWatch) -> None:
        """In an unresolved conflict with nothing else in use: test the sample against the shadow of
        the conflict's pair, and keep comparing the two sensors with each other."""
        watch = c.watch
        shadow = self._shadow(watch, partner)
        self._recheck_conflict(c, partner)
        # A shadow only tests (updated by a faulty sensor it would follow it), and its innovations share
        # the memory's own error, slow and growing: they are compared with the other sensor's, not with
        # a threshold.
        self.state.observe_pair(shadow, c, True, learn=False)
        shadow.reset_tests()
        if c.fresh and shadow.last_nis is not None:
            total, n = watch.conflict_nis
            watch.conflict_nis = (total + shadow.last_nis, n + 1)

    def _conflict_resolved(self, watch: SensorWatch, partner: SensorWatch, t: float) -> bool:
        """Resolved in this sensor's favour when its innovations against the memory of the pair are
        clearly smaller than the other's (both share the memory's own error, only the faulty one has
        the fault's), or when the two agree with each other again (the fault is over)."""
        mine, n = watch.conflict_nis
        theirs, m = partner.conflict_nis
        count = min(n, m)
        clear = count > 0 and theirs / m - mine / n > conflict_margin(count, watch.axes) / count
        consistent = t - (watch.pair_since if watch.pair_since is not None else t) >= \
            self.state.settings.readmit_after
        return clear or consistent

    def _conflict_partner(self, watch: SensorWatch) -> SensorWatch | None:
        """The other sensor of ``watch``'s unresolved conflict, if it is still in quarantine too."""
        for name in watch.conflict:
            other = self.state.watches.get(name)
            if name != watch.name and other is not None and other.isolated:
                return other
        return None

    def _recheck_conflict(self, c: SampleContext, partner: SensorWatch) -> None:
        """Keep comparing the two sensors of a conflict with each other (their pair, updated by both);
        an inconsistency starts their clock again."""
        pair = self.state.pair(c.name, partner.name)
        self.state.observe_pair(pair, c, c.spike, learn=False)
        if pair.alarm is not None:
            pair.reset_tests()
            for w in (c.watch, partner):
                w.pair_since = c.t if w.pair_since is None else max(w.pair_since, c.t)

    def _shadow(self, watch: SensorWatch, partner: SensorWatch) -> PairMonitor:
        """The shadow of the conflict pair against which ``watch``'s sensor is tested from now on."""
        st = self.state
        shadow = st.shadows.get(watch.name)
        if shadow is None:
            key = pair_key(watch.name, partner.name)
            shadow = st.shadows[watch.name] = st.pair(*key).copy()
            before = self._pair_state_at(key, watch.isolation_onset)
            if before is not None:
                shadow.load(before)
                shadow.reset_tests()
        return shadow

    def _pair_state_at(self, key: tuple[str, str], t: float | None) -> PairState | None:
        """The state a pair had before its first sample at or after ``t``, if still kept."""
        if t is None:
            return None
        for clock, _, (_, pairs, _) in self.state.saved.values():
            if clock >= t and key in pairs:
                return pairs[key]
        return None

    def _readmit(self, watch: SensorWatch, t: float, agreed: float, statistic: float, thr: Thresholds,
                 presence: Presence) -> Verdict:
        st = self.state
        watch.isolated = False
        watch.agree_since = None
        watch.signal = fresh_signal(watch.axes, watch.signal.scale, watch.signal.period)
        for key in [k for k in st.pairs if watch.name in k]:
            st.pairs[key].restart()  # compared afresh: what the pairs absorbed of the fault is gone
        events: list[Event] = []
        detail = (f"agreed with the sensors in use for {agreed:.4g} s (pairwise CUSUM {statistic:.3g} < "
                  f"{thr.pair_h:.3g}, NIS window and stuck test quiet): used again")
        events.append(st.event(EventType.RECOVERED, watch.name, t, detail, Code.READMITTED, {
            "test": "quarantine", "statistic": statistic, "threshold": thr.pair_h, "agreed_for": agreed}))
        st.shadows.pop(watch.name, None)
        if watch.conflict:
            members = watch.conflict
            for name in members:
                if name in st.watches:
                    st.watches[name].conflict = ()
                    st.watches[name].conflict_nis = (0.0, 0)
                    st.watches[name].pair_since = None
                st.shadows.pop(name, None)
            others = [m for m in members if m != watch.name]
            events.append(st.event(EventType.STRUCTURE, watch.name, t,
                                   f"conflict with {', '.join(others)} resolved: {watch.name} agrees with "
                                   "the estimate", Code.CONFLICT, {"test": "quarantine", "voters": others}))
        for other in st.watches.values():
            if other.isolated and other is not watch:
                other.agree_since = t  # the structure it is compared with has changed
        return Verdict(Decision.RESTORE, tuple(events))
