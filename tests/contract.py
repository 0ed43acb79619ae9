"""The offline replay contract (wire-v1), restated as a check the tests can run anywhere.

Users' machines have no copy of the shared ``wire_check.py``; :func:`wire_contract_problems` checks
the same properties, as strictly (a string or a boolean is not a number, an empty value and a badly
named topic are malformed), and a few more (log times, seq, prefix). :data:`WIRE_CHECK` is the shared
checker where a checkout has it beside the repository.
"""

import atexit
import functools
import json
import math
import re
import shutil
import tempfile
from collections import Counter, defaultdict
from operator import itemgetter
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from adaptnav.apps.simulate import write_simulation
from adaptnav.io.mcap.recording import RecordingWriter, seconds_to_ns
from adaptnav.sim import load_scenario, simulate
from adaptnav.sim.simulator import Simulation

REPO = Path(__file__).resolve().parents[1]
WIRE_CHECK = REPO.parent / "shared" / "tools" / "wire_check.py"



_NAME = r"[A-Za-z0-9_-]{1,64}"
MAX_PAYLOAD_BYTES = 65_536
"""adaptnav's bound on a payload: a larger one is skipped (with an input_rejected event)."""
MAX_ABS_TIME = 1e11
"""adaptnav's bound on a sample time (s): a time beyond it is physically impossible."""
_SENSOR_TOPIC = re.compile(rf"(?P<prefix>.+)/(?P<vehicle>{_NAME})/sensor/(?P<sensor>[^/]*)")
_OUTPUT_TOPIC = re.compile(rf"(?P<prefix>.+)/(?P<vehicle>{_NAME})/(?P<kind>estimate|params|event)")
_REQUIRED = ("t", "seq", "position", "velocity", "var_position", "var_velocity", "sensors", "mode")
_PER_AXIS = ("position", "velocity", "var_position", "var_velocity")


def _finite_number(x):
    try:
        return type(x) in (int, float) and math.isfinite(x)
    except OverflowError:  # an integer beyond float range
        return False


def _per_axis(x):
    return x if isinstance(x, list) else [x]


def _sample_t_and_axes(raw, limits=True):
    """``(t, axis count)`` of a well-formed wire-v1 SensorSample payload, or None.

    Well-formed as wire-v1 states it: JSON; ``t`` and every ``value`` entry JSON numbers,
    finite (not strings, not booleans, no NaN), a known kind, a non-empty value (a scalar is one axis); the
    optional hints do not matter. With ``limits``, a payload beyond adaptnav's limits counts as malformed.
    """
    if limits and len(raw) > MAX_PAYLOAD_BYTES:
        return None
    try:
        m = _strict_json(raw)
    except (ValueError, RecursionError):
        return None
    if not isinstance(m, dict) or not {"t", "kind", "value"} <= m.keys():
        return None
    value = _per_axis(m["value"])
    ok = (_finite_number(m["t"]) and (not limits or abs(m["t"]) <= MAX_ABS_TIME)
          and m["kind"] in ("position", "velocity", "acceleration")
          and len(value) > 0 and all(_finite_number(x) for x in value))
    return (float(m["t"]), len(value)) if ok else None


def _strict_json(data):
    """``json.loads`` refusing NaN and Infinity, which no wire-v1 output may hold."""
    def refuse(constant):
        raise ValueError(f"{constant} is not JSON")

    return json.loads(data, parse_constant=refuse)


