"""The self-check: is the indication itself to be trusted? (book section 12.6, "inputs" 2 and 3)

The error cannot be measured in flight, but the innovations can: with an honest model each one is
N(0, S) with the S the filter predicted, independently of the others, so over a window of n of them
sum nu^2/S is chi-square with n degrees of freedom (the normalised innovation squared, NIS). A sum
beyond its 1 - alpha quantile says the filter's covariance is too small; the measured factor
lambda = sum nu^2/S / n is how much larger the sensor's innovations really are than the filter says.

With redundant channels of one kind sampled together there is a second, model-free witness: the
disagreement of the two samples, z_B - z_A, whose prediction error is nu_B + (h_B' K_A - 1) nu_A (A's
innovation, B's after A's update) with predicted variance (h_B - h_A)' P (h_B - h_A) + r_A + r_B. The
coordinate cancels, so it holds whatever the motion does; a disagreement beyond its prediction points
at the sensors, not at the motion model.

:class:`ConsistencyWindow` is one windowed test with hysteresis; :class:`SelfCheck` keeps one per
sensor (:class:`SensorCheck`: the test on all its innovations; the factor by which its noise is larger
than modelled and its persistent offset, measured on the applied ones, which went into the estimate and
set how much wider the indication must be) and one per pair of redundant sensors.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from scipy.stats import chi2

from adaptnav.accuracy.tracker import GroupStep
from adaptnav.tuning.seam import Observation
from adaptnav.types import Code, Event, EventType

RECOVERY_ALPHA_FACTOR = 100.0
"""A flagged window is cleared when its sum is back below the 1 - alpha * this quantile."""


class Verdict(NamedTuple):
    """A change of a window's state: ``flagged`` is the new state."""

    flagged: bool
    factor: float
    nis: float
    dof: int
    threshold: float


class ConsistencyWindow:
    """sum nu^2/S over the last ``size`` samples, tested against chi-square with hysteresis."""

    def __init__(self, size: int, alpha: float) -> None:
        self.size = size
        self.alpha = alpha
        self.values: deque[tuple[float, int]] = deque()
        self.total = 0.0
        self.dof = 0
        self.flagged = False
        self._added = 0
        self._thresholds: dict[int, tuple[float, float]] = {}

    def _bounds(self, dof: int) -> tuple[float, float]:
        b = self._thresholds.get(dof)
        if b is None:
            b = (float(chi2.ppf(1.0 - self.alpha, dof)),
                 float(chi2.ppf(1.0 - min(0.5, self.alpha * RECOVERY_ALPHA_FACTOR), dof)))
            self._thresholds[dof] = b
        return b

    @property
    def full(self) -> bool:
        return len(self.values) >= self.size

    @property
    def factor(self) -> float:
        """The measured ratio of the innovations' variance to the predicted one (1 until full)."""
        return self.total / self.dof if self.full and self.dof else 1.0

    def add(self, nis: float, dof: int) -> Verdict | None:
        """One sample's sum nu^2/S over ``dof`` signals; a :class:`Verdict` when the state changes."""
        self.values.append((nis, dof))
        self.total += nis
        self.dof += dof
        while len(self.values) > self.size:
            old, k = self.values.popleft()
            self.total -= old
            self.dof -= k
        self._added += 1
        if self._added % (4 * self.size) == 0:  # no drift of the running sum
            self.total = sum(v for v, _ in self.values)
        if not self.full:
            return None
        high, clear = self._bounds(self.dof)
        if not self.flagged and self.total > high:
            self.flagged = True
            return Verdict(True, self.factor, self.total, self.dof, high)
        if self.flagged and self.total < clear:
            self.flagged = False
            return Verdict(False, self.factor, self.total, self.dof, clear)
        return None

    def clear(self) -> None:
        self.values.clear()
        self.total = 0.0
        self.dof = 0
        self.flagged = False

    def snapshot(self) -> dict:
        return {"values": [list(v) for v in self.values], "flagged": self.flagged, "added": self._added}

    def restore(self, snap: dict) -> None:
        self.clear()
        for v, k in snap["values"]:
            self.values.append((float(v), int(k)))
        self.total = sum(v for v, _ in self.values)
        self.dof = sum(k for _, k in self.values)
        self.flagged = bool(snap["flagged"])
        self._added = int(snap["added"])


