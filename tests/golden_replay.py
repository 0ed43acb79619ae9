"""Digests of replay outputs of every built-in scenario, clean and salted (the golden test's data).

Run as a script to write ``tests/golden/replay.json`` anew; the test compares the code against it.
"""
import hashlib
import json
import sys
from collections import defaultdict
from pathlib import Path

from contract import _messages, record_scenario

GOLDEN = Path(__file__).parent / "golden" / "replay.json"


DIGITS = 9
"""Significant digits a number is pinned to (a float64 carries about 16; the filters are stable, so the
last bits that another library version changes stay there)."""


def _rounded(value):
    if isinstance(value, float):
        return float(f"{value:.{DIGITS}g}")
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    return value


def output_digests(path) -> dict[str, dict]:
    """Per output kind (estimate, params, event): message count and the SHA-256 of every
    (topic, log_time, payload) in log-time order, each payload as canonical JSON (keys sorted, numbers
    rounded to :data:`DIGITS` significant digits and written as Python writes them: the same numbers
    whatever the encoder's way of writing exponents, and whatever the last binary digits a numpy,
    scipy or BLAS version leaves in a float). An event counts by its wire-v1 fields (t, type, sensor,
    detail), so that optional fields added to events (``code``) leave it as it was."""
    hashes: dict[str, hashlib._Hash] = defaultdict(hashlib.sha256)
    counts: dict[str, int] = defaultdict(int)
    for topic, log_time, data in _messages(path):
        kind = topic.rsplit("/", 1)[-1]
        h = hashes[kind]
        message = json.loads(data)
        if kind == "event":
            message = [message["t"], message["type"], message["sensor"], message["detail"]]
        data = json.dumps(_rounded(message), sort_keys=True).encode()
        h.update(topic.encode() + b"\0" + str(log_time).encode() + b"\0" + data + b"\n")
        counts[kind] += 1
    return {kind: {"count": counts[kind], "sha256": hashes[kind].hexdigest()} for kind in sorted(hashes)}


def golden_case(tmp: Path, name: str, salted: bool, replay) -> dict[str, dict]:
    inp, out = tmp / f"{name}-{salted}.mcap", tmp / f"{name}-{salted}-out.mcap"
    record_scenario(inp, name, salted)
    replay(inp, out)
    return output_digests(out)


if __name__ == "__main__":
    import tempfile

    from golden_config import golden_replay

    from adaptnav.sim import builtin_scenarios

    cases = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in builtin_scenarios():
            for salted in (False, True):
                key = f"{name}/{'salted' if salted else 'clean'}"
                cases[key] = golden_case(Path(tmp), name, salted, golden_replay)
                print(key, file=sys.stderr)
    GOLDEN.write_text(json.dumps(cases, indent=1, sort_keys=True) + "\n")
