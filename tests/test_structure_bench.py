"""``adaptnav bench structure`` measures what it says: one case, one run, through the shared harness."""

import numpy as np
from bench_parts import CASES, FDI, GATE, MAHALANOBIS, Case, run_case, worst_excursion


def test_the_bias_case_is_measured_against_the_ideal_filter():
    case = next(c for c in CASES if c.scenario == "structure_bias3")
    r = run_case(case, runs=1)
    fdi, gate = r.result.row(FDI, "whole"), r.result.row(GATE, "whole")
    assert fdi.efficiency > 0.9 and gate.efficiency < 0.2  # the gate follows the faulty meter
    assert r.result.row(MAHALANOBIS, "whole") is not None
    (found,) = r.detections[FDI]
    assert found.delay is not None and 0.0 <= found.delay < 30.0 and found.samples == round(found.delay) + 1
    assert r.detections[GATE][0].delay is None
    assert r.false_alarms[FDI] == 0
    assert r.excursion[FDI] < 3.0 < r.excursion[GATE]


def test_a_scheduled_case_switches_by_the_configuration():
    case = Case("scheduled", "schedule_vpv", "scheduled")
    sc = case.load()
    assert all(not s.announced for v in sc.vehicles for s in v.sensors)
    assert [(s.t, s.on) for s in case.schedule(sc)] == [(300.0, True), (900.0, False)]


def test_the_excursion_is_the_rms_error_over_the_rms_predicted_sigma_after_a_switch():
    t = np.arange(200.0)
    err = np.where(t >= 100.0, 6.0, 1.0)
    var = np.ones_like(t) * 4.0
    ratio, when = worst_excursion(t, err, var, [0.0, 100.0], window=50.0)
    assert ratio == 3.0 and when == 100.0
