"""The service configuration file of ``adaptnav serve --config adaptnav.toml``.

One TOML file holds the daemon's settings in tables of their own and the estimator's
configuration (:class:`~adaptnav.config.EngineConfig`) under ``[engine]``::

    [zenoh]
    listen = ["tcp/127.0.0.1:7447"]   # off loopback only with [security] tls or auth
    connect = []                      # other daemons' routers (a fleet shared by partition)
    prefix = "adaptnav"
    vehicles = ["*"]                  # this daemon's partition, e.g. ["east-$*"]
    [state]
    dir = "/var/lib/adaptnav"         # default: the XDG state directory
    snapshot_interval_s = 5.0
    [daemon]
    queue_size = 10000
    [engine]
    gate_sigma = 8.0
    [engine.sensors.radio]
    kind = "position"
    sigma2 = 1e6

A file with none of the daemon's tables is read as the estimator's configuration alone (the
format ``adaptnav replay --config`` takes), so one file serves both. The estimator's limits
(``max_payload``, ``max_vehicles``, ...) are ``[engine.limits]`` in a service file; a ``[limits]``
table there is taken as the same (docs/wire.md names it so). Command-line options override
the file. Every error is one line naming the file and the field, without links.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from adaptnav.config import EngineConfig, one_line
from adaptnav.io.zenoh.config import DEFAULT_ENDPOINT, LINK_LEASE_MS, check_endpoints, parse_endpoint
from adaptnav.io.zenoh.partition import vehicle_chunks
from adaptnav.io.zenoh.security import SecuritySettings
from adaptnav.types import NAME_PATTERN

_STRICT = ConfigDict(frozen=True, extra="forbid")


class ZenohSettings(BaseModel):
    """Where the daemon's router listens and what it serves."""

    model_config = _STRICT

    listen: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    connect: tuple[str, ...] = ()
    prefix: str = "adaptnav"
    vehicles: tuple[str, ...] = ("*",)
    """The partition: key-expression chunks of the vehicles served (``*``, ``v1``, ``east-$*``)."""
    name: str | None = Field(default=None, pattern=f"^{NAME_PATTERN}$")
    """Unique per daemon of a fleet; names the snapshot file and the health key. Default: from the
    prefix and the partition."""
    command_keys: tuple[str, ...] | None = None
    """Key expressions commands are taken from (default ``<prefix>/<vehicle chunk>/command``); ``[]``
    takes no commands at all."""
    lease_ms: int = Field(default=LINK_LEASE_MS, ge=100, le=60_000)

    @field_validator("listen", "connect")
    @classmethod
    def _endpoints(cls, endpoints: tuple[str, ...]) -> tuple[str, ...]:
        for endpoint in endpoints:
            parse_endpoint(endpoint)
        return endpoints

    @model_validator(mode="after")
    def _partition(self) -> ZenohSettings:
        if not self.listen:
            raise ValueError("listen: the daemon needs at least one endpoint")
        vehicle_chunks(self.prefix, self.vehicles)
        for key in self.command_keys or ():
            if not key.startswith(self.prefix + "/") or not key.endswith("/command"):
                raise ValueError(f"command key {key!r} is not <prefix>/<vehicle chunk>/command")
        return self


class StateSettings(BaseModel):
    """Snapshots of the learned state (on by default)."""

    model_config = _STRICT

    enabled: bool = True
    dir: Path | None = None
    """Default: ``$STATE_DIRECTORY`` (systemd), ``$XDG_STATE_HOME/adaptnav``, ``~/.local/state/adaptnav``."""
    snapshot_interval_s: float = Field(default=5.0, gt=0.0, allow_inf_nan=False)


class DaemonSettings(BaseModel):
    """The worker's queue and periodic duties."""

    model_config = _STRICT

    queue_size: int = Field(default=10_000, ge=1, le=10_000_000)
    batch_max: int = Field(default=64, ge=1, le=100_000)
    """Inputs the worker takes per round (parsed, fed and encoded together)."""
    idle_release_s: float | None = Field(default=3600.0, gt=0.0, allow_inf_nan=False)
    """Vehicles with no input for this long are released (their learned state too); None: never."""
    health_interval_s: float = Field(default=10.0, gt=0.0, allow_inf_nan=False)


