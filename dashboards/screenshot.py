"""Render the adaptnav dashboards of a recording headless, to a PNG (no display needed).

    python dashboards/screenshot.py adaptnav-demo.rrd -o demo.png [--size 1600x1000] [--blueprint bp.rbl]

It starts Rerun's native viewer headless on Vulkan (on a machine without a GPU, Mesa's software
driver: ``apt-get install mesa-vulkan-drivers``), bound to loopback, opens the recording, waits
until it is loaded and saves the window (:mod:`adaptnav.io.rerun.screenshot`). It prints each view
of the dashboards and whether the viewer reported a problem with it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from adaptnav.io.rerun.screenshot import render, vulkan_available


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("recording", help="an .rrd file (adaptnav demo, adaptnav serve --rrd)")
    parser.add_argument("-o", "--output", default="dashboard.png", help="PNG to write")
    parser.add_argument("--size", default="1600x1000", help="window size WIDTHxHEIGHT")
    parser.add_argument("--blueprint", help="a .rbl layout instead of the recording's own")
    args = parser.parse_args(argv)
    try:
        width, height = (int(x) for x in args.size.lower().split("x"))
    except ValueError:
        print(f"screenshot: --size {args.size!r} is not WIDTHxHEIGHT", file=sys.stderr)
        return 2
    if not vulkan_available():
        print("screenshot: no Vulkan driver (apt-get install mesa-vulkan-drivers)", file=sys.stderr)
        return 1
    try:
        views = render(args.recording, args.output, (width, height), args.blueprint)
    except (OSError, RuntimeError, TimeoutError) as exc:
        print(f"screenshot: {exc}", file=sys.stderr)
        return 1
    for view in views:
        problems = "; ".join(f"{r.severity}: {r.summary}" for r in view.reports) or "ok"
        print(f"  {view.name}: {problems}")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
