"""The ``adaptnav`` command (its ``--help`` text is :data:`DESCRIPTION`, plain text).

Each subcommand is a thin shell over a library function, so everything a command does can be
called and tested from Python too. Every ``--help`` shows the defaults. The exit codes are those of
:data:`DESCRIPTION`. A reader that goes away (``adaptnav simulate --list | head -2``) ends the command
quietly, with exit code 0: :func:`main` handles the broken pipe once for every subcommand.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable, Sequence

from adaptnav import __version__

# The estimator's matrices are small: BLAS threads only contend with the process's own work (on a
# shared 2-core machine they made small solves 4-20x slower). Set before numpy is first imported
# (nothing above imports it).
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130

DESCRIPTION = """\
adaptnav: a self-tuning navigation estimator (Chelpanov 1967). Each command below has its own
--help, which shows the defaults.

Exit codes, the same for every command:
  0    done (for serve and record: stopped cleanly by SIGTERM or SIGINT)
  1    the command could not do its work: an input that cannot be read, an endpoint that is
       taken or cannot be reached, a daemon that does not answer, a run that produced no usable
       result, calibration off with --strict
  2    a usage or configuration error: a bad option, an invalid configuration file (one line
       naming the field)
  130  interrupted by Ctrl-C where that is not the normal way to stop
"""


class DefaultsFormatter(argparse.RawDescriptionHelpFormatter):
    """Shows ``(default: X)`` after every option that has a real default and does not say it itself."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        hidden = default is None or default is False or default is argparse.SUPPRESS or default in ([], "")
        if "default" not in text and not hidden and action.option_strings and action.nargs != 0:
            text += " (default: %(default)s)"
        return text


def _has(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def _sub(sub: argparse._SubParsersAction, name: str, help_: str) -> argparse.ArgumentParser:
    return sub.add_parser(name, help=help_, description=help_, formatter_class=DefaultsFormatter)


def _design(d: argparse.ArgumentParser) -> None:
    d.add_argument("scenario", nargs="?", help="scenario TOML (built-in name or path) whose sensors to design for")
    d.add_argument("--sensor", action="append", default=[], metavar="KIND:k=v,...",
                   help="a sensor, e.g. position:sigma2=1e6 or velocity:sigma2=1,B2=0.01 (repeatable)")
    d.add_argument("--motion", default="", metavar="k=v,...", help="motion parameters, e.g. C2=100,beta=1e-3")
    d.add_argument("--mistune", type=float, action="append", default=[],
                   help="factor by which every sigma2 is mistuned in the criticality table (repeatable)")


def _simulate_arguments(s: argparse.ArgumentParser) -> None:
    from adaptnav.apps.simulate_zenoh import add_arguments as add_simulate_zenoh

    s.add_argument("scenario", nargs="?", help="scenario TOML path or built-in name (see --list)")
    s.add_argument("--output", "-o", help="output .mcap (default: SCENARIO.mcap)")
    s.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    s.add_argument("--duration", type=float, default=None,
                   help="simulated seconds, at most the scenario's (default: the scenario's)")
    s.add_argument("--list", action="store_true", help="list built-in scenarios (duration, sensor rates) and exit")
    add_simulate_zenoh(s)


def _replay_arguments(r: argparse.ArgumentParser) -> None:
    from adaptnav.apps.replay_zenoh import add_arguments as add_replay_zenoh

    r.add_argument("input", help="input .mcap")
    r.add_argument("--output", "-o", help="output .mcap with estimate, params, event channels (required "
                                          "unless --zenoh)")
    r.add_argument("--config", help="estimator configuration TOML")
    r.add_argument("--no-progress", action="store_true", help="no progress bar even on a terminal")
    r.add_argument("--two-pass", action="store_true", help="learn the parameters in a first pass, estimate with "
                                                           "them in a second")
    add_replay_zenoh(r)


def _bench(b: argparse.ArgumentParser) -> None:
    b.add_argument("which", nargs="*", default=[],
                   help="efficiency, throughput, learning, peers, tuning, structure, accuracy, service, "
                        "family, real, delays (default: efficiency and throughput)")
    b.add_argument("--runs", type=int, default=None, help="Monte Carlo runs per scenario")
    b.add_argument("--quick", action="store_true", help="fewer runs and samples (a smoke test)")
    b.add_argument("--streams", type=int, default=None, help="family: streams drawn (default 24)")
    b.add_argument("--split", choices=("test", "train"), default=None,
                   help="family: held-out seeds (test, the default) or training seeds")
    b.add_argument("--seed", type=int, default=None, help="family: offset of the first seed within the split")
    b.add_argument("--offline", action="store_true", help="family: also the offline EM bound (slow)")
    b.add_argument("--jobs", type=int, default=None, help="family: streams run in parallel processes (default 1)")


def _from(module: str) -> Callable[[argparse.ArgumentParser], None]:
    def add(p: argparse.ArgumentParser) -> None:
        importlib.import_module(module).add_arguments(p)

    return add


_SUBCOMMANDS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None]]] = {
    "design": ("optimal-filter synthesis report for a sensor set", _design),
    "simulate": ("simulate a scenario into a wire-v1 MCAP recording, or live onto Zenoh", _simulate_arguments),
    "replay": ("run the estimator offline over a wire-v1 recording, or replay it onto Zenoh", _replay_arguments),
    "serve": ("run the estimator daemon on Zenoh", _from("adaptnav.apps.serve")),
    "record": ("record a Zenoh stream to MCAP (crash-safe: readable up to its last flush)",
               _from("adaptnav.apps.record")),
    "state": ("ask a running daemon for a vehicle's state (or its health)", _from("adaptnav.apps.state")),
    "sensor": ("publish a real sensor (NMEA 0183, gpsd, CSV, x-io IMU exports) on Zenoh or into MCAP",
               _from("adaptnav.apps.sensor")),
    "demo": ("simulated vehicle + daemon over Zenoh on loopback, with the Rerun dashboards",
             _from("adaptnav.apps.demo")),
    "evaluate": ("score a replay's outputs against the recorded truth", _from("adaptnav.apps.evaluate")),
    "bench": ("the benchmarks, each printed with its method", _bench),
}


