"""Pairwise consistency of two channels (the book's redundancy logic, (12.19), Fig. 12.13).

The book reduces each meter to the coordinate with its own filter and compares the outputs two by
two, |z_i - z_j| against a tolerance Delta_0; a velocity meter, whose coordinate error grows without
bound, is compared at velocity level instead. Here each pair of sensors (i, j) has its own optimal
processor: a Kalman filter over the model of the motion and of those two sensors' errors only
(:func:`~adaptnav.models.assembly.assemble`). Its innovations compare each new sample of one sensor
with what the other sensor and the past predict, with the predicted variance of that comparison:
the covariance-scaled threshold k sqrt(P_i + P_j) of the modern reading (theory ch. 12, section
4.5 note) and the velocity-level comparison both come out of the model (a velocity meter's
position never enters, since nothing in the pair fixes it). Under the model the normalised
innovations are white N(0, 1); a two-sided CUSUM per sensor stream (:mod:`.detectors.cusum`), after
the stream's own level (:mod:`.detectors.scale`), turns them into an alarm with a false-alarm rate
that the configuration states. A pair whose CUSUM alarmed stays *inconsistent* until it is restarted.

A pair's state is immutable values (the filter never changes an array in place), so keeping it to go
back to costs a tuple.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from adaptnav.filters.kalman import ContinuousDiscreteKF, in_sigmas
from adaptnav.filters.measurement import innovate, restart_integrator
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.structure.detectors import cusum, scale


class Stream(NamedTuple):
    """One sensor's innovations in a pair: their level, the CUSUM, and for an accelerometer the
    time its interval integrator in the pair filter was last restarted."""

    scale: scale.Scale
    cusum: cusum.Cusum
    zeta_start: float | None


class PairAlarm(NamedTuple):
    """Why a pair is inconsistent: the stream whose CUSUM alarmed and its evidence."""

    sensor: str
    t: float
    onset: float
    statistic: float
    threshold: float
    axis: int
    direction: int


class PairState(NamedTuple):
    filter: Any
    """The pair filter's :class:`~adaptnav.filters.kalman.FilterMark`."""
    streams: tuple[Stream, Stream]
    alarm: PairAlarm | None


def pair_key(a: str, b: str) -> tuple[str, str]:
    return (a, b) if a < b else (b, a)


