"""The Allan deviation curves of ``adaptnav evaluate --allan --plot FILE.rrd`` in a Rerun recording.

Per vehicle ``v``, sensor ``s`` and axis ``a``, one 2D space of log-log coordinates, x = log10 tau (s),
y = log10 ADEV (the sensor's unit)::

    /allan/v/s/a/loglog/model              the noise model's ADEV (a line strip)
    /allan/v/s/a/loglog/raw                the raw samples' ADEV (a line strip), and
    /allan/v/s/a/loglog/raw/interval       its confidence interval, one vertical segment per octave
    /allan/v/s/a/loglog/residual           the residuals' ADEV, and
    /allan/v/s/a/loglog/residual/interval  its interval
    /allan/v/s/a/loglog/grid               decade lines, labelled

``/allan/v/s/a`` is the space of one 2D view; ``loglog`` carries a transform that flips y (a 2D view draws
y downwards), so the view reads as a log-log plot with ADEV upwards while the logged coordinates stay
(log10 tau, log10 ADEV). All is static.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from adaptnav.evaluation.allan import AllanCurve

if TYPE_CHECKING:
    from adaptnav.evaluation.allan import AllanEntry

ROOT = "allan"
LOGLOG = "loglog"
COLORS = {"model": (235, 235, 235), "raw": (230, 120, 0), "residual": (0, 110, 220)}
GRID_COLOR = (110, 110, 110)


def allan_path(vehicle: str, sensor: str, axis: str, part: str | None = None) -> str:
    """The space of one sensor axis's Allan plot, or the entity of one of its parts (``model``, ``raw``,
    ``raw/interval``, ...)."""
    base = f"/{ROOT}/{vehicle}/{sensor}/{axis}"
    return base if part is None else f"{base}/{LOGLOG}/{part}"


def _log_points(tau: np.ndarray, adev: np.ndarray) -> np.ndarray:
    ok = (tau > 0) & (adev > 0) & np.isfinite(adev)
    return np.column_stack([np.log10(tau[ok]), np.log10(adev[ok])])


def _intervals(c: AllanCurve) -> list[np.ndarray]:
    return [np.array([[math.log10(t), math.log10(lo)], [math.log10(t), math.log10(hi)]])
            for t, lo, hi in zip(c.tau, c.lo, c.hi, strict=True) if lo > 0 and hi > 0 and math.isfinite(hi)]


def _grid(points: Sequence[np.ndarray]) -> tuple[list[np.ndarray], list[str]]:
    xy = np.vstack(points)
    x0, x1 = math.floor(xy[:, 0].min()), math.ceil(xy[:, 0].max())
    y0, y1 = math.floor(xy[:, 1].min()), math.ceil(xy[:, 1].max())
    strips, labels = [], []
    for x in range(x0, x1 + 1):
        strips.append(np.array([[x, y0], [x, y1]], dtype=float))
        labels.append(f"tau 1e{x} s")
    for y in range(y0, y1 + 1):
        strips.append(np.array([[x0, y], [x1, y]], dtype=float))
        labels.append(f"1e{y}")
    return strips, labels


def log_entry(stream: Any, e: AllanEntry) -> int:
    """Log one sensor axis's curves; returns the number of curves logged."""
    import rerun as rr

    root = f"{allan_path(e.vehicle, e.sensor, e.axis)}/{LOGLOG}"
    stream.log(root, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    curves: dict[str, AllanCurve] = {k: c for k, c in (("raw", e.raw), ("residual", e.residual)) if c is not None}
    drawn: list[np.ndarray] = []
    for name, c in curves.items():
        line = _log_points(c.tau, c.adev)
        if line.shape[0] == 0:
            continue
        drawn.append(line)
        stream.log(f"{root}/{name}", rr.LineStrips2D([line], colors=[COLORS[name]], radii=rr.Radius.ui_points(1.5),
                                                      labels=[f"{name} ({c.n} samples)"], draw_order=30.0),
                   static=True)
        bars = _intervals(c)
        if bars:
            stream.log(f"{root}/{name}/interval",
                       rr.LineStrips2D(bars, colors=[COLORS[name]], radii=rr.Radius.ui_points(0.75),
                                       draw_order=30.0), static=True)
    if e.model is not None:
        ms = np.unique(np.concatenate([c.m for c in curves.values()])) if curves else np.array([1])
        model = _log_points(ms * e.dt, e.model.adev(ms, e.dt))
        if model.shape[0]:
            drawn.append(model)
            stream.log(f"{root}/model", rr.LineStrips2D([model], colors=[COLORS["model"]],
                                                        radii=rr.Radius.ui_points(2.5), labels=["model"],
                                                        draw_order=20.0),
                       static=True)
    if drawn:
        strips, labels = _grid(drawn)
        stream.log(f"{root}/grid", rr.LineStrips2D(strips, colors=[GRID_COLOR], radii=rr.Radius.ui_points(0.3),
                                                   labels=labels, show_labels=True, draw_order=10.0),
                   static=True)
    return len(drawn)


def log_allan(stream: Any, entries: Sequence[AllanEntry]) -> list[str]:
    """Log every sensor axis's Allan plot into ``stream``; returns the spaces that hold a curve (the
    origins of their 2D views)."""
    return [allan_path(e.vehicle, e.sensor, e.axis) for e in entries if log_entry(stream, e)]


def blueprint(series: Sequence[str], spaces: Sequence[str]) -> Any:
    """Two tabs: a time-series view per entity of ``series`` (the errors) and a 2D log-log view per Allan
    space (its origin at the space, so the ``loglog`` transform applies)."""
    import rerun.blueprint as rrb

    def title(space: str) -> str:
        _, _, vehicle, sensor, axis = space.split("/")
        return f"Allan deviation: {vehicle} {sensor} {axis}"

    tabs = []
    if series:
        tabs.append(rrb.Grid(*[rrb.TimeSeriesView(origin=p, name=p.strip("/")) for p in series], name="errors"))
    if spaces:
        tabs.append(rrb.Grid(*[rrb.Spatial2DView(origin=s, name=title(s)) for s in spaces],
                             name="Allan deviation"))
    return rrb.Blueprint(rrb.Tabs(*tabs, active_tab=len(tabs) - 1), collapse_panels=True)
