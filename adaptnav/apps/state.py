"""``adaptnav state VEHICLE``: ask the running daemon(s) for a vehicle's current state.

The query goes to ``<prefix>/VEHICLE/state`` (``VEHICLE`` may be ``*``: every vehicle of every
daemon of the fleet) and every reply is printed as one JSON object per line (``--pretty``: indented):
the last estimate, the parameters in use, the sensors and their presence, the mode, and the
daemon that serves the vehicle. ``--health`` asks for the daemons' health summaries instead.
Replies that no daemon sent are ignored (and counted on stderr).
Exit code 0 when the vehicle is known, 1 when no daemon answered or none knows it.
"""

from __future__ import annotations

import argparse
import json
import sys

from adaptnav.apps.client_options import add_client_arguments, client_settings


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("vehicle", nargs="?", default="*", help="vehicle name, or * for all")
    add_client_arguments(p)
    p.add_argument("--health", action="store_true", help="the daemons' health summaries instead")
    p.add_argument("--timeout", type=float, default=2.0, metavar="S", help="how long to wait for replies")
    p.add_argument("--pretty", action="store_true", help="indented JSON")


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
        print(f"adaptnav state: cannot connect to {args.connect}: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 1
    if forged:
        replies_word = "reply" if forged == 1 else "replies"
        print(f"adaptnav state: ignored {forged} {replies_word} that no daemon sent", file=sys.stderr)
    for reply in replies:
        print(json.dumps(reply, indent=2 if args.pretty else None, sort_keys=True))
    if not replies:
        print(f"adaptnav state: no daemon answered on {selector}", file=sys.stderr)
        return 1
    if not args.health and not any(r.get("known") for r in replies):
        print(f"adaptnav state: no daemon knows vehicle {args.vehicle!r}", file=sys.stderr)
        return 1
    return 0
