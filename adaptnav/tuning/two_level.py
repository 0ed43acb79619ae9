"""``tuning = "two_level"``: the book's low-cost self-tuning of a position meter (§12.4): two fixed
filters and a threshold element instead of continuous retuning.

Two settings of the position meter's filter (6.59), rho1 and rho2 = ratio x rho1 (12.13)-(12.14),
cover about 600x in sigma (§6.5): the design values are sigma_(1) (the sensor's prior, or
``two_level_sigma2``) and sigma_(2) = sigma_(1) / ratio^2 (rho is proportional to sigma^-1/2, 6.59).
The detector chain (:mod:`.detector`) senses sigma; the threshold element switches at
sigma* = 0.2875 sigma_(1) for ratio 5 (where both settings give equal error variances,
D(sigma; sigma0) proportional to rho0 (sigma0^2 / 2 + 1.5 sigma^2), theory of §12.4), with a
hysteresis of +-20 % so that a noise level near the threshold does not make it chatter. Switching is
bumpless: the vehicle keeps the state and hands the filter the other sigma2.

It watches every position meter of the vehicle with its own chain, assumes the motion in use (the
book's case 1 of §12.2: the signal's statistics known), and proposes only sigma2.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from adaptnav.models.state import ParamState
from adaptnav.settings.tuning import TuningSettings
from adaptnav.tuning.detector import DetectorChain
from adaptnav.tuning.seam import Observation, ParamProposal, Tuner

if TYPE_CHECKING:
    from adaptnav.config import EngineConfig

HYSTERESIS = 1.2
"""The switch goes to the narrow setting below sigma* / 1.2 and back above sigma* x 1.2."""
SMOOTHING = 20.0
"""The detector's smoothing time, in units of 1/alpha0 (much longer than the wide-band filter's)."""
ALPHA_MARGIN = 3.0
"""alpha0 = this many times rho2 (the book: alpha0 > sqrt(2) rho_max)."""


def switch_point(ratio: float) -> float:
    """sigma* / sigma_(1) where the two settings give equal error variance (0.2875 for ratio 5).

    With x = sigma / sigma_(1), the design values s1 = 1 and s2 = 1 / ratio^2 (in units of sigma_(1))
    and D(sigma; s0) proportional to rho0 (s0^2 / 2 + 1.5 sigma^2) (from (12.21)), rho2 = ratio rho1:
    (1/2 + 1.5 x^2) = ratio (s2^2 / 2 + 1.5 x^2), so x^2 = (ratio s2^2 / 2 - 1/2) / (1.5 (1 - ratio))."""
    s2 = 1.0 / ratio**2
    # rho1 (1/2 + 1.5 x^2) = rho2 (s2^2 / 2 + 1.5 x^2) with rho2 / rho1 = ratio
    return math.sqrt((ratio * s2 * s2 / 2.0 - 0.5) / (1.5 - 1.5 * ratio))


class TwoLevelTuner(Tuner):
    """Two fixed settings per position meter, switched on the detector chain's sigma estimate."""

    def __init__(self, vehicle: str, settings: TuningSettings | None = None) -> None:
        self.vehicle = vehicle
        self.settings = settings or TuningSettings()
        self.chains: dict[str, DetectorChain] = {}
        self.design: dict[str, float] = {}
        """sensor -> sigma_(1)^2."""
        self.level: dict[str, int] = {}
        """sensor -> 1 (wide, sigma_(1)) or 2 (narrow, sigma_(2))."""
        self._last: dict[str, float] = {}

    @classmethod
    def from_config(cls, vehicle: str, config: EngineConfig) -> TwoLevelTuner:
        return cls(vehicle, config.tuning_settings)

    def observe(self, observation: Observation, params: ParamState) -> ParamProposal | None:
        sensor = observation.sensor
        if observation.kind != "position" or not observation.used or sensor not in params.sensors:
            return None
        t = observation.sample.t
        last = self._last.get(sensor)
        self._last[sensor] = t
        chain = self.chains.get(sensor)
        if chain is None:
            if last is None or not t > last:
                return None
            chain = self._start(sensor, t - last, params)
        chain.step(observation.sample.value)
        s2 = [chain.sigma2(a, params.motion[a].beta, params.motion[a].C2) for a in range(params.axes)]
        if any(v is None for v in s2):
            return None
        sigma = math.sqrt(max(max(v for v in s2 if v is not None), 0.0))
        ratio = self.settings.two_level_ratio
        star = switch_point(ratio) * math.sqrt(self.design[sensor])
        level = self.level.get(sensor, 1)
        if level == 1 and sigma < star / HYSTERESIS:
            level = 2
        elif level == 2 and sigma > star * HYSTERESIS:
            level = 1
        if level == self.level.get(sensor, 1) and sensor in self.level:
            return None
        self.level[sensor] = level
        design = self.design[sensor] if level == 1 else self.design[sensor] / ratio**4
        current = params.sensors[sensor]
        if all(p.sigma2 == design for p in current):
            return None
        new = tuple(p.replace(sigma2=design) for p in current)
        se = [chain.sigma2_se(a) for a in range(params.axes)]
        return ParamProposal(
            sensors={sensor: new},
            reason=f"two-level switch (12.13)-(12.14): sigma {sigma:.4g} {'<' if level == 2 else '>'} "
                   f"threshold {star:.4g}, filter {level} (sigma2 = {design:.4g})",
            evidence={"method": "two-level switch", "sigma": sigma, "threshold": star, "level": level,
                      "sigma2_estimate": s2, "sigma2_se": se})

    def _start(self, sensor: str, period: float, params: ParamState) -> DetectorChain:
        """A chain for a sensor seen for the second time (its period is the first interval)."""
        p = params.sensors[sensor][0]
        m = params.motion[0]
        s1 = self.settings.two_level_sigma2 or p.sigma2
        self.design[sensor] = s1
        rho1 = (m.beta / 2.0) ** 0.25 * math.sqrt(math.sqrt(m.C2)) / s1**0.25
        alpha0 = ALPHA_MARGIN * self.settings.two_level_ratio * rho1
        alpha0 = min(alpha0, 0.2 / period)
        chain = self.chains[sensor] = DetectorChain(alpha0, period, SMOOTHING / alpha0, params.axes)
        return chain

    def snapshot(self) -> dict:
        return {"chains": {s: [c.alpha0, c.period, -c.period / math.log(c.forget), c.snapshot()]
                           for s, c in self.chains.items()},
                "design": self.design, "level": self.level, "last": self._last}

    def restore(self, snap: dict) -> None:
        self.chains = {}
        for s, (alpha0, period, smoothing, state) in snap.get("chains", {}).items():
            axes = len(state["square"])
            c = DetectorChain(alpha0, period, smoothing, axes)
            c.restore(state)
            self.chains[s] = c
        self.design = {k: float(v) for k, v in snap.get("design", {}).items()}
        self.level = {k: int(v) for k, v in snap.get("level", {}).items()}
        self._last = {k: float(v) for k, v in snap.get("last", {}).items()}
