"""``adaptnav bench``: every figure the issues ask for, printed with the method that measured it."""

from __future__ import annotations

import argparse


def run_bench(args: argparse.Namespace) -> int:
    """Entry point of ``adaptnav bench [efficiency] [throughput] [--runs N] [--quick]``."""
    unknown = set(args.which) - {"efficiency", "throughput"}
    if unknown:
        print(f"adaptnav bench: unknown benchmark {', '.join(sorted(unknown))} (efficiency, throughput)")
        return 2
    if "efficiency" in args.which:
        from adaptnav.apps.bench.efficiency import efficiency_rows, print_efficiency

        runs = args.runs or (3 if args.quick else 20)
        print_efficiency(efficiency_rows(runs=runs, duration=600.0 if args.quick else None))
        print()
    if "throughput" in args.which:
        from adaptnav.apps.bench.throughput import measure, print_throughput

        print_throughput(measure(repeat=1 if args.quick else 3, quick=args.quick))
    return 0