class SensorCheck:
    """The windows of one sensor: all its innovations against the filter's predicted variance (the
    test), and, since the test last flagged the sensor, what its errors really are, from the applied
    innovations:

    * a persistent offset d per axis (a bias step, a stuck or drifting output): the mean of
      nu - h' M over the last samples, M the mean error the offsets already caused; taken when it is
      beyond ``OFFSET_SIGMAS`` of its standard error: from the residuals' own spread (a noise larger
      than modelled is not taken for an offset), and h' X h, the persistent error the excess already
      carries (it moves all samples of the window alike);
    * the factor lambda by which its white noise is larger than modelled, by covariance matching:
      E (nu - h' M - d)^2 = h' (P + X) h + lambda r, with X the excess the indication already carries
      (so an error the estimate kept from earlier samples is not taken for noise)."""

    MIN_APPLIED = 3
    """Applied innovations since the flag before their own estimate is used (the test's until then)."""
    MIN_OFFSET = 10
    """Applied innovations since the flag before an offset is estimated."""
    OFFSET_SIGMAS = 4.0

    def __init__(self, size: int, alpha: float) -> None:
        self.all = ConsistencyWindow(size, alpha)
        self.matching = ConsistencyWindow(size, alpha)
        """sum over signals of ((nu - h'M - d)^2 - h' (P + X) h) / r per applied sample since the flag."""
        self.residuals: deque[tuple[list[float], float, float]] = deque(maxlen=max(size // 2, self.MIN_OFFSET))
        """Per applied sample since the flag: nu - h' M per axis, S and h' X h."""

    def offset(self) -> list[float] | None:
        """The persistent offset per axis while the sensor is flagged (None: none beyond its noise)."""
        if not self.all.flagged or len(self.residuals) < self.MIN_OFFSET:
            return None
        axes = len(self.residuals[0][0])
        n = len(self.residuals)
        mean_S = sum(S for _, S, _ in self.residuals) / n
        persistent = sum(x for _, _, x in self.residuals) / n
        out = []
        for a in range(axes):
            m = sum(r[a] for r, _, _ in self.residuals) / n
            spread = max(sum(r[a] * r[a] for r, _, _ in self.residuals) / n - m * m, mean_S)
            se = math.sqrt(spread / (n - 1) + persistent)
            out.append(m if abs(m) > self.OFFSET_SIGMAS * se else 0.0)
        return out if any(out) else None

    @property
    def excess(self) -> float:
        """lambda - 1 while the sensor is flagged, else 0."""
        if not self.all.flagged:
            return 0.0
        w = self.matching
        factor = w.total / w.dof if len(w.values) >= self.MIN_APPLIED and w.dof else self.all.factor
        return max(factor - 1.0, 0.0)

    def add(self, nis: float, dof: int, matching: float, matching_dof: int,
            residual: tuple[list[float], float, float] | None = None) -> Verdict | None:
        verdict = self.all.add(nis, dof)
        if verdict is not None and verdict.flagged:
            self.matching.clear()
            self.residuals.clear()
        if self.all.flagged:
            if matching_dof:
                self.matching.add(matching, matching_dof)
            if residual is not None:
                self.residuals.append(residual)
        return verdict

    def snapshot(self) -> dict:
        return {"all": self.all.snapshot(), "matching": self.matching.snapshot(),
                "residuals": [[list(r), S, x] for r, S, x in self.residuals]}

    def restore(self, snap: dict) -> None:
        self.all.restore(snap["all"])
        self.matching.restore(snap["matching"])
        self.residuals.clear()
        for r, S, x in snap["residuals"]:
            self.residuals.append(([float(v) for v in r], float(S), float(x)))


class SelfCheck:
    """The consistency windows of one vehicle's sensors and of its redundant pairs, and the events
    that say when the indication is not to be trusted and when it is again."""

    def __init__(self, vehicle: str, size: int, alpha: float) -> None:
        self.vehicle = vehicle
        self.size = size
        self.alpha = alpha
        self.sensors: dict[str, SensorCheck] = {}
        self.pairs: dict[tuple[str, str], ConsistencyWindow] = {}
        self._first_of_kind: dict[str, tuple[str, list]] = {}
        self._pending_t: float | None = None
        self.changed = False
        """Whether a sensor's flag changed with the last sample (the factors must be made again)."""

    def excess(self, sensor: str) -> float:
        """lambda - 1 of ``sensor``'s white noise while it is flagged, else 0."""
        c = self.sensors.get(sensor)
        return 0.0 if c is None else c.excess

    def offset(self, sensor: str) -> list[float] | None:
        """The persistent offset per axis of ``sensor`` while it is flagged (None: none)."""
        c = self.sensors.get(sensor)
        return None if c is None else c.offset()

    def observe(self, obs: Observation, steps: Sequence[GroupStep] | None) -> list[Event]:
        """The NIS test of one final sample's sensor, and what its errors really are."""
        self.changed = False
        nis, dof, matching, matching_dof = 0.0, 0, 0.0, 0
        matched = steps is not None and len(steps) == len(obs.results) == len(obs.groups)
        check = self.sensors.get(obs.sensor)
        flagged = check is not None and check.all.flagged
        offset = check.offset() if flagged else None  # type: ignore[union-attr]
        axes = sum(len(g) for g in obs.groups)
        residual = [0.0] * axes
        residual_S, residual_X, residual_n = 0.0, 0.0, 0
        for i, r in enumerate(obs.results):
            if r.diffuse or not r.variance > 0.0:
                continue
            nu2 = float(r.innovation @ r.innovation)
            q = nu2 / r.variance
            if not math.isfinite(q):
                continue
            nis += q
            dof += r.innovation.size
            if not (r.applied and matched and flagged):
                continue
            step = steps[i]  # type: ignore[index]
            noise = r.variance * (1.0 - float(r.gain @ step.measurement.h))
            nu = r.innovation if step.mean_prior is None else r.innovation - step.mean_prior
            group = obs.groups[i]
            for k, a in enumerate(group):
                if a < axes:
                    residual[a] = float(nu[k])
            residual_S += r.variance
            residual_X += step.excess_prior
            residual_n += 1
            if noise > 0.0:
                d = np.array([offset[a] for a in group]) if offset is not None else 0.0
                e = nu - d
                known = r.innovation.size * (r.variance - noise + step.excess_prior)
                matching += (float(e @ e) - known) / noise
                matching_dof += r.innovation.size
        if not dof:
            return []
        if check is None:
            check = self.sensors[obs.sensor] = SensorCheck(self.size, self.alpha)
        verdict = check.add(nis, dof, matching, matching_dof,
                            (residual, residual_S / residual_n, residual_X / residual_n) if residual_n else None)
        if verdict is None:
            return []
        self.changed = True
        return [self._event(obs, verdict)]

    def _event(self, obs: Observation, v: Verdict) -> Event:
        sensor, t = obs.sensor, obs.sample.t
        evidence = {"test": "nis", "nis": v.nis, "dof": v.dof, "threshold": v.threshold, "factor": v.factor,
                    "window": self.size}
        if v.flagged:
            detail = (f"innovations of {sensor} are {v.factor:.3g} times their predicted variance over the last "
                      f"{self.size} samples (NIS {v.nis:.4g} > {v.threshold:.4g}): the accuracy indication is not "
                      f"to be trusted as computed; it is widened by the part of {sensor}'s samples in the error, "
                      f"at the measured factor")
            return Event(self.vehicle, t, EventType.ALARM, sensor, detail, Code.SELF_CHECK, evidence)
        detail = (f"innovations of {sensor} agree with their predicted variance again "
                  f"(NIS {v.nis:.4g} < {v.threshold:.4g} over {self.size} samples)")
        return Event(self.vehicle, t, EventType.RECOVERED, sensor, detail, Code.SELF_CHECK, evidence)

    def observe_pair(self, obs: Observation, steps: Sequence[GroupStep] | None) -> list[Event]:
        """The disagreement of two sensors of one kind sampled at the same time, against its prediction."""
        if not steps:
            return []
        t = obs.sample.t
        if self._pending_t != t:
            self._first_of_kind = {}
            self._pending_t = t
        first = self._first_of_kind.get(obs.kind)
        if first is None:
            self._first_of_kind[obs.kind] = (obs.sensor, list(steps))
            return []
        sensor_a, steps_a = first
        if len(steps_a) != len(steps):
            return []
        q, dof = 0.0, 0
        for a, b in zip(steps_a, steps, strict=True):
            ra, rb, ma, mb, P = a.result, b.result, a.measurement, b.measurement, a.prior
            if ra.diffuse or rb.diffuse or ma.integrated or mb.integrated or P is None or b.prior is None:
                return []
            if ma.h.shape != mb.h.shape or P.shape != b.prior.shape or ra.gain.shape != mb.h.shape:
                return []  # the structure changed between the two samples: not comparable
            r_a = ra.variance - float(ma.h @ P @ ma.h)
            r_b = rb.variance - float(mb.h @ b.prior @ mb.h)
            dh = mb.h - ma.h
            var = float(dh @ P @ dh) + r_a + r_b
            if not var > 0.0:
                return []
            e = rb.innovation + (float(mb.h @ ra.gain) - 1.0) * ra.innovation
            q += float(e @ e) / var
            dof += e.size
        if not dof or not math.isfinite(q):
            return []
        key = (sensor_a, obs.sensor)
        w = self.pairs.get(key)
        if w is None:
            w = self.pairs[key] = ConsistencyWindow(self.size, self.alpha)
        v = w.add(q, dof)
        if v is None:
            return []
        evidence = {"test": "disagreement", "pair": [sensor_a, obs.sensor], "nis": v.nis, "dof": v.dof,
                    "threshold": v.threshold, "factor": v.factor, "window": self.size}
        if v.flagged:
            detail = (f"{sensor_a} and {obs.sensor} disagree {v.factor:.3g} times more than predicted over the last "
                      f"{self.size} common samples: one of them is not what its model says")
            return [Event(self.vehicle, t, EventType.ALARM, obs.sensor, detail, Code.SELF_CHECK, evidence)]
        detail = f"{sensor_a} and {obs.sensor} agree as predicted again"
        return [Event(self.vehicle, t, EventType.RECOVERED, obs.sensor, detail, Code.SELF_CHECK, evidence)]

    def snapshot(self) -> dict:
        return {"sensors": {k: c.snapshot() for k, c in self.sensors.items()},
                "pairs": [[list(k), w.snapshot()] for k, w in self.pairs.items()]}

    def restore(self, snap: dict) -> None:
        self.sensors = {}
        for k, s in snap["sensors"].items():
            c = self.sensors[k] = SensorCheck(self.size, self.alpha)
            c.restore(s)
        self.pairs = {}
        for k, s in snap["pairs"]:
            w = self.pairs[(k[0], k[1])] = ConsistencyWindow(self.size, self.alpha)
            w.restore(s)
