"""The estimator of one vehicle: an independent estimate per axis (the book's along-track /
cross-track decoupling, section 2.1), sharing the vehicle's sensors and their bookkeeping.

The axes are decoupled problems with the same sensors and parameters, so their error covariances
are equal: one :class:`ContinuousDiscreteKF` carries one mean per axis and one covariance for all."""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from adaptnav.config import EngineConfig
from adaptnav.filters.kalman import ContinuousDiscreteKF, FilterMark, UpdateResult
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.structure.presence import SensorTrack
from adaptnav.types import Estimate, Event, Output, ParamReport, ParamValue, SensorSample

GATE_PERSISTENCE = 3
"""After this many samples of one sensor in a row beyond the gate, the gate is suspended for it."""
GATE_REARM = 20
"""After this many of its samples in a row within the gate, a suspended gate is armed again."""


_Step = tuple[float, str, SensorSample, FilterMark, tuple]
"""A processed sample of the reorder window: (t, sensor, sample, filter state before it, the sensor
track's timing before it). A plain tuple: one is made for every sample."""


class VehicleEstimator:
    """Routes a vehicle's samples to its filter and produces its outputs."""

    def __init__(self, name: str, config: EngineConfig) -> None:
        self.name = name
        self.config = config
        self.axis_names = config.axes_for(name)
        self.n_axes: int | None = len(self.axis_names) if self.axis_names else None
        self.motion: MotionParams = config.motion_for(name)
        self.tracks: dict[str, SensorTrack] = {}
        self.announced: dict[str, bool] = {}
        """sensor_on/sensor_off commands for sensors that have not sent a sample yet."""
        self.announced_alive: dict[str, bool] = {}
        """Liveliness of sensors that have not sent a sample yet."""
        self.filter: ContinuousDiscreteKF | None = None
        self.seq = 0
        self.last_estimate: Estimate | None = None
        self._next_params_t: float | None = None
        self._in_use: tuple[str, ...] = ()
        self._hv = np.zeros(0)
        self._steady_mode = "memory"
        self._history: deque[_Step] = deque()
        """The samples of the reorder window with the filter state before each, oldest first."""
        self._rewind_floor = -math.inf
        """No sample older than this can be taken in its time order any more."""

    # -- structure ---------------------------------------------------------------------------------
    def _rebuild(self) -> None:
        """Assemble the model for the current sensor set and hand it to every axis filter bumplessly."""
        model = assemble(self.motion, {name: tr.params for name, tr in self.tracks.items()})
        if self.filter is None:
            self.filter = ContinuousDiscreteKF(model, signals=self.n_axes or 1)
        else:
            self.filter.set_model(model)
        assert model.states[0] == "s", "the coordinate is state 0 of every model"
        self._hv = model.velocity
        self._forget_history(self.filter.t)  # no going back across a change of the model
        self.structure_changed()

    def _forget_history(self, t: float | None) -> None:
        self._history.clear()
        if t is not None:
            self._rewind_floor = max(self._rewind_floor, t)

    def structure_changed(self) -> None:
        """Call after a sensor joins, is switched, or its liveliness changes."""
        self._in_use = tuple(name for name, tr in self.tracks.items() if tr.in_use)
        kinds = {self.tracks[s].kind for s in self._in_use}
        self._steady_mode = "memory" if not kinds else "normal" if "position" in kinds else "dead_reckoning"

    def join(self, sensor: str, kind: str, t: float) -> list[Output]:
        """A sensor seen for the first time: add its error blocks to the model (its configured kind
        wins over the sample's)."""
        params = self.config.sensor_for(self.name, sensor, kind)
        kind = params.kind
        alive = self.announced_alive.pop(sensor, None)
        self.tracks[sensor] = SensorTrack(sensor, params, commanded_on=self.announced.pop(sensor, True), alive=alive)
        self._rebuild()
        events: list[Output] = []
        if alive is None:  # no liveliness token announced it before
            events.append(Event(self.name, t, "sensor_joined", sensor, f"{kind} sensor, sigma2={params.sigma2:g}"))
        events.append(Event(self.name, t, "structure", sensor, "filter uses " + (", ".join(self._in_use) or "nothing")))
        return events

    def remove(self, sensor: str, t: float) -> list[Output]:
        """Take a sensor's blocks out of the model (its error states are marginalised out); it joins
        again, from its priors, with its next sample."""
        del self.tracks[sensor]
        self._rebuild()
        return [Event(self.name, t, "structure", sensor,
                      "removed from the model; filter uses " + (", ".join(self._in_use) or "nothing"))]

    def set_params(self, motion: MotionParams | None = None, sensors: dict[str, SensorParams] | None = None,
                   t: float | None = None, reason: str = "new parameters") -> list[Output]:
        """Retune: new parameter values take effect from the next sample, without a jump of the state."""
        if motion is not None:
            self.motion = motion
        for name, params in (sensors or {}).items():
            if name in self.tracks:
                self.tracks[name].params = params
        if self.filter is not None:
            self._rebuild()
        stamp = t if t is not None else (self.filter.t if self.filter is not None and self.filter.t else 0.0)
        return [Event(self.name, stamp, "retune", None, reason), self.param_report(stamp)]

    def sensors_in_use(self) -> tuple[str, ...]:
        return self._in_use

    def mode(self) -> str:
        """``normal`` with a position sensor in use, ``dead_reckoning`` with only velocity or inertial
        ones, ``memory`` with none (ch. 5), ``initializing`` while the coordinate is still diffuse."""
        f = self.filter
        if self._in_use and f is not None and f.Pinf is not None and f.is_diffuse(f.model.position):
            return "initializing"
        return self._steady_mode

    # -- data --------------------------------------------------------------------------------------
    def process(self, sensor: str, sample: SensorSample, gate: float | None) -> list[Output]:
        """Predict every axis to the sample time and update with it; returns the estimate and events."""
        track = self.tracks[sensor]
        t = sample.t
        events: list[Output] = []
        f = self.filter
        assert f is not None
        window = self.config.reorder_window
        if f.t is not None and t < f.t:
            if window > 0.0 and t >= self._rewind_floor:
                return self._reorder(sensor, sample, gate)
            # Too late to go back: taken at the current time (the prediction below does nothing).
            events.append(Event(self.name, t, "alarm", sensor,
                                f"{f.t - t:.3g} s older than the newest sample: taken at the current time"))
            self._forget_history(f.t)
        elif f.t is not None and t - f.t > self.config.max_gap:
            events.append(self.restart(t, f"a gap of {t - f.t:.3g} s in the data"))
            f = self.filter
        elif window > 0.0:
            history = self._history
            history.append((t, sensor, sample, f.mark(), track.timing()))
            while history[0][0] < t - window:
                self._rewind_floor = history.popleft()[0]
        f.predict(t)
        if track.in_use:
            m = f.model.measurements[sensor]
            interval = track.interval(t)
            usable = interval is not None and interval > 0.0
            # An isolated outlier is left out; innovations that stay beyond the gate mean the model
            # (or the sensor) is wrong, and the filter must follow the data rather than drift away.
            use_gate = None if track.gate_suspended else gate
            res = None
            if m.integrator is not None:
                if usable:
                    res = f.update(m.h, np.asarray(sample.value) * interval, 0.0, use_gate)
                f.reset_state(m.integrator)
            elif usable:
                res = f.update(m.h, np.asarray(sample.value), m.sigma2 / interval, use_gate)
            if res is not None and gate is not None and not res.diffuse and (
                track.gated_in_row or track.gate_suspended or res.worst * res.worst > gate * gate * res.variance
            ):
                events += self._follow_gate(track, res, gate, t)
        track.accept(t)
        outputs: list[Output] = [self.estimate(t), *events]
        if self._next_params_t is None or sample.t >= self._next_params_t:
            outputs.append(self.param_report(sample.t))
        return outputs

    def _reorder(self, sensor: str, sample: SensorSample, gate: float | None) -> list[Output]:
        """A sample older than the newest one processed, within the reorder window: go back to just
        before the first later sample, take this one, then the later ones again. Only this sample's
        outputs are returned; the later samples' estimates were published already."""
        f = self.filter
        assert f is not None
        history = self._history
        later: list[_Step] = []
        while history and history[-1][0] > sample.t:
            later.append(history.pop())
        later.reverse()
        f.rewind(later[0][3])
        for _, name, _, _, timing in reversed(later):
            self.tracks[name].restore_timing(timing)
        outputs = self.process(sensor, sample, gate)
        published = self.seq, self.last_estimate, self._next_params_t
        for _, name, again, _, _ in later:
            self.process(name, again, gate)
        self.seq, self.last_estimate, self._next_params_t = published
        return outputs

    def _follow_gate(self, track: SensorTrack, res: UpdateResult, gate: float, t: float) -> list[Output]:
        """Count a sensor's samples beyond the gate: report an outlier; suspend the gate for a sensor
        whose innovations stay beyond it, and re-arm it once they fit again for a while."""
        if res.variance <= 0.0:
            return []
        fits = abs(res.normalized) <= gate
        if track.gate_suspended:
            track.fits_in_row = track.fits_in_row + 1 if fits else 0
            if track.fits_in_row < GATE_REARM:
                return []
            track.gate_suspended, track.gated_in_row = False, 0
            return [Event(self.name, t, "recovered", track.name, f"innovations fit again: outliers beyond {gate:g} "
                          "sigma are left out again")]
        if fits:
            track.gated_in_row = 0
            return []
        track.gated_in_row += 1
        detail = f"innovation {res.normalized:+.1f} sigma, sample not used"
        if track.gated_in_row >= GATE_PERSISTENCE:
            track.gate_suspended, track.fits_in_row = True, 0
            detail += (f"; {GATE_PERSISTENCE} in a row beyond {gate:g} sigma: the sensor or its parameters are "
                       "wrong, its samples are used whatever their innovation until they fit again")
        return [Event(self.name, t, "alarm", track.name, detail)]

    def restart(self, t: float, why: str) -> Event:
        """Start the filter again from the priors (the sensors and their bookkeeping stay)."""
        assert self.filter is not None
        self._forget_history(t)
        self.filter = ContinuousDiscreteKF(self.filter.model, signals=self.filter.signals)
        for track in self.tracks.values():
            track.last_t = None
        return Event(self.name, t, "structure", None, f"{why}: estimator restarted from its priors")

    def process_unusable(self, sensor: str, sample: SensorSample, why: str) -> list[Output]:
        """A well-formed sample the filter must not use: predict only, estimate, and an alarm the
        first time it happens to this sensor."""
        track = self.tracks[sensor]
        assert self.filter is not None
        self._forget_history(self.filter.t)
        self.filter.predict(sample.t)
        track.accept(sample.t)
        outputs: list[Output] = [self.estimate(sample.t)]
        if not track.unusable_reported:
            track.unusable_reported = True
            outputs.append(Event(self.name, sample.t, "alarm", sensor, f"{why}: its samples are not used"))
        return outputs

    def estimate(self, t: float) -> Estimate:
        assert self.filter is not None
        pos, vel, var_pos, var_vel = self.filter.position_velocity(self._hv)
        n = len(pos)
        self.seq += 1
        est = Estimate(self.name, t, self.seq, tuple(pos), tuple(vel), (var_pos,) * n, (var_vel,) * n,
                       self._in_use, self.mode())
        self.last_estimate = est
        return est

    def param_report(self, t: float) -> ParamReport:
        """The parameters in use: configured priors (standard error 0 means 'not estimated')."""
        self._next_params_t = t + self.config.params_interval
        m = self.motion
        motion = {"C2": ParamValue(m.C2, 0.0), "beta": ParamValue(m.beta, 0.0)}
        if m.has_acceleration:
            motion |= {"A2": ParamValue(m.A2, 0.0), "alpha": ParamValue(m.alpha, 0.0)}
        sensors = {
            name: {"sigma2": ParamValue(tr.params.sigma2, 0.0), "B2": ParamValue(tr.params.B2, 0.0),
                   "gamma": ParamValue(tr.params.gamma, 0.0)}
            for name, tr in self.tracks.items()
        }
        return ParamReport(self.name, t, motion, sensors, source="prior")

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
            "motion": self.motion.model_dump(),
            "sensors": {
                name: {"params": tr.params.model_dump(), "in_use": tr.in_use, "commanded_on": tr.commanded_on,
                       "alive": tr.alive, "samples": tr.samples, "last_t": tr.last_t}
                for name, tr in self.tracks.items()
            },
            "states": list(self.filter.model.states) if self.filter else [],
            "mode": self.mode(),
        }

    def snapshot(self) -> dict:
        return {**self.state(), "filter": None if self.filter is None else self.filter.snapshot(), "seq": self.seq}
