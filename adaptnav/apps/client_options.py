"""Options shared by the commands that connect to a daemon as Zenoh clients (record, state, sensor,
``replay --zenoh``, ``simulate --zenoh``).

``--security FILE.toml`` holds this client's side of the daemon's security: a ``[tls]`` table
(``root_ca``, and ``certificate`` / ``private_key`` for mutual TLS) and/or an ``[auth]`` table
(``user``, ``password_file``), the same tables as the ``[security]`` of a service configuration.
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

from pydantic import ValidationError

from adaptnav.io.zenoh.config import DEFAULT_ENDPOINT, check_endpoints, parse_endpoint
from adaptnav.io.zenoh.security import SecuritySettings
from adaptnav.wire.keys import valid_prefix


def add_client_arguments(p: argparse.ArgumentParser, connect: bool = True) -> None:
    """``--connect``, ``--prefix`` and ``--security``."""
    if connect:
        p.add_argument("--connect", default=DEFAULT_ENDPOINT, metavar="ENDPOINT",
                       help="the daemon's Zenoh endpoint (tcp/HOST:PORT or tls/HOST:PORT)")
    p.add_argument("--prefix", default="adaptnav", help="key-expression prefix")
    p.add_argument("--security", metavar="FILE.toml",
                   help="this client's TLS and/or user/password settings ([tls], [auth] tables) (default: none)")


def client_settings(args: argparse.Namespace) -> SecuritySettings | None:
    """The ``--security`` settings, with ``--connect`` and ``--prefix`` checked (a ``tls/`` endpoint
    needs ``--security`` with a ``[tls] root_ca``); ValueError, one line."""
    security = _security(args)
    if hasattr(args, "connect"):
        parse_endpoint(args.connect)
        try:
            check_endpoints((), (args.connect,), security)
        except ValueError:
            raise ValueError(f"Zenoh endpoint {args.connect!r}: connecting with tls needs --security FILE.toml "
                             "with a [tls] root_ca") from None
    return security


def _security(args: argparse.Namespace) -> SecuritySettings | None:
    if not valid_prefix(args.prefix):
        raise ValueError(f"bad prefix {args.prefix!r}: '/'-separated non-empty chunks without * $ ? #")
    if not args.security:
        return None
    try:
        data = tomllib.loads(Path(args.security).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"cannot read {args.security}: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read {args.security}: {exc}") from None
    data = data.get("security", data)
    try:
        return SecuritySettings.model_validate(data)
    except ValidationError as exc:
        from adaptnav.config import one_line

        raise ValueError(f"invalid {args.security}: {one_line(exc)}") from None


def cannot_connect(command: str, connect: str, exc: BaseException) -> str:
    """The one line a client command prints when it cannot reach the daemon's router at ``connect``."""
    from adaptnav.io.zenoh.config import zenoh_reason

    return (f"adaptnav {command}: cannot connect to {connect}: {zenoh_reason(exc)} "
            f"(start the daemon with `adaptnav serve`, or give --connect)")
