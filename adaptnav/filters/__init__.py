"""Running estimators: the continuous-discrete Kalman filter and the book's fixed-gain filters."""

from adaptnav.filters.discretize import DiscretizationCache, van_loan
from adaptnav.filters.fixed_gain import (
    FixedGainFilter,
    complementary_filter,
    complementary_with_bias,
    from_observer,
    position_filter,
)
from adaptnav.filters.kalman import DIFFUSE_VARIANCE, ContinuousDiscreteKF, UpdateResult

__all__ = [
    "DIFFUSE_VARIANCE",
    "ContinuousDiscreteKF",
    "DiscretizationCache",
    "FixedGainFilter",
    "UpdateResult",
    "complementary_filter",
    "complementary_with_bias",
    "from_observer",
    "position_filter",
    "van_loan",
]
