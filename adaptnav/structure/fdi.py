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
from typing import TYPE_CHECKING

from adaptnav.filters.kalman import Innovation, normalized
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.settings.structure import ScheduledSwitch, StructureSettings
from adaptnav.structure import plain
from adaptnav.structure.detectors import scale, stuck
from adaptnav.structure.fdi_in_use import InUseJudge
from adaptnav.structure.fdi_state import FdiState, SampleContext
from adaptnav.structure.pairs import PairMonitor
from adaptnav.structure.policy import StructurePolicy, Verdict
from adaptnav.structure.presence import Presence, SensorTrack
from adaptnav.structure.quarantine import QuarantineJudge
from adaptnav.structure.watch import SensorWatch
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
    """Fault detection, isolation, quarantine and re-admission for one vehicle (see the module): it
    keeps the schedule, the timeouts and the states to go back to, and hands each sample, in a
    :class:`~.fdi_state.SampleContext`, to the judge of a sensor in use (:mod:`.fdi_in_use`) or of one
    in quarantine (:mod:`.quarantine`)."""

    def __init__(self, vehicle: str, settings: StructureSettings, config: EngineConfig | None = None,
                 reorder_window: float = 0.0) -> None:
        from adaptnav.config import EngineConfig

        self.vehicle = vehicle
        self.settings = settings
        self.config = config or EngineConfig()
        self.lookback = settings.lookback
        self._keep = max(settings.lookback, reorder_window) + 1.0
        self.state = FdiState(vehicle, settings, self.config)
        self.in_use = InUseJudge(self.state)
        self.quarantine = QuarantineJudge(self.state)
        self._schedule: tuple[ScheduledSwitch, ...] = tuple(sorted(
            (s for s in settings.schedule if s.vehicle in (None, vehicle)), key=lambda s: s.t))
        self._schedule_done = 0
        self._next_token = 0
        self._clock = -math.inf

    @classmethod
    def from_config(cls, vehicle: str, config: EngineConfig) -> FdiPolicy:
        return cls(vehicle, config.structure_settings, config, config.reorder_window)

    @property
    def watches(self) -> dict[str, SensorWatch]:
        """Every sensor as the policy follows it."""
        return self.state.watches

    @property
    def pairs(self) -> dict[tuple[str, str], PairMonitor]:
        """The pairwise consistency monitors."""
        return self.state.pairs

    @property
    def shadows(self) -> dict[str, PairMonitor]:
        """Per sensor of an unresolved conflict: its pair's filter as it was, updated by it alone."""
        return self.state.shadows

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
        watch = self.state.watch(sensor, track, len(sample.value))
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
        context = SampleContext(watch, track, sample, y, z, spike, stuck_state, thr, partners, fresh, presence,
                                track.interval(t))
        verdict = self.quarantine.judge(context) if watch.isolated else self.in_use.judge(context)
        if events:
            verdict = Verdict(verdict.decision, (*events, *verdict.events), verdict.since)
        return verdict

    # -- retuning ----------------------------------------------------------------------------------------
    def retuned(self, params: ParamState) -> None:
        """The pairs' models take the parameters in use (those of the first axis: a pair's filter
        serves all axes), so that the pairwise tests judge against what was learned; the states kept
        to go back to belong to the old models and are dropped (the vehicle does not go back across a
        retune either)."""
        st = self.state
        st.learned_motion = params.motion[0]
        st.learned = {name: per_axis[0] for name, per_axis in params.sensors.items()}
        for key, pair in st.pairs.items():
            pair.retune(st.motion(), {name: st.params(name) for name in key})
        st.saved.clear()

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
                events.append(self.state.event(EventType.STRUCTURE, name, t, f"{why}; filter uses {uses}", Code.TIMEOUT,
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
            events.append(self.state.event(EventType.STRUCTURE, switch.sensor, switch.t,
                                      f"{word} by schedule at t={switch.t:.6g}; filter uses {uses}", Code.ANNOUNCED))

    # -- going back ------------------------------------------------------------------------------------
    def mark(self, sensor: str) -> int:
        """A token for the state that judging a sample of ``sensor`` changes (its own tests and its
        pairs), kept for the reorder history's span."""
        token = self._next_token
        self._next_token += 1
        st = self.state
        watch = st.watches.get(sensor)
        pairs = {key: st.pairs[key].save() for key in st.pairs_of(sensor)}
        shadow = st.shadows.get(sensor)
        st.saved[token] = (self._clock, sensor, (None if watch is None else watch.signal, pairs,
                                                 None if shadow is None else shadow.save()))
        if token % 64 == 0:
            horizon = self._clock - self._keep
            old = [k for k, v in st.saved.items() if v[0] < horizon]
            for k in old:
                del st.saved[k]
        return token

    def rewind(self, sensor: str, mark: int) -> None:
        st = self.state
        saved = st.saved.get(mark)
        if saved is None:
            return
        signal, pairs, shadow = saved[2]
        watch = st.watches.get(sensor)
        if watch is not None and signal is not None:
            watch.signal = signal
        for key in st.pairs_of(sensor):
            if key in pairs:
                st.pairs[key].load(pairs[key])
            else:
                st.pairs[key].restart()
        if shadow is None:
            st.shadows.pop(sensor, None)
        elif sensor in st.shadows:
            st.shadows[sensor].load(shadow)

    # -- persistence -------------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        st = self.state
        return {
            "watches": {name: plain.watch_to_data(w) for name, w in st.watches.items()},
            "pairs": {key_text(key): pair.snapshot() for key, pair in st.pairs.items()},
            "shadows": {name: shadow.snapshot() for name, shadow in st.shadows.items()},
            "saved": [[token, t, sensor, plain.saved_to_data(state)] for token, (t, sensor, state) in
                      st.saved.items()],
            "next_token": self._next_token,
            "clock": None if self._clock == -math.inf else self._clock,
            "schedule_done": self._schedule_done,
            "learned": {"motion": None if st.learned_motion is None else st.learned_motion.model_dump(),
                        "sensors": {name: p.model_dump() for name, p in st.learned.items()}},
        }

    def restore(self, snap: dict) -> None:
        st = self.state
        learned = snap["learned"]
        st.learned_motion = None if learned["motion"] is None else MotionParams(**learned["motion"])
        st.learned = {name: SensorParams(**p) for name, p in learned["sensors"].items()}
        st.watches = {name: plain.watch_from_data(d) for name, d in snap["watches"].items()}
        st.forget_pairs()
        for text, psnap in snap["pairs"].items():
            pair = st.pair(*key_from_text(text))
            pair.restore(psnap)
        st.shadows = {}
        for name, ssnap in snap["shadows"].items():
            a, b = ssnap["names"]
            shadow = st.shadows[name] = st.pair(a, b).copy()
            shadow.restore(ssnap)
        st.saved = {}
        for token, t, sensor, state in snap["saved"]:
            restored = plain.saved_from_data(state, st.pairs, st.shadows.get(sensor))
            st.saved[int(token)] = (float(t), sensor, restored)
        self._next_token = int(snap["next_token"])
        self._clock = -math.inf if snap["clock"] is None else float(snap["clock"])
        self._schedule_done = int(snap["schedule_done"])
