"""The efficiency benchmark's yardstick: the independent reference filter and the engine agree when
both know the true parameters, and mistuned priors lose efficiency."""

import pytest
from bench_parts import efficiency_rows


def test_engine_with_true_priors_is_the_ideal_filter_and_mistuning_costs():
    rows = {r.priors: r for r in efficiency_rows(runs=3, scenarios=("aircraft_position",), duration=1200.0)}
    # Two different implementations of the optimal filter: equal MSE to the reference's large-prior
    # approximation of the diffuse start.
    assert rows["true priors"].efficiency == pytest.approx(1.0, abs=1e-3)
    assert rows["sigma x10"].efficiency < 0.5
    assert rows["sigma /10"].efficiency < 0.8
    assert rows["sigma /10"].nees > 10.0  # overconfident priors show in the calibration too
