"""A vehicle's filters: one :class:`ContinuousDiscreteKF` per group of axes that share parameters.

The book's axes are decoupled problems (section 2.1). With the same sensors and parameters their
error covariances are equal, so one filter carries one mean per axis and one covariance for all;
axes whose parameters differ (along-track and cross-track motion, a sensor worse on one axis) get
filters of their own. A group never merges again once split (its covariance has gone its own way).
"""

from __future__ import annotations

import numpy as np

from adaptnav.filters.consistency import carried_covariance, consistent_covariance, steady_covariance
from adaptnav.filters.kalman import ContinuousDiscreteKF, FilterMark, Innovation, UpdateResult
from adaptnav.filters.measurement import innovate, restart_integrator
from adaptnav.models.assembly import assemble
from adaptnav.models.state import ParamState
from adaptnav.models.statespace import StateSpaceModel


def _model(params: ParamState, axis: int) -> StateSpaceModel:
    model = assemble(*params.axis(axis))
    assert model.states[0] == "s", "the coordinate is state 0 of every model"
    return model


class FilterBank:
    """The filters of one vehicle's axes, grouped by equal parameters."""

    def __init__(self, params: ParamState) -> None:
        self.axes = params.axes
        self.groups: list[tuple[int, ...]] = [tuple(g) for g in params.groups()]
        self.filters = [ContinuousDiscreteKF(_model(params, g[0]), signals=len(g)) for g in self.groups]
        self._single = len(self.groups) == 1
        self._before: list[StateSpaceModel] = []
        """Each filter's model before the last rebuild (for the covariance a retune carries)."""

    @property
    def t(self) -> float | None:
        return self.filters[0].t

    def rebuild(self, params: ParamState) -> None:
        """Hand every filter the model of its axes' parameters, bumplessly, splitting groups whose
        axes no longer share parameters."""
        wanted = {a: i for i, group in enumerate(params.groups()) for a in group}
        groups, filters = [], []
        for group, f in zip(self.groups, self.filters, strict=True):
            parts: dict[int, list[int]] = {}
            for position, axis in enumerate(group):
                parts.setdefault(wanted[axis], []).append(position)
            for positions in parts.values():
                part = f if len(positions) == len(group) else f.select(positions)
                groups.append(tuple(group[p] for p in positions))
                filters.append(part)
        before = []
        for group, f in zip(groups, filters, strict=True):
            before.append(f.model)
            f.set_model(_model(params, group[0]))
        self.groups, self.filters, self._before = groups, filters, before
        self._single = len(groups) == 1

    def make_consistent(self, intervals: dict[str, float]) -> None:
        """Raise every filter's covariance to at least the steady state of its model under the
        sensors' sampling ``intervals`` and, where the model before the retune had the same states and
        dynamics, to the actual error covariance of the old gains under the new values (after a
        retune: the mean stays, see :mod:`.consistency`)."""
        before = self._before if len(self._before) == len(self.filters) else [None] * len(self.filters)
        for f, old in zip(self.filters, before, strict=True):
            sampled = {name: dt for name, dt in intervals.items() if name in f.model.measurements}
            steady = steady_covariance(f.model, sampled, f.P)
            carried = carried_covariance(old, f.model, sampled, f.P) if old is not None else None
            f.P = consistent_covariance(f.P, steady if carried is None else consistent_covariance(steady, carried))

    def restart(self) -> None:
        """Start every filter again from the priors of its model."""
        self.filters = [ContinuousDiscreteKF(f.model, signals=f.signals) for f in self.filters]

    # -- time and measurement updates --------------------------------------------------------------
    def predict(self, t: float) -> None:
        for f in self.filters:
            f.predict(t)

    def innovate(self, sensor: str, value: tuple[float, ...], interval: float) -> list[Innovation]:
        """The innovation of a sample in each group (the group's axes of ``value``)."""
        if self._single:
            f = self.filters[0]
            return [innovate(f, f.model.measurements[sensor], np.asarray(value), interval)]
        z = np.asarray(value)
        return [innovate(f, f.model.measurements[sensor], z[list(group)], interval)
                for group, f in zip(self.groups, self.filters, strict=True)]

    def apply(self, innovations: list[Innovation]) -> tuple[UpdateResult, ...]:
        if self._single:
            return (self.filters[0].apply(innovations[0]),)
        return tuple(f.apply(inn) for f, inn in zip(self.filters, innovations, strict=True))

    def skip(self, innovations: list[Innovation]) -> tuple[UpdateResult, ...]:
        return tuple(f.skip(inn) for f, inn in zip(self.filters, innovations, strict=True))

    def restart_integrator(self, sensor: str) -> None:
        for f in self.filters:
            restart_integrator(f, f.model.measurements[sensor])

    def integrated(self, sensor: str) -> bool:
        return self.filters[0].model.measurements[sensor].integrator is not None

    # -- outputs -----------------------------------------------------------------------------------
    def estimate(self, ahead: float = 0.0) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...],
                                                    tuple[float, ...]]:
        """Coordinates, velocities and their error variances, per axis in axis order, ``ahead`` seconds
        after the filters' time (:meth:`KalmanFilter.position_velocity`)."""
        if self._single:
            f = self.filters[0]
            pos, vel, var_pos, var_vel = f.position_velocity(f.model.velocity, ahead)
            n = len(pos)
            return tuple(pos), tuple(vel), (var_pos,) * n, (var_vel,) * n
        pos, vel, var_pos, var_vel = ([0.0] * self.axes for _ in range(4))
        for group, f in zip(self.groups, self.filters, strict=True):
            p, v, vp, vv = f.position_velocity(f.model.velocity, ahead)
            for k, a in enumerate(group):
                pos[a], vel[a], var_pos[a], var_vel[a] = p[k], v[k], vp, vv
        return tuple(pos), tuple(vel), tuple(var_pos), tuple(var_vel)

    def position_diffuse(self) -> bool:
        """Whether some axis's coordinate has not been observed yet."""
        if self._single:  # (the common case, without a generator)
            f = self.filters[0]
            return f.Pinf is not None and f.is_diffuse(f.model.position)
        return any(f.Pinf is not None and f.is_diffuse(f.model.position) for f in self.filters)

    @property
    def states(self) -> tuple[str, ...]:
        return self.filters[0].model.states

    # -- going back ----------------------------------------------------------------------------------
    def mark(self) -> tuple[FilterMark, ...]:
        if self._single:
            return (self.filters[0].mark(),)
        return tuple(f.mark() for f in self.filters)

    def rewind(self, marks: tuple[FilterMark, ...]) -> None:
        for f, mark in zip(self.filters, marks, strict=True):
            f.rewind(mark)

    # -- persistence ---------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        return {"groups": [list(g) for g in self.groups], "filters": [f.snapshot() for f in self.filters]}

    def restore(self, snap: dict, params: ParamState) -> None:
        """Load a :meth:`snapshot` taken with the same parameters."""
        self.groups = [tuple(g) for g in snap["groups"]]
        self.filters = []
        for group, fsnap in zip(self.groups, snap["filters"], strict=True):
            f = ContinuousDiscreteKF(_model(params, group[0]), signals=len(group))
            f.restore(fsnap)
            self.filters.append(f)
        self._single = len(self.groups) == 1