def _parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    """The parser; only the chosen subcommand's options are built (each imports what it needs).
    Its ``subcommands`` attribute maps each name to that subcommand's parser."""
    p = argparse.ArgumentParser(prog="adaptnav", description=DESCRIPTION, formatter_class=DefaultsFormatter)
    p.add_argument("--version", action="version", version=f"adaptnav {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    chosen = next((a for a in argv if not a.startswith("-")), None)
    subcommands = {}
    for name, (help_, add) in _SUBCOMMANDS.items():
        if name == "evaluate" and not _has("adaptnav.apps.evaluate"):
            continue
        parser = subcommands[name] = _sub(sub, name, help_)
        if name == chosen:
            add(parser)
    p.subcommands = subcommands  # type: ignore[attr-defined]
    return p


def parse(argv: Sequence[str]) -> argparse.Namespace:
    """The arguments of ``argv``; an option the chosen subcommand does not know is that subcommand's
    usage error (its usage line, exit 2), not the top-level parser's."""
    parser = _parser(argv)
    args, extra = parser.parse_known_args(argv)
    if extra:
        parser.subcommands[args.command].error(f"unrecognized arguments: {' '.join(extra)}")  # type: ignore[attr-defined]
    return args


def _replay(args: argparse.Namespace) -> int:
    if args.zenoh:
        from adaptnav.apps.replay_zenoh import run_replay_zenoh

        return run_replay_zenoh(args)
    if not args.output:
        print("adaptnav replay: give --output OUT.mcap (or --zenoh to publish the recording)", file=sys.stderr)
        return EXIT_USAGE
    if args.two_pass:
        return _two_pass(args)
    from adaptnav.apps.replay import run_replay

    return run_replay(args)


def _two_pass(args: argparse.Namespace) -> int:
    """``replay --two-pass``: :func:`adaptnav.apps.two_pass.two_pass_replay` (its own ``run_two_pass``
    when it has one)."""
    if not _has("adaptnav.apps.two_pass"):
        print("adaptnav replay: --two-pass is not available in this version", file=sys.stderr)
        return EXIT_USAGE
    module = importlib.import_module("adaptnav.apps.two_pass")
    if hasattr(module, "run_two_pass"):
        return module.run_two_pass(args)
    from adaptnav.apps.serve_config import engine_config_from_toml
    from adaptnav.config import with_adaptive_roles
    from adaptnav.io.mcap.recording import RecordingError

    try:
        config = with_adaptive_roles(engine_config_from_toml(args.config) if args.config else None)
    except ValueError as exc:
        print(f"adaptnav replay: {exc}", file=sys.stderr)
        return EXIT_USAGE
    try:
        stats = module.two_pass_replay(args.input, args.output, config)
    except RecordingError as exc:
        print(f"adaptnav replay: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:
        print(f"adaptnav replay: cannot write {args.output}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILED
    if stats.input_error is not None:
        print(f"adaptnav replay: warning: {stats.input_error}", file=sys.stderr)
    print(f"adaptnav replay --two-pass: {stats.samples} samples, {stats.outputs} outputs, "
          f"{sum(stats.stretches.values())} stationary stretches, {stats.wall_s:.1f} s", file=sys.stderr)
    return EXIT_OK


def _simulate(args: argparse.Namespace) -> int:
    if args.zenoh:
        from adaptnav.apps.simulate_zenoh import run_simulate_zenoh

        return run_simulate_zenoh(args)
    from adaptnav.apps.simulate import run_simulate

    return run_simulate(args)


def _command(module: str, function: str) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        return getattr(importlib.import_module(module), function)(args)

    return run


_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "design": _command("adaptnav.apps.design", "run_design"),
    "simulate": _simulate,
    "replay": _replay,
    "serve": _command("adaptnav.apps.serve", "run_serve"),
    "record": _command("adaptnav.apps.record", "run_record"),
    "state": _command("adaptnav.apps.state", "run_state"),
    "sensor": _command("adaptnav.apps.sensor", "run_sensor"),
    "demo": _command("adaptnav.apps.demo", "run_demo"),
    "evaluate": _command("adaptnav.apps.evaluate", "run_evaluate"),
    "bench": _command("adaptnav.apps.bench", "run_bench"),
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``adaptnav`` console script (exit codes: see the module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parse(argv)
        try:
            code = _COMMANDS[args.command](args)
        except KeyboardInterrupt:
            print(f"adaptnav {args.command}: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        sys.stdout.flush()  # a broken pipe shows here, not in the interpreter's exit
        return code
    except BrokenPipeError:
        return _reader_gone()


def _reader_gone() -> int:
    """The reader of stdout went away (``| head``): nothing more is wanted. Point stdout at
    /dev/null so that the interpreter's last flush does not fail again, and end quietly."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout is not a file descriptor (a test's capture)
        pass
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
