"""Parameter sets from the command line: ``KIND:k=v,...`` sensors and ``k=v,...`` motion.

    position:sigma2=1e6,B2=2500          velocity:sigma2=1,name=doppler
    acceleration:sigma2=1e-6,gyro.B2=1e-10,gyro.gamma=1e-2
    C2=100,beta=1e-3,var_c0=none          (none: a diffuse prior)

A sensor without ``name=`` is called after its kind and rank (position1, velocity1, ...).
Every error is a ValueError with a one-line reason.
"""

from __future__ import annotations

from collections.abc import Iterable

from pydantic import ValidationError

from adaptnav.models.params import MotionParams, SensorParams


def _pairs(text: str, what: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not key or not value:
            raise ValueError(f"{what}: expected key=value, got {item!r}")
        if key in out:
            raise ValueError(f"{what}: {key} given twice")
        out[key] = value
    return out


def _value(key: str, text: str, what: str) -> float | str | None:
    if text.lower() == "none":
        return None
    try:
        return float(text)
    except ValueError:
        if key in ("kind", "name"):
            return text
        raise ValueError(f"{what}: {key}={text!r} is not a number") from None


def _validated(
    cls: type[MotionParams] | type[SensorParams], data: dict, what: str
) -> MotionParams | SensorParams:
    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(x) for x in err["loc"]) or "value"
        raise ValueError(f"{what}: {where}: {err['msg']}") from None


def parse_motion(text: str, base: MotionParams | None = None) -> MotionParams:
    """MotionParams from ``k=v,...`` over ``base`` (default: the book's aircraft, C = 10 m/s,
    beta = 1e-3 1/s)."""
    data = {k: _value(k, v, "--motion") for k, v in _pairs(text, "--motion").items()}
    start = base.model_dump() if base is not None else {}
    return _validated(MotionParams, {**start, **data}, "--motion")  # type: ignore[return-value]


def parse_sensor(text: str) -> tuple[str | None, SensorParams]:
    """(name or None, SensorParams) from ``KIND:k=v,...``."""
    what = f"--sensor {text!r}"
    kind, sep, rest = text.partition(":")
    kind = kind.strip()
    if not kind:
        raise ValueError(f"{what}: expected KIND:k=v,...")
    items = _pairs(rest, what) if sep else {}
    name = items.pop("name", None)
    data: dict = {"kind": kind}
    gyro: dict = {}
    for key, raw in items.items():
        if key.startswith("gyro."):
            gyro[key.removeprefix("gyro.")] = _value(key, raw, what)
        else:
            data[key] = _value(key, raw, what)
    if gyro:
        data["gyro"] = gyro
    return name, _validated(SensorParams, data, what)  # type: ignore[return-value]


def parse_sensors(texts: Iterable[str]) -> dict[str, SensorParams]:
    """Named sensors from repeated ``--sensor`` flags."""
    out: dict[str, SensorParams] = {}
    counts: dict[str, int] = {}
    for text in texts:
        name, params = parse_sensor(text)
        if name is None:
            counts[params.kind] = counts.get(params.kind, 0) + 1
            name = f"{params.kind}{counts[params.kind]}"
        if name in out:
            raise ValueError(f"--sensor: two sensors named {name!r}")
        out[name] = params
    return out
