"""The ``adaptnav`` command: design, simulate, replay, serve, demo, bench.

Each subcommand is a thin shell over a library function, so everything the command does can be
called and tested from Python too.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="adaptnav", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("design", help="optimal-filter synthesis report for a sensor set")
    d.add_argument("scenario", nargs="?", help="scenario TOML (built-in name or path) whose sensors to design for")
    d.add_argument("--sensor", action="append", default=[], metavar="KIND:k=v,...",
                   help="a sensor, e.g. position:sigma2=1e6 or velocity:sigma2=1,B2=0.01 (repeatable)")
    d.add_argument("--motion", default="", metavar="k=v,...", help="motion parameters, e.g. C2=100,beta=1e-3")
    d.add_argument("--mistune", type=float, action="append", default=[],
                   help="factor by which every sigma2 is mistuned in the criticality table (repeatable)")

    s = sub.add_parser("simulate", help="simulate a scenario into a wire-v1 MCAP recording")
    s.add_argument("scenario", nargs="?", help="scenario TOML path or built-in name (see --list)")
    s.add_argument("--output", "-o", help="output .mcap")
    s.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    s.add_argument("--list", action="store_true", help="list built-in scenarios and exit")

    r = sub.add_parser("replay", help="run the estimator offline over a wire-v1 recording")
    r.add_argument("input", help="input .mcap")
    r.add_argument("--output", "-o", required=True, help="output .mcap with estimate, params, event channels")
    r.add_argument("--config", help="estimator configuration TOML")
    r.add_argument("--no-progress", action="store_true", help="no progress bar even on a terminal")

    v = sub.add_parser("serve", help="run the estimator daemon on Zenoh")
    v.add_argument("--config", help="estimator configuration TOML")
    v.add_argument("--listen", default="tcp/127.0.0.1:7447", help="Zenoh endpoint the daemon listens on")
    v.add_argument("--prefix", default="adaptnav", help="key-expression prefix")
    v.add_argument("--rrd", help="also log to this Rerun .rrd file")
    v.add_argument("--rerun-url", help="also stream to a Rerun viewer/proxy at this gRPC URL")
    v.add_argument("--record", help="also record inputs and outputs to this .mcap")

    m = sub.add_parser("demo", help="simulated vehicle + daemon over Zenoh on loopback, with a Rerun recording")
    m.add_argument("--scenario", default="aircraft_pos_vel", help="built-in scenario name or TOML path")
    m.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    m.add_argument("--speed", type=float, default=0.0, help="real-time factor; 0 publishes as fast as possible")
    m.add_argument("--rrd", default="adaptnav-demo.rrd", help="Rerun recording to write")
    m.add_argument("--listen", default="tcp/127.0.0.1:7447", help="Zenoh endpoint for the daemon")

    b = sub.add_parser("bench", help="the benchmarks, each printed with its method")
    b.add_argument("which", nargs="*", default=[],
                   help="efficiency, throughput, tuning, structure, accuracy, service (default: efficiency "
                        "and throughput)")
    b.add_argument("--runs", type=int, default=None, help="Monte Carlo runs per scenario")
    b.add_argument("--quick", action="store_true", help="fewer runs and samples (a smoke test)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``adaptnav`` console script."""
    args = _parser().parse_args(argv)
    if args.command == "design":
        from adaptnav.apps.design import run_design

        return run_design(args)
    if args.command == "simulate":
        from adaptnav.apps.simulate import run_simulate

        return run_simulate(args)
    if args.command == "replay":
        from adaptnav.apps.replay import run_replay

        return run_replay(args)
    if args.command == "serve":
        from adaptnav.apps.serve import run_serve

        return run_serve(args)
    if args.command == "demo":
        from adaptnav.apps.demo import run_demo

        return run_demo(args)
    if args.command == "bench":
        from adaptnav.apps.bench import run_bench

        return run_bench(args)
    raise AssertionError(args.command)


if __name__ == "__main__":
    sys.exit(main())
