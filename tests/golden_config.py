"""The replay the golden test pins: the behaviour of every role as it was before the roles were split
out, chosen explicitly (fixed parameters, the innovation gate, the filters' own covariance)."""
from adaptnav.apps.replay import replay
from adaptnav.config import EngineConfig

PINNED = EngineConfig(tuning="fixed", structure="gate", accuracy="covariance")


def golden_replay(inp, out):
    return replay(inp, out, PINNED)
