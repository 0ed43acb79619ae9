"""The operating mode an estimate is published with (wire-v1 ``Estimate.mode``).

``normal`` while a position sensor is in use; ``dead_reckoning`` with only velocity meters or
accelerometers (ch. 8: the error grows with time); ``memory`` with none (ch. 5: extrapolation from
the past); ``initializing`` while the coordinate has not been observed yet (its prior is diffuse).
"""

from __future__ import annotations

from collections.abc import Collection

from adaptnav.types import Mode


def steady_mode(kinds_in_use: Collection[str]) -> Mode:
    """The mode of a structure that uses sensors of these kinds, once it is initialised."""
    if not kinds_in_use:
        return Mode.MEMORY
    return Mode.NORMAL if "position" in kinds_in_use else Mode.DEAD_RECKONING
