"""The replay the golden test pins: today's behaviour of every role."""
from adaptnav.apps.replay import replay


def golden_replay(inp, out):
    return replay(inp, out)
