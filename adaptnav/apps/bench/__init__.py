"""``adaptnav bench``: every figure the issues ask for, printed with the method that measured it.

Each benchmark is a module of this package with a ``run(args) -> int``: ``efficiency``,
``throughput``, and those of the tuning, structure, accuracy and service work as they land.
"""

from __future__ import annotations

import argparse
import importlib

BENCHMARKS = ("efficiency", "throughput", "learning", "peers", "tuning", "structure", "accuracy", "service", "family",
              "real", "delays")
DEFAULT = ("efficiency", "throughput")
MODULES = {"peers": "adaptnav.apps.bench.peers.claims"}
"""Benchmarks whose module is not named after them (the peers' package holds the peers themselves)."""


def _module(name: str) -> str:
    return MODULES.get(name, f"adaptnav.apps.bench.{name}")


def available() -> list[str]:
    """The benchmarks this installation has."""
    return [name for name in BENCHMARKS if importlib.util.find_spec(_module(name)) is not None]


def run_bench(args: argparse.Namespace) -> int:
    """Entry point of ``adaptnav bench [NAME ...] [--runs N] [--quick]``."""
    which = args.which or list(DEFAULT)
    unknown = [name for name in which if name not in available()]
    if unknown:
        print(f"adaptnav bench: unknown benchmark {', '.join(unknown)} ({', '.join(available())})")
        return 2
    status = 0
    for i, name in enumerate(which):
        if i:
            print()
        module = importlib.import_module(_module(name))
        status = max(status, module.run(args))
    return status
