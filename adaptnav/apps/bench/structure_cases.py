"""The cases of ``adaptnav bench structure``: which scenario, how its changes are learned of, and what
counts as detecting them.

The book's three ways of learning of a change (section 12.5): a schedule known in advance (the
configuration's ``structure_settings.schedule``), announcements (``sensor_on``/``sensor_off`` commands),
or nothing (the data alone). A case names a built-in scenario and one of these; its *expected*
detections are the scenario's faults and unannounced switch-offs, each with the sensor, the time window
and the event codes that count as having noticed it.
"""

from __future__ import annotations

from dataclasses import dataclass

from adaptnav.config import EngineConfig
from adaptnav.settings.structure import ScheduledSwitch, StructureSettings
from adaptnav.sim import Scenario, load_scenario
from adaptnav.sim.scenario import Dropout
from adaptnav.types import Code, EventType

NOTICED = {
    "fault": (EventType.FAULT, EventType.ALARM),
    "dropout": (EventType.STRUCTURE,),
}
"""Event types that notice a fault (a fault event, or an alarm that left a sample out) and a dropout
or unannounced switch-off (the timeout's structure event)."""

STRUCTURE_CODES = frozenset({Code.CUSUM, Code.NIS, Code.VOTE, Code.PAIRWISE, Code.STUCK, Code.BURST, Code.SPIKE,
                             Code.TIME_JUMP, Code.CONFLICT, Code.GATE, Code.GATE_SUSPENDED})
"""Codes of the structure tests' fault and alarm events (what a false alarm can be)."""


@dataclass(frozen=True)
class Expected:
    """A change the estimator should notice: ``sensor`` over [t0, t1], by an event of ``kind``."""

    sensor: str
    t0: float
    t1: float
    kind: str
    label: str


@dataclass(frozen=True)
class Case:
    label: str
    scenario: str
    learn: str = "data"
    """``announced`` (commands), ``scheduled`` (the configuration's schedule) or ``data`` (nothing)."""
    duration: float | None = None

    def load(self) -> Scenario:
        """The scenario as this case runs it (announcements removed unless they are the case's way)."""
        sc = load_scenario(self.scenario)
        if self.duration is not None:
            sc = sc.model_copy(update={"duration": self.duration})
        if self.learn == "announced":
            return sc
        vehicles = [v.model_copy(update={"sensors": [s.model_copy(update={"announced": False}) for s in v.sensors]})
                    for v in sc.vehicles]
        return sc.model_copy(update={"vehicles": vehicles})

    def schedule(self, scenario: Scenario) -> tuple[ScheduledSwitch, ...]:
        """The switches known in advance (the scenario's on windows), for a ``scheduled`` case."""
        if self.learn != "scheduled":
            return ()
        original = load_scenario(self.scenario)
        switches = []
        for v in original.vehicles:
            for s in v.sensors:
                if not s.announced:
                    continue
                for t_on, t_off in s.windows(scenario.duration):
                    if t_on > 0.0:
                        switches.append(ScheduledSwitch(t=t_on, sensor=s.name, on=True, vehicle=v.name))
                    if t_off < scenario.duration:
                        switches.append(ScheduledSwitch(t=t_off, sensor=s.name, on=False, vehicle=v.name))
        return tuple(switches)

    def config(self, true_config: EngineConfig, scenario: Scenario, structure: str) -> EngineConfig:
        """The true configuration with the structure policy under test and the case's schedule."""
        settings = StructureSettings(schedule=self.schedule(scenario)) if structure == "fdi" else StructureSettings()
        return true_config.model_copy(update={"structure": structure, "structure_settings": settings})

    def expected(self, scenario: Scenario) -> list[Expected]:
        """The faults and the unannounced switch-offs of the scenario."""
        out = []
        for v in scenario.vehicles:
            for s in v.sensors:
                for f in s.faults:
                    t1 = scenario.duration if f.t1 is None else f.t1
                    kind = "dropout" if isinstance(f, Dropout) else "fault"
                    out.append(Expected(s.name, f.t0, t1, kind, f"{s.name} {f.type}"))
                if self.learn == "data":
                    for _, t_off in s.windows(scenario.duration):
                        if t_off < scenario.duration:
                            out.append(Expected(s.name, t_off, scenario.duration, "dropout",
                                                f"{s.name} off (unannounced)"))
        return out


CASES = (
    Case("V / V+P / V announced", "schedule_vpv", "announced"),
    Case("V / V+P / V scheduled", "schedule_vpv", "scheduled"),
    Case("V / V+P / V unannounced", "structure_vpv_unannounced"),
    Case("P dropout, DR on V", "structure_dropout_dr"),
    Case("3P: bias 3 sigma", "structure_bias3"),
    Case("3P: bias 10 sigma", "structure_bias10"),
    Case("3P: ramp", "structure_ramp"),
    Case("3P: stuck", "structure_stuck"),
    Case("3P: burst x30", "structure_burst"),
    Case("3P: spikes", "structure_spikes"),
    Case("2P: conflict", "structure_conflict"),
)
"""The scenarios of the issue, in its order."""

CLEAN = Case("clean 10 h", "structure_clean", duration=36000.0)
"""The fault-free run for false alarms."""
