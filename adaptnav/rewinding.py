"""Going back in a vehicle's history: taking a late sample in its time order, taking a faulty sensor's
samples out of the estimate since its fault's onset, and taking samples again with parameters that
hold from a time already past.

The vehicle keeps, with every sample its reorder history holds (:mod:`adaptnav.filters.history`), the
state that taking it changed: its filters' marks, its sensor's timing and the structure policy's mark
of that sensor (at a checkpoint, those of every sensor). A :class:`Rewinder` puts that state back and
takes the later samples again through the vehicle's own step, so that every role sees a re-taken
sample as if for the first time. The estimates of re-taken samples were published already: their
numbering and the parameter report's schedule stay as they were (:attr:`Conductor.published`).
"""

from __future__ import annotations

from typing import Any, Protocol

from adaptnav.filters.bank import FilterBank
from adaptnav.filters.history import Entry, ReorderHistory
from adaptnav.models.state import ParamState
from adaptnav.structure.policy import StructurePolicy
from adaptnav.structure.presence import Presence, SensorTrack
from adaptnav.types import Estimate, Output, SensorSample


class Conductor(Protocol):
    """What going back needs of a vehicle (:class:`adaptnav.vehicle.Vehicle`)."""

    bank: FilterBank | None
    presence: Presence
    policy: StructurePolicy
    history: ReorderHistory
    published: Any
    """What the published estimates have counted (sequence number, last estimate, next report)."""
    params: ParamState
    defer_proposals: bool
    """While set, a tuner's proposal waits for the next sample."""

    def take(self, sensor: str, sample: SensorSample) -> list[Output]:
        """Take one accepted sample (a late one included)."""
        ...

    def step(self, track: SensorTrack, sample: SensorSample, entry: Entry) -> tuple[Estimate, list[Output]]:
        """Predict, judge and update with one sample."""
        ...

    def finalize(self, entries: list[Entry], apply: bool = True) -> list[Output]:
        """Hand the samples that became final to the roles that see each sample once."""
        ...

    def estimated_again(self, outputs: list[Output]) -> list[Output]:
        """``outputs`` with their estimates made anew from the filters as they are now."""
        ...


class Rewinder:
    """Puts a vehicle back to the state before a sample of its history and takes the later ones again."""

    def __init__(self, vehicle: Conductor) -> None:
        self.vehicle = vehicle

    def _bank(self) -> FilterBank:
        bank = self.vehicle.bank
        assert bank is not None
        return bank

    # -- the state to go back to ---------------------------------------------------------------------
    def keep_state(self, entry: Entry) -> None:
        """Give a new history entry the state that taking it changes (and, at a checkpoint, the whole
        state), to go back to."""
        v = self.vehicle
        entry.mark = self._mark(entry.sensor)
        if v.history.wants_checkpoint(entry.t):
            tracks = v.presence.tracks
            entry.full = (entry.mark[0], {name: tr.timing() for name, tr in tracks.items()},
                          {name: v.policy.mark(name) for name in tracks})

    def _mark(self, sensor: str) -> tuple:
        """The state that taking a sample of ``sensor`` changes, to go back to."""
        v = self.vehicle
        return self._bank().mark(), v.presence.tracks[sensor].timing(), v.policy.mark(sensor)

    def _rewind(self, entries: list[Entry], keep: str | None = None) -> None:
        """Go back to the state before the first of ``entries`` (the structure policy's state of sensor
        ``keep`` stays as it is: it has just decided about that sensor)."""
        v = self.vehicle
        bank = self._bank()
        first = entries[0]
        if first.mark is None:  # a checkpoint beyond the window: its whole state
            marks, timings, policy_marks = first.full
            bank.rewind(marks)
            for name, timing in timings.items():
                v.presence.tracks[name].restore_timing(timing)
            for name, policy_mark in policy_marks.items():
                if name != keep:
                    v.policy.rewind(name, policy_mark)
            return
        bank.rewind(first.mark[0])
        for e in reversed(entries):
            _, timing, policy_mark = e.mark
            v.presence.tracks[e.sensor].restore_timing(timing)
            if e.sensor != keep:
                v.policy.rewind(e.sensor, policy_mark)

    # -- taking samples again ------------------------------------------------------------------------
    def _retake(self, e: Entry) -> list[Output]:
        """Take a sample of the history again (after going back); returns what finalising said."""
        v = self.vehicle
        again = Entry(e.t, e.sensor, e.sample, None)
        self.keep_state(again)
        final = v.history.record(again)
        v.step(v.presence.tracks[e.sensor], e.sample, again)
        return v.finalize(final, apply=False) if final else []

    def retake_all(self, entries: list[Entry]) -> list[Output]:
        """Take ``entries`` again (their estimates were published already); what finalising said."""
        v = self.vehicle
        outputs: list[Output] = []
        published = v.published
        for e in entries:
            outputs += self._retake(e)
        v.published = published
        return outputs

    def reorder(self, sensor: str, sample: SensorSample, t: float) -> list[Output]:
        """A sample (measured at ``t``) older than the newest one processed, within the history: go back
        to just before the first later sample (or to the checkpoint before it), take this one, then the
        later ones again. Only this sample's outputs are returned; the later samples' estimates were
        published already (with time offsets, this one's estimate is made again after them)."""
        v = self.vehicle
        earlier, later = v.history.take_since(t)
        self._rewind(earlier + later)
        outputs = self.retake_all(earlier)
        v.defer_proposals = True  # no retune between a sample and the later ones taken again after it
        try:
            mine = v.take(sensor, sample)
        finally:
            v.defer_proposals = False
        retaken = self.retake_all(later)
        if later and v.params.has_delays:
            mine = v.estimated_again(mine)
        return outputs + mine + retaken

    def without(self, sensor: str, since: float) -> None:
        """Take out of the estimate the samples of ``sensor`` since ``since`` (a fault's onset, found
        later): go back to before the first sample at or after it that the history still holds, and
        take the later samples again without that sensor's."""
        v = self.vehicle
        earlier, later = v.history.take_since(max(since, v.history.floor), inclusive=True)
        if not later:
            return
        self._rewind(earlier + later, keep=sensor)
        published = v.published
        bank = self._bank()
        for e in earlier:
            self._retake(e)
        for e in later:
            if e.sensor != sensor:
                self._retake(e)
                continue
            again = Entry(e.t, e.sensor, e.sample, None)
            self.keep_state(again)
            v.history.record(again)
            bank.predict(e.t)
            if bank.integrated(sensor):
                bank.restart_integrator(sensor)
            v.presence.tracks[sensor].accept(e.t)
            again.result = ((), False)
        v.published = published

    def back_to(self, since: float) -> list[Entry]:
        """Go back to before the first sample after ``since`` that the history still holds (a
        proposal that holds from then on); returns the entries to take again."""
        v = self.vehicle
        earlier, later = v.history.take_since(max(since, v.history.floor))
        if not later:
            return earlier
        self._rewind(earlier + later)
        return earlier + later
