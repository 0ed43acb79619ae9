"""wire-v1 messages: strict parsing with codes and reasons, encoding round trips, JSON Schemas, key
expressions."""

import importlib.util
import json
import math
import random
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from contract import _sample_t_and_axes

from adaptnav.types import (
    NAME_PATTERN,
    Code,
    Command,
    Estimate,
    Event,
    ParamReport,
    ParamValue,
    SensorSample,
    Truth,
    is_name,
)
from adaptnav.wire.encode import (
    encode_command,
    encode_estimate,
    encode_event,
    encode_output,
    encode_params,
    encode_sample,
    encode_truth,
)
from adaptnav.wire.keys import TopicParts, parse_topic, topic
from adaptnav.wire.parse import Rejection, parse_command, parse_sample, sample_seq
from adaptnav.wire.schema import (
    MESSAGE_MODELS,
    decode_estimate,
    decode_event,
    decode_params,
    decode_truth,
    json_schema,
)

WIRE_CHECK = Path(__file__).resolve().parents[2] / "shared" / "tools" / "wire_check.py"

# ---------------------------------------------------------------- SensorSample parsing

GOOD_SAMPLES = [
    (b'{"t":1.25,"kind":"position","value":[1.0,-2.5]}', SensorSample(1.25, "position", (1.0, -2.5))),
    (b'{"t":3,"kind":"velocity","value":2}', SensorSample(3.0, "velocity", (2.0,))),
    (b'{"t":0.5,"kind":"acceleration","value":[1e-3],"seq":7,"std":0.2}',
     SensorSample(0.5, "acceleration", (1e-3,), 7, (0.2,))),
    (b'{"t":-4.0,"kind":"position","value":[0,1e308],"std":[1,2]}',
     SensorSample(-4.0, "position", (0.0, 1e308), None, (1.0, 2.0))),
    # fields added by a later wire version are ignored
    ('{"t":1,"kind":"position","value":[5],"frame":"ned","quality":{"hdop":0.9}}',
     SensorSample(1.0, "position", (5.0,))),
    (b'  {"value":[1],"kind":"position","t":2}\n', SensorSample(2.0, "position", (1.0,))),
    (b'{"t":1,"kind":"position","value":[1' + b"0" * 300 + b"]}", SensorSample(1.0, "position", (1e300,))),
    # malformed optional hints are dropped, not the sample
    (b'{"t":2,"kind":"position","value":1,"seq":1.0}', SensorSample(2.0, "position", (1.0,))),
    (b'{"t":2,"kind":"position","value":1,"seq":-1}', SensorSample(2.0, "position", (1.0,))),
    (b'{"t":2,"kind":"position","value":1,"seq":true}', SensorSample(2.0, "position", (1.0,))),
    (b'{"t":2,"kind":"position","value":1,"seq":"4"}', SensorSample(2.0, "position", (1.0,))),
    (b'{"t":2,"kind":"position","value":1,"std":0}', SensorSample(2.0, "position", (1.0,))),
    (b'{"t":2,"kind":"position","value":1,"std":[-1]}', SensorSample(2.0, "position", (1.0,))),
    (b'{"t":2,"kind":"position","value":1,"std":[NaN]}', SensorSample(2.0, "position", (1.0,))),
    (b'{"t":2,"kind":"position","value":1,"std":[]}', SensorSample(2.0, "position", (1.0,))),
    (b'{"t":2,"kind":"position","value":[1,2],"std":[1]}', SensorSample(2.0, "position", (1.0, 2.0))),
    (b'{"t":2,"kind":"position","value":1,"std":1e400,"seq":1' + b"0" * 400 + b"}",
     SensorSample(2.0, "position", (1.0,))),
    (b'{"t":2,"kind":"position","value":[1],"std":[1,Infinity],"later":NaN}', SensorSample(2.0, "position", (1.0,))),
    # JSON in UTF-16 or UTF-32 is JSON too (RFC 8259 section 8.1)
    ('{"t":1,"kind":"position","value":[1]}'.encode("utf-16"), SensorSample(1.0, "position", (1.0,))),
    ('{"t":1,"kind":"position","value":[1]}'.encode("utf-32-le"), SensorSample(1.0, "position", (1.0,))),
]


@pytest.mark.parametrize(("data", "expected"), GOOD_SAMPLES)
def test_well_formed_samples_parse_to_the_engine_dataclass(data, expected):
    sample = parse_sample(data)
    assert sample == expected
    assert all(type(x) is float for x in sample.value) and type(sample.t) is float


