"""Write the adaptnav Rerun dashboard as a ``.rbl`` blueprint file.

    python dashboards/blueprint.py --scenario aircraft_pos_vel -o adaptnav.rbl
    python dashboards/blueprint.py --vehicle v1 --axis along --axis cross -o adaptnav.rbl
    rerun run.rrd adaptnav.rbl

The layout itself lives in the package (:mod:`adaptnav.io.rerun.blueprint`), so the daemon and
the demo embed the same dashboards in every ``.rrd`` they write (and extend them when a new
vehicle or parameter kind appears); this script exports them for recordings made elsewhere or for
a viewer that should start with them.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from adaptnav.io.rerun.blueprint import build_blueprint, save_blueprint
from adaptnav.sim import load_scenario

__all__ = ["build_blueprint", "main", "save_blueprint"]


def _layout(args: argparse.Namespace) -> tuple[list[str], dict[str, list[str]]]:
    """Vehicles and their axes, from a scenario or from --vehicle/--axis."""
    if args.scenario:
        scenario = load_scenario(args.scenario)
        return [v.name for v in scenario.vehicles], {v.name: list(v.axes) for v in scenario.vehicles}
    vehicles = args.vehicle or ["v1"]
    axes = args.axis or ["axis0"]
    return vehicles, dict.fromkeys(vehicles, axes)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", help="take vehicles and axes from this scenario (name or TOML path)")
    parser.add_argument("--vehicle", action="append", help="a vehicle name (repeatable; default v1)")
    parser.add_argument("--axis", action="append", help="an axis name (repeatable; default axis0)")
    parser.add_argument("-o", "--output", default="adaptnav.rbl", help="blueprint file to write")
    args = parser.parse_args(argv)
    try:
        vehicles, axes = _layout(args)
        path = save_blueprint(args.output, vehicles, axes)
    except (OSError, RuntimeError, ValueError) as exc:  # rerun: RuntimeError for an unwritable file
        print(f"blueprint: {exc}", file=sys.stderr)
        return 2
    layout = "; ".join(f"{v}: {', '.join(axes[v])}" for v in vehicles)
    print(f"wrote {path} ({layout})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
