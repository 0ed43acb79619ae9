"""`adaptnav bench learning` measures what it says: both replays of the same samples, the stall of
every sample, and what the default roles learned (against the stream's truth)."""

from adaptnav.apps.bench.learning import measure, scenario


def test_the_learning_benchmark_replays_both_ways_and_learns_the_two_meters():
    sc = scenario("two_1hz", quick=True)
    cost = measure("two_1hz", repeat=1, quick=True)
    assert cost.samples == 2 * round(sc.duration)  # two sensors at 1 Hz
    assert cost.fixed > 0.0 and cost.default > 0.0
    assert 0.0 < cost.stall_p999 <= cost.stall
    assert set(cost.learned) == {"gnss", "radio"}
    for value, se, truth in cost.learned.values():
        # 18 min of two position meters 100x apart in noise: each level within a factor 2 of the truth,
        # with an SE below a third of it
        assert truth / 2.0 < value < 2.0 * truth
        assert 0.0 < se < value / 3.0
