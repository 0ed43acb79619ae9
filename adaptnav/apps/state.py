"""``adaptnav state VEHICLE``: ask the running daemon(s) for a vehicle's current state.

The query goes to ``<prefix>/VEHICLE/state`` (``VEHICLE`` may be ``*``: every vehicle of every
daemon of the fleet). Each reply is shown for a person by default (:func:`format_state`): the mode,
the last estimate with its 1-sigma accuracy per axis, the sensors and their part in the structure,
the daemon that serves the vehicle. ``--json`` prints each reply as the daemon sent it, one JSON
object per line (``--pretty``: indented, implies ``--json``). ``--health`` asks for the daemons'
health summaries instead (one line each, or JSON with ``--json``).

The reply's top-level ``mode`` is the vehicle's mode now; ``estimate.mode`` is the mode stamped on
the last estimate published. They differ after the sensors stop (no sample, so no new estimate: the
vehicle is in ``memory`` while its last estimate, from when the sensors were in use, says
``normal``); the view says which is which. Exit code 0 when the vehicle is known, 1 when no daemon
answered or none knows it. Replies that no daemon sent are ignored (and counted on stderr).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from typing import Any

from adaptnav.apps.client_options import add_client_arguments, cannot_connect, client_settings


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("vehicle", nargs="?", default="*", help="vehicle name, or * for all")
    add_client_arguments(p)
    p.add_argument("--health", action="store_true", help="the daemons' health summaries instead")
    p.add_argument("--timeout", type=float, default=2.0, metavar="S", help="how long to wait for replies")
    p.add_argument("--json", action="store_true", help="the replies as JSON, one object per line")
    p.add_argument("--pretty", action="store_true", help="indented JSON (implies --json)")


def query_state(connect: str, selector: str, timeout: float, security: object = None,
                prefix: str = "adaptnav") -> tuple[list[dict], int]:
    """The JSON replies of the daemons to a query (error replies and non-JSON payloads left out), and
    how many replies were ignored because no daemon sent them
    (:class:`~adaptnav.io.zenoh.origin.DaemonOrigins`). Every queryable is asked and every reply
    kept: a forged queryable can neither take the query nor replace the daemon's reply."""
    import zenoh

    from adaptnav.io.zenoh.config import client_config, open_session
    from adaptnav.io.zenoh.origin import DaemonOrigins

    with open_session(client_config(connect, security)) as session:  # type: ignore[arg-type]
        origins = DaemonOrigins(session, prefix, timeout)
        replies = [r for r in session.get(selector, target=zenoh.QueryTarget.ALL,
                                          consolidation=zenoh.ConsolidationMode.NONE, timeout=timeout)
                   if origins.from_daemon(r)]
    out = []
    for reply in replies:
        if reply.ok is None:
            continue
        try:
            value = json.loads(reply.ok.payload.to_bytes())
        except ValueError:
            continue
        if isinstance(value, dict):
            out.append(value)
    return out, origins.forged


def _number(x: Any, unit: str = "") -> str:
    if not isinstance(x, int | float) or isinstance(x, bool):
        return "?"
    return f"{x:.6g}{unit}"


def _sigma(variance: Any, unit: str) -> str:
    if not isinstance(variance, int | float) or not variance >= 0 or not math.isfinite(variance):
        return "?"
    return f"{math.sqrt(variance):.3g}{unit}"


def _axes(state: Mapping[str, Any], count: int) -> list[str]:
    axes = state.get("axes")
    if isinstance(axes, list) and len(axes) == count:
        return [str(a) for a in axes]
    return [f"axis{i}" for i in range(count)]


def _sensor_line(name: str, s: Mapping[str, Any]) -> str:
    if s.get("in_use"):
        part = "in use"
    elif s.get("isolated"):
        part = "isolated (a fault)"
    elif not s.get("alive", True):
        part = "gone (its liveliness token went)"
    elif not s.get("commanded_on", True):
        part = "off by command"
    else:
        part = "not used"
    params = s.get("params") or [{}]
    kind = params[0].get("kind", "?") if isinstance(params[0], dict) else "?"
    sigma2 = params[0].get("sigma2") if isinstance(params[0], dict) else None
    return (f"    {name:<16} {kind:<13} {part:<34} {s.get('samples', 0)} samples, last at t = "
            f"{_number(s.get('last_t'), ' s')}, sigma2 {_number(sigma2)}")


