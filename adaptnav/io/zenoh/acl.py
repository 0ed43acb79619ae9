"""The access-control list of the daemon's router (Zenoh ``access_control``): deny unless allowed.

Zenoh applies a rule to a message only when the rule's key expression *includes* the message's key.
A deny rule on ``adaptnav/*/estimate`` therefore says nothing about a put on ``adaptnav/**`` or
``**``, although such a put reaches every subscriber of ``adaptnav/aircraft/estimate``. So the
default permission is ``deny`` and every rule *allows* an exact key space: a message on a wider key
than a rule's is outside the rule and is refused. What every other session may send in:

* **everyone** (every session; without authentication that is everybody on the host): subscribe
  and query under ``<prefix>/**`` (data and liveliness), and what the next two items give when
  their list of users is empty;
* **sensor users** (``sensor_users``): put sensor samples (``<prefix>/*/sensor/*``) and truth
  (``<prefix>/*/truth``), hold sensor liveliness tokens (``<prefix>/*/alive/*``);
* **command users** (``command_users``): put commands (``<prefix>/*/command``, or the daemon's
  ``command_keys``);
* **peer daemons** (``trusted_daemons`` by Zenoh id, ``trusted_users`` by user name): publish the
  outputs (``<prefix>/*/estimate|params|event``) and health, declare the ``state`` and health
  queryables and reply on them, hold a daemon's liveliness token, and pass on what their own
  clients may send (sensor samples, tokens, commands).

Nobody else may publish an output, declare a queryable, reply to a query, or query the admin space
(``@/**``). Everything the router sends out (``egress``) is allowed: it either came in under
these rules or is the daemon's own. The daemon's own session is the router itself, and its
publications are not checked.
"""

from __future__ import annotations

from typing import Any

from adaptnav.io.zenoh.security import OUTPUT_KINDS, SERVICE_CHUNK, SecuritySettings, daemon_zenoh_id

EVERY_MESSAGE = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token",
                 "declare_liveliness_subscriber", "liveliness_query")
"""The message kinds Zenoh's access control knows."""
READ_MESSAGES = ("declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query")


def _allow(rule_id: str, messages: tuple[str, ...], flow: str, keys: list[str]) -> dict[str, Any]:
    return {"id": rule_id, "messages": list(messages), "flows": [flow], "permission": "allow", "key_exprs": keys}


def access_control(prefix: str, security: SecuritySettings | None,
                   command_keys: tuple[str, ...] = ()) -> dict[str, Any]:
    """The ``access_control`` section of the daemon's router (see the module docstring)."""
    security = security or SecuritySettings()
    commands = list(command_keys) or [f"{prefix}/*/command"]
    service = f"{prefix}/{SERVICE_CHUNK}/*"
    queryables = [f"{prefix}/*/state", f"{service}/health"]
    rules = [
        _allow("deliver", EVERY_MESSAGE, "egress", ["**"]),
        _allow("read", READ_MESSAGES, "ingress", [f"{prefix}/**"]),
        _allow("inputs", ("put",), "ingress", [f"{prefix}/*/sensor/*", f"{prefix}/*/truth"]),
        _allow("sensor_tokens", ("liveliness_token",), "ingress", [f"{prefix}/*/alive/*"]),
        _allow("commands", ("put",), "ingress", commands),
    ]
    subjects: list[dict[str, Any]] = [{"id": "everyone"}]
    policies: list[dict[str, Any]] = [{"rules": ["deliver", "read"], "subjects": ["everyone"]}]
    for role, users, role_rules in (("sensor_users", security.sensor_users, ["inputs", "sensor_tokens"]),
                                    ("command_users", security.command_users, ["commands"])):
        if users:
            subjects.append({"id": role, "usernames": list(users)})
            policies.append({"rules": role_rules, "subjects": [role]})
        else:
            policies[0]["rules"] += role_rules
    peers: dict[str, list[str]] = {}
    if security.trusted_daemons:
        peers["zids"] = [daemon_zenoh_id(name) for name in security.trusted_daemons]
    if security.trusted_users:
        peers["usernames"] = list(security.trusted_users)
    if peers:
        rules += [
            _allow("daemon_outputs", ("put", "delete"), "ingress",
                   [*(f"{prefix}/*/{kind}" for kind in OUTPUT_KINDS), f"{service}/health"]),
            _allow("daemon_service", ("declare_queryable", "reply"), "ingress", queryables),
            _allow("daemon_token", ("liveliness_token",), "ingress", [service]),
        ]
        for i, (field, values) in enumerate(peers.items()):
            subjects.append({"id": f"peers{i}", field: values})
            policies.append({"rules": ["daemon_outputs", "daemon_service", "daemon_token", "inputs", "sensor_tokens",
                                       "commands"], "subjects": [f"peers{i}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}