BAD_SAMPLES = [
    (b'{"t":1,"kind":"position","value":[NaN]}', Code.NON_FINITE, "non-finite value", 1.0),
    (b'{"t":1,"kind":"position","value":[1,Infinity]}', Code.NON_FINITE, "non-finite value", 1.0),
    (b'{"t":1,"kind":"position","value":-Infinity}', Code.NON_FINITE, "non-finite value", 1.0),
    (b'{"t":1,"kind":"position","value":[1e400]}', Code.NON_FINITE, "non-finite value", 1.0),
    (b'{"t":1,"kind":"position","value":[1' + b"0" * 400 + b"]}", Code.NON_FINITE, "non-finite value", 1.0),
    (b'{"t":1,"kind":"position","value":"3.5"}', Code.BAD_VALUE, "value not a number or a list of numbers", 1.0),
    (b'{"t":1,"kind":"position","value":["3.5"]}', Code.BAD_VALUE, "value not a number or a list of numbers", 1.0),
    (b'{"t":1,"kind":"position","value":[[1,2]]}', Code.BAD_VALUE, "value not a number or a list of numbers", 1.0),
    (b'{"t":1,"kind":"position","value":{"x":1}}', Code.BAD_VALUE, "value not a number or a list of numbers", 1.0),
    (b'{"t":1,"kind":"position","value":null}', Code.BAD_VALUE, "value not a number or a list of numbers", 1.0),
    (b'{"t":1,"kind":"position","value":[true]}', Code.BAD_VALUE, "value not a number or a list of numbers", 1.0),
    (b'{"t":1,"kind":"position","value":false}', Code.BAD_VALUE, "value not a number or a list of numbers", 1.0),
    (b'{"t":1,"kind":"position","value":[' + b"[" * 10000 + b"]" * 10000 + b"]}", Code.BAD_VALUE,
     "value not a number or a list of numbers", None),  # (too deep to read its t)
    (b'{"t":2,"kind":"position","value":1,"std":[' + b"[" * 5000 + b"]" * 5000 + b"]}", Code.NOT_JSON,
     "nested too deeply", None),
    (b'{"t":1,"kind":"position","value":[]}', Code.EMPTY_VALUE, "value has no axes", 1.0),
    (b'{"t":NaN,"kind":"position","value":1}', Code.BAD_TIME, "t not a finite number", None),
    (b'{"t":1e999,"kind":"position","value":1}', Code.BAD_TIME, "t not a finite number", None),
    (b'{"t":null,"kind":"position","value":1}', Code.BAD_TIME, "t not a finite number", None),
    (b'{"t":true,"kind":"position","value":1}', Code.BAD_TIME, "t not a finite number", None),
    (b'{"t":"1.5","kind":"position","value":1}', Code.BAD_TIME, "t not a finite number", None),
    (b'{"t":' + b"[" * 10000 + b"]" * 10000 + b',"kind":"position","value":1}', Code.BAD_TIME,
     "t not a finite number", None),
    (b'{"kind":"position","value":1}', Code.MISSING_FIELD, "missing field 't'", None),
    (b'{"t":2,"value":1}', Code.MISSING_FIELD, "missing field 'kind'", 2.0),
    (b'{"t":2,"kind":"position"}', Code.MISSING_FIELD, "missing field 'value'", 2.0),
    (b'{"t":2,"kind":"altitude","value":1}', Code.UNKNOWN_KIND, "unknown kind 'altitude'", 2.0),
    (b'{"t":2,"kind":"Position","value":1}', Code.UNKNOWN_KIND, "unknown kind 'Position'", 2.0),
    (b'{"t":2,"kind":3,"value":1}', Code.UNKNOWN_KIND, "kind not a string", 2.0),
    (b'{"t":2,"kind":["position"],"value":1}', Code.UNKNOWN_KIND, "kind not a string", 2.0),
    (b"garbage \x00\xff", Code.NOT_JSON, "not JSON", None),
    (b"", Code.NOT_JSON, "not JSON", None),
    (b'{"t":1,"kind":"position","value":[1,2]', Code.NOT_JSON, "not JSON", None),
    (b"\xff\xfe{}", Code.NOT_JSON, "not JSON", None),
    (b"[" * 100000 + b"]" * 100000, Code.TOO_LARGE, "payload of 200000 bytes, limit 65536", None),
    (b"[1, 2]", Code.NOT_OBJECT, "not a JSON object", None),
    (b"3.5", Code.NOT_OBJECT, "not a JSON object", None),
    (b"null", Code.NOT_OBJECT, "not a JSON object", None),
    (b'"position"', Code.NOT_OBJECT, "not a JSON object", None),
    (b"[" * 30000 + b"]" * 30000, Code.NOT_OBJECT, "not a JSON object", None),
]


@pytest.mark.parametrize(("data", "code", "reason", "t"), BAD_SAMPLES)
def test_malformed_samples_are_rejected_with_a_code_a_short_reason_and_their_time(data, code, reason, t):
    assert parse_sample(data) == Rejection(code, reason, t)


def test_a_long_unknown_kind_is_shortened_in_the_reason():
    r = parse_sample(json.dumps({"t": 1, "kind": "x" * 500, "value": 1}).encode())
    assert isinstance(r, Rejection) and r.reason == f"unknown kind '{'x' * 37}...'"