def format_state(state: Mapping[str, Any]) -> str:
    """One reply of the ``state`` queryable, for a person."""
    vehicle, daemon = state.get("vehicle", "?"), state.get("daemon", "?")
    if not state.get("known"):
        return f"{vehicle}: not known to daemon {daemon}"
    est = state.get("estimate")
    mode = state.get("mode", "?")
    lines = []
    if not isinstance(est, dict):
        lines.append(f"{vehicle} (daemon {daemon}): mode {mode}, no estimate yet")
    else:
        then = est.get("mode")
        since = "" if then == mode else f" (since the last estimate, which was {then}: no sample has come since)"
        lines.append(f"{vehicle} (daemon {daemon}): mode {mode}{since}")
        position, velocity = est.get("position") or [], est.get("velocity") or []
        var_p, var_v = est.get("var_position") or [], est.get("var_velocity") or []
        used = ", ".join(est.get("sensors") or []) or "none"
        lines.append(f"  last estimate at t = {_number(est.get('t'), ' s')} (seq {est.get('seq', '?')}), "
                     f"sensors used: {used}")
        for k, axis in enumerate(_axes(state, len(position))):
            p = position[k] if k < len(position) else None
            v = velocity[k] if k < len(velocity) else None
            sp = _sigma(var_p[k] if k < len(var_p) else None, " m")
            sv = _sigma(var_v[k] if k < len(var_v) else None, " m/s")
            lines.append(f"    {axis:<8} position {_number(p, ' m')} (1 sigma {sp}), "
                         f"velocity {_number(v, ' m/s')} (1 sigma {sv})")
    sensors = state.get("sensors")
    if isinstance(sensors, dict) and sensors:
        lines.append("  sensors:")
        lines += [_sensor_line(name, s) for name, s in sorted(sensors.items()) if isinstance(s, dict)]
    states = state.get("states")
    if isinstance(states, list) and states:
        lines.append(f"  filter states: {', '.join(map(str, states))}")
    return "\n".join(lines)


def format_health(record: Mapping[str, Any]) -> str:
    """One daemon's health summary, in one line."""
    from adaptnav.io.zenoh.health import health_line

    try:
        line = health_line(record)
    except (KeyError, TypeError, ValueError):
        line = json.dumps(record, sort_keys=True)
    return f"{record.get('daemon', '?')}: {line}"


def _print(replies: Sequence[dict], args: argparse.Namespace) -> None:
    as_json = args.json or args.pretty
    for reply in replies:
        if as_json:
            print(json.dumps(reply, indent=2 if args.pretty else None, sort_keys=True))
        else:
            print(format_health(reply) if args.health else format_state(reply))


def run_state(args: argparse.Namespace) -> int:
    import zenoh

    from adaptnav.io.zenoh.security import SERVICE_CHUNK
    from adaptnav.types import is_name

    try:
        security = client_settings(args)
        if args.vehicle != "*" and not is_name(args.vehicle):
            raise ValueError(f"bad vehicle name {args.vehicle!r}")
        if not args.timeout > 0:
            raise ValueError("--timeout must be > 0")
    except ValueError as exc:
        print(f"adaptnav state: {exc}", file=sys.stderr)
        return 2
    selector = (f"{args.prefix}/{SERVICE_CHUNK}/*/health" if args.health else f"{args.prefix}/{args.vehicle}/state")
    try:
        replies, forged = query_state(args.connect, selector, args.timeout, security, args.prefix)
    except zenoh.ZError as exc:
        print(cannot_connect("state", args.connect, exc), file=sys.stderr)
        return 1
    if forged:
        replies_word = "reply" if forged == 1 else "replies"
        print(f"adaptnav state: ignored {forged} {replies_word} that no daemon sent", file=sys.stderr)
    _print(replies, args)
    if not replies:
        print(f"adaptnav state: no daemon answered on {selector} via {args.connect} within {args.timeout:g} s "
              "(start one with `adaptnav serve`)", file=sys.stderr)
        return 1
    if not args.health and not any(r.get("known") for r in replies):
        print(f"adaptnav state: no daemon knows vehicle {args.vehicle!r}", file=sys.stderr)
        return 1
    return 0
