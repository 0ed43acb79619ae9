"""``adaptnav design``: the steady-state synthesis report for a sensor set.

Sensors come from a scenario (the first vehicle's sensors and motion; ``--motion`` overrides some
motion parameters) or from ``--sensor`` flags (see :mod:`adaptnav.synthesis.spec`); the report is
:func:`adaptnav.synthesis.report.write_report`.
"""

from __future__ import annotations

import argparse
import math
import sys

from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.sim import load_scenario
from adaptnav.synthesis.criticality import DEFAULT_FACTORS, criticality_table
from adaptnav.synthesis.regions import analyze
from adaptnav.synthesis.report import write_report
from adaptnav.synthesis.spec import parse_motion, parse_sensors


def run_design(args: argparse.Namespace) -> int:
    """Print the design report; a one-line error and exit code 2 for invalid input."""
    try:
        motion, sensors, source = _inputs(args)
        factors = tuple(args.mistune) or DEFAULT_FACTORS
        if not all(math.isfinite(f) and f > 0.0 for f in factors):
            raise ValueError(f"--mistune factors must be finite and > 0, got {list(factors)}")
        analysis = analyze(motion, sensors)
        table = criticality_table(motion, sensors, factors)
    except ValueError as exc:
        print(f"adaptnav design: error: {exc}", file=sys.stderr)
        return 2
    write_report(sys.stdout, motion, sensors, source, analysis, table, factors)
    return 0


def _inputs(args: argparse.Namespace) -> tuple[MotionParams, dict[str, SensorParams], str]:
    if args.scenario:
        if args.sensor:
            raise ValueError("give a scenario or --sensor flags, not both")
        vehicle = load_scenario(args.scenario).vehicles[0]
        motion = parse_motion(args.motion, base=vehicle.motion)
        source = f"scenario {args.scenario}, vehicle {vehicle.name}"
        return motion, {s.name: s.params for s in vehicle.sensors}, source
    if not args.sensor:
        raise ValueError("no sensors: give a scenario or at least one --sensor KIND:k=v,...")
    return parse_motion(args.motion), parse_sensors(args.sensor), "command line"
