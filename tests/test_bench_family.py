"""The randomized family of ``adaptnav bench family``: the shares and ranges its documentation states,
counted over many drawn streams (no simulation), and the split of training and held-out seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from bench_parts import family_seeds, family_streams


@pytest.fixture(scope="module")
def streams():
    return [family_streams.draw_stream(seed) for seed in range(1, 601)]


def _share_within(hits: list[bool], share: float) -> None:
    n = len(hits)
    se = math.sqrt(share * (1 - share) / n)
    assert abs(np.mean(hits) - share) < 4 * se, (np.mean(hits), share, n)


def test_half_of_the_sensors_have_a_slow_error_and_the_rest_none(streams):
    sensors = [s for st in streams for s in st.sensors if s.kind != "fixes"]
    _share_within([s.has_slow for s in sensors], family_streams.SLOW_SHARE)


def test_events_come_in_their_stated_shares(streams):
    for event in ("fault", "sigma_step"):
        _share_within([event in st.events for st in streams], family_streams.EVENT_SHARES[event])


def test_the_defaults_are_the_truth_no_more_often_than_chance(streams):
    c2 = np.log10([c for st in streams for c in st.C2]) - 2.0
    beta = np.log10([b for st in streams for b in st.beta]) + 3.0
    for x in (c2, beta):
        assert x.min() >= -2.0 and x.max() <= 2.0
        # log-uniform over four decades: within 1.5x of the default on 2 log10(1.5) / 4 = 8.8 % of axes
        _share_within(list(np.abs(x) < math.log10(1.5)), 2 * math.log10(1.5) / 4)


def test_every_stream_has_a_position_meter_and_fits_its_sample_budget(streams):
    for st in streams:
        assert 1 <= st.axes <= 4 and 2 <= len(st.sensors) <= 5
        assert any(s.kind == "position" for s in st.sensors)
        assert sum(s.rate for s in st.sensors) * st.duration <= family_streams.MAX_SAMPLES + 1e-6
        assert family_streams.MIN_DURATION <= st.duration <= 10800.0


def test_training_and_held_out_seeds_never_meet():
    train = set(family_seeds("train", 0, 50))
    test = set(family_seeds("test", 0, 50))
    assert not train & test
    with pytest.raises(ValueError):
        family_seeds("test", family_streams.TRAINING_SEEDS - 10, 20)
