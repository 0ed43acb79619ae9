"""The retune policy (adaptnav.tuning.policy): the dead band against values that were learned or
configured, and a kind's default white level replaced by the first learned estimate that differs from
it by one SE."""

from __future__ import annotations

import math

from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import ParamState
from adaptnav.settings.tuning import TuningSettings
from adaptnav.tuning.estimates import Learned
from adaptnav.tuning.policy import RetunePolicy


def _params(source: str, sigma2: float = 1e6) -> ParamState:
    return ParamState.uniform(MotionParams(), 1).with_sensor("s", SensorParams(kind="position", sigma2=sigma2),
                                                            source)


def _propose(params: ParamState, value: float, se_log: float):
    estimates = {("s", "sigma2"): [Learned(value, se_log, True, 8, "first guess")]}
    return RetunePolicy(TuningSettings()).propose(estimates, params, 10.0, 0.0, {"method": "first guess"})


def test_a_default_white_level_gives_way_to_a_learned_one_beyond_one_se():
    """A kind's default (source "prior") is no information: an estimate 2 SE away replaces it; the same
    estimate against a configured (or learned) value is inside the z_retune = 3 SE dead band."""
    se = 0.8
    value = 1e6 * math.exp(-2.0 * se)  # 2 SE below the value in use
    replaced = _propose(_params("prior"), value, se)
    assert replaced is not None and replaced.sensors["s"][0].sigma2 == value
    assert _propose(_params("config"), value, se) is None
    assert _propose(_params("learned"), value, se) is None


def test_within_one_se_or_twenty_percent_nothing_changes():
    """One SE is a difference the data do not show; 15 % is one the filter would not notice (§6.5)."""
    assert _propose(_params("prior"), 1e6 * math.exp(-0.7), 0.8) is None
    assert _propose(_params("prior"), 0.85e6, 0.01) is None
    learned = _propose(_params("learned"), 1e6 * math.exp(-3.5 * 0.1), 0.1)
    assert learned is not None  # 3.5 SE beyond a learned value: changed


def test_a_value_the_data_do_not_determine_reports_at_most_a_factor_e():
    """A not-learned value keeps the value in use, and its SE is capped at a factor e (its posterior SD,
    about a default's prior SD of 7 in the log, would inflate a published variance that folds it in); a
    learned value reports its own SE."""
    m = MotionParams()
    estimates = {("s", "sigma2"): [Learned(2.0e5, 0.1, True, 300, "whittle")],
                 ("motion", "C2"): [Learned(m.C2 * 50.0, 7.0, False, 300, "whittle")]}
    p = RetunePolicy(TuningSettings()).propose(estimates, _params("learned"), 10.0, 0.0, {"method": "spectral fit"})
    assert p is not None and p.motion is None
    assert p.se[("motion", "C2")][0] == m.C2 * 1.0
    assert math.isclose(p.se[("s", "sigma2")][0], 2.0e5 * 0.1)
