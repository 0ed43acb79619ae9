"""The accuracy seam (book section 12.6): from the filters' covariance to the published variance.

The vehicle calls :meth:`AccuracyIndicator.indicate` for every estimate it publishes, with its
:class:`~adaptnav.filters.bank.FilterBank` and the :class:`~adaptnav.models.state.ParamState` in
use (whose standard errors say how sure the parameters are) and the filters' own variances; the
:class:`Indication` it returns
gives the estimate's predicted error variances and may add optional Estimate fields (an error
budget, the covariance, a tolerance forecast). It sees final samples once, in time order, through
:meth:`~AccuracyIndicator.observe` (for a self-check), and may answer with events. It changes
nothing in the filters.

Optional Estimate fields (``Indication.extras``) are JSON-able and hold finite numbers only (``null``
where a value does not exist, e.g. no tolerance crossing within the horizon). The names in use:

* ``cov_position_velocity``: per axis, the covariance of the position and velocity errors (with
  ``var_position`` and ``var_velocity``, the full 2x2 covariance of each axis);
* ``budget``, ``budget_velocity``: per part (``fluctuation``, ``systematic``, ``initial``,
  ``parameters``, ``self_check``), the share of the published variance per axis (12.20)-(12.23);
* ``self_check``: per axis, the factor by which the self-check widened the position variance;
* ``time_to_tolerance``: per axis, seconds until the predicted RMS error reaches the tolerance;
* ``systematic_rms``: per sensor, the B per axis of its systematic error as its configured source
  gives it ((a)/(b)/(c) of section 12.6, (12.24)).

An indicator must accept its own :meth:`~AccuracyIndicator.snapshot` in
:meth:`~AccuracyIndicator.restore` on a new instance built by ``from_config`` with the same
configuration, and continue exactly.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple, Protocol

from adaptnav.filters.bank import FilterBank
from adaptnav.models.state import ParamState
from adaptnav.tuning.seam import Observation
from adaptnav.types import Event


class Indication(NamedTuple):
    """The predicted error variances per axis of one estimate, and optional Estimate fields."""

    var_position: tuple[float, ...]
    var_velocity: tuple[float, ...]
    extras: Mapping[str, Any] | None = None


class AccuracyIndicator(Protocol):
    """Turns the filters' covariance (and the parameters' standard errors) into the published variance.

    An indicator subclasses this class to take the defaults of its two flags."""

    observes: bool = True
    """Whether it looks at final samples at all (False: :meth:`observe` is not called, unless the
    vehicle's tuner observes them)."""
    passthrough: bool = False
    """Whether its indication is always the filters' own variances (then the vehicle takes those as
    they are and does not call :meth:`indicate`)."""

    def indicate(self, bank: FilterBank, params: ParamState, mode: str, filtered: Indication) -> Indication:
        """The accuracy of the estimate the vehicle is about to publish (never negative, never NaN);
        ``filtered`` holds the filters' own variances of it."""
        ...

    def observe(self, observation: Observation, params: ParamState) -> list[Event]:
        """Take one final sample (for a self-check of the indication); returns events, if any."""
        ...

    def snapshot(self) -> dict:
        ...

    def restore(self, snap: dict) -> None:
        ...