def _load_wire_check():
    spec = importlib.util.spec_from_file_location("wire_check", WIRE_CHECK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.skipif(not WIRE_CHECK.exists(), reason="the shared wire_check.py is not on this machine")
def test_parse_sample_agrees_with_the_external_checker_on_what_is_well_formed():
    wire_check = _load_wire_check()
    cases = [d for d, _ in GOOD_SAMPLES] + [d for d, _, _, _ in BAD_SAMPLES if len(d) < 65536]
    for data in cases:
        ours = not isinstance(parse_sample(data), Rejection)
        theirs, _, _ = wire_check.well_formed(data, -math.inf)
        assert ours == theirs, data



# ---------------------------------------------------------------- Command parsing

BAD_SENSOR = f"sensor not a name matching {NAME_PATTERN}"


@pytest.mark.parametrize(("data", "expected"), [
    (b'{"type":"sensor_off","sensor":"gnss1","t":12.5}', Command("sensor_off", "gnss1", 12.5)),
    (b'{"type":"reset"}', Command("reset")),
    (b'{"type":"reset","sensor":null,"t":null}', Command("reset")),
    (b'{"type":"sensor_on","sensor":"dvl","t":3}', Command("sensor_on", "dvl", 3.0)),
    (b'{"type":"calibrate","sensor":"imu","extra":1}', Command("calibrate", "imu")),
    (b'{"type":"sensor_off","sensor":"a","t":"x"}', Rejection(Code.BAD_TIME, "t not a finite number", None)),
    (b'{"type":"sensor_off","sensor":"a","t":NaN}', Rejection(Code.NON_FINITE, "non-finite value", None)),
    (b'{"type":"sensor_off","sensor":"a b","t":1}', Rejection(Code.BAD_NAME, BAD_SENSOR, 1.0)),
    (b'{"type":"sensor_off","sensor":7}', Rejection(Code.BAD_NAME, BAD_SENSOR, None)),
    (b'{"type":"","t":1}', Rejection(Code.BAD_FIELD, "type not a non-empty string", 1.0)),
    (b'{"type":5}', Rejection(Code.BAD_FIELD, "type not a non-empty string", None)),
    (b'{"sensor":"a"}', Rejection(Code.MISSING_FIELD, "missing field 'type'", None)),
    (b"reset", Rejection(Code.NOT_JSON, "not JSON", None)),
    (b'["reset"]', Rejection(Code.NOT_OBJECT, "not a JSON object", None)),
])
def test_commands_parse_or_are_rejected(data, expected):
    assert parse_command(data) == expected


# ---------------------------------------------------------------- encoding


EST = Estimate("v1", 12.5, 3, (1.0, -2.0), (0.5, 0.25), (4.0, 9.0), (0.01, 0.0), ("gnss", "dvl"), "normal")
PARAMS = ParamReport(
    "v1", 10.0,
    motion={"C2": ParamValue(100.0, 0.0), "beta": ParamValue(1e-3, 2e-4)},
    sensors={"gnss": {"sigma2": ParamValue(1e6, 5e4)}, "dvl": {"B2": ParamValue(0.01, 0.001),
                                                               "sigma2": ParamValue(0.5, 0.0)}},
    source="learned",
)
EVENT = Event("v1", 4.0, "input_rejected", "gnss", 'non-finite value "x"\n', "non_finite")


def test_estimate_bytes_are_compact_with_the_spec_field_order():
    assert encode_estimate(EST) == (
        b'{"t":12.5,"seq":3,"position":[1.0,-2.0],"velocity":[0.5,0.25],"var_position":[4.0,9.0],'
        b'"var_velocity":[0.01,0.0],"sensors":["gnss","dvl"],"mode":"normal"}'
    )


def test_every_output_round_trips_through_its_payload():
    assert decode_estimate(encode_estimate(EST), "v1") == EST
    assert decode_params(encode_params(PARAMS), "v1") == PARAMS
    assert decode_event(encode_event(EVENT), "v1") == EVENT
    assert decode_event(encode_event(Event("v2", 1.0, "structure")), "v2") == Event("v2", 1.0, "structure")


@pytest.mark.parametrize("sample", [
    SensorSample(1.5, "position", (3.0, 4.0)),
    SensorSample(0.0, "velocity", (-1e-300,), seq=0),
    SensorSample(2.0, "acceleration", (1.0, 2.0, 3.0), seq=99, std=(0.1, 0.2, 0.3)),
])
def test_samples_round_trip_and_omit_unset_optional_fields(sample):
    data = encode_sample(sample)
    assert parse_sample(data) == sample
    assert (b'"seq"' in data) == (sample.seq is not None) and (b'"std"' in data) == (sample.std is not None)


def _utf8_json(data: object) -> bool:
    """Whether ``data`` is bytes of JSON in UTF-8 (no byte order mark)."""
    if not isinstance(data, bytes):
        return False
    try:
        json.loads(data.decode("utf-8"))
    except (UnicodeError, ValueError):
        return False
    return True


def test_the_seq_of_a_shed_sample_is_read_by_the_parsers_rule():
    assert sample_seq(b'{"t":1,"kind":"position","value":[1],"seq":12}') == 12
    for payload in (b'{"seq":-1}', b'{"seq":1.0}', b'{"seq":true}', b'{"seq":"4"}', b'{"seq":%d}' % 2**63,
                    b'{"t":1}', b"not json", b"[12]", b'{"seq":12'):
        assert sample_seq(payload) is None, payload
    rng = random.Random(11)
    compared = 0
    for _ in range(20000):
        data = _random_sample_payload(rng)
        sample = parse_sample(bytes(data) if isinstance(data, bytearray) else data)
        if isinstance(sample, SensorSample) and _utf8_json(data):  # (shed payloads are read as UTF-8 only)
            assert sample_seq(data) == sample.seq, data
            compared += sample.seq is not None
    assert compared > 60


def test_commands_and_truth_round_trip():
    for c in (Command("sensor_off", "gnss", 5.0), Command("reset")):
        assert parse_command(encode_command(c)) == c
    assert encode_command(Command("reset")) == b'{"type":"reset","sensor":null,"t":null}'
    truth = Truth(3.0, (1.0, 2.0), (0.1, -0.2))
    assert decode_truth(encode_truth(truth)) == truth


def test_params_bytes_do_not_depend_on_dict_insertion_order():
    shuffled = ParamReport(
        "v1", 10.0,
        motion={"beta": PARAMS.motion["beta"], "C2": PARAMS.motion["C2"]},
        sensors={"dvl": {"sigma2": ParamValue(0.5, 0.0), "B2": ParamValue(0.01, 0.001)},
                 "gnss": PARAMS.sensors["gnss"]},
        source="learned",
    )
    assert shuffled == PARAMS and encode_params(shuffled) == encode_params(PARAMS)
    assert json.loads(encode_params(PARAMS))["sensors"]["dvl"]["B2"] == {"value": 0.01, "se": 0.001}


def test_numpy_numbers_encode_exactly_like_python_numbers():
    as_numpy = Estimate("v1", np.float64(12.5), 3, tuple(np.array([1.0, -2.0])), tuple(np.array([0.5, 0.25])),
                        tuple(np.array([4.0, 9.0])), tuple(np.array([0.01, 0.0])), ("gnss", "dvl"), "normal")
    assert encode_estimate(as_numpy) == encode_estimate(EST)


def test_encode_output_names_the_topic_kind():
    assert encode_output(EST) == ("estimate", encode_estimate(EST))
    assert encode_output(PARAMS) == ("params", encode_params(PARAMS))
    assert encode_output(EVENT) == ("event", encode_event(EVENT))


NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize("encode", [
    lambda: encode_estimate(Estimate("v", NAN, 1, (1.0,), (1.0,), (1.0,), (1.0,), (), "normal")),
    lambda: encode_estimate(Estimate("v", 1.0, 1, (INF,), (1.0,), (1.0,), (1.0,), (), "normal")),
    lambda: encode_estimate(Estimate("v", 1.0, 1, (1.0,), (1.0,), (NAN,), (1.0,), (), "normal")),
    lambda: encode_estimate(Estimate("v", 1.0, 1, (1.0,), (1.0,), (1.0,), (-1e-12,), (), "normal")),
    lambda: encode_estimate(Estimate("v", 1.0, 1, (1.0, 2.0), (1.0,), (1.0, 1.0), (1.0, 1.0), (), "normal")),
    lambda: encode_estimate(Estimate("v", 1.0, 1, (), (), (), (), (), "normal")),
    lambda: encode_params(ParamReport("v", 1.0, {"C2": ParamValue(NAN, 0.0)}, {})),
    lambda: encode_params(ParamReport("v", 1.0, {}, {"gnss": {"sigma2": ParamValue(1.0, -1.0)}})),
    lambda: encode_params(ParamReport("v", 1.0, {}, {"bad name": {}})),
    lambda: encode_event(Event("v", INF, "fault")),
    lambda: encode_event(Event("v", 1.0, "fault", sensor="a/b")),
    lambda: encode_sample(SensorSample(1.0, "position", (NAN,))),
    lambda: encode_sample(SensorSample(1.0, "altitude", (1.0,))),
    lambda: encode_sample(SensorSample(1.0, "position", (1.0,), std=(0.0,))),
    lambda: encode_truth(Truth(1.0, (1.0,), (INF,))),
    lambda: encode_command(Command("sensor_off", "gnss", NAN)),
])
def test_encoding_an_invalid_value_raises_instead_of_writing_it(encode):
    with pytest.raises(ValueError):
        encode()


def test_encoding_is_deterministic():
    assert encode_estimate(EST) == encode_estimate(Estimate(*[getattr(EST, f) for f in EST._fields]))
    same_event = Event("v1", 4.0, "input_rejected", "gnss", 'non-finite value "x"\n', "non_finite")
    assert encode_event(EVENT) == encode_event(same_event)


# ---------------------------------------------------------------- JSON Schemas

_KNOWN_KEYWORDS = {
    "$schema", "$defs", "$ref", "title", "description", "default", "type", "properties", "required",
    "additionalProperties", "patternProperties", "items", "minItems", "anyOf", "enum", "minimum",
    "exclusiveMinimum", "minLength", "pattern",
}
_TYPES = {"object": dict, "array": list, "string": str, "null": type(None)}


def _keywords(schema):
    """Every keyword used anywhere in a schema (to prove the mini validator below knows them all)."""
    if isinstance(schema, dict):
        found = set(schema)
        for key, sub in schema.items():
            if key in ("properties", "patternProperties", "$defs"):
                for s in sub.values():
                    found |= _keywords(s)
            elif key in ("items", "additionalProperties") and isinstance(sub, dict):
                found |= _keywords(sub)
            elif key == "anyOf":
                for s in sub:
                    found |= _keywords(s)
        return found
    return set()


def _is_type(x, name):
    if name == "number":
        return type(x) in (int, float)
    if name == "integer":
        return type(x) is int
    return isinstance(x, _TYPES[name])


def _valid(x, schema, root):
    """A JSON Schema validator for the keywords of :data:`_KNOWN_KEYWORDS` (enough for ours)."""
    if "$ref" in schema:
        return _valid(x, root["$defs"][schema["$ref"].rsplit("/", 1)[1]], root)
    if "anyOf" in schema and not any(_valid(x, s, root) for s in schema["anyOf"]):
        return False
    checks = [
        "type" not in schema or _is_type(x, schema["type"]),
        "enum" not in schema or x in schema["enum"],
    ]
    if _is_type(x, "number"):
        checks += [x >= schema.get("minimum", -math.inf), x > schema.get("exclusiveMinimum", -math.inf)]
    if isinstance(x, str):
        checks += [len(x) >= schema.get("minLength", 0),
                   "pattern" not in schema or re.search(schema["pattern"], x) is not None]
    if isinstance(x, list):
        checks += [len(x) >= schema.get("minItems", 0)]
        checks += [_valid(item, schema["items"], root) for item in x if "items" in schema]
    if isinstance(x, dict):
        checks += [k in x for k in schema.get("required", ())]
        for key, value in x.items():
            if key in schema.get("properties", {}):
                checks.append(_valid(value, schema["properties"][key], root))
                continue
            patterns = [s for p, s in schema.get("patternProperties", {}).items() if re.search(p, key)]
            if patterns:
                checks += [_valid(value, s, root) for s in patterns]
            elif isinstance(schema.get("additionalProperties"), dict):
                checks.append(_valid(value, schema["additionalProperties"], root))
            elif "patternProperties" in schema:
                checks.append(False)
    return all(checks)


def _schema(kind):
    name, data = json_schema(kind)
    return name, json.loads(data)


def test_every_topic_kind_with_a_payload_has_a_draft_2020_schema_in_the_known_keywords():
    assert set(MESSAGE_MODELS) == {"sensor", "command", "estimate", "params", "event", "truth"}
    for kind in MESSAGE_MODELS:
        name, schema = _schema(kind)
        assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
        assert schema["type"] == "object" and schema["title"] == name
        assert _keywords(schema) <= _KNOWN_KEYWORDS, kind
    assert _schema("sensor")[1]["required"] == ["t", "kind", "value"]
    assert _schema("estimate")[1]["required"] == [
        "t", "seq", "position", "velocity", "var_position", "var_velocity", "sensors", "mode"]
    assert _schema("event")[1]["required"] == ["t", "type"]


def test_encoded_messages_satisfy_their_schemas():
    payloads = {
        "estimate": encode_estimate(EST),
        "params": encode_params(PARAMS),
        "event": encode_event(EVENT),
        "sensor": encode_sample(SensorSample(2.0, "acceleration", (1.0, 2.0), seq=9, std=(0.1, 0.2))),
        "truth": encode_truth(Truth(3.0, (1.0,), (0.1,))),
        "command": encode_command(Command("sensor_off", "gnss", 5.0)),
    }
    for kind, data in payloads.items():
        _, schema = _schema(kind)
        assert _valid(json.loads(data), schema, schema), kind


@pytest.mark.parametrize(("kind", "payload"), [
    ("sensor", {"t": 1, "kind": "position", "value": 3}),
    ("sensor", {"t": 1, "kind": "velocity", "value": [3, 4], "seq": 2, "std": 0.5, "later": "field"}),
    ("estimate", json.loads(encode_estimate(EST))),
    ("command", {"type": "reset"}),
])
def test_schemas_accept_the_scalar_shorthand_and_additions(kind, payload):
    _, schema = _schema(kind)
    assert _valid(payload, schema, schema)


@pytest.mark.parametrize(("kind", "payload"), [
    ("sensor", {"t": 1, "kind": "altitude", "value": 3}),
    ("sensor", {"t": 1, "kind": "position", "value": []}),
    ("sensor", {"t": 1, "kind": "position", "value": ["3"]}),
    ("sensor", {"t": 1, "kind": "position", "value": 1, "std": 0}),
    ("sensor", {"kind": "position", "value": 1}),
    ("estimate", {**json.loads(encode_estimate(EST)), "var_position": [-1.0, 1.0]}),
    ("estimate", {**json.loads(encode_estimate(EST)), "sensors": ["a b"]}),
    ("params", {"t": 1, "motion": {"C2": {"value": 1}}, "sensors": {}}),
    ("params", {"t": 1, "motion": {}, "sensors": {"bad name": {}}}),
    ("event", {"t": 1, "type": ""}),
    ("command", {"type": "reset", "sensor": "a/b"}),
])
def test_schemas_reject_what_the_models_reject(kind, payload):
    _, schema = _schema(kind)
    assert not _valid(payload, schema, schema)
    with pytest.raises(ValueError):
        MESSAGE_MODELS[kind].model_validate(payload)


# ---------------------------------------------------------------- key expressions


@pytest.mark.parametrize(("args", "key"), [
    (("adaptnav", "v1", "sensor", "gnss1"), "adaptnav/v1/sensor/gnss1"),
    (("adaptnav", "v1", "alive", "gnss1"), "adaptnav/v1/alive/gnss1"),
    (("adaptnav", "AUV-7_b", "estimate"), "adaptnav/AUV-7_b/estimate"),
    (("fleet/north", "v1", "params"), "fleet/north/v1/params"),
    (("p", "v", "command"), "p/v/command"),
    (("p", "v", "event"), "p/v/event"),
    (("p", "v", "truth"), "p/v/truth"),
    (("p", "v", "state"), "p/v/state"),
])
def test_topics_are_built_and_taken_apart(args, key):
    assert topic(*args) == key
    prefix, vehicle, kind, *sensor = args
    assert parse_topic(key) == TopicParts(prefix, vehicle, kind, sensor[0] if sensor else None)


@pytest.mark.parametrize("args", [
    ("adaptnav", "v 1", "estimate"),
    ("adaptnav", "", "estimate"),
    ("adaptnav", "x" * 65, "estimate"),
    ("adaptnav", "v1/v2", "estimate"),
    ("adaptnav", "v*", "estimate"),
    ("adaptnav", "vé", "estimate"),
    ("", "v1", "estimate"),
    ("a//b", "v1", "estimate"),
    ("adaptnav/", "v1", "estimate"),
    ("adaptnav", "v1", "sensor"),
    ("adaptnav", "v1", "sensor", "gnss/1"),
    ("adaptnav", "v1", "estimate", "gnss"),
    ("adaptnav", "v1", "estimates"),
])
def test_bad_names_and_kinds_are_refused(args):
    with pytest.raises(ValueError):
        topic(*args)


@pytest.mark.parametrize("key", [
    "adaptnav/v1/sensor", "adaptnav/v1/sensor/", "adaptnav/v 1/sensor/gnss", "adaptnav/v1/sensor/gnss 1",
    "adaptnav/v1/estimates", "v1/estimate", "adaptnav/v1/sensor/a/b", "/v1/estimate", "adaptnav//estimate",
    "adaptnav/v1/alive/" + "s" * 65, "", "adaptnav/**", "adaptnav/v1/estimate/extra",
])
def test_keys_that_are_not_wire_v1_parse_to_none(key):
    assert parse_topic(key) is None


def test_name_rule_is_64_ascii_letters_digits_dash_underscore():
    assert is_name("a" * 64) and is_name("A-z_09") and not is_name("a" * 65)
    assert not is_name("a.b") and not is_name(None) and not is_name("a\n")


# ---------------------------------------------------------------- the hot paths agree with the general ones


def _json_estimate(e):
    """The Estimate payload as the JSON encoder writes it, with the encoder's own checks (the reference)."""
    if not (len(e.position) == len(e.velocity) == len(e.var_position) == len(e.var_velocity) > 0):
        raise ValueError("axes")
    if min(e.var_position) < 0 or min(e.var_velocity) < 0:
        raise ValueError("negative")
    payload = {"t": e.t, "seq": e.seq, "position": e.position, "velocity": e.velocity,
               "var_position": e.var_position, "var_velocity": e.var_velocity, "sensors": e.sensors,
               "mode": e.mode}
    return json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()


def _outcome(f, *args):
    """What ``f(*args)`` returns, or the type of what it raises."""
    try:
        return f(*args)
    except Exception as error:
        return type(error)


def _random_float(rng):
    return rng.choice([
        lambda: rng.uniform(-1e4, 1e4),
        lambda: rng.choice([-1, 1]) * 10 ** rng.uniform(-324, 308.25),
        lambda: float(rng.randint(-10**17, 10**17)),
        lambda: rng.choice([0.0, -0.0, 5e-324, -5e-324, 1.7976931348623157e308, 1e16, 1e-5, 1e22, 0.1]),
        lambda: rng.choice([math.nan, math.inf, -math.inf]) if rng.random() < 0.05 else 1.5,
    ])()


def _same_payload(ours, reference):
    """Both bytes with equal JSON values (field order included), or the same exception type."""
    if isinstance(ours, bytes) and isinstance(reference, bytes):
        return list(json.loads(ours).items()) == list(json.loads(reference).items())
    return ours == reference


def _random_estimate(rng):
    axes = rng.choice([1, 1, 2, 2, 3, 4])
    n = axes if rng.random() > 0.02 else axes + 1

    def row(non_negative=False):
        values = [_random_float(rng) for _ in range(n if rng.random() < 0.5 else axes)]
        if non_negative and rng.random() < 0.97:
            values = [abs(v) for v in values]
        if rng.random() < 0.3:
            values = [values[0]] * len(values)  # a covariance shared by the axes
        return tuple(values)

    sensors = rng.choice([(), ("gnss",), ("gnss", "dvl", "imu"), ("é", 'q"uote', "tab\t", "\u2603")])
    mode = rng.choice(["normal", "initializing", "degraded \\ \n", "ünïcode"])
    return Estimate("v", _random_float(rng), rng.randint(0, 10**12), row(), row(), row(True), row(True),
                    sensors, mode)


def test_estimate_payloads_hold_the_json_encoders_values_for_random_estimates():
    rng = random.Random(2)
    outcomes = Counter()
    for _ in range(20000):
        e = _random_estimate(rng)
        ours, reference = _outcome(encode_estimate, e), _outcome(_json_estimate, e)
        assert _same_payload(ours, reference), e
        outcomes[type(ours).__name__] += 1
    assert outcomes["bytes"] > 10000 and outcomes["type"] > 1000  # both well-formed and refused ones


def _reference_with_extras(e):
    """An Estimate payload with optional fields as the JSON encoder writes it, refusing any non-finite
    number wherever it is nested (the reference)."""
    required = json.loads(_json_estimate(e))
    return json.dumps({**required, **e.extras}, separators=(",", ":"), allow_nan=False).encode()


def _random_extras(rng):
    def leaf():
        if rng.random() < 0.03:
            return rng.choice([NAN, INF, -INF, np.float64(NAN)])
        return rng.choice([_random_float(rng), None, rng.randint(0, 9), "null", True])

    def nested(depth):
        if depth == 0 or rng.random() < 0.4:
            return leaf()
        if rng.random() < 0.5:
            return [nested(depth - 1) for _ in range(rng.randint(0, 3))]
        return {f"k{i}": nested(depth - 1) for i in range(rng.randint(0, 3))}

    return {name: nested(3) for name in rng.sample(["budget", "self_check", "time_to_tolerance", "cov"],
                                                    rng.randint(1, 3))}


def test_estimate_optional_fields_are_written_as_the_json_encoder_does_and_never_non_finite():
    rng = random.Random(7)
    outcomes = Counter()
    for _ in range(5000):
        e = EST._replace(extras=_random_extras(rng))
        ours, reference = _outcome(encode_estimate, e), _outcome(_reference_with_extras, e)
        assert _same_payload(ours, reference), e
        outcomes[type(ours).__name__ if isinstance(ours, bytes) else ours.__name__] += 1
        if isinstance(ours, bytes):
            outcomes["with null"] += b"null" in ours
    assert outcomes["bytes"] > 1000 and outcomes["ValueError"] > 300 and outcomes["with null"] > 500, outcomes


@pytest.mark.parametrize("extras", [
    {"budget": {"fluctuation": [0.5, NAN]}},
    {"self_check": [1.0, INF]},
    {"time_to_tolerance": [None, -INF]},  # next to a null that is meant
    {"deep": [[[{"x": NAN}]]]},
])
def test_a_non_finite_optional_field_is_refused(extras):
    with pytest.raises(ValueError, match="non-finite optional field"):
        encode_estimate(EST._replace(extras=extras))


def test_a_null_optional_field_is_written_as_null():
    payload = encode_estimate(EST._replace(extras={"time_to_tolerance": [None, 2.5]}))
    assert payload.endswith(b',"mode":"normal","time_to_tolerance":[null,2.5]}')


def test_an_estimate_that_cannot_be_encoded_is_counted_and_not_published():
    from adaptnav.wire.ingest import Ingest

    ingest = Ingest(prefix="adaptnav")
    outputs = [EST._replace(extras={"budget": [NAN]}), EST._replace(var_velocity=(NAN, 0.0)), EST]
    published = ingest.encode_for("adaptnav", "v1", outputs)
    assert [p.payload for p in published] == [encode_estimate(EST)]
    assert ingest.stats.unpublishable == 2 and ingest.stats.estimates == 1


class _Name(str):
    pass


@pytest.mark.parametrize("e", [
    Estimate("v", 1.0, 2, (1,), (2,), (3,), (4,), ("a",), "m"),  # integers
    Estimate("v", 1, 2, (1.0,), (2.0,), (3.0,), (4.0,), ("a",), "m"),
    Estimate("v", 1.0, True, (1.0,), (2.0,), (3.0,), (4.0,), ("a",), "m"),  # booleans
    Estimate("v", 1.0, 2, (True,), (2.0,), (3.0,), (4.0,), ("a",), "m"),
    Estimate("v", np.float64(1.5), 2, (np.float64(-0.0),), (2.0,), (np.float64(3.0),), (4.0,), ("a",), "m"),
    Estimate("v", 1.0, 2, [1.0, 2.0], [2.0, 3.0], [3.0, 3.0], [4.0, 4.0], ["a", "b"], "m"),  # lists
    Estimate("v", 1.0, 2, (1.0,), (2.0,), (3.0,), (4.0,), ("a", None, 3), "m"),  # not names
    Estimate("v", 1.0, 2, (1.0,), (2.0,), (3.0,), (4.0,), (["a"],), "m"),  # unhashable
    Estimate("v", 1.0, 2, (1.0,), (2.0,), (3.0,), (4.0,), ("a",), None),
    Estimate("v", 1.0, 2, (1e308,), (1e308,), (1e308,), (1e308,), ("a",), "m"),  # a sum that overflows
    Estimate("v", 1.0, 2, (1.0,), (2.0,), ("3",), (4.0,), ("a",), "m"),
])
def test_estimates_with_odd_types_encode_as_the_json_encoder_does(e):
    assert _same_payload(_outcome(encode_estimate, e), _outcome(_json_estimate, e))


def test_numpy_numbers_and_string_subclasses_are_written_by_value():
    e = Estimate("v", 1.0, np.int64(2), (np.float32(0.5),), (2.0,), (3.0,), (4.0,), (_Name("a"),), _Name("m"))
    assert json.loads(encode_estimate(e)) == {"t": 1.0, "seq": 2, "position": [0.5], "velocity": [2.0],
                                              "var_position": [3.0], "var_velocity": [4.0], "sensors": ["a"],
                                              "mode": "m"}


def _random_sample_payload(rng):
    """A JSON object, mostly a well-formed SensorSample, often not, in many spellings."""
    def number():
        return rng.choice([_random_float(rng), rng.randint(-5, 5), True, False, 10**400])

    def anything():
        return rng.choice([None, "x", "1.5", [], {}, [1.0], {"a": 1}, number()])

    m = {}
    if rng.random() < 0.97:
        m["t"] = rng.uniform(0, 1e5) if rng.random() < 0.5 else rng.choice([_random_float(rng), anything()])
    if rng.random() < 0.97:
        m["kind"] = rng.choice(["position", "velocity", "acceleration"] * 5 + ["Position", "", 3, ["position"]])
    if rng.random() < 0.97:
        value = [rng.choice([_random_float(rng), _random_float(rng), number(), anything()])
                 for _ in range(rng.choice([0, 1, 2, 2, 3]))]
        if rng.random() < 0.5:
            value = [_random_float(rng) for _ in value]
        m["value"] = rng.choice([value, value, value[0] if value else 1.0, anything()])
    if rng.random() < 0.5:
        m["seq"] = rng.choice([rng.randint(0, 99), -1, 1.0, True, "4", None])
    if rng.random() < 0.3:
        m["std"] = rng.choice([[0.1] * 2, [1.0], 0.5, [0.0, 1.0], [-1.0], "x", None, [True, 1]])
    if rng.random() < 0.1:
        m["later"] = {"field": [1, 2]}
    keys = list(m)
    rng.shuffle(keys)
    text = json.dumps({k: m[k] for k in keys}, separators=rng.choice([(",", ":"), (", ", ": ")]))
    return rng.choice([
        lambda: text.encode(), lambda: text.encode(), lambda: text, lambda: f" {text}\n".encode(),
        lambda: text.encode() + b"x", lambda: text.encode("utf-16"), lambda: text.encode("utf-16-le"),
        lambda: b"\xef\xbb\xbf" + text.encode(), lambda: bytearray(text.encode()), lambda: text.encode()[:-1],
    ])()


def test_parse_sample_decides_as_the_restated_contract_on_random_payloads():
    rng = random.Random(5)
    outcomes = Counter()
    for _ in range(20000):
        data = _random_sample_payload(rng)
        ours = parse_sample(bytes(data) if isinstance(data, bytearray) else data)
        reference = _sample_t_and_axes(data, limits=False)
        assert isinstance(ours, SensorSample) == (reference is not None), data
        if reference is not None:
            assert (ours.t, len(ours.value)) == reference
            value = json.loads(data)["value"]
            assert list(ours.value) == (value if isinstance(value, list) else [value])
            assert all(type(x) is float for x in (ours.t, *ours.value))
        outcomes[ours.code if isinstance(ours, Rejection) else "accepted"] += 1
    assert outcomes["accepted"] > 4000 and len(outcomes) >= 8, outcomes