class RerunSettings(BaseModel):
    """Optional live dashboards."""

    model_config = _STRICT

    rrd: Path | None = None
    """Also log to this ``.rrd`` file."""
    url: str | None = None
    """Also stream to a viewer or proxy at this gRPC URL (e.g. ``rerun+http://127.0.0.1:9877/proxy``)."""


class RecordSettings(BaseModel):
    """Optional recording of everything the daemon takes and gives."""

    model_config = _STRICT

    path: Path | None = None
    flush_interval_s: float = Field(default=1.0, gt=0.0, allow_inf_nan=False)
    """At most this long of recording is lost when the daemon is killed."""


class LogSettings(BaseModel):
    """The daemon's own log (on stderr)."""

    model_config = _STRICT

    format: Literal["text", "json"] = "text"
    level: Literal["debug", "info", "warning", "error"] = "info"


class ServiceConfig(BaseModel):
    """Everything ``adaptnav serve`` runs with (see the module docstring)."""

    model_config = _STRICT

    zenoh: ZenohSettings = ZenohSettings()
    security: SecuritySettings = SecuritySettings()
    state: StateSettings = StateSettings()
    daemon: DaemonSettings = DaemonSettings()
    rerun: RerunSettings = RerunSettings()
    record: RecordSettings = RecordSettings()
    log: LogSettings = LogSettings()
    engine: EngineConfig = EngineConfig()

    @model_validator(mode="after")
    def _secure_endpoints(self) -> ServiceConfig:
        check_endpoints(self.zenoh.listen, self.zenoh.connect, self.security)
        return self

    @classmethod
    def from_toml(cls, path: str | Path) -> ServiceConfig:
        """Read a service (or bare estimator) configuration; ValueError with a one-line reason."""
        try:
            data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except OSError as exc:
            raise ValueError(f"cannot read configuration {path}: {exc.strerror or exc}") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"cannot read configuration {path}: {exc}") from None
        return cls.from_data(data, str(path))

    @classmethod
    def from_data(cls, data: dict[str, Any], source: str = "configuration") -> ServiceConfig:
        """Validate plain data (a bare estimator configuration goes under ``engine``)."""
        if not set(data) & set(cls.model_fields):
            data = {"engine": data}
        elif "limits" in data:  # the estimator's [limits] (docs/wire.md) in a service file: [engine.limits]
            data = dict(data)
            limits = data.pop("limits")
            engine = dict(data.get("engine") or {})
            inner = engine.get("limits") or {}
            if not isinstance(limits, dict) or not isinstance(inner, dict):
                raise ValueError(f"invalid configuration {source}: limits: a table of limits")
            both = sorted(set(limits) & set(inner))
            if both:
                raise ValueError(f"invalid configuration {source}: limits.{both[0]}: set both in [limits] and "
                                 "[engine.limits]")
            engine["limits"] = {**inner, **limits}
            data["engine"] = engine
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            raise ValueError(f"invalid configuration {source}: {one_line(exc)}") from None

    def with_overrides(self, **tables: dict[str, Any]) -> ServiceConfig:
        """A copy with some fields of some tables replaced (command-line options), validated again."""
        data = self.model_dump(exclude_unset=False)
        for table, values in tables.items():
            data[table] = {**data[table], **{k: v for k, v in values.items() if v is not None}}
        data["engine"] = self.engine  # already valid; keeps which fields were set
        try:
            return type(self).model_validate(data)
        except ValidationError as exc:
            raise ValueError(f"invalid option: {one_line(exc)}") from None


def defaults() -> dict[str, dict[str, Any]]:
    """The default of every daemon setting, by table (for ``--help``)."""
    config = ServiceConfig()
    return {name: getattr(config, name).model_dump() for name in ("zenoh", "state", "daemon", "record", "log")}


def engine_config_from_toml(path: str | Path) -> EngineConfig:
    """The estimator configuration of a file that is either a service configuration (its ``[engine]``
    table) or a bare estimator configuration, so one file serves ``serve`` and ``replay``;
    ValueError with a one-line reason."""
    return ServiceConfig.from_toml(path).engine
