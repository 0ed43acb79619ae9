"""The tolerance forecast and alarm (book section 12.6, use case 3): when must a correction come?

Given sigma0 per axis, :class:`ToleranceMonitor` forecasts the time at which the published variance
V = P (V/P) of the position reaches sigma0^2 in the current mode (:mod:`.forecast`: the filter's
covariance propagated under the continuous sensors in use, without further discrete fixes; in dead
reckoning that is (12.23), in memory mode (6.89)), and raises an ``alarm`` (code ``tolerance``) when
V reaches sigma0^2 (or ``tolerance_lead`` seconds before the forecast crossing), a ``recovered`` event
when the RMS is back below ``tolerance_hysteresis`` sigma0. The forecast is made again when the mode,
the sensors in use or the parameters change, every ``forecast_interval`` seconds, and when the
variance leaves the forecast trajectory.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from adaptnav.accuracy.forecast import Forecast, continuous_form, restrict
from adaptnav.accuracy.shadow import GroupShadow
from adaptnav.models.state import ParamState
from adaptnav.settings.accuracy import AccuracySettings
from adaptnav.tuning.seam import Observation
from adaptnav.types import Code, Event, EventType, Mode

CHECK_EVERY = 25
"""Final samples between two comparisons of the variance with the forecast trajectory."""
DRIFT = 0.05
"""A variance this far (relative) from the forecast trajectory makes the forecast again."""
IN_USE_PERIODS = 3.0
"""A sensor is in use for the forecast while its last used sample is at most this many periods old."""


class ToleranceMonitor:
    """Forecast crossing times and alarms of one vehicle."""

    def __init__(self, vehicle: str, settings: AccuracySettings, axis_names: Sequence[str] | None = None) -> None:
        self.vehicle = vehicle
        self.settings = settings
        self.axis_names = tuple(axis_names) if axis_names else None
        self.enabled = settings.tolerance is not None or any(v.tolerance is not None
                                                             for v in settings.vehicles.values())
        self.tolerance: tuple[float, ...] | None = None
        self._resolved = False
        self.crossing: list[float | None] = []
        """Per axis, the absolute time at which V is forecast to reach sigma0^2 (None: not within the
        horizon)."""
        self.alarmed: list[bool] = []
        self._last_used: dict[str, tuple[float, float | None]] = {}
        self._key: tuple | None = None
        self._params: ParamState | None = None
        self._next = -math.inf
        self._since_check = 0
        self._ref: tuple[float, list[tuple[Forecast, np.ndarray] | None]] | None = None
        self._adopt_params = False
        self._sensors: list[list[str]] = []
        """The sensors each group's forecast propagates with."""

    # -- what is in use -------------------------------------------------------------------------------
    def track_use(self, obs: Observation, params: ParamState) -> None:
        """Note a used final sample (the forecast propagates with the continuous sensors in use)."""
        if not obs.used or not self.enabled:
            return
        t = obs.sample.t
        prev = self._last_used.get(obs.sensor)
        per_axis = params.sensors.get(obs.sensor)
        period = per_axis[0].period if per_axis else None
        if period is None and prev is not None and t > prev[0]:
            period = t - prev[0]
        if period is None and prev is not None:
            period = prev[1]
        self._last_used[obs.sensor] = (t, period)

    def in_use(self, t: float) -> tuple[str, ...]:
        """The continuous sensors in use at ``t``."""
        out = []
        for sensor, (last, period) in self._last_used.items():
            if period is not None and period < self.settings.continuous_period and \
                    t - last <= IN_USE_PERIODS * period:
                out.append(sensor)
        return tuple(sorted(out))

    # -- the alarm ------------------------------------------------------------------------------------
    def check(self, t: float, mode: str, groups: Sequence[Sequence[int]], shadows: Sequence[GroupShadow],
              factors: Sequence[float], params: ParamState) -> list[Event]:
        """Alarms and recoveries at the final sample at ``t`` (``factors``: V/P per axis)."""
        if not self.enabled:
            return []
        axes = len(factors)
        events: list[Event] = []
        if not self._resolved or len(self.alarmed) != axes:
            self._resolved = True
            self.tolerance = self.settings.tolerance_for(self.vehicle, axes)
            self.alarmed = [False] * axes
            self.crossing = [None] * axes
            if self.tolerance is None:
                events.append(Event(self.vehicle, t, EventType.ALARM, None,
                                    f"the tolerance is not given for {axes} axes: no tolerance forecast",
                                    Code.TOLERANCE))
        tol = self.tolerance
        if tol is None or mode == Mode.INITIALIZING or not shadows:
            return events
        variances = [0.0] * axes
        for group, shadow in zip(groups, shadows, strict=True):
            for a in group:
                variances[a] = float(shadow.P[0, 0]) * float(factors[a])
        self._forecast(t, mode, groups, shadows, factors, params)
        lead, hysteresis = self.settings.tolerance_lead, self.settings.tolerance_hysteresis
        for a in range(axes):
            v, sigma0, crossing = variances[a], tol[a], self.crossing[a]
            soon = lead > 0.0 and crossing is not None and crossing - t <= lead
            rms = math.sqrt(max(v, 0.0))
            name = self.axis_names[a] if self.axis_names and a < len(self.axis_names) else str(a)
            evidence = {"axis": a, "rms": rms, "tolerance": sigma0, "t_exceed": crossing}
            if not self.alarmed[a] and (rms >= sigma0 or soon):
                self.alarmed[a] = True
                when = "exceeds" if rms >= sigma0 else f"will exceed in {max(crossing - t, 0.0):.4g} s"  # type: ignore[operator]
                detail = (f"predicted RMS position error on axis {name} is {rms:.4g} and {when} the tolerance "
                          f"{sigma0:.4g}: a correction is needed")
                events.append(Event(self.vehicle, t, EventType.ALARM, None, detail, Code.TOLERANCE, evidence))
            elif self.alarmed[a] and rms < hysteresis * sigma0 and not soon:
                self.alarmed[a] = False
                detail = (f"predicted RMS position error on axis {name} is {rms:.4g}, back within the tolerance "
                          f"{sigma0:.4g}")
                events.append(Event(self.vehicle, t, EventType.RECOVERED, None, detail, Code.TOLERANCE, evidence))
        return events

    # -- the forecast ---------------------------------------------------------------------------------
    def _forecast(self, t: float, mode: str, groups: Sequence[Sequence[int]], shadows: Sequence[GroupShadow],
                  factors: Sequence[float], params: ParamState) -> None:
        sensors = self.in_use(t)
        key = (str(mode), sensors, tuple(tuple(g) for g in groups))
        new_params = params is not self._params and params != self._params and not self._adopt_params
        self._params, self._adopt_params = params, False
        due = new_params or key != self._key or t >= self._next
        if not due and self._ref is not None:
            self._since_check += 1
            if self._since_check >= CHECK_EVERY:
                self._since_check = 0
                due = self._drifted(t, shadows)
        if not due:
            return
        self._key, self._next, self._since_check = key, t + self.settings.forecast_interval, 0
        tol = self.tolerance
        assert tol is not None
        refs: list[tuple[Forecast, np.ndarray] | None] = []
        self._sensors = []
        for group, shadow in zip(groups, shadows, strict=True):
            use = [s for s in sensors if s in shadow.model.measurements]
            self._sensors.append(use)
            ref = self._reference(shadow, use, shadow.P)
            refs.append(ref)
            if ref is None:
                for a in group:
                    self.crossing[a] = None
                continue
            fc, P = ref
            for a in group:
                target = tol[a] * tol[a] / max(float(factors[a]), 1e-300)
                try:
                    dt = fc.time_to(P, target)
                except np.linalg.LinAlgError:
                    dt = None
                self.crossing[a] = None if dt is None or not math.isfinite(dt) else t + dt
        self._ref = (t, refs)

    def _reference(self, shadow: GroupShadow, sensors: list[str], P_full: np.ndarray
                   ) -> tuple[Forecast, np.ndarray] | None:
        """The forecast flow of a group's model with ``sensors`` and its covariance now in its states."""
        model = shadow.model
        try:
            form = continuous_form(model, sensors)
            return Forecast(form, self.settings.forecast_horizon), restrict(P_full, model.states, form.states)
        except (ValueError, np.linalg.LinAlgError):
            return None

    def _drifted(self, t: float, shadows: Sequence[GroupShadow]) -> bool:
        """Whether the filter's position variance has left the forecast trajectory."""
        assert self._ref is not None
        t_ref, refs = self._ref
        for shadow, ref in zip(shadows, refs, strict=False):
            if ref is None:
                continue
            fc, P = ref
            try:
                predicted = float(fc.at(P, t - t_ref)[fc.position, fc.position])
            except np.linalg.LinAlgError:
                return True
            if not abs(float(shadow.P[0, 0]) - predicted) <= DRIFT * max(predicted, 1e-300):
                return True
        return False

    # -- persistence ---------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        ref = None
        if self._ref is not None:
            t_ref, refs = self._ref
            ref = [t_ref, [None if r is None else r[1].tolist() for r in refs]]
        return {"resolved": self._resolved, "tolerance": None if self.tolerance is None else list(self.tolerance),
                "crossing": list(self.crossing), "alarmed": list(self.alarmed),
                "last_used": {k: list(v) for k, v in self._last_used.items()},
                "key": None if self._key is None else [self._key[0], list(self._key[1]),
                                                       [list(g) for g in self._key[2]]],
                "next": self._next if math.isfinite(self._next) else None, "since_check": self._since_check,
                "sensors": self._sensors, "ref": ref}

    def restore(self, snap: dict, shadows: Sequence[GroupShadow] = ()) -> None:
        """Load a :meth:`snapshot`; ``shadows`` (restored first) give the models of its forecast."""
        self._resolved = bool(snap["resolved"])
        self.tolerance = None if snap["tolerance"] is None else tuple(snap["tolerance"])
        self.crossing = list(snap["crossing"])
        self.alarmed = [bool(a) for a in snap["alarmed"]]
        self._last_used = {k: (float(v[0]), v[1]) for k, v in snap["last_used"].items()}
        key = snap["key"]
        self._key = None if key is None else (key[0], tuple(key[1]), tuple(tuple(g) for g in key[2]))
        self._next = -math.inf if snap["next"] is None else float(snap["next"])
        self._since_check = int(snap["since_check"])
        self._sensors = [list(s) for s in snap["sensors"]]
        self._params, self._adopt_params = None, True
        self._ref = None
        ref = snap["ref"]
        if ref is not None and len(ref[1]) == len(shadows) == len(self._sensors):
            refs = []
            for shadow, use, P in zip(shadows, self._sensors, ref[1], strict=True):
                if P is None:
                    refs.append(None)
                    continue
                built = self._reference(shadow, use, np.zeros((shadow.model.n, shadow.model.n)))
                refs.append(None if built is None else (built[0], np.array(P, dtype=float)))
            self._ref = (float(ref[0]), refs)
