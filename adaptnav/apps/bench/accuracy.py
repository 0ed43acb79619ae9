"""``adaptnav bench accuracy``: the automatic accuracy indication (book section 12.6), measured.

Three parts, each printed with its method:

1. calibration of the predicted variance per segment (steady, learning, at switches, during faults,
   after them), for adaptnav's ``covariance`` and ``honest`` indicators with true, learned and wrong
   parameters and for the peers (a Kalman filter with wrong fixed parameters, Sage-Husa)
   (:mod:`.accuracy_calibration`);
2. the tolerance forecast, predicted against actual crossing time, and fixes taken on demand
   (:mod:`.accuracy_forecast`);
3. the systematic variance B^2 from a data sheet, from auxiliary data or from the initial segment, and
   from fixes (12.24) (:mod:`.accuracy_systematic`);

and the cost of the honest indicator against the plain one, per sample, in the same runs.
``--quick`` runs three scenarios for 1200 s and few runs (a smoke test, figures not resolved).
"""

from __future__ import annotations

import argparse
import sys


def _print(text: str) -> None:
    print(text)
    sys.stdout.flush()


def run(args: argparse.Namespace) -> int:
    try:
        from adaptnav.apps.bench import accuracy_calibration as cal
        from adaptnav.apps.bench import accuracy_forecast as fc
        from adaptnav.apps.bench import accuracy_systematic as sy
        from adaptnav.apps.bench import harness as h
    except ImportError as exc:  # the shared harness comes with the peers' work
        print(f"adaptnav bench accuracy: needs the shared benchmark harness ({exc})")
        return 2
    quick = bool(getattr(args, "quick", False))
    runs = getattr(args, "runs", None) or (2 if quick else 20)
    which = getattr(args, "parts", None) or ("calibration", "forecast", "systematic")

    if "calibration" in which:
        _print("== 1. calibration of the predicted variance ==")
        _print(cal.__doc__.split("Method (printed with the figures): ", 1)[1].strip())
        _print(h.method())
        results, cells = [], []
        for r in cal.run_calibration(runs, quick):
            results.append(r)
            cells += cal.cells(r)
            _print("")
            _print(cal.table(r))
        names = [n for n in results[0].contenders if n != results[0].reference] if results else []
        _print("")
        _print(cal.summary(cells, names))
        wall = {n: sum(r.wall_s.get(n, 0.0) for r in results) for n in names}
        samples = sum(r.samples for r in results)
        cost = ", ".join(f"{n} {1e6 * w / max(samples, 1):.0f}" for n, w in wall.items())
        _print(f"cost, us per sample over all runs (the same samples, one process): {cost}")

    if "forecast" in which:
        _print("")
        _print("== 2. tolerance forecast ==")
        _print(fc.__doc__.split("Method (printed with the figures): ", 1)[1].strip())
        f_runs = max(2, runs // 2) if quick else runs
        _print(fc.format_forecast(fc.run_forecast(f_runs, duration=3600.0 if quick else None), f_runs))

    if "systematic" in which:
        _print("")
        _print("== 3. systematic errors ==")
        _print(sy.__doc__.split("Method (printed with the figures):", 1)[1].strip())
        _print(sy.format_options(sy.run_options(runs, duration=1800.0 if quick else None)))
        _print(sy.format_fixes(*sy.run_fixes(max(2, runs // 2))))
    return 0