def _messages(path):
    """(topic, log_time, data) of every message, in mcap's log-time order (ties in file order).

    mcap's ``log_time_order=True`` merges the chunks through a heap that compares in Python at every
    step (most of the time of reading a recording here); when the chunks lie in the file in the order of
    the summary's index, the same order is one stable sort of the file's order by log time."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        offsets = [c.chunk_start_offset for c in summary.chunk_indexes] if summary is not None else []
        by_file = offsets == sorted(offsets)
        rows = [(channel.topic, message.log_time, message.data)
                for _, channel, message in reader.iter_messages(log_time_order=not by_file)]
    if by_file:
        rows.sort(key=itemgetter(1))
    yield from rows


def wire_contract_problems(input_path, output_path):
    """Everything in ``output_path`` that breaks the offline replay contract for ``input_path``.

    Each well-formed sample (per sensor topic, ``t`` strictly increasing; per vehicle, one axis
    count) must have exactly one Estimate of its vehicle, under the same prefix, with the same
    ``t`` and the sample's ``log_time``; every Estimate has all fields, one finite number per axis,
    non-negative variances and an increasing ``seq``; every malformed sample (or sample on a
    badly named sensor topic) gets an ``input_rejected`` event of its vehicle.
    """
    problems = []
    expected = defaultdict(Counter)  # (prefix, vehicle) -> (t, log_time) counts
    malformed = Counter()
    axes = {}
    last_t = {}
    for key, log_time, data in _messages(input_path):
        match = _SENSOR_TOPIC.fullmatch(key)
        if match is None:
            continue
        vehicle = (match["prefix"], match["vehicle"])
        parsed = _sample_t_and_axes(data) if re.fullmatch(_NAME, match["sensor"]) else None
        if parsed is not None and parsed[0] - last_t.get(key, -math.inf) >= 1e-9 and axes.setdefault(
                vehicle, parsed[1]) == parsed[1]:
            last_t[key] = parsed[0]
            expected[vehicle][(round(parsed[0], 9), log_time)] += 1
        else:
            malformed[vehicle] += 1
    got = defaultdict(Counter)
    rejected = Counter()
    last_seq = {}
    for key, log_time, data in _messages(output_path):
        match = _OUTPUT_TOPIC.fullmatch(key)
        if match is None:
            problems.append(f"unexpected output topic {key}")
            continue
        vehicle = (match["prefix"], match["vehicle"])
        try:
            m = _strict_json(data)
        except ValueError:
            problems.append(f"{key}: not strict JSON: {data!r}")
            continue
        if match["kind"] == "event":
            rejected[vehicle] += m.get("type") == "input_rejected"
        if match["kind"] != "estimate":
            continue
        missing = [k for k in _REQUIRED if k not in m]
        if missing:
            problems.append(f"{key}: estimate at t={m.get('t')} lacks {missing}")
            continue
        for k in _PER_AXIS:
            xs = m[k]
            if (not isinstance(xs, list) or len(xs) != axes.get(vehicle, len(xs))
                    or not all(_finite_number(x) for x in xs)):
                problems.append(f"{key}: estimate at t={m['t']} has a bad {k}: {xs}")
            elif k.startswith("var") and min(xs) < 0:
                problems.append(f"{key}: negative {k} at t={m['t']}")
        if not (type(m["seq"]) is int and m["seq"] > last_seq.get(vehicle, -1)):
            problems.append(f"{key}: seq {m['seq']} at t={m['t']} does not increase")
        last_seq[vehicle] = m["seq"]
        got[vehicle][(round(float(m["t"]), 9), log_time)] += 1
    for vehicle in expected.keys() | got.keys():
        short = sum((expected[vehicle] - got[vehicle]).values())
        extra = sum((got[vehicle] - expected[vehicle]).values())
        if short:
            problems.append(f"{vehicle}: {short} well-formed samples produced no estimate")
        if extra:
            problems.append(f"{vehicle}: {extra} estimates match no well-formed sample")
    for vehicle, n in malformed.items():
        if rejected[vehicle] < n:
            problems.append(f"{vehicle}: {n} malformed samples but {rejected[vehicle]} input_rejected events")
    return problems


def write_raw(path, rows, chunk_size=1024 * 1024):
    """(topic, log_time, payload) rows written straight with mcap's own Writer, in the given file
    order: any topic, schemaless, zstd chunks of ``chunk_size`` bytes (a recording adaptnav did not
    write)."""
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk_size)
        w.start()
        channels = {}
        for key, log_time, data in rows:
            if key not in channels:
                channels[key] = w.register_channel(topic=key, message_encoding="json", schema_id=0)
            w.add_message(channels[key], log_time=log_time, data=data, publish_time=log_time)
        w.finish()
    return path


# Malformed for every reader of the contract; each goes to one of the vehicle's sensor topics.
SALT = [
    b'{"t":%(t)s,"kind":"position","value":[NaN]}',
    b'{"t":%(t)s,"kind":"velocity","value":"fast"}',
    b'{"kind":"position","value":[1]}',
    b'{"t":%(t)s,"kind":"sonar","value":[1]}',
    b"\x00\x01 not json",
    b'{"t":-1e999,"kind":"position","value":[1]}',
]


def scenario_group(name: str) -> pytest.MarkDecorator:
    """The pytest-xdist group of a built-in scenario's golden, contract and restore tests: under
    ``--dist loadgroup`` one worker runs them all, so :func:`simulated` and :func:`record_scenario`
    do the scenario's simulation and recordings once."""
    return pytest.mark.xdist_group(f"scenario-{name}")


@functools.cache
def simulated(name: str, seed: int = 3) -> Simulation:
    """``simulate(load_scenario(name), seed)``, computed once per test process: the golden, contract and
    restore tests of a built-in scenario all start from its seed-3 run (a simulation is a function of
    scenario and seed alone, and :meth:`Simulation.messages` makes its messages afresh on every call;
    the slowest built-ins take seconds to simulate)."""
    return simulate(load_scenario(name), seed=seed)


@functools.cache
def _recordings() -> Path:
    """This process's own directory of recorded built-ins (each pytest-xdist worker has its own)."""
    path = Path(tempfile.mkdtemp(prefix="adaptnav-recordings-"))
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path


@functools.cache
def _recorded(name: str, salted: bool) -> tuple[Path, int]:
    path = _recordings() / f"{name}-{'salted' if salted else 'clean'}.mcap"
    return path, _record(path, name, salted)


def record_scenario(path, name: str, salted: bool) -> int:
    """Record a built-in scenario (seed 3) with, if ``salted``, bad messages spread over it; returns
    how many bad ones. Each (scenario, salted) is recorded once per test process and copied to
    ``path`` (the bytes are those a fresh recording writes: the recording is deterministic)."""
    recorded, bad = _recorded(name, salted)
    shutil.copyfile(recorded, path)
    return bad


def _record(path, name: str, salted: bool) -> int:
    scenario = load_scenario(name)
    sim = simulated(name)
    bad = 0
    with RecordingWriter(path) as w:
        write_simulation(sim, w)
        if salted:
            for vehicle, axes in sim.axes.items():
                sensors = sorted(sim.vehicles[vehicle].sensors)
                for i, payload in enumerate(SALT):
                    t = scenario.duration * (i + 1) / (len(SALT) + 2)
                    topic = f"adaptnav/{vehicle}/sensor/{sensors[i % len(sensors)]}"
                    w.write(topic, payload % {b"t": repr(t).encode()}, seconds_to_ns(t), seconds_to_ns(t))
                    bad += 1
                # a sample with one axis too many
                w.write(f"adaptnav/{vehicle}/sensor/{sensors[0]}",
                        b'{"t":1.0,"kind":"position","value":[%s]}' % b",".join([b"0"] * (len(axes) + 1)),
                        seconds_to_ns(scenario.duration), seconds_to_ns(scenario.duration))
                bad += 1
    return bad