class PairMonitor:
    """The consistency of sensors ``names[0]`` and ``names[1]`` of one vehicle."""

    def __init__(self, names: tuple[str, str], motion: MotionParams, sensors: dict[str, SensorParams],
                 axes: int) -> None:
        self.names = names
        self.axes = axes
        # A pair starts whenever its second sensor joins: the prior of the coordinate (var_c0, at t = 0)
        # does not hold then, and a pair compares its sensors, not a known start.
        self.model = assemble(motion.replace(var_c0=None), {n: sensors[n] for n in names})
        self.restart()

    def retune(self, motion: MotionParams, sensors: dict[str, SensorParams]) -> None:
        """Take new parameters without a jump (the shared states are carried); the tests start again,
        since what they had summed was judged against the old model."""
        self.model = assemble(motion.replace(var_c0=None), {n: sensors[n] for n in self.names})
        self.kf.set_model(self.model)
        fresh = Stream(scale.initial(self.axes), cusum.initial(self.axes), None)
        self.streams = (fresh._replace(zeta_start=self.streams[0].zeta_start),
                        fresh._replace(zeta_start=self.streams[1].zeta_start))
        self.alarm = None

    def copy(self) -> PairMonitor:
        """A pair in the same state, with its tests started again (its model is shared)."""
        other = PairMonitor.__new__(PairMonitor)
        other.names, other.axes, other.model = self.names, self.axes, self.model
        other.kf = ContinuousDiscreteKF(self.model, signals=self.axes)
        other.kf.rewind(self.kf.mark())
        other.streams, other.alarm, other.last_nis = self.streams, self.alarm, None
        other.reset_tests()
        return other

    def restart(self) -> None:
        """Start again from the priors: nothing the pair saw before counts."""
        self.kf = ContinuousDiscreteKF(self.model, signals=self.axes)
        fresh = Stream(scale.initial(self.axes), cusum.initial(self.axes), None)
        self.streams: tuple[Stream, Stream] = (fresh, fresh)
        self.alarm: PairAlarm | None = None
        self.last_nis: float | None = None
        """The squared normalised innovation (summed over axes) of the last sample tested."""

    def reset_tests(self) -> None:
        """Forget an inconsistency and start the CUSUMs again from zero; the filter keeps what it knows
        (a sensor's bias as it was before its fault, so that a fault that persists shows again)."""
        a, b = self.streams
        zero = cusum.initial(self.axes)
        self.streams = (a._replace(cusum=zero), b._replace(cusum=zero))
        self.alarm = None

    def other(self, sensor: str) -> str:
        return self.names[1] if sensor == self.names[0] else self.names[0]

    def observe(self, sensor: str, t: float, value: tuple[float, ...], interval: float, previous_t: float | None,
                k: float, h: float, memory: int, outlier: bool, learn: bool = True) -> PairAlarm | None:
        """Take one sample of ``sensor`` (a sample its vehicle's filter judged an ``outlier`` is
        tested but not used; with ``learn`` False the streams' usual level is kept as it is). Returns
        the alarm it raised, if any (a new one only)."""
        role = 0 if sensor == self.names[0] else 1
        stream = self.streams[role]
        f = self.kf
        f.predict(t)
        m = self.model.measurements[sensor]
        zeta_start = stream.zeta_start
        if m.integrated:
            restart = True
            usable = zeta_start is not None and previous_t is not None and zeta_start == previous_t
            zeta_start = t
        else:
            restart, usable = False, True
        alarm = None
        self.last_nis = None
        if usable:
            inn = innovate(f, m, np.array(value), interval)
            if inn.diffuse or not inn.variance > 0.0:
                f.apply(inn)
            else:
                y = in_sigmas(inn.innovation, inn.variance)
                z = scale.normalise(stream.scale, y)
                self.last_nis = sum(v * v for v in z)
                state, found = cusum.step(stream.cusum, z, t, k, h)
                level = scale.step(stream.scale, y, memory) if learn and not outlier else stream.scale
                stream = Stream(level, state, zeta_start)
                if not outlier:
                    f.apply(inn)
                if found is not None and self.alarm is None:
                    alarm = self.alarm = PairAlarm(sensor, t, found.onset, found.statistic, h, found.axis,
                                                   found.direction)
        if restart:
            restart_integrator(f, m)
        stream = stream._replace(zeta_start=zeta_start)
        self.streams = (stream, self.streams[1]) if role == 0 else (self.streams[0], stream)
        return alarm

    # -- going back and persistence ----------------------------------------------------------------
    def save(self) -> PairState:
        return PairState(self.kf.mark(), self.streams, self.alarm)

    def load(self, state: PairState) -> None:
        self.kf.rewind(state.filter)
        self.streams, self.alarm = state.streams, state.alarm

    def snapshot(self) -> dict:
        return {"names": list(self.names), "filter": self.kf.snapshot(),
                "streams": [stream_to_data(s) for s in self.streams],
                "alarm": None if self.alarm is None else list(self.alarm)}

    def restore(self, snap: dict) -> None:
        self.kf = ContinuousDiscreteKF(self.model, signals=self.axes)
        self.kf.restore(snap["filter"])
        a, b = (stream_from_data(s) for s in snap["streams"])
        self.streams = (a, b)
        self.alarm = None if snap["alarm"] is None else alarm_from_data(snap["alarm"])


def stream_to_data(s: Stream) -> list:
    return [list(s.scale), [list(x) for x in s.cusum], s.zeta_start]


def stream_from_data(d: list) -> Stream:
    level, sums, zeta_start = d
    return Stream(tuple(float(x) for x in level), cusum.Cusum(*(tuple(float(x) for x in part) for part in sums)),
                  None if zeta_start is None else float(zeta_start))


def alarm_from_data(d: list) -> PairAlarm:
    sensor, t, onset, statistic, threshold, axis, direction = d
    return PairAlarm(str(sensor), float(t), float(onset), float(statistic), float(threshold), int(axis),
                     int(direction))
