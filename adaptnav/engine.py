"""The estimator without I/O: samples and commands in; estimates, parameter reports and events out.

It never touches Zenoh, files, threads or the wall clock (docs/design.md, principle 1): the daemon, offline
replay, tests and benchmarks all drive this same object, so replay is deterministic. Several vehicles
run side by side (:mod:`adaptnav.vehicle`).

Inputs are checked where they enter (docs/design.md, principle 6): a malformed sample becomes an
``input_rejected`` event with its :class:`~adaptnav.types.Code` and a counter, never an exception, and
nothing already accepted is lost. A vehicle exists once one of its samples is accepted, never for a
sample that is rejected, and no input grows the engine without bound (:class:`~adaptnav.config.Limits`).
A well-formed sample always gets its estimate, even when it cannot be used (an outlier, or a kind that
contradicts its sensor's): it is then left out of the update and an ``alarm`` event says why.

One vehicle's failure is that vehicle's alone: an unexpected error while a vehicle takes a sample
(a bug, or a state no check caught) becomes an ``alarm`` event with code ``internal_error``, logged
once, and that vehicle restarts from its priors (its ``seq`` goes on) and takes the sample again; the
other vehicles, and the other samples of a batch, are not touched. A run of samples older than the
reorder window (a hung publisher's backlog) gives one ``late`` alarm at its start and one with the
count at its end, not one per sample.
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict

from adaptnav.config import EngineConfig
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.persistence import restore_vehicle, snapshot_vehicle
from adaptnav.types import (
    SENSOR_KINDS,
    Code,
    Command,
    CommandType,
    Counters,
    Estimate,
    Event,
    EventType,
    Output,
    SensorSample,
)
from adaptnav.vehicle import Vehicle

log = logging.getLogger(__name__)

ENGINE_SNAPSHOT_VERSION = 1
LATE_SUMMARY_EVERY = 1000
"""A run of late samples of one sensor is summed up in one ``late`` alarm at its end, or every this many."""

TIME_RESOLUTION = 1e-9
"""Two samples of one sensor closer than this (s: the nanosecond of the recordings' and Zenoh's
timestamps) are not in increasing time: a white noise over such an interval has a per-sample variance
sigma2 / dt beyond floating point."""



class Engine:
    """All vehicles' estimators behind one pure interface."""

    def __init__(self, config: EngineConfig | None = None) -> None:
        self.config = config or EngineConfig()
        self.vehicles: dict[str, Vehicle] = {}
        self.counters = Counters()
        self._clock: dict[str, tuple[float, float | None]] = {}
        """Per vehicle: its newest sample time and the receive time of that sample."""
        self._jumps: dict[str, tuple[int, float]] = {}
        """Per vehicle: samples in a row too far ahead of its clock, and the time of the last one."""
        self._pending: OrderedDict[tuple[str, str], tuple[bool | None, bool | None]] = OrderedDict()
        """(vehicle, sensor) -> (commanded on, alive) announced before the vehicle's first sample."""
        self._late: dict[tuple[str, str], int] = {}
        """(vehicle, sensor) -> late samples since the first of the current run (its alarm went out)."""
        self._young: dict[str, int] = {}
        """Vehicles with fewer than ``consistent_jumps`` samples accepted since they were created: their
        clock was set by their first samples alone, which may be the odd ones."""
        self._restart = False
        """Set by :meth:`_check_against` when a young vehicle's first samples turn out to be on another
        time base than the samples that agree after them."""
        self.seq_floor: dict[str, int] = {}
        """Vehicle -> the ``seq`` its estimates must go on above when it is created (a daemon that may
        have published up to there before a crash sets it; see :meth:`_create`)."""

    # -- inputs ------------------------------------------------------------------------------------
    def feed(self, vehicle: str, sensor: str, sample: SensorSample, receive_t: float | None = None) -> list[Output]:
        """Process one sample; exactly one Estimate (t == sample.t) comes back if it is accepted.

        ``receive_t`` (s, any time base) is when the sample arrived: with it, a sample whose time jumps
        ahead of its vehicle's clock by more than the receive time that passed (plus
        ``limits.max_time_lead``) is implausible and rejected, so no single sample can set a vehicle's
        clock far ahead; a few in a row that agree on the new time are a real jump of the clock. The
        ingest always passes it.
        """
        v = self.vehicles.get(vehicle)
        rejection = _check_sample(sample) or self._check_against(vehicle, v, sensor, sample, receive_t)
        if rejection is not None:
            code, reason = rejection
            return self.reject(vehicle, sensor, sample.t if math.isfinite(sample.t) else None, code, reason)
        restarted: list[Output] = []
        if v is None:
            v = self._create(vehicle, len(sample.value))
            self._young[vehicle] = 0
        elif self._restart:
            self._restart = False
            behind = self._clock.pop(vehicle)[0] - sample.t
            v = self._fresh(v)
            self._young[vehicle] = 0
            agree = self.config.limits.consistent_jumps
            restarted.append(Event(vehicle, sample.t, EventType.STRUCTURE, None,
                                   f"its first samples were {behind:.3g} s ahead of the {agree} in a row since: "
                                   "the vehicle restarts from its priors on their time base", Code.GAP))
        clock = self._clock.get(vehicle)
        if clock is None or sample.t >= clock[0]:
            self._clock[vehicle] = (sample.t, receive_t)
        self._jumps.pop(vehicle, None)
        young = self._young.get(vehicle)
        if young is not None:
            if young + 1 >= self.config.limits.consistent_jumps:
                del self._young[vehicle]
            else:
                self._young[vehicle] = young + 1
        try:
            outputs = restarted + v.take(sensor, sample)
        except Exception as exc:  # that vehicle's failure, not the engine's
            outputs = restarted + self._vehicle_failed(v, sensor, sample, exc)
        else:
            self.counters.accepted += 1  # one estimate per accepted sample
        if self._late or any(type(o) is Event and o.code == Code.LATE for o in outputs):
            outputs = self._aggregate_late(vehicle, sensor, outputs)
        return outputs

    def _vehicle_failed(self, v: Vehicle, sensor: str, sample: SensorSample, exc: Exception) -> list[Output]:
        """A vehicle raised while taking a sample: it restarts from its priors (the sensors' commanded
        and liveliness states and its ``seq`` carried over) and takes the sample again; if that fails too
        the sample is rejected. Only this vehicle is touched."""
        name = v.name
        reason = _one_line(exc)
        log.error("vehicle %s failed on a sample of %s (%s); it restarts from its priors", name, sensor, reason,
                  exc_info=log.isEnabledFor(logging.DEBUG))
        fresh = self._fresh(v)
        event = Event(name, sample.t, EventType.ALARM, sensor,
                      f"the estimator of this vehicle failed ({reason}): it restarts from its priors",
                      Code.INTERNAL_ERROR)
        try:
            outputs = fresh.take(sensor, sample)
        except Exception as again:
            self._fresh(fresh)
            log.error("vehicle %s failed again on that sample (%s): rejected", name, _one_line(again))
            return [event, *self.reject(name, sensor, sample.t, Code.INTERNAL_ERROR,
                                        f"the estimator fails on this sample ({_one_line(again)})")]
        self.counters.accepted += 1
        return [event, *outputs]

    def _fresh(self, v: Vehicle) -> Vehicle:
        """A new vehicle in ``v``'s place: from its priors, with what was commanded and announced of its
        sensors, its ``seq`` going on."""
        fresh = self.vehicles[v.name] = Vehicle(v.name, self.config, v.n_axes)
        fresh.seq = v.seq
        fresh.inherit_announcements(v)
        return fresh

    def _aggregate_late(self, vehicle: str, sensor: str, outputs: list[Output]) -> list[Output]:
        """Keep the first ``late`` alarm of a run of late samples of one sensor; count the others and say
        how many in one alarm when the run ends (or every :data:`LATE_SUMMARY_EVERY`)."""
        key = (vehicle, sensor)
        late = [o for o in outputs if type(o) is Event and o.code == Code.LATE and o.sensor == sensor]
        if not late:
            count = self._late.pop(key, None)
            if not count:
                return outputs
            t = next((o.t for o in outputs if type(o) is Estimate), self._last_time(vehicle))
            return [*outputs, _late_summary(vehicle, sensor, t, count)]
        if key not in self._late:  # the first of a run: its alarm goes out
            self._late[key] = 0
            return outputs
        count = self._late[key] = self._late[key] + 1
        kept = [o for o in outputs if not (type(o) is Event and o.code == Code.LATE and o.sensor == sensor)]
        if count >= LATE_SUMMARY_EVERY:
            self._late[key] = 0
            kept.append(_late_summary(vehicle, sensor, late[-1].t, count))
        return kept

    def _check_against(self, name: str, v: Vehicle | None, sensor: str, sample: SensorSample,
                       receive_t: float | None) -> tuple[Code, str] | None:
        """Checks that need what the engine already knows of the vehicle and sensor, and its limits."""
        limits = self.config.limits
        n = len(sample.value)
        if abs(sample.t) > limits.max_abs_time:
            return Code.TIME_IMPLAUSIBLE, f"t={sample.t!r} beyond {limits.max_abs_time:g} s"
        bound = limits.max_abs_value.get(sample.kind, math.inf)
        if max(map(abs, sample.value)) > bound:
            return Code.VALUE_IMPLAUSIBLE, f"a {sample.kind} value beyond {bound:g} in magnitude"
        if v is None:
            if len(self.vehicles) >= limits.max_vehicles:
                return Code.VEHICLE_LIMIT, f"already {len(self.vehicles)} vehicles, the limit"
            if n > limits.max_axes:
                return Code.AXIS_LIMIT, f"{n} axes, limit {limits.max_axes}"
            axes = self.config.axes_for(name)
            if axes is not None and n != len(axes):
                return Code.AXIS_COUNT, f"{n} axes, vehicle has {len(axes)}"
            return None
        if n != v.n_axes:
            return Code.AXIS_COUNT, f"{n} axes, vehicle has {v.n_axes}"
        if name in self._young:
            clock_t = self._clock.get(name, (None, None))[0]
            if clock_t is not None and clock_t - sample.t > limits.max_time_lead:
                if not self._clock_jumped(name, sample.t):
                    return Code.TIME_IMPLAUSIBLE, (
                        f"t={sample.t!r} is {clock_t - sample.t:.3g} s behind the clock its vehicle's first samples "
                        f"set (limit {limits.max_time_lead:g} s, unless {limits.consistent_jumps} in a row agree)")
                self._restart = True  # they agree: the first samples were the odd ones
                return None
        track = v.track(sensor)
        if track is None:
            if v.sensor_count >= limits.max_sensors:
                return Code.SENSOR_LIMIT, f"already {v.sensor_count} sensors, the limit"
        elif track.last_t is not None and not sample.t - track.last_t >= TIME_RESOLUTION:
            return Code.NOT_INCREASING, (f"t={sample.t!r} not after the sensor's previous sample "
                                         f"t={track.last_t!r} (by {TIME_RESOLUTION:g} s at least)")
        clock, clock_receive = self._clock.get(name, (None, None))
        if clock is not None and receive_t is not None and clock_receive is not None:
            lead = sample.t - clock - max(receive_t - clock_receive, 0.0)
            if lead > limits.max_time_lead and not self._clock_jumped(name, sample.t):
                return Code.TIME_IMPLAUSIBLE, (f"t={sample.t!r} is {lead:.3g} s ahead of the vehicle's clock "
                                               f"(limit {limits.max_time_lead:g} s)")
        return None

    def _clock_jumped(self, vehicle: str, t: float) -> bool:
        """Whether a sample far ahead of its vehicle's clock is the ``consistent_jumps``-th in a row that
        agrees on a new time base (each within ``max_time_lead`` after the one before)."""
        limits = self.config.limits
        count, last = self._jumps.get(vehicle, (0, math.nan))
        count = count + 1 if 0.0 < t - last <= limits.max_time_lead else 1
        self._jumps[vehicle] = (count, t)
        return count >= limits.consistent_jumps

    def _create(self, name: str, n_axes: int) -> Vehicle:
        """A new vehicle, with what was announced for its sensors before its first sample; its ``seq``
        starts above :attr:`seq_floor` when that names it."""
        v = self.vehicles[name] = Vehicle(name, self.config, n_axes)
        v.seq = self.seq_floor.pop(name, 0)
        for key in [k for k in self._pending if k[0] == name]:
            on, alive = self._pending.pop(key)
            v.announce(key[1], on, alive)
        return v

    def reject(self, vehicle: str, sensor: str | None, t: float | None, code: Code, reason: str) -> list[Output]:
        """Record an input that cannot be used (the ingest calls this for unparseable messages)."""
        self.counters.count(code)
        stamp = t if t is not None and math.isfinite(t) else self._last_time(vehicle)
        return [Event(vehicle, stamp, EventType.INPUT_REJECTED, sensor, reason, code)]

    def _last_time(self, vehicle: str) -> float:
        v = self.vehicles.get(vehicle)
        if v is None or v.last_estimate is None:
            return 0.0
        return v.last_estimate.t

    def _announce(self, vehicle: str, sensor: str, on: bool | None = None, alive: bool | None = None) -> bool:
        """Remember a command or liveliness change of a sensor of a vehicle not seen yet (bounded, the
        oldest forgotten first); False if it changes nothing."""
        key = (vehicle, sensor)
        old_on, old_alive = self._pending.get(key, (None, None))
        new = (old_on if on is None else on, old_alive if alive is None else alive)
        if new == (old_on, old_alive):
            return False
        self._pending[key] = new
        self._pending.move_to_end(key)
        while len(self._pending) > self.config.limits.pending:
            self._pending.popitem(last=False)
        return True

    def command(self, vehicle: str, command: Command) -> list[Output]:
        """An announced schedule change: ``sensor_on``, ``sensor_off`` or ``reset``."""
        v = self.vehicles.get(vehicle)
        t = command.t if command.t is not None and math.isfinite(command.t) else self._last_time(vehicle)
        if command.type == CommandType.RESET:
            if v is not None:
                self.vehicles[vehicle] = Vehicle(vehicle, self.config, v.n_axes)
                self._clock.pop(vehicle, None)
            return [Event(vehicle, t, EventType.STRUCTURE, None, "reset: estimator restarted from its priors",
                          Code.RESET)]
        if command.type not in (CommandType.SENSOR_ON, CommandType.SENSOR_OFF):
            return self.reject(vehicle, command.sensor, t, Code.UNKNOWN_COMMAND, f"unknown command {command.type!r}")
        if not command.sensor:
            return self.reject(vehicle, None, t, Code.NO_SENSOR, f"{command.type} names no sensor")
        on = command.type == CommandType.SENSOR_ON
        if v is None or v.track(command.sensor) is None:
            # announced before its first sample: it joins in the commanded state
            if v is not None:
                v.announce(command.sensor, on=on)
            else:
                self._announce(vehicle, command.sensor, on=on)
            return [Event(vehicle, t, EventType.STRUCTURE, command.sensor,
                          f"{command.type} announced before its first sample", Code.ANNOUNCED)]
        if not v.switch(command.sensor, on=on):
            return []
        return [Event(vehicle, t, EventType.STRUCTURE, command.sensor,
                      f"{command.type} by command; filter uses {v.uses()}", Code.COMMAND)]

    def sensor_alive(self, vehicle: str, sensor: str, alive: bool, t: float | None = None) -> list[Output]:
        """A sensor's liveliness token appeared or disappeared."""
        v = self.vehicles.get(vehicle)
        stamp = t if t is not None else self._last_time(vehicle)
        kind = EventType.SENSOR_JOINED if alive else EventType.SENSOR_LEFT
        if v is None or v.track(sensor) is None:  # seen before its first sample: remembered for when it joins
            if v is not None:
                if not v.announce(sensor, alive=alive):
                    return []
            elif not self._announce(vehicle, sensor, alive=alive):
                return []
            return [Event(vehicle, stamp, kind, sensor, "liveliness, before its first sample", Code.LIVELINESS)]
        if not v.switch(sensor, alive=alive):
            return []
        return [Event(vehicle, stamp, kind, sensor, f"liveliness; filter uses {v.uses()}", Code.LIVELINESS)]

    def remove_sensor(self, vehicle: str, sensor: str, t: float | None = None) -> list[Output]:
        """Remove a sensor's blocks from a vehicle's model, bumplessly (structure change, ch. 12.5)."""
        v = self.vehicles.get(vehicle)
        stamp = t if t is not None else self._last_time(vehicle)
        if v is None or v.track(sensor) is None:
            return self.reject(vehicle, sensor, stamp, Code.UNKNOWN_SENSOR, f"cannot remove unknown sensor {sensor!r}")
        return v.remove(sensor, stamp)

    def set_params(self, vehicle: str, motion: MotionParams | tuple[MotionParams, ...] | None = None,
                   sensors: dict[str, SensorParams | tuple[SensorParams, ...]] | None = None,
                   t: float | None = None) -> list[Output]:
        """Hand a vehicle new parameter values (an operator's); bumpless. Unknown vehicle: nothing."""
        v = self.vehicles.get(vehicle)
        return [] if v is None else v.set_params(motion, sensors, t)

    def release(self, vehicle: str) -> bool:
        """Forget a vehicle (idle for long); it starts afresh with its next sample."""
        self._clock.pop(vehicle, None)
        self._jumps.pop(vehicle, None)
        self._young.pop(vehicle, None)
        for key in [k for k in self._late if k[0] == vehicle]:
            del self._late[key]
        return self.vehicles.pop(vehicle, None) is not None

    # -- introspection and persistence ---------------------------------------------------------------
    def state(self, vehicle: str) -> dict:
        """JSON-able current estimate, parameters and structure of one vehicle."""
        v = self.vehicles.get(vehicle)
        return {"vehicle": vehicle, "known": False} if v is None else {"known": True, **v.state()}

    def snapshot(self, history: bool = True) -> dict:
        """Plain data of every vehicle and the counters; :meth:`restore` resumes from it exactly.

        Without ``history`` the snapshot leaves out the samples each vehicle keeps to go back to (most
        of its size): the restored engine then takes a sample older than the snapshot at the current
        time, and its tuner misses the samples that were not final yet; all else is exact."""
        return {
            "version": ENGINE_SNAPSHOT_VERSION,
            "vehicles": {name: snapshot_vehicle(v, history) for name, v in self.vehicles.items()},
            "clock": {name: list(c) for name, c in self._clock.items()},
            "jumps": {name: list(j) for name, j in self._jumps.items()},
            "pending": [[v, s, on, alive] for (v, s), (on, alive) in self._pending.items()],
            "seq_floor": dict(self.seq_floor),
            "counters": {"accepted": self.counters.accepted, "rejected": self.counters.rejected,
                         "by_code": {str(k): n for k, n in self.counters.by_code.items()}},
        }

    def restore(self, snap: dict) -> dict[str, str]:
        """Resume from a :meth:`snapshot` (of an engine with the same configuration): the next outputs
        are those the snapshotted engine would have given.

        Each vehicle is checked as it is restored (:func:`~adaptnav.persistence.restore_vehicle`: shapes,
        finite numbers, covariances positive semi-definite, ...): one whose data does not restore is
        left out and starts afresh with its next sample (its ``seq`` going on above the snapshot's), the
        others resume. Returns the vehicles left out, each with the reason. Raises ValueError if the
        snapshot as a whole does not fit (another version, or not an engine snapshot at all); the
        engine is then as it was."""
        if not isinstance(snap, dict) or snap.get("version") != ENGINE_SNAPSHOT_VERSION:
            version = snap.get("version") if isinstance(snap, dict) else None
            raise ValueError(f"engine snapshot version {version!r}, expected {ENGINE_SNAPSHOT_VERSION}")
        try:
            entries = dict(snap["vehicles"])
            clock = {str(name): (float(c[0]), None if c[1] is None else float(c[1]))
                     for name, c in snap["clock"].items()}
            jumps = {str(name): (int(j[0]), float(j[1])) for name, j in snap["jumps"].items()}
            pending = OrderedDict(((str(v), str(s)), (on, alive)) for v, s, on, alive in snap["pending"])
            c = snap["counters"]
            counters = Counters(int(c["accepted"]), int(c["rejected"]),
                                {Code(k): int(n) for k, n in c["by_code"].items()})
            floor = {str(k): int(n) for k, n in snap.get("seq_floor", {}).items()}
        except (KeyError, TypeError, ValueError, AttributeError, IndexError, RecursionError) as exc:
            raise ValueError(f"not an engine snapshot ({_one_line(exc)})") from None
        vehicles: dict[str, Vehicle] = {}
        dropped: dict[str, str] = {}
        for name, vsnap in entries.items():
            try:
                v = Vehicle(name, self.config, int(vsnap["axes"]))
                restore_vehicle(v, vsnap)
            except Exception as exc:  # RecursionError too: whatever a damaged file holds
                dropped[str(name)] = _one_line(exc)
                seq = vsnap.get("seq") if isinstance(vsnap, dict) else None
                if type(seq) is int and seq > 0:
                    floor[str(name)] = max(seq, floor.get(str(name), 0))
                continue
            vehicles[name] = v
        self.vehicles = vehicles
        self._clock = {name: c for name, c in clock.items() if name not in dropped}
        self._jumps = {name: j for name, j in jumps.items() if name not in dropped}
        self._pending = pending
        self._late = {}
        self._young = {}
        self.counters = counters
        self.seq_floor = floor
        return dropped


def _late_summary(vehicle: str, sensor: str, t: float, count: int) -> Event:
    return Event(vehicle, t, EventType.ALARM, sensor,
                 f"{count} more sample(s) older than the reorder window: taken at the current time", Code.LATE,
                 {"count": count})


def _one_line(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}".splitlines()[0] if str(exc) else type(exc).__name__
    return text if len(text) <= 200 else text[:197] + "..."


def _check_sample(sample: SensorSample) -> tuple[Code, str] | None:
    """Checks a sample can fail on its own (the parser makes the same ones; the engine is also fed
    directly, as a library)."""
    if not math.isfinite(sample.t):
        return Code.BAD_TIME, "t is not a finite number"
    if sample.kind not in SENSOR_KINDS:
        return Code.UNKNOWN_KIND, f"unknown kind {sample.kind!r}"
    if not sample.value:
        return Code.EMPTY_VALUE, "empty value"
    if not math.isfinite(sum(sample.value)) and not all(math.isfinite(x) for x in sample.value):
        # (the sum of finite numbers can only overflow, hence the second look)
        return Code.NON_FINITE, "non-finite value"
    return None
